"""Recorded steps read back for review: a console session folder (``steps.jsonl``,
:mod:`console.session`) or an evaluation episode (``episode.json``,
:mod:`pipeline.storage`), as one list of :class:`RecordedStep`.

Nothing here writes the recording. A reviewer's verdicts go to ``review.jsonl`` beside it
(:class:`ReviewNotes`), one JSON line per saved verdict (the last one per step counts),
so opening a recording for review never changes what was recorded.

A step recorded with its depth and camera (this release on) gives back its
:class:`scenes.views.Observation` (:meth:`RecordedStep.observation`, no truth), so the
review shows its point cloud, marks and grasps in 3D as they were; older recordings show
their images only.
"""

from __future__ import annotations

import datetime as _dt
import json
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from console.state import FAILURE_KINDS
from console.step_text import model_calls_markdown, recognitions_line
from pipeline.records import GraspCandidate, Mark
from pipeline.storage import decode_depth_png
from scenes.camera import Camera
from scenes.errors import DatasetError
from scenes.files import read_json_object
from scenes.metagraspnet import atomic_write_bytes, decode_png
from scenes.untrusted_files import check_png, member, read_json_lines
from scenes.views import Observation

REVIEW_FILE = "review.jsonl"
FILTERS = ("all", *FAILURE_KINDS, "no failure")
"""What the review can show: every step, the steps of one failure kind, or those without."""


@dataclass(frozen=True)
class RecordedStep:
    """One recorded step. ``key`` names it in ``review.jsonl`` (``"step0004"`` in a
    session, ``"step2"`` in an episode); ``record`` is the
    :class:`pipeline.records.StepRecord` as JSON; ``files`` role -> image path (``rgb``,
    ``marked``, ``depth``, ``mask``; only those recorded); ``camera`` its JSON or None;
    ``status`` the console's step status (an evaluation's steps: "auto");
    ``annotation`` the operator's verdict recorded with it; ``truth`` what the simulator
    knew (session steps; for judging only)."""

    key: str
    episode: int | None
    record: dict[str, Any]
    files: dict[str, Path]
    camera: dict[str, Any] | None = None
    status: str = "auto"
    annotation: dict[str, Any] | None = None
    truth: dict[str, Any] | None = None
    label: str = ""
    """What makes the title unique in its recording (a session step's ``#id``)."""
    tabs: dict[str, str] = field(default_factory=dict)
    """Which tab proposed, approved and executed a session step (``by``, ``approved_by``,
    ``executed_by``; console sessions since the action log)."""

    @property
    def index(self) -> int:
        """The step's index in its episode (0-based)."""
        return int(self.record["index"])

    @property
    def failures(self) -> tuple[str, ...]:
        """The failure kinds this step is filed under: the operator's annotation where
        there is one, else the step's own attribution (S, P or M against the truth)."""
        if self.annotation and self.annotation.get("failures"):
            return tuple(self.annotation["failures"])
        return (self.record["failure"],) if self.record.get("failure") else ()

    def title(self) -> str:
        """``"#4 ep0 step 2: mark 3 (mug, obstacle), placed"``: one line for lists."""
        d, o = self.record["decision"], self.record["outcome"]
        what = (f"mark {d['mark_id']} ({d['class_name'] or '?'}, "
                f"{'target' if d['is_target'] else 'obstacle'})" if d["mark_id"] is not None
                else str(d["status"]))
        if o.get("executed"):
            res = "placed" if o.get("placed") else "not placed"
        else:
            res = self.status if self.status != "auto" else "not executed"
        fail = f" [{', '.join(self.failures)}]" if self.failures else ""
        ep = f"ep{self.episode} " if self.episode is not None else ""
        head = f"{self.label} " if self.label else ""
        return f"{head}{ep}step {self.index + 1}: {what}, {res}{fail}"

    def image(self, role: str) -> np.ndarray | None:
        """The recorded ``rgb`` or ``marked`` image (H, W, 3) uint8, or None."""
        path = self.files.get(role)
        if path is None or not path.exists():
            return None
        return decode_png(path.read_bytes(), str(path))

    def mask(self) -> np.ndarray | None:
        """The chosen object's (H, W) bool mask, or None."""
        path = self.files.get("mask")
        if path is None or not path.exists():
            return None
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise DatasetError(f"{path}: not a readable PNG")
        return img > 0

    def observation(self) -> Observation | None:
        """The step's RGB-D view with its camera (no truth), or None when it was recorded
        without depth or camera."""
        depth_path = self.files.get("depth")
        rgb = self.image("rgb")
        if self.camera is None or depth_path is None or not depth_path.exists() or rgb is None:
            return None
        depth = decode_depth_png(depth_path.read_bytes(), str(depth_path))
        if depth.shape != rgb.shape[:2]:
            raise DatasetError(f"{depth_path}: {depth.shape[1]} x {depth.shape[0]} px but the "
                               f"step's RGB is {rgb.shape[1]} x {rgb.shape[0]}")
        return Observation(rgb, depth, Camera.from_json(self.camera))

    def marks(self) -> list[Mark]:
        """The step's marks; a ValueError for a mark off the finite plane."""
        out = [Mark(int(m["id"]), (float(m["uv"][0]), float(m["uv"][1])), str(m["label"]))
               for m in self.record["marks"]]
        if not all(np.isfinite(m.uv).all() for m in out):
            raise ValueError("a mark's uv is not finite")
        return out

    def grasps(self) -> list[GraspCandidate]:
        """The step's grasp candidates; a ValueError for a pose that is not a finite 4 x 4
        matrix."""
        return [GraspCandidate(_pose(g["T_world_grasp"]), _pose(g["T_cam_grasp"]),
                               float(g["width"]), float(g["depth"]), float(g["score"]),
                               float(g["height"]), int(g["object_id"]))
                for g in self.record["grasps"]]


