"""Results of a static evaluation and their tables, in the paper's shape: per category
(Easy / Medium / Hard x without / with ambiguity) the mean and standard deviation over the
three instruction splits, the row count, and the paper's rows beside ours.

Standard deviation: the population std (``numpy.std``, ddof 0) of the per-split rates, as
the paper's "mean +- std over the three splits" is computed from three numbers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from pipeline.metrics import LocalizationScore, localization_summary
from scenes.dataset_build import CATEGORIES, category_name

CATEGORY_NAMES: tuple[str, ...] = tuple(category_name(d, a) for d, a in CATEGORIES)
"""Easy, Medium, Hard without ambiguity, then the same with ambiguity (our build order)."""
PAPER_COLUMNS: tuple[str, ...] = tuple(category_name(d, a) for d in ("Easy", "Medium", "Hard")
                                       for a in (False, True))
"""The paper's column order: each difficulty without, then with ambiguity."""


def _paper(values: Sequence[float]) -> dict[str, float]:
    return dict(zip(PAPER_COLUMNS, values, strict=True))


PAPER_STATIC: dict[str, dict[str, dict[str, float]]] = {
    "FreeGrasp (paper), GT localization": {
        "rsr": _paper([0.83, 0.77, 0.46, 0.31, 0.21, 0.16])},
    "FreeGrasp (paper), Molmo localization": {
        "rsr": _paper([0.83, 0.85, 0.46, 0.33, 0.22, 0.15]),
        "ssr": _paper([0.64, 0.64, 0.40, 0.35, 0.13, 0.13])},
    "ThinkGrasp (paper)": {
        "ssr": _paper([0.63, 0.46, 0.13, 0.16, 0.05, 0.15])},
}
"""The paper's FreeGraspData table (real images, people's instructions, GPT-4o): RSR with
ground-truth and with Molmo localization, SSR of FreeGrasp and ThinkGrasp."""


@dataclass(frozen=True)
class RowResult:
    """One row: its dataset index, the predicted instance (1-based, None: no object), RSR
    and SSR, the decision's status, mark and target flag, seconds of reasoning and
    segmentation [s] (perception is per scene), and ``grounded``: the mark the reasoner
    took for the target lies on the target (the paper's "GPT score" per instruction)."""

    row: int
    scene_id: int
    target: int
    split: str
    category: str
    predicted: int | None
    rsr: bool
    ssr: bool
    status: str
    mark_id: int | None = None
    is_target: bool = False
    reason_s: float = 0.0
    segment_s: float = 0.0
    grounded: bool = False


def split_stats(rows: Sequence[Any], metric: str) -> tuple[float, float]:
    """Mean and std over splits of the per-split mean of ``metric`` (rows with ``split``)."""
    splits = sorted({r.split for r in rows})
    per_split = [float(np.mean([getattr(r, metric) for r in rows if r.split == s]))
                 for s in splits]
    return (float(np.mean(per_split)), float(np.std(per_split))) if per_split else (0.0, 0.0)


