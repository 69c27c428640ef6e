"""A console session on disk: one JSON line per step plus its images, written atomically
after every change, so a crash loses nothing already shown.

Layout of a session folder::

    session.json              started, console version, backends at start
    steps.jsonl               one line per proposal shown (see :meth:`SessionRecorder.add_step`)
    actions.jsonl             one line per operator action: time, action, ``by`` (the tab),
                              accepted (see :meth:`SessionRecorder.log_action`)
    step{id:04d}_rgb.png      what the camera saw
    step{id:04d}_depth.png    its depth (16-bit, 0.1 mm units: pipeline.storage.DEPTH_UNIT)
    step{id:04d}_marked.png   the marked image the reasoner saw
    step{id:04d}_mask.png     the chosen object's mask (white on black), if any
    step{id:04d}_instances.png  simulator truth: instance ids (16-bit), when known

A line holds ``id``, ``time``, ``status`` ("proposed", "approved", "executed",
"superseded"), ``by`` (the tab whose action proposed it) and ``approved_by`` /
``executed_by``, ``episode`` / ``episode_step``, ``files`` (role -> image file),
``camera`` (intrinsics, T_world_cam), ``scene`` (kind, seed or dataset row and scene
id), ``scenario`` (a dataset row's target, first picks, difficulty...), ``record``
(the :class:`pipeline.records.StepRecord`, mask replaced by ``mask``: file, area, mark id),
``truth`` (per mark the simulator instance under it, class names, the occlusion graph's ids
and edges) and ``annotation`` (the operator's failure kinds, note and correct answer, with
the instances the marks resolve to). ``steps.jsonl`` is rewritten whole (atomically) on
every change.
"""

from __future__ import annotations

import datetime as _dt
import json
import threading
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.records import StepRecord
from pipeline.step import Proposal
from pipeline.storage import encode_gray_png, step_json, write_step_files
from scenes.errors import DatasetError
from scenes.metagraspnet import atomic_write_bytes, atomic_write_json
from scenes.untrusted_files import read_json_lines

STEPS_FILE = "steps.jsonl"
SESSION_FILE = "session.json"
ACTIONS_FILE = "actions.jsonl"


