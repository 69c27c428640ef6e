"""Argument checks of the ``freegrasp`` command line, done before any work starts.

The ``argparse`` types (:func:`seed`, :func:`positive_int`, :func:`workers`, ...) turn a
bad value into ``freegrasp ...: error: argument --seed: ...`` with exit status 2; the
``--out`` checks (:func:`output_folder`, :func:`output_file`) make sure a path can be
written before minutes of work are spent on what would land there, and leave nothing
behind when it cannot. Also what the command groups share: the stop settings' names and
the warning lines for damaged input left out.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from console.terminal import printable
from scenes.errors import FreeGraspError

if TYPE_CHECKING:
    from pipeline.backends import BackendChoice

MAX_SEED = 2**63 - 1


def _int(text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} must be an integer, got {text!r}") from None


def int_in(lo: int, hi: int | None, what: str) -> Callable[[str], int]:
    """An argparse type: an integer in ``lo..hi`` (``hi`` None: no upper bound)."""

    def parse(text: str) -> int:
        v = _int(text, what)
        if v < lo or (hi is not None and v > hi):
            span = f">= {lo}" if hi is None else f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"{what} must be {span}, got {v}")
        return v

    parse.__name__ = what  # argparse names the type in some messages
    return parse


seed = int_in(0, MAX_SEED, "a seed")
positive_int = int_in(1, None, "a count")
non_negative_int = int_in(0, None, "a row or index")
port = int_in(0, 65535, "a port (0: any free port)")


def workers(text: str) -> int:
    """Worker processes: 1 up to the number of CPUs of this machine."""
    cpus = os.cpu_count() or 1
    return int_in(1, cpus, f"workers (this machine has {cpus} CPUs)")(text)


def non_negative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return v


def positive_float(text: str) -> float:
    v = non_negative_float(text)
    if v == 0:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return v


def probability(text: str) -> float:
    """A number strictly between 0 and 1."""
    v = positive_float(text)
    if v >= 1:
        raise argparse.ArgumentTypeError(f"must be a probability between 0 and 1, got {text!r}")
    return v


# ----------------------------------------------------------------------------- output paths


def output_folder(path: Path, flag: str = "--out") -> Path:
    """Check that ``path`` is, or can be made, a folder this process can write in: create
    it (and missing parents), write and remove a probe file. On failure remove the folders
    made here and raise :class:`FreeGraspError` naming the path, the ``flag`` that gave it
    and the reason."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FreeGraspError(f"{path}: exists and is not a folder; give a folder for {flag}")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise FreeGraspError(f"{path}: {parent} is a file, not a folder")
    made = [p for p in (path, *path.parents) if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as err:
        for p in made:  # deepest first
            try:
                p.rmdir()
            except OSError:
                break
        raise FreeGraspError(f"{path}: cannot write there ({err.strerror or err})") from None
    return path


def output_file(path: Path, suffixes: tuple[str, ...] = (), flag: str = "--out") -> Path:
    """Check that the file ``path`` (given by ``flag``) can be written: not a folder, its
    folder writable (see :func:`output_folder`), and, when ``suffixes`` are given, one of
    those endings."""
    path = Path(path)
    if path.is_dir():
        raise FreeGraspError(f"{path}: is a folder; give a file name for {flag}"
                             + (f" ending in {' or '.join(suffixes)}" if suffixes else ""))
    if suffixes and path.suffix.lower() not in suffixes:
        raise FreeGraspError(f"{path}: {flag} must end in {' or '.join(suffixes)}")
    output_folder(path.parent, flag)
    return path


def os_error_text(err: OSError) -> str:
    """``PATH: reason`` for an OSError (``reason`` alone when it names no path)."""
    reason = err.strerror or str(err)
    if err.filename is not None:
        return f"{os.fsdecode(err.filename)}: {reason}"
    return reason


def backend_choice(a: argparse.Namespace) -> BackendChoice:
    """The backends a command was given: ``--config``'s, then the flags over it, each
    stage's options checked against its backend
    (:func:`pipeline.backend_config.check_choice`)."""
    from pipeline.backend_config import STAGES, check_choice, load_backend_config, with_flags
    from pipeline.backends import BackendChoice

    base = load_backend_config(a.config) if getattr(a, "config", None) else BackendChoice()
    return check_choice(with_flags(base, **{s: getattr(a, s, None) for s in STAGES}),
                        str(a.config) if getattr(a, "config", None) else None)


def add_backend_flags(p: argparse.ArgumentParser, grasper: bool = False) -> None:
    """``--config`` and one ``--STAGE NAME`` flag per stage (the registry's names)."""
    from pipeline.backends import REGISTRY, BackendChoice

    default = BackendChoice()
    stages = ("localizer", "recognizer", "reasoner", "segmenter",
              *(("grasper",) if grasper else ()))
    p.add_argument("--config", type=Path, default=None, metavar="TOML",
                   help="backends and their settings from a TOML file (see README, "
                   "'Model backends'); the flags below override it")
    for stage in stages:
        choice = getattr(default, stage)
        p.add_argument(f"--{stage}", default=None, choices=tuple(REGISTRY[stage]),
                       help=f"{stage} backend (default {choice}, or the config's)")


def add_call_flags(p: argparse.ArgumentParser) -> None:
    """``--record-calls DIR`` / ``--replay DIR`` (one or the other)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--record-calls", type=Path, default=None, metavar="DIR",
                   help="store every model call (prompt, image hash, answer, tokens, latency; "
                   "never the key) in DIR/model_calls.jsonl")
    g.add_argument("--replay", type=Path, default=None, metavar="DIR",
                   help="answer the model backends from DIR/model_calls.jsonl instead of "
                   "calling the model (no key, no network)")


STOP_KEYS = ("SPM", "PM", "P")
"""The episode stop settings a run may name (pipeline.episode.STOP_SETTINGS' keys)."""


def warn_skipped(warnings: Sequence[str]) -> None:
    """One ``freegrasp: warning:`` line on stderr per damaged line or file left out."""
    for w in warnings:
        print(f"freegrasp: warning: {printable(w)}", file=sys.stderr, flush=True)
