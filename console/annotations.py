"""``freegrasp annotations export``: a console session's instructions and the operator's
answers as FreeGraspData rows, so a session grows the benchmark.

One row per step whose correct answer is known in simulator instance ids:

* the operator's ``correct_mark`` (annotated), resolved to the instance under it; else
* the executed object, when the operator approved (or overrode) the step, annotated no
  failure, and the simulator found none.

Columns (see :mod:`scenes.freegraspdata`): ``image`` the step's camera PNG; ``sceneId``
the scene seed (generated scenes) or the dataset's scene id; ``queryObjId`` the 0-based
target (the scenario's, else the operator's ``target_mark``, else the executed object when
the reasoner called it the target and the step succeeded; -1 if unknown); ``annotation``
the instruction; ``groundTruthObjIds`` the answer, 0-based; ``difficulty`` / ``ambiguious``
the scenario's, else from the step's occlusion graph and classes (for the target, or for
the answer when the target is unknown); ``split`` "0".
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from console.session import read_steps
from scenes.errors import DatasetError
from scenes.files import atomic_write_json
from scenes.freegraspdata import PARQUET_NAME, Scenario, write_parquet
from scenes.ground_truth import OcclusionGraph, is_ambiguous
from scenes.metagraspnet import atomic_write_bytes

SOURCES_FILE = "sources.json"
"""In an exported folder: where each row's image came from (session, step, scene)."""


@dataclass
class ExportReport:
    rows: list[Scenario] = field(default_factory=list)
    step_ids: list[int] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)
    lines: list[dict[str, Any]] = field(default_factory=list)  # the exported steps' lines
    sessions: list[Path] = field(default_factory=list)  # each exported step's session
    files: list[dict[str, Path]] = field(default_factory=list)  # their checked images
    warnings: list[str] = field(default_factory=list)  # damaged lines, unsafe files: skipped


def session_rows(session: Path | str,
                 keep: Callable[[dict[str, Any]], bool] | None = None) -> ExportReport:
    """The FreeGraspData rows of a session folder (nothing written); ``keep(line)``
    selects steps (default: all). The folder is untrusted: a damaged line is left out
    with a warning, and so is a step whose files are not PNGs of its own inside the
    folder (:func:`console.recording.recorded_files`)."""
    from console.recording import recorded_files

    folder = Path(session)
    report = ExportReport()
    for line in read_steps(folder, report.warnings):
        if keep is not None and not keep(line):
            continue
        sid = int(line["id"])
        try:
            files = recorded_files(folder, line.get("files") or {}, line.get("camera"),
                                   f"{folder / 'steps.jsonl'} step {sid}")
            row = _row(line, files)
        except DatasetError as err:
            report.warnings.append(f"{err}; step skipped")
            continue
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as err:
            report.skipped.append((sid, f"malformed line ({type(err).__name__}: {err})"))
            continue
        if isinstance(row, str):
            report.skipped.append((sid, row))
        else:
            report.rows.append(row)
            report.step_ids.append(sid)
            report.lines.append(line)
            report.files.append(files)
            report.sessions.append(folder)
    return report


def of_kind(kind: str) -> Callable[[Path, dict[str, Any]], bool]:
    """A step selection for :func:`export_folder`: the steps under the review's filter
    ``kind`` (:data:`console.recording.FILTERS`: a reviewer's verdict in ``review.jsonl``,
    else the operator's annotation, else the step's own S / P / M)."""
    from console.recording import FILTERS, ReviewNotes, open_recording

    if kind not in FILTERS:
        raise DatasetError(f"unknown step kind {kind!r}; kinds: {', '.join(FILTERS)}")
    chosen: dict[Path, set[str]] = {}

    def keep(session: Path, line: dict[str, Any]) -> bool:
        if session not in chosen:
            rec = open_recording(session)
            verdicts = ReviewNotes.load(session).verdicts()
            chosen[session] = {s.key for s in rec.filtered(kind, verdicts)}
        return f"step{int(line['id']):04d}" in chosen[session]

    return keep