@dataclass
class StaticResults:
    """A static run: ``rows`` (dataset order), per-scene ``localization`` scores and
    perception ``seconds``, the run's ``spec`` (backends, dataset, row count), ``labels``
    (where the marks' class names came from) and a display ``name``."""

    rows: list[RowResult] = field(default_factory=list)
    localization_scores: list[LocalizationScore] = field(default_factory=list)
    perception_seconds: list[dict[str, float]] = field(default_factory=list)
    spec: dict[str, Any] = field(default_factory=dict)
    labels: str = ""
    name: str = ""
    recorded: dict[str, Any] | None = None
    """A run read back from ``results.json``: its ``localization`` and ``stage_seconds``
    as recorded (the per-scene figures they came from are not in that file)."""

    @classmethod
    def from_units(cls, units: Sequence[Mapping[str, Any]], spec: Mapping[str, Any],
                   labels: str, name: str) -> StaticResults:
        rows = sorted((RowResult(**r) for u in units for r in u["rows"]), key=lambda r: r.row)
        return cls(rows, [LocalizationScore(**u["localization"]) for u in units],
                   [dict(u["seconds"]) for u in units], dict(spec), labels, name)

    @property
    def backends(self) -> dict[str, Any]:
        return dict(self.spec.get("backends", {}))

    @property
    def localization(self) -> dict[str, float]:
        if self.recorded is not None:
            return dict(self.recorded["localization"])
        return localization_summary(self.localization_scores)

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> StaticResults:
        """A run as :meth:`to_json` wrote it."""
        return cls([RowResult(**r) for r in doc.get("per_row", [])], [], [],
                   dict(doc.get("spec", {})), str(doc.get("labels", "")),
                   str(doc.get("name", "")),
                   {"localization": dict(doc.get("localization", {"AP": 0.0, "AR": 0.0,
                                                                   "F1": 0.0})),
                    "stage_seconds": dict(doc.get("stage_seconds", {}))})

    def table(self) -> dict[str, dict[str, Any]]:
        """category -> {"rows": n, "rsr": (mean, std), "ssr": (mean, std)} over splits, in
        :data:`CATEGORY_NAMES` order; categories without rows are left out."""
        out: dict[str, dict[str, Any]] = {}
        for name in CATEGORY_NAMES:
            rows = [r for r in self.rows if r.category == name]
            if rows:
                out[name] = {"rows": len(rows), "rsr": split_stats(rows, "rsr"),
                             "ssr": split_stats(rows, "ssr")}
        return out

    def stage_seconds(self) -> dict[str, float]:
        """Median seconds per call of each stage: localize / mark / recognize once per
        scene, reason / segment once per row."""
        if self.recorded is not None:
            return dict(self.recorded["stage_seconds"])
        out: dict[str, float] = {}
        for stage in ("localize", "mark", "recognize"):
            vals = [s[stage] for s in self.perception_seconds if stage in s]
            out[stage] = float(np.median(vals)) if vals else 0.0
        for stage in ("reason", "segment"):
            vals = [getattr(r, f"{stage}_s") for r in self.rows]
            out[stage] = float(np.median(vals)) if vals else 0.0
        return out

    def statuses(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in self.rows:
            out[r.status] = out.get(r.status, 0) + 1
        return dict(sorted(out.items()))

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "spec": self.spec, "labels": self.labels,
                "rows": len(self.rows), "splits": sorted({r.split for r in self.rows}),
                "table": {k: {"rows": v["rows"], "rsr": list(v["rsr"]), "ssr": list(v["ssr"])}
                          for k, v in self.table().items()},
                "localization": self.localization, "stage_seconds": self.stage_seconds(),
                "statuses": self.statuses(), "paper": PAPER_STATIC,
                "per_row": [asdict(r) for r in self.rows]}

    def format(self) -> str:
        """The table for a terminal: backends, labels, rows, RSR / SSR mean +- std."""
        t = self.table()
        b = self.backends
        backends = ", ".join(f"{k} {b[k]}" for k in ("localizer", "recognizer", "reasoner",
                                                     "segmenter") if k in b)
        splits = len({r.split for r in self.rows})
        head = f"{'category':28s} {'rows':>5s} {'RSR':>13s} {'SSR':>13s}"
        lines = [f"backends: {backends}", f"labels: {self.labels}",
                 f"{len(self.rows)} rows; mean +- std over {splits} instruction splits", "",
                 head, "-" * len(head)]
        for name, m in t.items():
            lines.append(f"{name:28s} {m['rows']:5d} {m['rsr'][0]:6.2f}+-{m['rsr'][1]:.2f} "
                         f"{m['ssr'][0]:6.2f}+-{m['ssr'][1]:.2f}")
        loc = self.localization
        s = self.stage_seconds()
        lines.append(f"localization AP {loc['AP']:.2f} AR {loc['AR']:.2f} F1 {loc['F1']:.2f}")
        lines.append("median seconds: " + ", ".join(f"{k} {v:.3f}" for k, v in s.items()))
        return "\n".join(lines)

    def markdown(self) -> str:
        """``results.md``: our RSR and SSR beside the paper's, in the paper's columns."""
        return "\n".join(markdown_tables([self]))