def _pose(value: Any) -> np.ndarray:
    T = np.asarray(value, float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"a grasp pose of shape {T.shape}, not a finite 4 x 4 matrix")
    return T


@dataclass(frozen=True)
class Beliefs:
    """What the reasoner believed at a step, over mark ids: ``edges`` (a, b), a lies on b
    (its estimated occlusion graph); ``chain`` from the pick down to the target; its
    grounded ``target`` mark."""

    edges: tuple[tuple[int, int], ...]
    chain: tuple[int, ...] = ()
    target: int | None = None
    probability: Mapping[tuple[int, int], float] = field(default_factory=dict)
    """Each edge's probability, where the estimator gave one (the learned one does)."""

    @property
    def chain_edges(self) -> set[tuple[int, int]]:
        return set(zip(self.chain, self.chain[1:], strict=False))


def beliefs(record: Mapping[str, Any]) -> Beliefs | None:
    """The occlusion graph and plan in a decision's raw answer (the geometric reasoner and
    its variants write them), or None when the reasoner wrote none (a VLM's answer)."""
    try:
        doc = json.loads(record["decision"].get("raw") or "")
    except (ValueError, TypeError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("occlusion"), list):
        return None
    plan = doc.get("plan") or {}
    if not isinstance(plan, dict):
        return None
    try:
        return Beliefs(tuple((int(e[0]), int(e[1])) for e in doc["occlusion"]),
                       tuple(int(x) for x in plan.get("chain", [])),
                       int(plan["target"]) if plan.get("target") is not None else None,
                       {(int(e[0]), int(e[1])): float(e[4]) for e in doc["occlusion"]
                        if len(e) > 4})
    except (TypeError, ValueError, IndexError, KeyError):
        return None


