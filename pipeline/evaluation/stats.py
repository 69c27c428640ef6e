"""Instruction statistics, as the paper reports them for FreeGraspData: per category,

- embedding similarity: the mean pairwise cosine of the scenario's instructions in the
  shipped all-MiniLM-L6-v2 (the paper's SBERT score), averaged over scenarios;
- Rouge-L: the mean pairwise Rouge-L F-measure (:func:`pipeline.metrics.rouge_l`);
- grounding: the fraction of instructions whose decision took the target's mark for the
  target (the paper's "GPT score", here of the chosen reasoner), read from a static run.

A scenario is a (scene, target) pair; its instructions are the rows that share it (three
in a build, one or more in an export of console sessions). Scenarios with one instruction
count for grounding only. Histograms of the per-scenario scores go to PNG.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.evaluation.results import CATEGORY_NAMES, PAPER_COLUMNS, RowResult
from pipeline.metrics import rouge_l
from scenes.freegraspdata import FreeGraspDataset, Scenario


@dataclass
class InstructionStats:
    """Per category: scenario count, instruction count, the per-scenario embedding and
    Rouge-L scores, and (with a static run) per-instruction grounding."""

    scenarios: dict[str, int] = field(default_factory=dict)
    instructions: dict[str, int] = field(default_factory=dict)
    embedding: dict[str, list[float]] = field(default_factory=dict)
    rouge: dict[str, list[float]] = field(default_factory=dict)
    grounding: dict[str, list[bool]] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, float | int | None]]:
        out: dict[str, dict[str, float | int | None]] = {}
        for cat in (*CATEGORY_NAMES, "all"):
            cats = CATEGORY_NAMES if cat == "all" else (cat,)
            emb = [v for c in cats for v in self.embedding.get(c, [])]
            rou = [v for c in cats for v in self.rouge.get(c, [])]
            gro = [v for c in cats for v in self.grounding.get(c, [])]
            n = sum(self.scenarios.get(c, 0) for c in cats)
            if n:
                out[cat] = {"scenarios": n,
                            "instructions": sum(self.instructions.get(c, 0) for c in cats),
                            "embedding": float(np.mean(emb)) if emb else None,
                            "rouge_l": float(np.mean(rou)) if rou else None,
                            "grounding": float(np.mean(gro)) if gro else None}
        return out

    def markdown(self, title: str = "Instruction statistics") -> str:
        s = self.summary()
        lines = [f"# {title}", "",
                 "| category | scenarios | instructions | embedding similarity | Rouge-L | "
                 "grounding |", "| --- | --- | --- | --- | --- | --- |"]
        for cat in (*PAPER_COLUMNS, "all"):
            if cat in s:
                v = s[cat]
                lines.append(f"| {cat} | {v['scenarios']} | {v['instructions']} | "
                             + " | ".join("-" if v[k] is None else f"{v[k]:.2f}"
                                          for k in ("embedding", "rouge_l", "grounding"))
                             + " |")
        return "\n".join(lines) + "\n"


def scenarios(rows: Iterable[Scenario]) -> dict[tuple[int, int], list[Scenario]]:
    """Rows grouped by (scene, target), in first-seen order."""
    out: dict[tuple[int, int], list[Scenario]] = {}
    for r in rows:
        out.setdefault((r.scene_id, r.target), []).append(r)
    return out


def pairwise_mean(vectors: np.ndarray) -> float:
    """Mean cosine over the pairs of unit row vectors (N >= 2)."""
    sims = vectors @ vectors.T
    iu = np.triu_indices(len(vectors), 1)
    return float(sims[iu].mean())


def instruction_stats(rows: Sequence[Scenario], static_rows: Sequence[RowResult] = (),
                      encode: Any = None) -> InstructionStats:
    """The statistics of ``rows``; ``static_rows`` (a static run of the same dataset) give
    the grounding; ``encode(texts) -> (N, D)`` unit vectors (default: MiniLM)."""
    if encode is None:
        from pipeline.reasoning.embedding import get_model

        def encode(texts: Sequence[str]) -> np.ndarray:
            return get_model().encode(list(texts))
    groups = scenarios(rows)
    texts = sorted({r.annotation for r in rows})
    vec = dict(zip(texts, encode(texts), strict=True)) if texts else {}
    st = InstructionStats()
    for group in groups.values():
        cat = group[0].category
        st.scenarios[cat] = st.scenarios.get(cat, 0) + 1
        st.instructions[cat] = st.instructions.get(cat, 0) + len(group)
        notes = [r.annotation for r in group]
        if len(notes) >= 2:
            st.embedding.setdefault(cat, []).append(pairwise_mean(np.stack([vec[t] for t in notes])))
            st.rouge.setdefault(cat, []).append(float(np.mean(
                [rouge_l(a, b) for a, b in combinations(notes, 2)])))
    for r in static_rows:
        st.grounding.setdefault(r.category, []).append(bool(r.grounded))
    return st


def write_stats(out: Path, st: InstructionStats, title: str = "Instruction statistics",
                meta: dict[str, Any] | None = None) -> list[str]:
    """``stats.json`` (with ``meta``), ``stats.md``, ``embedding_hist.png`` and
    ``rouge_hist.png``."""
    import json

    from pipeline.evaluation.chart import histogram_png
    from scenes.files import atomic_write_bytes

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"kind": "stats", "title": title, "meta": dict(meta or {}), "summary": st.summary(),
           "markdown": st.markdown(title), "per_scenario": {"embedding": st.embedding,
                                                      "rouge_l": st.rouge}}
    atomic_write_bytes(out / "stats.json", (json.dumps(doc, indent=1) + "\n").encode())
    atomic_write_bytes(out / "stats.md", st.markdown(title).encode())
    every = [v for vs in st.embedding.values() for v in vs]
    atomic_write_bytes(out / "embedding_hist.png", histogram_png(
        "pairwise embedding similarity of a scenario's instructions", every,
        x_label="scenarios"))
    every = [v for vs in st.rouge.values() for v in vs]
    atomic_write_bytes(out / "rouge_hist.png", histogram_png(
        "pairwise Rouge-L of a scenario's instructions", every, x_label="scenarios"))
    return ["stats.json", "stats.md", "embedding_hist.png", "rouge_hist.png"]


def static_rows_of(run: Path) -> list[RowResult]:
    """The per-row results of a static run folder (its ``units.jsonl``)."""
    from pipeline.evaluation.runner import finished_units

    units = finished_units(Path(run))
    if not units:
        from scenes.errors import DatasetError

        raise DatasetError(f"{run}: no finished static rows (units.jsonl); run "
                           "`freegrasp eval static --out` there first")
    return sorted((RowResult(**r) for u in units.values() for r in u.get("rows", [])),
                  key=lambda r: r.row)


def dataset_rows(root: Path) -> list[Scenario]:
    return list(FreeGraspDataset(root))