def _cell(v: tuple[float, float] | None, std: bool = True) -> str:
    if v is None:
        return "-"
    return f"{v[0]:.2f} ± {v[1]:.2f}" if std else f"{v[0]:.2f}"


def markdown_tables(runs: Sequence[StaticResults], paper: bool = True) -> list[str]:
    """RSR and SSR tables (rows: our runs, then the paper's; columns: the paper's order)
    and a details table (rows, labels, localization, seconds)."""
    head = "| | " + " | ".join(c.replace(" ambiguity", "") for c in PAPER_COLUMNS) + " |"
    sep = "| --- " * (len(PAPER_COLUMNS) + 1) + "|"
    lines: list[str] = []
    for metric in ("rsr", "ssr"):
        lines += [f"**{metric.upper()}** (mean ± std over the instruction splits)", "",
                  head, sep]
        for r in runs:
            t = r.table()
            lines.append(f"| {r.name} | " + " | ".join(
                _cell(t[c][metric] if c in t else None) for c in PAPER_COLUMNS) + " |")
        if paper:
            for name, metrics in PAPER_STATIC.items():
                if metric in metrics:
                    lines.append(f"| {name} | " + " | ".join(
                        f"{metrics[metric][c]:.2f}" for c in PAPER_COLUMNS) + " |")
        lines.append("")
    lines += ["| run | rows | labels | localization AP / AR / F1 | median s: localize, "
              "recognize, reason, segment |", "| --- | --- | --- | --- | --- |"]
    for r in runs:
        loc, s = r.localization, r.stage_seconds()
        lines.append(f"| {r.name} | {len(r.rows)} | {r.labels} | {loc['AP']:.2f} / "
                     f"{loc['AR']:.2f} / {loc['F1']:.2f} | {s['localize']:.3f}, "
                     f"{s['recognize']:.3f}, {s['reason']:.3f}, {s['segment']:.3f} |")
    lines.append("")
    return lines


def chart_png(runs: Sequence[StaticResults], metric: str) -> bytes:
    """``metric`` ("rsr" / "ssr") per category in the paper's column order: our runs, then
    the paper's rows that report it."""
    from pipeline.evaluation.chart import bar_chart_png

    groups = [c.replace(" without ambiguity", "\nwithout amb.").replace(
        " with ambiguity", "\nwith amb.") for c in PAPER_COLUMNS]
    series: list[tuple[str, list[float | None]]] = []
    for r in runs:
        t = r.table()
        series.append((r.name, [t[c][metric][0] if c in t else None for c in PAPER_COLUMNS]))
    for name, metrics in PAPER_STATIC.items():
        if metric in metrics:
            series.append((name, [metrics[metric][c] for c in PAPER_COLUMNS]))
    return bar_chart_png(f"{metric.upper()} per category: ours and the paper's", groups, series,
                         y_label=metric.upper())


def write_static(out: Any, runs: Sequence[StaticResults],
                 meta: Mapping[str, Any] | None = None) -> list[str]:
    """``results.json``, ``results.md``, ``rsr.png`` and ``ssr.png`` in folder ``out`` for
    one run (or several side by side); ``meta`` (command, machine, commit) goes into the
    JSON. Returns the file names written."""
    import json
    from pathlib import Path

    from scenes.files import atomic_write_bytes

    out = Path(out)
    doc = {"kind": "static", "meta": dict(meta or {}), "runs": [r.to_json() for r in runs]}
    atomic_write_bytes(out / "results.json", (json.dumps(doc, indent=1) + "\n").encode())
    md = ["# Static evaluation", "", *markdown_tables(runs)]
    atomic_write_bytes(out / "results.md", ("\n".join(md) + "\n").encode())
    for metric in ("rsr", "ssr"):
        atomic_write_bytes(out / f"{metric}.png", chart_png(runs, metric))
    return ["results.json", "results.md", "rsr.png", "ssr.png"]
