"""Resumable, parallel runs of independent work units (a scene's rows, an episode).

A run lives in its output folder:

- ``run.json``: what the run is (the command's kind, the dataset and its fingerprint, the
  backends and their public options, the settings that shape results, a fingerprint of
  the code). A run resumed in the same folder must match it, else it is an error naming
  what differs: results of two settings, or of two versions of the code, are never mixed.
- ``units.jsonl``: one line per finished unit, ``{"key": ..., "result": ...}``, appended
  by the parent process as each unit finishes; a killed run loses at most the units in
  flight (a torn last line is ignored and that unit reruns).

Units run in the parent (``workers == 1``), in ``workers`` spawned processes, or on a Ray
cluster (one actor per CPU), each set up once by ``init(payload)``; every process runs torch on one thread, so a unit's result
does not depend on how many workers ran or where a run was interrupted. Results come back
in the order of ``keys``.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from scenes.errors import FreeGraspError
from scenes.untrusted_files import read_json_lines

RUN_FILE = "run.json"
UNITS_FILE = "units.jsonl"

Work = Callable[[str], dict[str, Any]]
Progress = Callable[[int, int, str], None]


class RunError(FreeGraspError):
    """An output folder that holds another run, or a unit that failed."""


def code_fingerprint() -> str:
    """A hash [16 hex digits] of the code and shipped weights that compute results: every
    ``.py`` file of the ``pipeline``, ``scenes`` and ``robots`` packages and every file
    under ``pipeline/recognize/weights``, by path and content. Works without git (an
    installed copy) and changes with any edit, committed or not."""
    import hashlib

    root = Path(__file__).resolve().parents[2]
    files = [f for pkg in ("pipeline", "scenes", "robots") for f in (root / pkg).rglob("*.py")]
    files += [f for f in (root / "pipeline" / "recognize" / "weights").glob("*") if f.is_file()]
    h = hashlib.sha256()
    for f in sorted(files):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def check_run(out: Path, spec: Mapping[str, Any]) -> None:
    """Create ``out`` with ``run.json`` = ``spec`` plus the ``code`` that computes it
    (:func:`code_fingerprint`), or check that the run already there has the same spec and
    code: units computed by other code are never mixed into a resumed run."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / RUN_FILE
    spec = json.loads(json.dumps({**spec, "code": code_fingerprint()}, sort_keys=True))
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except ValueError as err:
            raise RunError(f"{path}: damaged ({err}); remove the folder or choose another "
                           "--out") from None
        if old != spec and {k: v for k, v in old.items() if k != "code"} == {
                k: v for k, v in spec.items() if k != "code"}:
            raise RunError(f"{out} holds a run made by other code (code {old.get('code')!r} "
                           f"-> {spec['code']!r}: pipeline, scenes, robots or the recognizer's "
                           "weights changed since it started), so its finished units could "
                           "differ from new ones; choose another --out, or remove it to start "
                           "over")
        if old != spec:
            keys = sorted(k for k in set(old) | set(spec) if old.get(k) != spec.get(k))
            raise RunError(f"{out} holds a run with other settings ({', '.join(keys)} differ: "
                           f"{', '.join(f'{k} {old.get(k)!r} -> {spec.get(k)!r}' for k in keys)}); "
                           "choose another --out, or remove it to start over")
        return
    path.write_text(json.dumps(spec, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def finished_units(out: Path) -> dict[str, dict[str, Any]]:
    """The units already in ``out/units.jsonl`` (a torn or damaged line is skipped)."""
    path = out / UNITS_FILE
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    for _, entry in read_json_lines(path).objects:  # damaged lines are redone
        if "key" in entry and isinstance(entry.get("result"), dict):
            done[str(entry["key"])] = entry["result"]
    return done


def _append(out: Path, key: str, result: dict[str, Any]) -> None:
    with (out / UNITS_FILE).open("a", encoding="utf-8") as f:
        f.write(json.dumps({"key": key, "result": result}, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _unit_failed(key: str, err: Exception, out: Path) -> RunError:
    """The error for a unit that failed unexpectedly (not with a :class:`FreeGraspError`,
    which says what is wrong itself and passes unchanged), the same for any number of
    workers."""
    return RunError(f"unit {key} failed: {type(err).__name__}: {err}; the units finished so "
                    f"far are kept in {out}")


# the worker processes' unit function, set by _worker_init
_WORK: Work | None = None


def _worker_init(init: Callable[[Any], Work], payload: Any) -> None:
    global _WORK
    import torch

    torch.set_num_threads(1)
    _WORK = init(payload)


def _worker_run(key: str) -> dict[str, Any]:
    assert _WORK is not None, "worker not initialised"
    return _WORK(key)


class _RayWorker:
    """A Ray actor: set up once by ``init(payload)``, then runs units by key."""

    def __init__(self, init: Callable[[Any], Work], payload: Any) -> None:
        import torch

        torch.set_num_threads(1)
        self.work = init(payload)

    def run(self, key: str) -> tuple[str, dict[str, Any]]:
        return key, self.work(key)


def _run_on_ray(address: str, todo: Sequence[str], init: Callable[[Any], Work], payload: Any,
                finish: Callable[[str, dict[str, Any]], None]) -> None:
    from scenes.distributed import cluster_cpus, connect

    ray = connect(address)
    from ray.util import ActorPool

    actor = ray.remote(num_cpus=1)(_RayWorker)
    n = min(cluster_cpus(ray), len(todo))
    pool = ActorPool([actor.remote(init, payload) for _ in range(n)])
    try:
        for key, result in pool.map_unordered(lambda a, k: a.run.remote(k), list(todo)):
            finish(key, result)
    except ray.exceptions.RayError as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise RunError(f"a unit failed on Ray: {first}") from err


def run_units(out: Path, keys: Sequence[str], init: Callable[[Any], Work], payload: Any,
              workers: int = 1, progress: Progress | None = None,
              ray: str | None = None) -> list[dict[str, Any]]:
    """Run every unit of ``keys`` not yet in ``out`` and return all results in ``keys``
    order. ``init(payload)`` (a module-level function, so a spawned worker can import it)
    returns the function that runs one unit by key; ``progress(done, total, text)``
    hears of every finished unit. ``ray``: a Ray address (:mod:`scenes.distributed`) to
    run the units on, one actor per cluster CPU, instead of ``workers`` processes."""
    done = finished_units(out)
    todo = [k for k in keys if k not in done]
    total = len(keys)
    n_done = total - len(todo)
    if progress:
        progress(0, total, f"{n_done} already done" if n_done else "")
    def finish(key: str, result: dict[str, Any]) -> None:
        nonlocal n_done
        done[key] = result
        _append(out, key, result)
        n_done += 1
        if progress:
            progress(n_done, total, key)

    if todo and ray is not None:
        _run_on_ray(ray, todo, init, payload, finish)
    elif todo and workers <= 1:
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            work = init(payload)
            for key in todo:
                try:
                    result = work(key)
                except FreeGraspError:
                    raise  # already says what is wrong and what to do
                except Exception as err:
                    raise _unit_failed(key, err, out) from err
                finish(key, result)
        finally:
            torch.set_num_threads(threads)
    elif todo:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(init, payload)) as pool:
            pending: dict[Future, str] = {}
            queue = list(todo)
            while queue or pending:
                while queue and len(pending) < 2 * workers:
                    key = queue.pop(0)
                    pending[pool.submit(_worker_run, key)] = key
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    key = pending.pop(fut)
                    try:
                        result = fut.result()
                    except Exception as err:
                        for f in pending:
                            f.cancel()
                        if isinstance(err, FreeGraspError):
                            raise
                        raise _unit_failed(key, err, out) from err
                    finish(key, result)
    return [done[k] for k in keys]
