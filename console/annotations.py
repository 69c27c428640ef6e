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

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from console.session import read_steps
from scenes.errors import DatasetError
from scenes.freegraspdata import Scenario, write_parquet
from scenes.ground_truth import OcclusionGraph, is_ambiguous


@dataclass
class ExportReport:
    rows: list[Scenario] = field(default_factory=list)
    step_ids: list[int] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)


def session_rows(session: Path | str) -> ExportReport:
    """The FreeGraspData rows of a session folder (nothing written)."""
    folder = Path(session)
    report = ExportReport()
    for line in read_steps(folder):
        sid = int(line["id"])
        try:
            row = _row(folder, line)
        except (KeyError, TypeError, ValueError) as err:
            report.skipped.append((sid, f"malformed line ({type(err).__name__}: {err})"))
            continue
        if isinstance(row, str):
            report.skipped.append((sid, row))
        else:
            report.rows.append(row)
            report.step_ids.append(sid)
    return report


def export_annotations(session: Path | str, out: Path | str) -> ExportReport:
    """Write the rows of ``session`` to the parquet ``out`` (atomically)."""
    report = session_rows(session)
    if not report.rows:
        reasons = "; ".join(f"#{i}: {r}" for i, r in report.skipped[:5]) or "no steps"
        raise DatasetError(f"{session}: no step has a known answer to export ({reasons})")
    write_parquet(Path(out), report.rows)
    return report


def _row(folder: Path, line: dict[str, Any]) -> Scenario | str:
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
    image = folder / line["files"]["rgb"]
    if not image.exists():
        return f"{image.name} is missing"
    return Scenario(image_png=image.read_bytes(), scene_id=int(line["scene"]["scene_id"]),
                    target=target - 1 if target is not None else -1,
                    annotation=str(rec["instruction"]), ground_truth=(int(answer) - 1,),
                    difficulty=difficulty, ambiguous=bool(ambiguous), split="0")
