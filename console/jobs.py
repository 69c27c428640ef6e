"""One action at a time: the console's job runner.

Every action that takes time (a step, an execution, a new scene) runs in one worker
thread; a second action while one runs is refused (so a double click never executes
twice). Errors never escape an action: a :class:`scenes.errors.FreeGraspError` (bad
instruction, no grasp, unreachable pose, backend failure) becomes a warning, anything
else an error; both are logged. The emergency stop is not a job: it is never refused.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from scenes.errors import FreeGraspError

log = logging.getLogger("freegrasp.console")

Notify = Callable[[str, str, str], None]


class JobRunner:
    """Runs jobs in a worker thread, one at a time.

    ``notify(level, title, body)`` hears refusals and failures; ``on_busy(label | None)``
    is called when a job starts and when it ends (after ``on_end``, which clears the
    progress line); ``timeline`` gets ``(event, perf_counter)`` pairs.
    """

    def __init__(self, notify: Notify, on_busy: Callable[[str | None], None],
                 timeline: deque[tuple[str, float]]) -> None:
        self._notify = notify
        self._on_busy = on_busy
        self.timeline = timeline
        self.busy: str | None = None
        self._lock = threading.Lock()
        self._worker: threading.Thread | None = None
        self.on_end: Callable[[], None] | None = None

    def submit(self, label: str, fn: Callable[..., None], *args: Any) -> bool:
        """Run ``fn(*args)`` in the worker thread; False (and a notification) if busy."""
        if not self._lock.acquire(blocking=False):
            self._notify("warning", "Busy", f"'{self.busy}' is still running; wait for it "
                         "(or press Emergency stop).")
            return False
        self.busy = label
        self.timeline.append((f"start:{label}", time.perf_counter()))
        self._on_busy(label)
        t = threading.Thread(target=self._run, args=(label, fn, args), daemon=True,
                             name=f"console-{label}")
        self._worker = t
        t.start()
        return True

    def _run(self, label: str, fn: Callable[..., None], args: tuple[Any, ...]) -> None:
        try:
            fn(*args)
        except FreeGraspError as err:
            self._notify("warning", f"{label}: not done", str(err))
        except Exception as err:
            log.exception("%s failed", label)
            self._notify("error", f"{label} failed", f"{type(err).__name__}: {err}")
        finally:
            self.busy = None
            if self.on_end is not None:
                self.on_end()
            self.timeline.append((f"end:{label}", time.perf_counter()))
            self._lock.release()
            self._on_busy(None)

    def try_now(self) -> bool:
        """Take the job lock for a quick action in the caller's thread (release with
        :meth:`release`); False when a job runs."""
        return self._lock.acquire(blocking=False)

    def release(self) -> None:
        self._lock.release()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the running job ends (True) or ``timeout`` [s] passes (False)."""
        t = self._worker
        if t is not None:
            t.join(timeout)
            return not t.is_alive()
        return True
