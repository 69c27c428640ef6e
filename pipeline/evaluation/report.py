"""``freegrasp eval report DIR``: one Markdown report of the evaluation files under DIR.

It reads what the evaluation commands wrote (``results.json`` of ``eval static`` and
``eval baselines``, ``episodes.json`` of ``eval episodes``, ``stats.json`` of ``eval
stats``; DIR itself and one or two levels down) and writes the tables, links to the
charts beside them, and for every part the command, the machine, the backends, the
dataset (folder, build seed, scenarios, rows) and the git commit that made it. Nothing is
recomputed: the report says exactly what the files say.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pipeline.evaluation.episodes import PAPER_EPISODES, RETRIES, EpisodeResults
from pipeline.evaluation.results import PAPER_COLUMNS, PAPER_STATIC, StaticResults, markdown_tables
from scenes.errors import DatasetError
from scenes.files import read_json_object

LIKE_FOR_LIKE = (
    "Like for like: our rows run on scenes and instructions our generator made (the paper's "
    "FreeGraspData is real photographs with instructions people wrote) over the 40-class "
    "catalog our recognizer was trained on (GPT-4o is open-vocabulary and saw only the "
    "numbered image). Our side also had a depth image and a region per mark; the paper's "
    "GPT-4o had the RGB image alone. Our episodes run in simulation (PyBullet, UR5e + "
    "2F-85); the paper's episode table is a real robot, 10 episodes per cell. No decision "
    "backend sees the simulator's truth except those named oracle-*, which say so.")


def _load(path: Path) -> dict[str, Any]:
    return read_json_object(path, "rerun the eval command that wrote it", DatasetError)


_DAMAGE = (KeyError, TypeError, ValueError, IndexError, AttributeError)


@contextlib.contextmanager
def _reading(path: Path) -> Iterator[None]:
    """Inside it, what a file of another shape than the one an eval command writes (a
    damaged or foreign file) raises becomes a DatasetError naming ``path``."""
    try:
        yield
    except _DAMAGE as err:
        raise DatasetError(f"{path}: not the {path.name} an eval command writes "
                           f"({type(err).__name__}: {err}); rerun the eval command that wrote "
                           "it") from None


def read_static(doc: dict[str, Any]) -> list[StaticResults]:
    """The runs of a ``results.json``."""
    runs = doc.get("runs", [])
    if not isinstance(runs, list):
        raise TypeError(f"runs is {type(runs).__name__}, not a list")
    return [StaticResults.from_json(r) for r in runs]


def _provenance(doc: dict[str, Any], spec: dict[str, Any]) -> list[str]:
    meta = doc.get("meta", {})
    ds = spec.get("dataset_id", {})
    lines = []
    if meta.get("command"):
        lines.append(f"- command: `{meta['command']}`")
    lines.append(f"- dataset: `{spec.get('dataset', '?')}` (build seed {ds.get('seed', '?')}, "
                 f"{ds.get('scenarios', '?')} scenarios, {ds.get('rows', '?')} rows; "
                 f"{spec.get('rows', '?')} evaluated; parquet sha256 "
                 f"{ds.get('parquet_sha256', '?')}, which tells two builds of a seed apart)")
    b = spec.get("backends", {})
    if b:
        names = ", ".join(f"{k} {b[k]}" for k in ("localizer", "recognizer", "reasoner",
                                                   "segmenter", "grasper") if k in b)
        lines.append(f"- backends: {names}")
    bits = [f"{k} {meta[k]}" for k in ("machine", "python", "torch", "commit", "date")
            if meta.get(k)]
    if bits:
        lines.append("- " + "; ".join(bits))
    packages = meta.get("packages") or {}
    if packages:
        lines.append("- packages: " + ", ".join(f"{k} {v}" for k, v in packages.items()
                                                if k != "python"))
    return lines


def _found(folder: Path, name: str) -> list[Path]:
    paths = [folder / name, *sorted(folder.glob(f"*/{name}")),
             *sorted(folder.glob(f"*/*/{name}"))]
    return [p for p in paths if p.is_file()]


def build_report(folder: Path) -> str:
    """The report's Markdown for the evaluation files under ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a folder; give the folder the eval commands "
                           "wrote into")
    parts = ["# FreeGrasp evaluation report", ""]
    found = 0
    static = []
    for path in _found(folder, "results.json"):
        doc = _load(path)
        with _reading(path):
            runs = read_static(doc)
            static.append((path, doc, runs, _provenance(doc, runs[0].spec) if runs else [],
                           markdown_tables(runs) if runs else []))
    # single runs (the static table) before side-by-side ones (baselines)
    for path, _doc, runs, provenance, tables in sorted(static, key=lambda t: (len(t[2]) > 1,
                                                                                str(t[0]))):
        if not runs:
            continue
        found += 1
        rel = os.path.relpath(path.parent, folder)
        title = "Baselines and ablations" if len(runs) > 1 else "Static evaluation"
        parts += [f"## {title} (`{rel}`)", "", *provenance, "",
                  *tables, f"![RSR]({rel}/rsr.png) ![SSR]({rel}/ssr.png)", ""]
    for path in _found(folder, "episodes.json"):
        doc = _load(path)
        found += 1
        rel = os.path.relpath(path.parent, folder)
        with _reading(path):
            res = EpisodeResults(doc.get("per_episode", []), doc.get("spec", {}),
                                 doc.get("name", ""))
            md = res.markdown().split("\n", 2)[2]  # without its own title
            parts += [f"## Simulated episodes (`{rel}`)", "", *_provenance(doc, res.spec), "",
                      f"Median episode {float(doc.get('median_episode_s', 0)):.1f} s.", "",
                      md, f"![episode SR]({rel}/episodes_sr.png)", "",
                      f"Contact sheets of failed episodes: "
                      f"`{rel}/episodes/row*/contact_sheet.png`", ""]
    for path in _found(folder, "stats.json"):
        doc = _load(path)
        found += 1
        rel = os.path.relpath(path.parent, folder)
        md = str(doc.get("markdown", "")).split("\n", 2)[-1]
        with _reading(path):
            meta = doc.get("meta", {})
            parts += [f"## {doc.get('title', 'Instruction statistics')} (`{rel}`)", ""]
            if meta.get("command"):
                parts += [f"- command: `{meta['command']}`", ""]
        parts += [md, f"![embedding]({rel}/embedding_hist.png) ![Rouge-L]({rel}/rouge_hist.png)",
                  ""]
    if not found:
        raise DatasetError(f"{folder}: no results.json, episodes.json or stats.json here or "
                           "one or two levels down; run `freegrasp eval static|baselines|"
                           "episodes|stats --out` into it first")
    parts += ["## Like for like", "", LIKE_FOR_LIKE, ""]
    return "\n".join(parts)


