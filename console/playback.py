"""Playback of an execution in the browser: joint states paced to (a multiple of)
simulated time and streamed to the views at most ``stream_hz`` times per second, with
the poses of the objects outside the red bin (the one in the gripper, those in the blue
bin) and the execution's phase as a progress line.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from console.state import ConsoleView


class Playback:
    """Paces and streams the joint states of one world to ``views``.

    ``speed``: 1 = real time, 2 = twice as fast, 0 = as fast as the simulation runs;
    ``objects_outside()`` gives ``{instance: T_world_obj}`` of the objects to draw
    outside the red bin; ``progress(text)`` shows the phase; ``stop`` ends a wait at once.
    """

    def __init__(self, views: Sequence[ConsoleView], speed: float, stream_hz: float,
                 objects_outside: Callable[[], dict[int, np.ndarray]],
                 progress: Callable[[str | None], None], stop: threading.Event,
                 timeline: deque[tuple[str, float]], safe: Callable[..., Any]) -> None:
        self.views = views
        self.speed = max(0.0, float(speed))
        self.stream_hz = float(stream_hz)
        self._objects_outside = objects_outside
        self._progress = progress
        self._stop = stop
        self.timeline = timeline
        self._safe = safe
        self.objects_out: dict[int, np.ndarray] = {}
        self._last_stream = 0.0
        self._last_progress = 0.0
        self._pace: tuple[float, float] | None = None
        self._q_start: np.ndarray | None = None

    def begin(self, q_start: np.ndarray | None) -> None:
        """A new motion starts from joint angles ``q_start`` (for the first-motion time)."""
        self._pace = None
        self._q_start = None if q_start is None else np.asarray(q_start, dtype=float)

    def on_joint_state(self, js: Any) -> None:
        """The executor's callback: wait until the state's time is due, then stream it."""
        now = time.perf_counter()
        if self._q_start is not None and np.max(np.abs(np.asarray(js.q) - self._q_start)) > 1e-4:
            self.timeline.append(("first_motion", now))
            self._q_start = None
        if self.speed > 0:
            if self._pace is None:
                self._pace = (now, float(js.t))
            t_wall = self._pace[0] + (float(js.t) - self._pace[1]) / self.speed
            while t_wall - now > 1e-3 and not self._stop.is_set():
                time.sleep(min(t_wall - now, 0.02))
                now = time.perf_counter()
        self.stream(js)

    def stream(self, js: Any, force: bool = False) -> None:
        """Send a joint state (and the outside objects) to the views, rate-limited."""
        now = time.perf_counter()
        if not force and now - self._last_stream < 1.0 / self.stream_hz:
            return
        self._last_stream = now
        try:
            objects = self._objects_outside()
        except Exception:  # a removed body mid-motion: skip the objects this frame
            objects = {}
        self.objects_out = objects
        if getattr(js, "phase", None) and now - self._last_progress > 0.25:
            self._last_progress = now
            self._progress(f"Executing: {js.phase} (t = {js.t:.1f} s simulated)")
        for v in self.views:
            self._safe(v.joint_state, js, objects)