def belief_picture(b: Beliefs | None, marks: Sequence[Mark], width: int = 360,
                   height: int = 240) -> np.ndarray | None:
    """The estimated occlusion graph as a small RGB picture over the marks: one node per
    mark (laid out by occlusion layer and image column), an arrow from each object to the
    one it lies on (labelled with its probability where the estimator gave one), the
    target gold and the pick green; None without beliefs."""
    if b is None:
        return None
    from scenes.ground_truth import OcclusionGraph
    from scenes.show import draw_graph

    ids = sorted({m.id for m in marks} | {i for e in b.edges for i in e})
    graph = OcclusionGraph.from_edges(ids, [(int(a), int(c)) for a, c in b.edges],
                                      b.probability or None)
    x_of = {m.id: float(m.uv[0]) for m in marks}
    names = {m.id: m.label for m in marks if m.label}
    pick = (b.chain[0],) if b.chain else ()
    bgr = draw_graph(graph, x_of, names, width, height, b.target, pick,
                     title="what the reasoner believed: A -> B = A lies on B"
                     + (" (probability)" if b.probability else ""),
                     fractions=bool(b.probability), legend=f"target {b.target} (gold), pick "
                     f"{pick[0] if pick else '-'} (green)")
    return np.ascontiguousarray(bgr[..., ::-1])


def true_mark_edges(t: Mapping[str, Any] | None) -> set[tuple[int, int]] | None:
    """The simulator's occlusion graph carried over to a step's marks (a mark stands for
    the instance under it), from the step's ``truth`` record
    (:func:`console.session.truth_json`); None when there is no truth."""
    if not t or "mark_instances" not in t:
        return None
    marks_of: dict[int, list[int]] = {}
    for mark, inst in t["mark_instances"].items():
        if inst:
            marks_of.setdefault(int(inst), []).append(int(mark))
    return {(ma, mb) for a, b, *_ in t.get("edges", [])
            for ma in marks_of.get(int(a), []) for mb in marks_of.get(int(b), [])}


@dataclass(frozen=True)
class Recording:
    """A recording opened for review: ``kind`` "session" or "episode", its ``folder``,
    a ``title``, its ``meta`` (session.json, or the episode's meta and ending), ``steps``
    in recorded order and the ``warnings`` of what was skipped."""

    kind: str
    folder: Path
    title: str
    meta: dict[str, Any]
    steps: tuple[RecordedStep, ...]
    warnings: tuple[str, ...] = ()
    """One line per step (or file line) left out because it was damaged or named a file
    it may not (:mod:`scenes.untrusted_files`)."""

    def filtered(self, kind: str, verdicts: Mapping[str, Sequence[str]] | None = None
                 ) -> list[RecordedStep]:
        """The steps under filter ``kind`` (one of :data:`FILTERS`). ``verdicts`` (step
        key -> failure kinds, a reviewer's) override the recorded ones."""
        if kind not in FILTERS:
            raise DatasetError(f"unknown filter {kind!r}; filters: {', '.join(FILTERS)}")
        verdicts = verdicts or {}

        def kinds(s: RecordedStep) -> tuple[str, ...]:
            return tuple(verdicts[s.key]) if s.key in verdicts else s.failures

        if kind == "all":
            return list(self.steps)
        if kind == "no failure":
            return [s for s in self.steps if not kinds(s)]
        return [s for s in self.steps if kind in kinds(s)]

    def counts(self, verdicts: Mapping[str, Sequence[str]] | None = None) -> dict[str, int]:
        """Steps per filter (a step with two failure kinds counts under both)."""
        return {k: len(self.filtered(k, verdicts)) for k in FILTERS}


RECORD_KEYS = ("index", "instruction", "marks", "decision", "grasps", "outcome")
"""What every recorded step holds (what the review reads)."""

_DAMAGE = (KeyError, TypeError, ValueError, IndexError, AttributeError)
"""What reading a damaged record raises (a list where an object was, a word for a number)."""


def _checked(record: Any, where: str) -> dict[str, Any]:
    if not isinstance(record, dict):
        raise DatasetError(f"{where}: a step record is {type(record).__name__}, not an object")
    missing = [k for k in RECORD_KEYS if k not in record]
    if missing:
        raise DatasetError(f"{where}: the step record lacks {', '.join(missing)}")
    return record