README_BEGIN = "<!-- eval-report:begin -->"
README_END = "<!-- eval-report:end -->"


def _largest_static(folder: Path) -> tuple[Path, dict[str, Any], list[StaticResults]]:
    """The results.json under ``folder`` with the most runs (the side-by-side baselines
    over a lone static run), read."""
    static = []
    for path in _found(folder, "results.json"):
        doc = _load(path)
        with _reading(path):
            runs = read_static(doc)
        if runs:
            static.append((path, doc, runs))
    if not static:
        raise DatasetError(f"{folder}: no results.json here or below; run `freegrasp eval "
                           "all --out` into it first")
    return max(static, key=lambda t: len(t[2]))


def build_summary(folder: Path) -> str:
    """The short form of the report for a README: where the numbers come from, the RSR and
    SSR tables of the side-by-side runs (else the static run) with the paper's rows, the
    episode table and the instruction statistics."""
    folder = Path(folder)
    path, doc, runs = _largest_static(folder)
    with _reading(path):
        meta, spec = doc.get("meta", {}), runs[0].spec
        ds = spec.get("dataset_id", {})
        parts = [f"Generated by `freegrasp eval report {folder} --readme docs/evaluation.md` from "
                 f"`{meta.get('command', '?')}` (commit {meta.get('commit', '?')}, "
                 f"{meta.get('machine', '?')}; dataset build seed {ds.get('seed', '?')}, "
                 f"{ds.get('scenarios', '?')} scenarios, {spec.get('rows', '?')} rows, parquet "
                 f"sha256 {ds.get('parquet_sha256', '?')}).", "",
                 *([f"Packages: {', '.join(f'{k} {v}' for k, v in meta['packages'].items())}.",
                    ""] if meta.get("packages") else []),
                 *markdown_tables(runs)]
    for path in _found(folder, "episodes.json"):
        edoc = _load(path)
        with _reading(path):
            res = EpisodeResults(edoc.get("per_episode", []), edoc.get("spec", {}), "")
            body = res.markdown().split("\n", 2)[2]
            parts += [f"Simulated episodes (median {float(edoc.get('median_episode_s', 0)):.1f}"
                      " s each):", "", body]
    for path in _found(folder, "stats.json"):
        sdoc = _load(path)
        parts += [str(sdoc.get("markdown", "")).split("\n", 2)[-1]]
    return "\n".join(parts).rstrip() + "\n"


