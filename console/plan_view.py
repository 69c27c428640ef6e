"""The motion preview of an approved step in 3D: the tcp path, a ghost arm that plays it,
and where a refused plan fails.

Nodes under ``/plan``: ``/plan/path`` the tcp path as line segments coloured by phase
(approach, descend, lift, transfer) · ``/plan/grasp`` the grasp pose's axes ·
``/plan/problem`` a red sphere with the refusal at the point where planning failed ·
``/plan/ghost`` a translucent copy of the UR5e + 2F-85 (made on the first plan, so a
console that never plans never sends its meshes twice) posed at one sample of the plan.

:func:`path_segments` is pure geometry; :class:`PlanView` holds the viser handles and
the ghost's position on the plan (a fraction 0..1 of its duration); :meth:`PlanView.play`
runs the ghost through the plan in a thread at the console's playback speed.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import viser

from console.scene_draw import wxyz_from_matrix

PHASE_RGB = {"approach": (70, 130, 255), "descend": (40, 200, 90), "lift": (250, 170, 30),
             "transfer": (170, 90, 230)}
"""Colour of each phase's stretch of the tcp path."""
PROBLEM_RGB = (230, 30, 30)
GHOST_RGBA = (0.45, 0.65, 1.0, 0.35)
GHOST_KEEP = 0.08
"""Share of the arm's triangles the translucent ghost is drawn with (its outline is what
matters)."""
PLAY_HZ = 30.0


def path_segments(tcp: np.ndarray, phase: np.ndarray, names: tuple[str, ...]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Line segments (K-1, 2, 3) joining consecutive tcp points (K, 3) [m] and their colours
    (K-1, 2, 3) uint8, each in the colour of the phase its end point belongs to."""
    tcp = np.asarray(tcp, dtype=np.float32)
    if len(tcp) < 2:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    seg = np.stack([tcp[:-1], tcp[1:]], axis=1)
    rgb = np.array([PHASE_RGB.get(names[k], (200, 200, 200)) for k in phase[1:]], np.uint8)
    return seg, np.repeat(rgb[:, None, :], 2, axis=1)


class PlanView:
    """The ``/plan`` nodes of ``server``'s scene."""

    def __init__(self, server: viser.ViserServer, ghost: bool = True) -> None:
        self.server = server
        self.want_ghost = ghost
        self.ghost: Any = None  # console.robot_view.RobotView, made on the first plan
        self.root = server.scene.add_frame("/plan", show_axes=False)
        self.shown: Any = None  # console.state.PlanShown
        self.fraction = 0.0
        self._lock = threading.RLock()
        self._play: threading.Event | None = None
        self._nodes: dict[str, Any] = {}  # the grasp axes and the problem marker, if drawn

    def _drop(self, *names: str) -> None:
        for name in names:
            h = self._nodes.pop(name, None)
            if h is not None:
                h.remove()

    # ------------------------------------------------------------------ showing

    def show(self, shown: Any) -> None:
        """Draw ``shown`` (a :class:`console.state.PlanShown`), or clear with None. The ghost
        starts at the grasp (the end of the descent), or where a refused plan stopped."""
        self.stop()
        with self._lock:
            self.shown = shown
            scene = self.server.scene
            if shown is None:
                self.root.visible = False
                return
            s = shown.samples
            seg, rgb = path_segments(s.tcp, s.phase, s.names)
            scene.add_line_segments("/plan/path", seg, rgb, thickness=4.0,
                                    thickness_units="screen", visible=len(seg) > 0)
            pv = shown.preview
            self._drop("grasp", "problem")
            if pv.plan is not None:
                T = pv.plan.T_grasp
                self._nodes["grasp"] = scene.add_frame(
                    "/plan/grasp", axes_length=0.05, axes_radius=0.003,
                    position=tuple(T[:3, 3]), wxyz=wxyz_from_matrix(T[:3, :3]))
            elif pv.where is not None:
                self._nodes["problem"] = scene.add_icosphere(
                    "/plan/problem", radius=0.012, color=PROBLEM_RGB,
                    position=tuple(float(v) for v in pv.where))
                scene.add_label("/plan/problem/label", f"refused ({pv.phase}): {pv.reason}",
                                position=(0.0, 0.0, 0.03))
            self.root.visible = True
            self.fraction = grasp_fraction(s)
            self._pose()

    def scrub(self, fraction: float) -> None:
        """Put the ghost at ``fraction`` (0..1) of the plan's duration."""
        with self._lock:
            self.fraction = min(max(float(fraction), 0.0), 1.0)
            self._pose()

    def _pose(self) -> None:
        s = self.shown.samples if self.shown is not None else None
        if s is None or not len(s.t) or not self.want_ghost:
            if self.ghost is not None:
                self.ghost.urdf.show_visual = False
            return
        if self.ghost is None:
            from console.robot_view import RobotView

            self.ghost = RobotView(self.server, root="/plan/ghost", colour=GHOST_RGBA,
                                   keep=GHOST_KEEP)
        self.ghost.urdf.show_visual = True
        k = s.index_at(self.fraction)
        # the gripper is open until the grasp closes, then closed on the object
        closed = s.names[s.phase[k]] in ("lift", "transfer")
        self.ghost.show(s.q[k], 0.7 if closed else 0.0)

    # ------------------------------------------------------------------ playing

    def play(self, speed: float = 1.0, on_frame: Any = None) -> bool:
        """Run the ghost from the start to the end of the plan (``speed`` x real time; 0
        plays it in 2 s) in a thread; ``on_frame(fraction)`` after each pose. False when
        there is nothing to play."""
        with self._lock:
            if self.shown is None or not len(self.shown.samples.t):
                return False
            self.stop()
            stop = self._play = threading.Event()
            duration = max(self.shown.samples.duration, 1e-3)
        wall = 2.0 if speed <= 0 else duration / speed

        def run() -> None:
            t0 = time.perf_counter()
            while not stop.is_set():
                f = min((time.perf_counter() - t0) / wall, 1.0)
                self.scrub(f)
                if on_frame is not None:
                    on_frame(f)
                if f >= 1.0:
                    break
                stop.wait(1.0 / PLAY_HZ)

        threading.Thread(target=run, name="plan-play", daemon=True).start()
        return True

    def stop(self) -> None:
        if self._play is not None:
            self._play.set()
            self._play = None


def grasp_fraction(samples: Any) -> float:
    """Where on the plan (0..1) the grasp is: the end of the descent, else the last sample."""
    if not len(samples.t) or samples.duration <= 0:
        return 0.0
    if "descend" in samples.names:
        k = samples.names.index("descend")
        idx = np.nonzero(samples.phase == k)[0]
        if len(idx):
            return float(samples.t[idx[-1]] / samples.duration)
    return 1.0