def recorded_files(folder: Path, files: Any, camera: Any, where: str) -> dict[str, Path]:
    """A step's role -> image name map, each checked (:mod:`scenes.untrusted_files`): a
    PNG inside ``folder`` (symlinks followed), of its role's kind, every one of the size
    the step was recorded at (its camera's, else its RGB's). :class:`DatasetError`
    (:class:`~scenes.untrusted_files.UnsafeFile`) names the first file that is not."""
    if not isinstance(files, dict):
        raise DatasetError(f"{where}: its files are {type(files).__name__}, not an object")
    paths = {str(role): member(folder, name, f"{where}'s {role}")
             for role, name in files.items()}
    size: tuple[int, int] | None = None
    if isinstance(camera, dict):
        try:
            size = (int(camera["width"]), int(camera["height"]))
        except (KeyError, TypeError, ValueError):
            raise DatasetError(f"{where}: its camera has no whole width and height") from None
    for role in sorted(paths, key=lambda r: r != "rgb"):  # the RGB first: it sets the size
        header = check_png(paths[role], role, size)
        size = size or (header.width, header.height)
    return paths


def _readable(step: RecordedStep, where: str) -> RecordedStep:
    """``step`` when everything the review, the history panel and the exports read of it
    is there and of the right type (each is read once here); else a DatasetError."""
    try:
        step.title()
        step.marks()
        step.grasps()
        step_markdown(step)
        true_mark_edges(step.truth)
        if step.camera is not None:
            Camera.from_json(step.camera)
        chosen = step.record.get("chosen_grasp")
        if chosen is not None and not (isinstance(chosen, int)
                                       and 0 <= chosen < len(step.record["grasps"])):
            raise ValueError(f"chosen_grasp {chosen!r} is not one of its grasps")
        if not (step.record["decision"]["mark_id"] is None
                or isinstance(step.record["decision"]["mark_id"], int)):
            raise ValueError("its decision's mark_id is not a whole number")
    except _DAMAGE as err:
        raise DatasetError(f"{where}: the step record is damaged ({type(err).__name__}: "
                           f"{err})") from None
    return step


