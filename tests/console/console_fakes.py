"""Fast stand-ins for the console tests: a kinematic world (a pick removes the object under
the grasp and puts it in the blue bin), a name-matching reasoner and a top-down grasper.
Rendering is real (at 320x240), so marks, masks and truth are consistent."""

from __future__ import annotations

import functools
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scene_builders import box_scene

from console.state import Annotation
from pipeline.localize import OracleLocalizer
from pipeline.records import Decision, GraspCandidate, Mask
from pipeline.segment import OracleSegmenter
from pipeline.step import Pipeline
from robots.assets import ARM_JOINT_NAMES
from robots.executor import JointState
from robots.kinematics import ArmKinematics
from robots.pick import PickOutcome
from robots.pick_config import PickConfig
from robots.pick_plan import PickPlan
from robots.pick_preview import PickPreview
from scenes.camera import Intrinsics
from scenes.generate import Scene
from scenes.transforms import pose_to_matrix
from scenes.views import Observation, default_camera, observe

SMALL = Intrinsics(320, 240, 277.128, 277.128, 160.0, 120.0)
S = 0.06


def fake_scene(seed: int = 0) -> Scene:
    """A rubik's cube on a tennis-ball-free floor: a cube, a sponge, a mug (upright), and a
    second cube stacked on the first sponge, so there is one occlusion edge."""
    return box_scene([("rubik's cube", S, (0.45, -0.08, 0.01 + S / 2)),
                      ("sponge", 0.09, (0.55, 0.08, 0.03)),
                      ("rubik's cube", 0.05, (0.55, 0.08, 0.08)),
                      ("mug", 0.09, (0.42, 0.10, 0.06))], seed=seed)