def new_session_folder(root: Path | str = "out/sessions",
                       now: _dt.datetime | None = None) -> Path:
    """A new, empty folder ``root/YYYYmmdd-HHMMSS`` made for this console start; when that
    name is taken (two consoles started in the same second) ``...-HHMMSS-2``, ``-3``...
    Made with an exclusive ``mkdir``, so two processes never share one."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    stem = (now or _dt.datetime.now()).strftime("%Y%m%d-%H%M%S")
    for k in range(1, 10_000):
        folder = root / (stem if k == 1 else f"{stem}-{k}")
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        return folder
    raise DatasetError(f"{root}: 10 000 session folders named {stem}*; clean it up")


def _now() -> str:
    return _dt.datetime.now().isoformat(timespec="seconds")


def truth_json(p: Proposal) -> dict[str, Any] | None:
    """Per mark the simulator instance under it, classes and occlusion graph (or None)."""
    t = p.obs.truth
    if t is None:
        return None
    h, w = t.instances.shape
    under: dict[str, int | None] = {}
    for m in p.marks:
        u = int(np.clip(round(m.uv[0]), 0, w - 1))
        v = int(np.clip(round(m.uv[1]), 0, h - 1))
        patch = t.instances[max(0, v - 2):v + 3, max(0, u - 2):u + 3]
        inst = int(t.instances[v, u]) or int(np.bincount(patch[patch > 0]).argmax()
                                             if (patch > 0).any() else 0)
        under[str(m.id)] = inst or None
    g = t.graph
    return {"mark_instances": under,
            "classes": {str(o.instance): o.class_name for o in t.scene.objects},
            "ids": [int(i) for i in g.ids],
            "edges": [[int(a), int(b), round(float(f), 4)] for a, b, f in g.edges()]}


class SessionRecorder:
    """Writes the session in ``folder`` (created)."""

    def __init__(self, folder: Path | str, meta: dict[str, Any] | None = None) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self.lines: list[dict[str, Any]] = []
        if (self.folder / STEPS_FILE).exists():  # continue a session folder
            self.lines = read_steps(self.folder)
        atomic_write_json(self.folder / SESSION_FILE, {"started": _now(), **(meta or {})})

    # ------------------------------------------------------------------ writing

    def add_step(self, p: Proposal, rec: StepRecord, meta: dict[str, Any]) -> int:
        """Record a proposal as shown (images and one line); returns the step id."""
        with self._lock:
            sid = 1 + max((int(ln["id"]) for ln in self.lines), default=-1)
            stem = f"step{sid:04d}"
            files = write_step_files(self.folder, stem, p, rec)
            if p.obs.truth is not None:
                files["instances"] = f"{stem}_instances.png"
                atomic_write_bytes(self.folder / files["instances"],
                                   encode_gray_png(p.obs.truth.instances.astype(np.uint16)))
            line = {"id": sid, "time": _now(), "status": "proposed", **meta,
                    "files": files, "camera": p.obs.camera.to_json(),
                    "record": step_json(rec, files.get("mask")),
                    "truth": truth_json(p), "annotation": None}
            self.lines.append(line)
            self._flush()
            return sid

    def update_step(self, step_id: int, record: StepRecord | None = None,
                    status: str | None = None, extra: dict[str, Any] | None = None) -> None:
        with self._lock:
            line = self._line(step_id)
            if record is not None:
                mask = line["record"].get("mask") or {}
                line["record"] = step_json(record, mask.get("file"))
            if status is not None:
                line["status"] = status
            line.update(extra or {})
            line["time_updated"] = _now()
            self._flush()

    def annotate(self, step_id: int, annotation: Any) -> dict[str, Any]:
        """Store an :class:`console.controller.Annotation`; resolves its marks to simulator
        instances (``correct_instance``, ``target_instance``) where the truth is known."""
        with self._lock:
            line = self._line(step_id)
            d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(annotation).items()}
            marks = {int(m["id"]) for m in line["record"]["marks"]}
            for key in ("correct_mark", "target_mark"):
                if d[key] is not None and int(d[key]) not in marks:
                    raise DatasetError(f"step {step_id} has no mark {d[key]}; marks: {sorted(marks)}")
            n_grasps = len(line["record"]["grasps"])
            if d["correct_grasp"] is not None and not 0 <= int(d["correct_grasp"]) < n_grasps:
                raise DatasetError(f"step {step_id} has {n_grasps} grasp candidates; "
                                   f"got grasp {int(d['correct_grasp']) + 1}")
            under = (line.get("truth") or {}).get("mark_instances", {})
            d["correct_instance"] = under.get(str(d["correct_mark"])) if d["correct_mark"] else None
            d["target_instance"] = under.get(str(d["target_mark"])) if d["target_mark"] else None
            d["time"] = _now()
            line["annotation"] = d
            self._flush()
            return d

    def log_action(self, action: str, by: str, accepted: bool = True,
                   detail: dict[str, Any] | None = None) -> None:
        """Append one line to ``actions.jsonl``: time, action, the tab that did it, whether
        it was accepted (a second action while one runs is not), details."""
        line = {"time": _now(), "action": action, "by": by, "accepted": bool(accepted),
                **({"detail": detail} if detail else {})}
        with self._lock, open(self.folder / ACTIONS_FILE, "a", encoding="utf-8") as f:
            f.write(json.dumps(line, separators=(",", ":")) + "\n")

    def _line(self, step_id: int) -> dict[str, Any]:
        for ln in self.lines:
            if int(ln["id"]) == int(step_id):
                return ln
        raise DatasetError(f"{self.folder}: no step {step_id} in this session")

    def _flush(self) -> None:
        text = "".join(json.dumps(ln, separators=(",", ":")) + "\n" for ln in self.lines)
        atomic_write_bytes(self.folder / STEPS_FILE, text.encode())

    # ------------------------------------------------------------------ reading

    def summaries(self) -> list[tuple[int, str]]:
        """(id, one-line description) of every step, newest first."""
        out = []
        for ln in reversed(self.lines):
            r = ln["record"]
            d = r["decision"]
            what = f"mark {d['mark_id']}" if d["mark_id"] is not None else d["status"]
            o = r["outcome"]
            res = ("placed" if o["placed"] else (r.get("failure") or "failed")) \
                if ln["status"] == "executed" else ln["status"]
            ann = " (annotated)" if ln.get("annotation") else ""
            out.append((int(ln["id"]), f"#{ln['id']} ep{ln.get('episode')} step "
                        f"{int(r['index']) + 1}: {what}, {res}{ann}"))
        return out

    def line(self, step_id: int) -> dict[str, Any]:
        with self._lock:
            return json.loads(json.dumps(self._line(step_id)))


def read_steps(folder: Path | str, skipped: list[str] | None = None) -> list[dict[str, Any]]:
    """The lines of a session's ``steps.jsonl`` (a folder someone may have damaged or
    tampered with: :func:`scenes.untrusted_files.read_json_lines`). With a ``skipped``
    list, a line that is too long, not UTF-8, not JSON, not an object or without a whole
    ``id`` is left out and its warning appended there; without one (the recorder, which
    rewrites the file whole and must lose nothing) such a line is a :class:`DatasetError`."""
    path = Path(folder) / STEPS_FILE
    if not path.exists():
        raise DatasetError(f"{path}: file is missing; is {folder} a console session folder?")
    read = read_json_lines(path)
    out: list[dict[str, Any]] = []
    for n, line in read.objects:
        sid = line.get("id")
        if isinstance(sid, int) and not isinstance(sid, bool) and 0 <= sid < 10**6:
            out.append(line)
        else:
            read.warnings.append(f"{path}:{n}: step id {sid!r} is not a whole number from 0; "
                                 "line skipped")
    if read.warnings and skipped is None:
        raise DatasetError(f"{read.warnings[0]}: the file is damaged, and a recorder "
                           "continues only an intact session; record into a new folder")
    if skipped is not None:
        skipped.extend(read.warnings)
    return out
