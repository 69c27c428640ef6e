"""A pick planned but not executed: what the operator sees after Approve, before Execute.

:func:`preview_pick` runs every check and plan of :mod:`robots.pick_plan` on a cell
without moving anything and returns a :class:`PickPreview`: the plan (joint paths of the
approach, descent, lift and transfer; the place is the transfer's end above the blue
bin), or the refusal with the phase and the world point where it failed and what was
planned before it. :meth:`PickPreview.samples` turns the paths into the timed
configurations and tcp points the executor will run through (the same retiming as
:mod:`robots.pick`), for the path line, the ghost arm and its slider.

A preview holds for the world state it was made in (``revision``, see
:attr:`robots.world.SimWorld.revision`): :func:`robots.pick.pick_and_place` runs it as it
is while the world is unchanged and the grasp is the same, and replans (saying so in the
outcome's ``plan_note``) otherwise.

Frames: world = robot base [m]; grasps are ``T_world_tcp`` (z = approach, x = closing).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.cell import PickCell
from robots.errors import InvalidPose
from robots.kinematics import ArmKinematics
from robots.pick_config import PickConfig
from robots.pick_plan import PickPlan, Refusal, plan_pick, validate_grasp
from robots.planning import PlanningError
from robots.trajectory import retime_dense, retime_waypoints

Array = NDArray[np.float64]

__all__ = ["LINE_PHASES", "PickPreview", "PreviewSamples", "preview_pick"]

LINE_PHASES = {"descend": "approach_speed", "lift": "lift_speed"}
"""Phases run as straight tcp lines, with the :class:`PickConfig` field of their speed;
the others are joint-space moves."""
PREVIEW_DT = 1.0 / 30.0
"""Sample period of a preview [s] (a browser frame, not the control tick)."""


@dataclass(frozen=True)
class PreviewSamples:
    """A plan as timed samples: ``t`` (K,) [s] from the start of the approach, ``q`` (K, 6)
    arm joints [rad], ``tcp`` (K, 3) world [m], ``phase`` (K,) index into ``names``."""

    t: Array
    q: Array
    tcp: Array
    phase: NDArray[np.int64]
    names: tuple[str, ...]

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def index_at(self, fraction: float) -> int:
        """The sample at ``fraction`` (0..1, clipped) of the duration."""
        if not len(self.t):
            raise IndexError("an empty preview has no samples")
        f = min(max(float(fraction), 0.0), 1.0)
        return int(min(np.searchsorted(self.t, f * self.duration), len(self.t) - 1))

    def phase_spans(self) -> list[tuple[str, float, float]]:
        """(phase, start [s], end [s]) in order."""
        out = []
        for k, name in enumerate(self.names):
            sel = np.nonzero(self.phase == k)[0]
            if len(sel):
                out.append((name, float(self.t[sel[0]]), float(self.t[sel[-1]])))
        return out


@dataclass(frozen=True)
class PickPreview:
    """The checked plan of one grasp (``plan``), or why it is refused.

    ``T_world_tcp`` / ``width`` [m] / ``expected``: the request, as given; ``revision``:
    the world state it was planned in; ``reason``: the refusal ("" when planned);
    ``phase``: the part of the motion that failed; ``where``: the world point [m] where
    (None: the request itself was malformed); ``partial``: (phase, joint path) planned
    before the failure; ``seconds``: wall time of the planning.
    """

    T_world_tcp: Array | None
    width: float | None
    expected: int | None
    revision: Any
    plan: PickPlan | None = None
    reason: str = ""
    phase: str = ""
    where: Array | None = None
    partial: tuple[tuple[str, Array], ...] = ()
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.plan is not None

    @property
    def segments(self) -> tuple[tuple[str, Array], ...]:
        """(phase, joint path (N, 6) [rad]) to draw: the plan, or what was planned before the
        refusal."""
        return self.plan.phases if self.plan is not None else self.partial

    def matches(self, T_world_tcp: ArrayLike, width: float | None, expected: int | None) -> bool:
        """Whether this preview is of that request (same pose, width and object)."""
        if self.T_world_tcp is None or expected != self.expected:
            return False
        if (width is None) != (self.width is None):
            return False
        if width is not None and abs(float(width) - float(self.width)) > 1e-9:  # type: ignore[arg-type]
            return False
        try:
            T = np.asarray(T_world_tcp, dtype=float)
        except (TypeError, ValueError):
            return False
        return T.shape == (4, 4) and bool(np.allclose(T, self.T_world_tcp, atol=1e-9))

    def samples(self, kin: ArmKinematics, config: PickConfig,
                dt: float = PREVIEW_DT) -> PreviewSamples:
        """The segments timed as the executor runs them (min-jerk under ``config.limits``;
        the lines at least as long as their tcp speed needs), sampled every ``dt`` [s]."""
        ts, qs, ph, names = [], [], [], []
        t0 = 0.0
        for k, (name, path) in enumerate(self.segments):
            names.append(name)
            path = np.asarray(path, dtype=float)
            if len(path) < 2:
                traj_t, traj_q = np.zeros(1), path[:1]
            elif name in LINE_PHASES:
                speed = float(getattr(config, LINE_PHASES[name]))
                length = float(np.linalg.norm(kin.fk(path[-1])[:3, 3] - kin.fk(path[0])[:3, 3]))
                tr = retime_dense(path, config.limits, dt,
                                  min_duration=1.875 * length / max(speed, 1e-6))
                traj_t, traj_q = tr.t, tr.q
            else:
                tr = retime_waypoints(path, config.limits, dt)
                traj_t, traj_q = tr.t, tr.q
            if ts:  # a segment starts where the last one ended: that sample once
                traj_t, traj_q = traj_t[1:], traj_q[1:]
                if not len(traj_t):
                    continue
            ts.append(traj_t + t0)
            qs.append(traj_q)
            ph.append(np.full(len(traj_t), k, np.int64))
            t0 += float(traj_t[-1])
        if not ts:
            return PreviewSamples(np.zeros(0), np.zeros((0, 6)), np.zeros((0, 3)),
                                  np.zeros(0, np.int64), ())
        q = np.concatenate(qs)
        tcp = np.array([kin.fk(x)[:3, 3] for x in q])
        return PreviewSamples(np.concatenate(ts), q, tcp, np.concatenate(ph), tuple(names))

    def summary(self, samples: PreviewSamples | None = None) -> str:
        """One line for the operator: the phases and their durations, or the refusal."""
        if not self.ok:
            at = "" if self.where is None else \
                " at (" + ", ".join(f"{v:.3f}" for v in self.where) + ") m"
            return f"refused in the {self.phase or 'request'}{at}: {self.reason}"
        plan = self.plan
        assert plan is not None
        parts = []
        if samples is not None:
            parts = [f"{n} {b - a:.1f} s" for n, a, b in samples.phase_spans()]
            parts.append(f"total {samples.duration:.1f} s")
        raise_note = (f"; grasp raised {plan.depth_raise * 1e3:.0f} mm off the floor"
                      if plan.depth_raise > 1e-4 else "")
        return "planned: " + ", ".join(parts) + raise_note + f" ({self.seconds:.1f} s to plan)"


def preview_pick(w: PickCell, T_world_tcp: ArrayLike, width: float | None = None,
                 expected: int | None = None, revision: Any = None) -> PickPreview:
    """Check and plan the pick of :func:`robots.pick.pick_and_place` without moving: never
    raises for a bad or unsafe grasp (the preview says why it is refused)."""
    t0 = time.perf_counter()
    try:
        T_req = np.array(T_world_tcp, dtype=float)
    except (TypeError, ValueError):
        T_req = None
    if T_req is not None and T_req.shape != (4, 4):
        T_req = None
    base = dict(T_world_tcp=T_req, width=width, expected=expected, revision=revision)

    def refused(reason: str, phase: str, where: ArrayLike | None,
                partial: tuple[tuple[str, Array], ...] = ()) -> PickPreview:
        return PickPreview(**base, reason=reason, phase=phase,  # type: ignore[arg-type]
                           where=None if where is None else np.asarray(where, float),
                           partial=partial, seconds=time.perf_counter() - t0)

    try:
        T, reason = validate_grasp(w, T_world_tcp, width, expected)
    except InvalidPose as err:
        return refused(str(err), "request", None)
    if reason:
        return refused(reason, "grasp", T[:3, 3])
    try:
        plan = plan_pick(w, T, width, expected)
    except Refusal as err:
        return refused(str(err), err.phase, err.where, err.partial)
    except PlanningError as err:
        return refused(str(err), "plan", err.where)
    return PickPreview(**base, plan=plan, seconds=time.perf_counter() - t0)  # type: ignore[arg-type]
