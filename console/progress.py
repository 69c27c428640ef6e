"""Progress of long commands: a bar that redraws itself on a terminal, plain lines in a log.

A :class:`ProgressPrinter` is called as ``progress(done, total, text)``; a call with
``done == 0`` starts its clock (else its creation does). On a terminal it
redraws one line (``\\r``) with a bar, the count, the rate and the time left; written to a
file or a pipe it prints a plain line at most every ``log_every`` seconds (and the last
one), so a log holds a readable history instead of one long line of carriage returns.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from console.terminal import printable


class ProgressPrinter:
    def __init__(self, label: str, stream: TextIO | None = None, width: int = 28,
                 log_every: float = 10.0) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.log_every = log_every
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last = -1e9
        self._open = False

    def __call__(self, done: int, total: int, text: str = "") -> None:
        """Report ``done`` of ``total``; ``done == 0`` (re)starts the clock."""
        now = time.perf_counter()
        if done == 0:
            self.t0 = now
        elapsed = now - self.t0
        eta = elapsed / done * (total - done) if done and total >= done else float("nan")
        count = f"{done}/{total}" if total else str(done)
        tail = f"{count} {_clock(elapsed)} elapsed, {_clock(eta)} left" + \
            (f" | {printable(text)}" if text else "")
        if self.tty:
            frac = min(done / total, 1.0) if total else 0.0
            n = int(round(frac * self.width))
            self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (self.width - n)}] {tail}\x1b[K")
            self._open = True
            if total and done >= total:
                self.close()
        elif now - self._last >= self.log_every or (total and done >= total):
            self.stream.write(f"{self.label}: {tail}\n")
            self._last = now
        self.stream.flush()

    def line(self, text: str) -> None:
        """Report progress as a line of text (a callback of ``Callable[[str], None]``):
        redrawn in place on a terminal, printed every ``log_every`` seconds in a log."""
        now = time.perf_counter()
        if self.tty:
            self.stream.write(f"\r{self.label}: {printable(text)}\x1b[K")
            self._open = True
        elif now - self._last >= self.log_every:
            self.stream.write(f"{self.label}: {printable(text)}\n")
            self._last = now
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line (a terminal only)."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False


def _clock(seconds: float) -> str:
    if seconds != seconds:  # NaN: unknown yet
        return "?"
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