class FakeWorld:
    """The console's world interface without physics."""

    PARK = np.array([-1.534, -1.653, 1.750, -1.668, -np.pi / 2, 0.0])

    def __init__(self, scene: Scene, steps: int = 12, dt: float = 0.0,
                 gate: threading.Event | None = None, slips: int = 0) -> None:
        self.loaded = scene
        self.scene = scene
        self.workcell = scene.workcell
        self.camera = default_camera(scene.workcell, SMALL)
        self.steps, self.dt, self.gate = steps, dt, gate
        self.slips = slips  # picks to come that lose the object in the lift
        self.placed: dict[int, np.ndarray] = {}
        self.picks: list[int | None] = []
        self.q = self.PARK.copy()
        self.t = 0.0
        self.closed = False
        self.refuse = False
        self.config = PickConfig()
        self.planned: list[PickPreview] = []  # plan_pick's answers
        self.ran: list[PickPreview | None] = []  # the plan each pick_and_place was given
        self.pushes: list[tuple[Any, Any, int | None]] = []  # push's calls

    @functools.cached_property
    def kin(self) -> ArmKinematics:
        return ArmKinematics()

    # observation
    def observe(self) -> Observation:
        return Observation.from_view(observe(self.scene, self.camera))

    def joint_state(self) -> JointState:
        return JointState(self.t, self.q.copy(), 0.0, 0.086, "idle", ARM_JOINT_NAMES)

    # objects
    def object_ids(self) -> tuple[int, ...]:
        return tuple(sorted([o.instance for o in self.scene.objects] + list(self.placed)))

    def in_red_bin(self, i: int) -> bool:
        return i not in self.placed

    def in_blue_bin(self, i: int) -> bool:
        return i in self.placed

    def object_pose(self, i: int) -> np.ndarray:
        if i in self.placed:
            return self.placed[i]
        p = self.scene.poses[i]
        return pose_to_matrix(np.asarray(p.position), np.asarray(p.quaternion))

    def model(self, i: int) -> Any:
        return self.loaded.spec(i).model()

    # motion
    def plan_pick(self, T_world_tcp: np.ndarray, width: float | None = None,
                  expected: int | None = None) -> PickPreview:
        """Straight joint moves park -> pre-grasp -> grasp -> lift -> place; refused (at
        the grasp point) when ``refuse`` is set."""
        T = np.asarray(T_world_tcp, dtype=float)
        if self.refuse:
            pv = PickPreview(T, width, expected, self.t, reason="unreachable grasp pose",
                             phase="pre-grasp", where=T[:3, 3])
        else:
            pre, low = self.PARK + 0.2, self.PARK + 0.3
            place = self.PARK - 0.4
            plan = PickPlan(T, 0.0, 0.08, pre, np.array([self.PARK, pre]), np.array([pre, low]),
                            np.array([low, pre]), place, expected, np.array([pre, place]))
            pv = PickPreview(T, width, expected, self.t, plan=plan)
        self.planned.append(pv)
        return pv

    def pick_and_place(self, T_world_tcp: np.ndarray, width: float | None = None,
                       expected: int | None = None, on_joint_state: Any = None,
                       stop: threading.Event | None = None,
                       plan: PickPreview | None = None) -> PickOutcome:
        self.ran.append(plan)
        if plan is not None and not plan.ok:
            return PickOutcome(None, False, False, "P", f"refused: {plan.reason}", refused=True,
                               plan_note="as previewed")
        if self.refuse:
            return PickOutcome(None, False, False, "P", "refused: unreachable grasp pose",
                               refused=True)
        for k in range(self.steps):
            if self.gate is not None:
                self.gate.wait(10.0)
            if stop is not None and stop.is_set():
                return PickOutcome(None, False, False, None, "stopped", stopped=True)
            self.q = self.q + 0.01
            self.t += 1 / 60
            if on_joint_state is not None:
                on_joint_state(JointState(self.t, self.q.copy(), 0.4 * k / self.steps, 0.05,
                                          "move", ARM_JOINT_NAMES))
            if self.dt:
                time.sleep(self.dt)
        view = observe(self.scene, self.camera)
        uv, _ = view.camera.project(np.asarray(T_world_tcp)[:3, 3][None])
        h, w = view.instances.shape
        u, v = np.clip(np.round(uv[0]).astype(int), 0, [w - 1, h - 1])
        held = int(view.instances[v, u]) or None
        self.picks.append(held)
        self.q = self.PARK.copy()
        if held is None:
            return PickOutcome(None, False, False, "P", "closed on nothing")
        if self.slips > 0:
            self.slips -= 1
            return PickOutcome(held, False, False, "P",
                               f"object {held} was lost during the lift (moved 250 mm in the "
                               "gripper)")
        T = np.eye(4)
        T[:3, 3] = (0.15, -0.45, 0.03)
        self.placed[held] = T
        objs = tuple(o for o in self.scene.objects if o.instance != held)
        self.scene = replace(self.scene, objects=objs,
                             poses={k: p for k, p in self.scene.poses.items() if k != held})
        return PickOutcome(held, True, True, None, "ok")

    def push(self, start: Any, end: Any, yaw: float | None = None, lean: float = 0.0,
             expected: int | None = None, on_joint_state: Any = None,
             stop: threading.Event | None = None) -> Any:
        """Records the push and moves nothing (the scene stays as it was)."""
        from robots.push import PushOutcome

        self.pushes.append((tuple(start), tuple(end), expected))
        return PushOutcome(True, "ok", expected=expected, moved=0.0)

    def go_home(self, on_joint_state: Any = None, stop: threading.Event | None = None) -> bool:
        self.q = self.PARK.copy()
        return True

    def reset(self) -> None:
        self.scene, self.placed, self.q = self.loaded, {}, self.PARK.copy()

    def close(self) -> None:
        self.closed = True


class FakeWorlds:
    """World factory of the fakes; remembers what it made."""

    def __init__(self, **kw: Any) -> None:
        self.kw = kw
        self.made: list[tuple[str, Any]] = []

    def generated(self, seed: int, n_objects: int | None, **_: Any) -> FakeWorld:
        self.made.append(("generated", seed))
        return FakeWorld(fake_scene(seed), **self.kw)

    def from_folder(self, folder: Path, **_: Any) -> FakeWorld:
        from scenes.scene_store import load_scene

        scene, _cams = load_scene(Path(folder))
        self.made.append(("folder", Path(folder)))
        return FakeWorld(scene, **self.kw)


