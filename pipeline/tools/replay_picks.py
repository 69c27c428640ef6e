"""``freegrasp bench replay``: an episode run's recorded picks, executed again in a fresh world.

Each episode record (``eval episodes --out RUN``: ``RUN/episodes/<row>/episode.json``)
keeps, for every step, the grasp the arm executed (``T_world_grasp``, ``width``) and what
came of it. Replaying those grasps in order, in a fresh world of the same scene (the
dataset's ``scenes/scene<id>``), reproduces the run step for step: the simulation is
deterministic. Run on a changed executor, gripper or physics (lift speed, grip force,
contacts), the replay tells which recorded failures the change turns into picks and which
picks it loses, without the perception and the grasper in between.

The replay is open-loop: once a step ends differently than recorded, the bin differs, and
later steps are judged on a bin the recorded grasps were not made for (``diverged``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.records import R_GRASPNET_TCP
from scenes.errors import FreeGraspError


@dataclass(frozen=True)
class ReplayedPick:
    """One executed step: ``recorded`` and ``now`` the executor's reason (``"ok"`` for a
    placed pick); ``diverged`` once an earlier step of the episode ended otherwise."""

    row: str
    step: int
    object_name: str
    recorded: str
    now: str
    recorded_placed: bool
    placed: bool
    diverged: bool

    @property
    def changed(self) -> bool:
        return self.recorded_placed != self.placed or _lost(self.recorded) != _lost(self.now)


def _lost(reason: str) -> bool:
    return "was lost during" in reason


def tcp_pose(T_world_grasp: Sequence[Sequence[float]]) -> np.ndarray:
    """The executor's TCP pose (z approach, x closing) of a recorded graspnet-axes pose."""
    T = np.array(T_world_grasp, dtype=float)
    if T.shape != (4, 4):
        raise FreeGraspError(f"a recorded grasp pose is {T.shape}, not 4 x 4: the episode "
                             "record is damaged; run the episode again")
    T[:3, :3] = T[:3, :3] @ R_GRASPNET_TCP
    return T


def load_episode(path: Path) -> dict[str, Any]:
    """An ``episode.json``, with a clear error for a missing or damaged one."""
    try:
        ep = json.loads(path.read_text())
    except FileNotFoundError:
        raise FreeGraspError(f"{path}: no episode record here; point --run at an "
                             "'eval episodes' output folder") from None
    except (OSError, ValueError) as e:
        raise FreeGraspError(f"{path}: not a readable episode record ({e})") from None
    if not isinstance(ep, dict) or not isinstance(ep.get("steps"), list) \
            or "scene_id" not in (ep.get("meta") or {}):
        raise FreeGraspError(f"{path}: an episode record needs 'steps' and meta.scene_id")
    return ep


def replay_episode(world: Any, ep: dict[str, Any], row: str) -> list[ReplayedPick]:
    """Execute ``ep``'s recorded picks on ``world`` in order (see the module docstring)."""
    margin = float(getattr(getattr(world, "config", None), "preshape_margin", 0.0))
    out: list[ReplayedPick] = []
    diverged = False
    for s in ep["steps"]:
        o = s.get("outcome") or {}
        k = s.get("chosen_grasp")
        if not o.get("executed") or o.get("pushed") or k is None or not s.get("grasps"):
            continue  # a step that moved nothing (or pushed) is not replayed
        g = s["grasps"][k]
        r = world.pick_and_place(tcp_pose(g["T_world_grasp"]), max(float(g["width"]) - margin,
                                                                   0.0),
                                 s.get("chosen_instance"))
        name = str((s.get("decision") or {}).get("class_name") or "?")
        pick = ReplayedPick(row, int(s.get("index", len(out))), name, str(o.get("reason", "")),
                            str(r.reason), bool(o.get("placed")), bool(r.placed), diverged)
        diverged = diverged or pick.changed
        out.append(pick)
    return out


def replay_run(run: Path, dataset: Path | None = None, rows: Iterable[str] | None = None,
               make_world: Callable[[Path], Any] | None = None,
               progress: Callable[[str], None] | None = None) -> list[ReplayedPick]:
    """Replay the episodes of run folder ``run`` (all, or ``rows``: ``row15`` or ``15``) on
    the scenes of ``dataset`` (default: the dataset ``run/run.json`` names)."""
    run = Path(run)
    if not (run / "episodes").is_dir():
        raise FreeGraspError(f"{run}: no episodes/ folder; point it at the --out folder of "
                             "'freegrasp eval episodes'")
    if dataset is None:
        try:
            dataset = Path(json.loads((run / "run.json").read_text())["dataset"])
        except (OSError, ValueError, KeyError):
            raise FreeGraspError(f"{run}: no run.json naming its dataset; pass --dataset") from None
    if make_world is None:
        from robots.world import SimWorld

        make_world = SimWorld.from_folder
    names = sorted((p.name for p in (run / "episodes").glob("row*") if p.is_dir()),
                   key=lambda n: int(n[3:]) if n[3:].isdigit() else 0)
    if rows is not None:
        wanted = [r if str(r).startswith("row") else f"row{r}" for r in rows]
        missing = sorted(set(wanted) - set(names))
        if missing:
            raise FreeGraspError(f"{run}: no episode record for {', '.join(missing)}")
        names = wanted
    out: list[ReplayedPick] = []
    for name in names:
        ep = load_episode(run / "episodes" / name / "episode.json")
        folder = Path(dataset) / "scenes" / f"scene{ep['meta']['scene_id']}"
        if not folder.is_dir():
            raise FreeGraspError(f"{folder}: the scene of {name} is not in {dataset}")
        world = make_world(folder)
        try:
            picks = replay_episode(world, ep, name)
        finally:
            world.close()
        out += picks
        if progress is not None:
            for p in picks:
                mark = "  " if not p.changed else ("+ " if p.placed else "- ")
                progress(f"{mark}{p.row} step {p.step} {p.object_name}: recorded "
                         f"{p.recorded[:60]!r} now {p.now[:60]!r}"
                         + (" (diverged)" if p.diverged else ""))
    return out


def summary(picks: Sequence[ReplayedPick]) -> dict[str, Any]:
    """Counts: picks, placed and lost as recorded and now, and the changed steps before
    any divergence (the comparable ones)."""
    first = [p for p in picks if not p.diverged]
    return {
        "picks": len(picks),
        "placed": {"recorded": sum(p.recorded_placed for p in picks),
                   "now": sum(p.placed for p in picks)},
        "lost": {"recorded": sum(_lost(p.recorded) for p in picks),
                 "now": sum(_lost(p.now) for p in picks)},
        "before_divergence": {"picks": len(first),
                              "won": sum(p.placed and not p.recorded_placed for p in first),
                              "lost": sum(p.recorded_placed and not p.placed for p in first)},
    }