BRIEF_BEGIN = "<!-- eval-brief:begin -->"
BRIEF_END = "<!-- eval-brief:end -->"


def build_brief(folder: Path) -> str:
    """The shortest form, for the front page: RSR per category, one line per backend set
    and the paper's rows; SR of the simulated episodes under the paper's (P) protocol (and
    with retries, where run) beside the paper's real robot."""
    folder = Path(folder)
    path, doc, runs = _largest_static(folder)
    cols = [c.replace(" without ambiguity", "").replace(" with ambiguity", " (amb.)")
            for c in PAPER_COLUMNS]
    with _reading(path):
        meta, ds = doc.get("meta", {}), runs[0].spec.get("dataset_id", {})
        parts = [f"Generated by `freegrasp eval report {folder} --brief README.md` (commit "
                 f"{meta.get('commit', '?')}; build seed {ds.get('seed', '?')}, "
                 f"{runs[0].spec.get('rows', '?')} rows); the full tables: "
                 "[docs/evaluation.md](docs/evaluation.md).", "",
                 "| RSR | " + " | ".join(cols) + " |", "| --- " * (len(cols) + 1) + "|"]
        for r in runs:
            t = r.table()
            parts.append(f"| {r.name} | " + " | ".join(
                f"{t[c]['rsr'][0]:.2f}" if c in t else "-" for c in PAPER_COLUMNS) + " |")
        for name, metrics in PAPER_STATIC.items():
            if "rsr" in metrics:
                parts.append(f"| {name} | " + " | ".join(
                    f"{metrics['rsr'][c]:.2f}" for c in PAPER_COLUMNS) + " |")
    for epath in _found(folder, "episodes.json"):
        edoc = _load(epath)
        with _reading(epath):
            res = EpisodeResults(edoc.get("per_episode", []), edoc.get("spec", {}), "")
            t = res.table()
            parts += ["", "| episodes, SR | " + " | ".join(cols) + " | all |",
                      "| --- " * (len(cols) + 2) + "|"]
            for setting in [s for s in ("P", RETRIES) if s in t]:
                parts.append(f"| ours {'(P)' if setting == 'P' else '(P) with retries'} "
                             f"({len(res.episodes)} episodes) | " + " | ".join(
                                 f"{t[setting][c]['SR']:.2f}" if c in t[setting] else "-"
                                 for c in (*PAPER_COLUMNS, "all")) + " |")
            for name, settings in PAPER_EPISODES.items():
                if "P" in settings:
                    parts.append(f"| {name} (P) | " + " | ".join(
                        f"{settings['P'][c]:.2f}" for c in PAPER_COLUMNS) + " | |")
    return "\n".join(parts).rstrip() + "\n"


def update_readme(readme: Path, folder: Path, brief: bool = False) -> Path:
    """Replace what lies between :data:`README_BEGIN` and :data:`README_END` in ``readme``
    with :func:`build_summary` of ``folder`` (``brief``: between :data:`BRIEF_BEGIN` and
    :data:`BRIEF_END`, with :func:`build_brief`)."""
    from scenes.files import atomic_write_bytes

    begin, end = (BRIEF_BEGIN, BRIEF_END) if brief else (README_BEGIN, README_END)
    readme = Path(readme)
    text = readme.read_text(encoding="utf-8")
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise DatasetError(f"{readme}: needs one {begin} line and, after it, one "
                           f"{end} line around the section to regenerate")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    body = build_brief(folder) if brief else build_summary(folder)
    atomic_write_bytes(readme, (head + begin + "\n" + body + "\n" + end + tail).encode())
    return readme


def write_report(folder: Path, out: Path | None = None) -> Path:
    from scenes.files import atomic_write_bytes

    text = build_report(folder)
    path = Path(out) if out is not None else Path(folder) / "report.md"
    atomic_write_bytes(path, text.encode())
    return path