class NameReasoner:
    """Picks the first mark whose label occurs in the instruction; 'explode' raises."""

    name = "names"

    def decide(self, obs: Observation, marked: np.ndarray, marks: Any, instruction: str,
               context: Any) -> Decision:
        if "explode" in instruction:
            raise RuntimeError("the reasoner exploded")
        for m in marks:
            if m.label and m.label in instruction:
                return Decision(m.id, m.label, True, f"'{m.label}' is named", target_id=m.id)
        return Decision(None, "", False, "no mark matches the instruction", status="not_found")


class TopGrasper:
    """Three top-down grasps at the mask's 3D centroid (yaw 0, 60, 120 degrees)."""

    name = "top"

    def estimate(self, obs: Observation, mask: Mask) -> list[GraspCandidate]:
        ys, xs = np.nonzero(mask.mask)
        z = obs.depth[ys, xs]
        ok = np.isfinite(z)
        if not ok.any():
            return []
        p = obs.camera.deproject(np.stack([xs[ok], ys[ok]], 1).astype(float), z[ok]).mean(0)
        out = []
        for k, yaw in enumerate(np.radians([0.0, 60.0, 120.0])):
            T = np.eye(4)
            c, s = np.cos(yaw), np.sin(yaw)
            T[:3, 0] = (0.0, 0.0, -1.0)  # approach down
            T[:3, 1] = (c, s, 0.0)  # closing
            T[:3, 2] = np.cross(T[:3, 0], T[:3, 1])
            T[:3, 3] = p
            out.append(GraspCandidate(T, obs.camera.T_cam_world @ T, 0.05, 0.02, 1.0 - 0.1 * k))
        return out


class Recorder:
    """A ConsoleView that keeps what it was told."""

    def __init__(self) -> None:
        self.changes: list[frozenset[str]] = []
        self.notes: list[tuple[str, str, str]] = []
        self.joint_states: list[Any] = []
        self.progress_lines: list[str | None] = []

    def update(self, state: Any, changed: frozenset[str]) -> None:
        self.changes.append(changed)

    def joint_state(self, js: Any, objects: dict) -> None:
        self.joint_states.append(js)

    def notify(self, level: str, title: str, body: str) -> None:
        self.notes.append((level, title, body))

    def progress(self, text: str | None) -> None:
        self.progress_lines.append(text)

    def titles(self, level: str | None = None) -> list[str]:
        return [t for lv, t, _ in self.notes if level is None or lv == level]


def fake_pipeline() -> Pipeline:
    return Pipeline(OracleLocalizer(labelled=True), NameReasoner(), OracleSegmenter(), TopGrasper())


def click(handle: Any, client_id: int | None = 1) -> None:
    """Run a GUI handle's callbacks as a browser click / edit would."""
    from viser import GuiEvent

    for cb in list(handle._impl.update_cb):
        cb(GuiEvent(client=None, client_id=client_id, target=handle))


def record_session(make_controller: Any) -> Any:
    """Three steps: an approved success (mug), an annotated correction, a superseded one."""
    ctl, _ = make_controller()
    ctl.run_step("the mug")
    ctl.wait(30)
    ctl.approve()
    ctl.wait(30)
    ctl.execute()
    ctl.wait(30)
    ctl.run_step("the sponge")  # the operator says: take the cube on top of it first
    ctl.wait(30)
    ctl.annotate(ctl.step_id, Annotation(("S",), "the cube is on it", correct_mark=3,
                                         target_mark=2))
    ctl.run_step("the thing")  # not found; superseded without an answer
    ctl.wait(30)
    ctl.rerun("the rubik's cube")
    ctl.wait(30)
    return ctl
