"""``bench replay``: recorded picks executed again, in order, on a fresh world."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.records import GraspCandidate
from pipeline.tools.replay_picks import replay_run, summary
from scenes.errors import FreeGraspError
from scenes.transforms import rot_z


def _grasp(x: float, yaw: float, width: float) -> dict:
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw)[:3, :3] @ np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)
    T[:3, 3] = (x, 0.0, 0.08)
    return {"T_world_grasp": T.tolist(), "width": width}


def _step(k: int, name: str, reason: str, placed: bool, executed: bool = True,
          grasp: dict | None = None) -> dict:
    return {"index": k, "decision": {"class_name": name}, "chosen_instance": k + 1,
            "grasps": [grasp] if grasp else [], "chosen_grasp": 0 if grasp else None,
            "outcome": {"executed": executed, "placed": placed, "reason": reason,
                        "pushed": False}}


class _World:
    """Answers each pick with the next scripted (placed, reason)."""

    config = SimpleNamespace(preshape_margin=0.01)

    def __init__(self, script: list[tuple[bool, str]]) -> None:
        self.script, self.calls, self.closed = list(script), [], False

    def pick_and_place(self, T, width, expected):  # type: ignore[no-untyped-def]
        self.calls.append((np.array(T), width, expected))
        placed, reason = self.script.pop(0)
        return SimpleNamespace(placed=placed, reason=reason)

    def close(self) -> None:
        self.closed = True


def _run(tmp_path: Path) -> tuple[Path, list[dict]]:
    g0, g2 = _grasp(0.45, 0.3, 0.06), _grasp(0.55, -1.1, 0.085)
    steps = [_step(0, "mug", "ok", True, grasp=g0),
             _step(1, "lemon", "no grasp on mark 3", False, executed=False),
             _step(2, "spray bottle", "object 3 was lost during the lift (moved 197 mm)",
                   False, grasp=g2),
             _step(3, "dice", "ok", True, grasp=g0)]
    ep = tmp_path / "run" / "episodes" / "row7"
    ep.mkdir(parents=True)
    (ep / "episode.json").write_text(json.dumps({"meta": {"scene_id": 4}, "steps": steps}))
    (tmp_path / "ds" / "scenes" / "scene4").mkdir(parents=True)
    (tmp_path / "run" / "run.json").write_text(json.dumps({"dataset": str(tmp_path / "ds")}))
    return tmp_path / "run", steps


def test_recorded_picks_are_executed_in_order_with_the_executors_pose(tmp_path: Path) -> None:
    run, steps = _run(tmp_path)
    worlds: list[_World] = []

    def make(folder: Path) -> _World:
        assert folder == tmp_path / "ds" / "scenes" / "scene4"
        worlds.append(_World([(True, "ok"), (True, "ok"), (False, "closed on nothing")]))
        return worlds[-1]

    picks = replay_run(run, make_world=make)
    w = worlds[0]
    assert w.closed and len(w.calls) == 3  # the step that moved nothing is not replayed
    for (T, width, expected), s in zip(w.calls, [steps[0], steps[2], steps[3]], strict=True):
        g = s["grasps"][0]
        ref = GraspCandidate(np.array(g["T_world_grasp"]), np.eye(4), g["width"], 0.02, 1.0)
        np.testing.assert_allclose(T, ref.T_world_tcp, atol=1e-12)
        assert T[2, 2] == pytest.approx(-1.0)  # the TCP's z is the approach: straight down
        assert width == pytest.approx(g["width"] - 0.01) and expected == s["index"] + 1
    assert [p.step for p in picks] == [0, 2, 3]
    assert [p.changed for p in picks] == [False, True, True]
    assert [p.diverged for p in picks] == [False, False, True]
    r = summary(picks)
    assert r["placed"] == {"recorded": 2, "now": 2} and r["lost"] == {"recorded": 1, "now": 0}
    assert r["before_divergence"] == {"picks": 2, "won": 1, "lost": 0}


def test_a_damaged_or_missing_record_is_a_clear_error(tmp_path: Path) -> None:
    run, _ = _run(tmp_path)
    with pytest.raises(FreeGraspError, match="no episodes/ folder"):
        replay_run(tmp_path / "ds", make_world=lambda f: _World([]))
    with pytest.raises(FreeGraspError, match="no episode record for row9"):
        replay_run(run, rows=["9"], make_world=lambda f: _World([]))
    (run / "episodes" / "row7" / "episode.json").write_text("{not json")
    with pytest.raises(FreeGraspError, match="not a readable episode record"):
        replay_run(run, make_world=lambda f: _World([]))
    (run / "run.json").unlink()
    with pytest.raises(FreeGraspError, match="pass --dataset"):
        replay_run(run, make_world=lambda f: _World([]))