def export_folder(sessions: Sequence[Path | str], out: Path | str,
                  keep: Callable[[Path, dict[str, Any]], bool] | None = None) -> ExportReport:
    """Write the rows of several sessions (``keep(session, line)`` selects steps) as a
    FreeGraspData folder: ``freegraspdata.parquet``, ``npz_file/{sceneId}.npz`` with the
    step's ``instances_objects`` (the simulator's 1-based instance map of that very image)
    and ``object_ids`` (every object of its occlusion graph, seen or hidden), and
    ``sources.json``. Each exported image is its own scene (``sceneId`` 0, 1, ... in
    export order; objects picked earlier are gone from it), so ``sources.json`` maps every
    ``sceneId`` back to its session, step and original scene."""
    out = Path(out)
    report = ExportReport()
    for session in sessions:
        part = session_rows(session, None if keep is None else
                            (lambda line, s=Path(session): keep(s, line)))
        for field_name in ("rows", "step_ids", "skipped", "lines", "sessions", "files",
                           "warnings"):
            getattr(report, field_name).extend(getattr(part, field_name))
    if not report.rows:
        raise DatasetError(f"{', '.join(map(str, sessions))}: no selected step has a known "
                           f"answer to export ({_why_none(report)})")
    rows, sources = [], []
    for k, (row, line, folder, files) in enumerate(zip(report.rows, report.lines,
                                                        report.sessions, report.files)):
        path = files.get("instances")
        if path is None:
            raise DatasetError(f"{folder}: step #{line['id']} has no instance map (not "
                               "recorded); export it as a .parquet instead")
        inst = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if inst is None or inst.ndim != 2 or inst.dtype != np.uint16:
            raise DatasetError(f"{path}: not a readable 16-bit instance map")
        truth = line.get("truth") if isinstance(line.get("truth"), dict) else {}
        ids = truth.get("ids") or sorted(set(np.unique(inst).tolist()) - {0})
        if not (isinstance(ids, list) and all(isinstance(i, int) and 0 < i < 2**16
                                               for i in ids)):
            raise DatasetError(f"{folder}: step #{line['id']}'s truth ids are not instance "
                               "ids; the file is damaged")
        buf = io.BytesIO()
        np.savez_compressed(buf, instances_objects=inst.astype(np.uint16),
                            object_ids=np.asarray(ids, np.int32))
        atomic_write_bytes(out / "npz_file" / f"{k}.npz", buf.getvalue())
        rows.append(replace(row, scene_id=k))
        sources.append({"sceneId": k, "session": str(folder), "step": int(line["id"]),
                        "scene": line.get("scene"), "instruction": row.annotation})
    write_parquet(out / PARQUET_NAME, rows)
    atomic_write_json(out / SOURCES_FILE, sources)
    report.rows = rows
    return report


def export_annotations(session: Path | str, out: Path | str) -> ExportReport:
    """Write the rows of ``session`` to the parquet ``out`` (atomically)."""
    report = session_rows(session)
    if not report.rows:
        raise DatasetError(f"{session}: no step has a known answer to export "
                           f"({_why_none(report)})")
    write_parquet(Path(out), report.rows)
    return report


def _why_none(report: ExportReport) -> str:
    """Why ``report`` has no row: the first skipped steps' reasons and damaged lines, else
    that there was no step."""
    reasons = [f"#{i}: {r}" for i, r in report.skipped[:5]] + report.warnings[:2]
    return "; ".join(reasons) or "no steps"


def _row(line: dict[str, Any], files: dict[str, Path]) -> Scenario | str:
    """The row of a session line whose ``files`` were checked, or why it has none."""
    rec = line["record"]
    ann = line.get("annotation") or {}
    truth = line.get("truth") or {}
    under = {int(k): v for k, v in (truth.get("mark_instances") or {}).items()}
    decision = rec["decision"]
    answer: int | None = None
    from_operator = False
    if ann.get("correct_mark") is not None:
        answer = ann.get("correct_instance")
        if answer is None:
            return f"mark {ann['correct_mark']} has no known simulator instance"
        from_operator = True
    elif line.get("status") == "executed" and rec.get("operator") in ("approved", "overridden") \
            and not ann.get("failures") and rec.get("failure") is None and rec["outcome"]["placed"]:
        answer = rec.get("chosen_instance") or under.get(decision.get("mark_id"))
        if answer is None:
            return "the executed object has no known simulator instance"
    else:
        return "no correct answer: not annotated, and not an approved, successful step"
    scenario = line.get("scenario")
    target: int | None = None
    if scenario is not None:
        target = int(scenario["target"]) + 1
    elif ann.get("target_instance") is not None:
        target = int(ann["target_instance"])
    elif not from_operator and decision.get("is_target"):
        target = int(answer)
    if scenario is not None:
        difficulty, ambiguous = str(scenario["difficulty"]), bool(scenario["ambiguous"])
    else:
        if not truth.get("ids"):
            return "no ground truth to derive difficulty from"
        graph = OcclusionGraph.from_edges(truth["ids"], [(int(a), int(b)) for a, b, _ in
                                                         truth.get("edges", [])])
        who = target if target in graph.ids else int(answer)
        if who not in graph.ids:
            return f"instance {who} is not in the step's occlusion graph"
        classes = {int(k): v for k, v in truth.get("classes", {}).items()}
        difficulty = graph.difficulty(who).value
        ambiguous = who in classes and is_ambiguous(classes, who)
    image = files.get("rgb")
    if image is None:
        return "no camera image recorded"
    png = image.read_bytes()
    if cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR) is None:
        return f"{image.name} is not a readable PNG"
    return Scenario(image_png=png, scene_id=int(line["scene"]["scene_id"]),
                    target=target - 1 if target is not None else -1,
                    annotation=str(rec["instruction"]), ground_truth=(int(answer) - 1,),
                    difficulty=difficulty, ambiguous=bool(ambiguous), split="0")