def open_recording(path: Path | str) -> Recording:
    """A session folder (with ``steps.jsonl``), an episode folder (with
    ``episode.json``) or an ``episode.json`` file, read for review. Everything in it is
    untrusted: a damaged step, or one naming a file outside the folder or of another kind
    or size, is left out with a line in :attr:`Recording.warnings`; a recording with steps
    of which none is left is a :class:`DatasetError`."""
    path = Path(path)
    if path.is_file() and path.name == "episode.json":
        return _episode(path.parent)
    if path.is_file():
        raise DatasetError(f"{path}: not an episode.json; give an evaluation episode "
                           "(OUT/episodes/rowK/episode.json) or a console session folder")
    if (path / "steps.jsonl").is_file():
        return _session(path)
    if (path / "episode.json").is_file():
        return _episode(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file or folder")
    raise DatasetError(f"{path}: neither a console session (no steps.jsonl) nor an "
                       "evaluation episode (no episode.json)")


def open_sessions(root: Path | str) -> Recording:
    """Every console session under ``root`` (its sub-folders holding ``steps.jsonl``, oldest
    first) as one recording, for browsing and filtering across sessions: a step's ``key``
    is ``"<session>/step0004"`` and its title starts with the session's name. A session
    with nothing readable left is skipped with a warning."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: no such folder (give the folder that holds the "
                           "sessions, e.g. out/sessions)")
    folders = sorted(p for p in root.iterdir() if (p / "steps.jsonl").is_file())
    if not folders:
        raise DatasetError(f"{root}: holds no console session (no sub-folder with "
                           "steps.jsonl)")
    steps: list[RecordedStep] = []
    warnings: list[str] = []
    opened: list[str] = []
    for folder in folders:
        try:
            one = _session(folder)
        except DatasetError as err:
            warnings.append(f"{err}; session skipped")
            continue
        opened.append(folder.name)
        warnings.extend(one.warnings)
        for st in one.steps:
            steps.append(replace(st, key=f"{folder.name}/{st.key}",
                                 label=f"{folder.name} {st.label}"))
    if not opened:
        raise DatasetError(f"{root}: no session under it could be read ({warnings[0]})")
    return Recording("sessions", root, f"{len(opened)} console sessions under {root}",
                     {"sessions": opened}, tuple(steps), tuple(warnings))


def step_source(rec: Recording, step: RecordedStep) -> tuple[Path, int] | None:
    """The session folder and step id of a session step of ``rec`` (None: an episode's)."""
    if rec.kind == "session":
        return rec.folder, int(step.key.removeprefix("step"))
    if rec.kind == "sessions":
        session, key = step.key.split("/", 1)
        return rec.folder / session, int(key.removeprefix("step"))
    return None


def _nothing_left(warnings: list[str]) -> DatasetError:
    """The error of a recording none of whose steps could be read: the first reason."""
    more = f"; {len(warnings) - 1} more skipped" if len(warnings) > 1 else ""
    first = warnings[0].removesuffix("; step skipped").removesuffix("; line skipped")
    return DatasetError(f"{first}{more}; no step of the recording is readable")


def _session(folder: Path) -> Recording:
    from console.session import SESSION_FILE, STEPS_FILE, read_steps

    meta_path = folder / SESSION_FILE
    meta = read_json_object(meta_path, "it is written when a console starts", DatasetError) \
        if meta_path.exists() else {}
    warnings: list[str] = []
    steps = []
    for ln in read_steps(folder, warnings):
        sid = int(ln["id"])
        where = f"{folder / STEPS_FILE} step {sid}"
        try:
            tabs = {k: str(ln[k]) for k in ("by", "approved_by", "executed_by") if ln.get(k)}
            annotation, truth = ln.get("annotation"), ln.get("truth")
            for name, value in (("annotation", annotation), ("truth", truth)):
                if value is not None and not isinstance(value, dict):
                    raise DatasetError(f"{where}: its {name} is not an object")
            episode = ln.get("episode")
            if episode is not None and (not isinstance(episode, int) or isinstance(episode, bool)):
                raise DatasetError(f"{where}: its episode {episode!r} is not a whole number")
            steps.append(_readable(RecordedStep(
                f"step{sid:04d}", episode, _checked(ln.get("record"), where),
                recorded_files(folder, ln.get("files") or {}, ln.get("camera"), where),
                ln.get("camera"), str(ln.get("status", "proposed")), annotation, truth,
                f"#{sid}", tabs), where))
        except DatasetError as err:
            warnings.append(f"{err}; step skipped")
    if warnings and not steps:
        raise _nothing_left(warnings)
    return Recording("session", folder, f"console session {folder.name}", meta, tuple(steps),
                     tuple(warnings))


def _episode(folder: Path) -> Recording:
    doc = read_json_object(folder / "episode.json", "rerun the evaluation that wrote it",
                           DatasetError)
    listed = doc.get("steps", [])
    if not isinstance(listed, list):
        raise DatasetError(f"{folder / 'episode.json'}: its steps are not a list; rerun the "
                           "evaluation that wrote it")
    warnings: list[str] = []
    steps = []
    for n, s in enumerate(listed):
        where = f"{folder / 'episode.json'} step {n}"
        try:
            if not isinstance(s, dict):
                raise DatasetError(f"{where}: not an object")
            k = int(s["index"])
            files = s.get("files") or {"rgb": f"step{k}_rgb.png",
                                       "marked": f"step{k}_marked.png",
                                       **({"mask": s["mask"]["file"]} if s.get("mask") else {})}
            record = _checked({key: v for key, v in s.items() if key not in ("files", "camera")},
                              where)
            steps.append(_readable(RecordedStep(
                f"step{k}", None, record, recorded_files(folder, files, s.get("camera"), where),
                s.get("camera")), where))
        except DatasetError as err:
            warnings.append(f"{err}; step skipped")
        except _DAMAGE as err:
            warnings.append(f"{where}: damaged ({type(err).__name__}: {err}); step skipped")
    if warnings and not steps:
        raise _nothing_left(warnings)
    meta = dict(doc["meta"]) if isinstance(doc.get("meta"), dict) else {}
    meta.update({k: doc[k] for k in ("success", "stop_reason", "oracle_steps") if k in doc})
    if "success" not in doc:
        meta["stop_reason"] = "unfinished (the run stopped during this episode)"
    row = f"row {meta['row']}" if "row" in meta else folder.name
    title = f"evaluation episode {row}: {meta.get('instruction', doc.get('instruction', ''))}"
    return Recording("episode", folder, title, meta, tuple(steps), tuple(warnings))


@dataclass
class ReviewNotes:
    """The reviewer's verdicts on a recording's steps, in ``folder/review.jsonl``: each
    save appends ``{"step", "failures", "note", "time", "by"}``; the last line per step
    is its verdict. A torn last line (a crash while saving) or any other damaged line is
    skipped, with a line in ``warnings``."""

    folder: Path
    notes: dict[str, dict[str, Any]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @classmethod
    def load(cls, folder: Path | str) -> ReviewNotes:
        out = cls(Path(folder))
        path = out.folder / REVIEW_FILE
        if path.is_file():
            read = read_json_lines(path)
            for n, d in read.objects:
                failures = d.get("failures", [])
                if isinstance(d.get("step"), str) and isinstance(failures, list) and all(
                        isinstance(k, str) for k in failures):
                    out.notes[d["step"]] = d
                else:
                    read.warnings.append(f"{path}:{n}: not a verdict (a step key and a list "
                                         "of failure kinds); line skipped")
            out.warnings = read.warnings
        return out

    def save(self, step: str, failures: Iterable[str], note: str,
             by: str = "") -> dict[str, Any]:
        """Record the verdict on ``step`` (its key); ``failures`` from
        :data:`console.state.FAILURE_KINDS`; ``by`` names who saved it (a tab)."""
        kinds = list(failures)
        bad = [k for k in kinds if k not in FAILURE_KINDS]
        if bad:
            raise DatasetError(f"unknown failure kind(s) {bad}; valid: {', '.join(FAILURE_KINDS)}")
        d = {"step": step, "failures": kinds, "note": note,
             "time": _dt.datetime.now().isoformat(timespec="seconds"), "by": by}
        with self._lock:
            path = self.folder / REVIEW_FILE
            old = path.read_bytes() if path.exists() else b""
            if old and not old.endswith(b"\n"):
                old += b"\n"  # a torn line stays torn, on its own line
            atomic_write_bytes(path, old + (json.dumps(d) + "\n").encode())
            self.notes[step] = d
        return d

    def verdicts(self) -> dict[str, list[str]]:
        """Step key -> the failure kinds of its latest verdict."""
        return {k: list(d.get("failures", [])) for k, d in self.notes.items()}


@dataclass
class SessionsNotes:
    """The verdicts of a multi-session recording (:func:`open_sessions`), each kept in its
    own session's ``review.jsonl`` under the session's step key, so the single-session
    review and ``annotations export --kind`` see them too. Same interface as
    :class:`ReviewNotes`, keys ``"<session>/step0004"``."""

    root: Path
    parts: dict[str, ReviewNotes]

    @property
    def notes(self) -> dict[str, dict[str, Any]]:
        return {f"{name}/{k}": v for name, part in self.parts.items() for k, v in part.notes.items()}

    def save(self, step: str, failures: Iterable[str], note: str,
             by: str = "") -> dict[str, Any]:
        name, key = step.split("/", 1)
        if name not in self.parts:
            raise DatasetError(f"{self.root}: no session {name!r}")
        return {**self.parts[name].save(key, failures, note, by), "step": step}

    def verdicts(self) -> dict[str, list[str]]:
        return {k: list(d.get("failures", [])) for k, d in self.notes.items()}

    def file_of(self, step: str) -> Path:
        return self.root / step.split("/", 1)[0] / REVIEW_FILE


def load_notes(rec: Recording) -> ReviewNotes | SessionsNotes:
    """The verdicts of ``rec``: beside it, or beside each of its sessions."""
    if rec.kind == "sessions":
        return SessionsNotes(rec.folder, {name: ReviewNotes.load(rec.folder / name)
                                          for name in rec.meta.get("sessions", [])})
    return ReviewNotes.load(rec.folder)


def step_markdown(step: RecordedStep, verdict: dict[str, Any] | None = None) -> str:
    """What a reviewer reads about a recorded step: the instruction, the decision and its
    rationale, what the recognizer made of each mark, the model calls (prompt and raw
    answer), the grasps, the outcome and failure, the operator's action and annotation,
    and the reviewer's own ``verdict``."""
    from pipeline.vlm.record import ModelCall

    r = step.record
    d, o, t = r["decision"], r["outcome"], r.get("times") or {}
    if d["mark_id"] is not None:
        kind = "the **target**" if d["is_target"] else "an **obstacle** on the target"
        head = f"**Mark {d['mark_id']}**: {d['class_name'] or 'object'}, {kind}"
    else:
        tied = f" (tied: {', '.join(map(str, d.get('tied') or ()))})" if d.get("tied") else ""
        head = f"**No object chosen**: {d['status']}{tied}"
    lines = [f"*Instruction:* \"{r['instruction']}\"", "", head, "",
             f"> {d.get('rationale') or '(no rationale)'}", ""]
    seen = recognitions_line(r.get("recognitions") or [])
    if seen:
        lines += [seen, ""]
    n = len(r.get("grasps") or [])
    chosen = r.get("chosen_grasp")
    lines.append(f"*Grasps:* {n} candidate{'s' * (n != 1)}"
                 + (f", number {chosen + 1} chosen" if chosen is not None and n else ""))
    if o.get("executed"):
        res = "target placed in the blue bin" if o.get("placed") and d.get("is_target") else (
            "placed in the blue bin" if o.get("placed") else "not placed")
        lines.append(f"*Outcome:* executed, {res}" + (f" ({o['reason']})" if o.get("reason") else ""))
    else:
        lines.append(f"*Outcome:* not executed ({step.status})")
    fail = r.get("failure")
    lines.append(f"*Failure:* {fail or 'none'} · *operator:* {r.get('operator', 'auto')}")
    if t:
        lines.append("*Times [s]:* " + " · ".join(
            f"{k} {float(v):.2f}" for k, v in t.items() if v))
    if step.annotation:
        a = step.annotation
        lines += ["", f"*Operator's annotation:* {', '.join(a.get('failures') or []) or 'no failure'}"
                  + (f" · correct mark {a['correct_mark']}" if a.get("correct_mark") else "")
                  + (f" · \"{a['note']}\"" if a.get("note") else "")]
    if verdict:
        lines += ["", f"*Your verdict ({verdict.get('time', '')}):* "
                  f"{', '.join(verdict.get('failures') or []) or 'no failure'}"
                  + (f" · \"{verdict['note']}\"" if verdict.get("note") else "")]
    b = beliefs(r)
    if b is not None:
        def arrows(edges: Iterable[tuple[int, int]]) -> str:
            return ", ".join(f"{a} on {c}" for a, c in sorted(edges)) or "none"

        lines += ["", f"*Occlusion believed (mark on mark):* {arrows(b.edges)}"
                  + (f" · *chain:* {' → '.join(map(str, b.chain))}" if len(b.chain) > 1 else "")]
        truth = true_mark_edges(step.truth)
        if truth is not None:
            missed, extra = truth - set(b.edges), set(b.edges) - truth
            lines.append(f"*Simulator's graph:* {arrows(truth)} · *missed:* {arrows(missed)}"
                         f" · *not there:* {arrows(extra)}")
    calls = [ModelCall.from_json(c) for c in r.get("model_calls") or []]
    if calls:
        lines += ["", model_calls_markdown(calls)]
    return "\n".join(lines)
