"""Episode evaluation: every row as a full simulated episode (PyBullet arm, the episode
engine), SR, PE and SPL per category under the paper's three stop settings, failures
counted by kind and stage, and a contact sheet per failed episode.

One run per episode gives all three settings. The episode runs under ``(P)``, the most
lenient setting, and the other two are read off its steps: up to its first S or M failure
an episode runs the same under every setting (the simulation is deterministic), and a
setting ends the episode where the first failure of a kind it lists occurs. So under a
setting an episode succeeds when a step places the target before any step fails with a
listed kind; ``picks`` is then the number of steps taken (p_i), and ``oracle_picks`` the
length of the true grasp sequence at the start (l_i).

Failure kinds (:func:`pipeline.episode.attribute`): S (the mask is not an acceptable
object), P (no grasp, or the gripper closed on nothing or on the wrong object), M (lost in
motion), and R when the reasoner gave no object (not found, ambiguous, invalid). Stage of
an S failure: ``reason`` when the chosen mark's point is on no acceptable object, else
``segment``; P: ``grasp`` when no candidate was found, else ``execute``; M: ``execute``.

Each episode's record (``episode.json`` and its images, :mod:`pipeline.storage`) goes to
``OUT/episodes/row{K}/``, and a failed one also gets ``contact_sheet.png``: the marked
image of each step with its decision and outcome.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.evaluation.results import CATEGORY_NAMES, PAPER_COLUMNS
from pipeline.evaluation.runner import Progress, check_run, run_units
from pipeline.evaluation.static import backends_record, chosen_rows, dataset_fingerprint
from pipeline.metrics import EpisodeResult, episode_summary
from scenes.errors import DatasetError
from scenes.freegraspdata import FreeGraspDataset

SETTINGS: dict[str, tuple[str, ...]] = {"SPM": ("S", "P", "M"), "PM": ("P", "M"), "P": ("P",)}
"""The paper's stop settings, by name: the failure kinds that end an episode."""
RETRIES = "P+retries"
"""``(P)`` where a pick that closed on nothing or lost its object is tried again
(``EpisodeConfig.pick_tries``): what the engine itself ran. Not the paper's protocol,
which counts the first failed attempt; reported beside it."""
FAILURE_KINDS = ("S", "P", "M", "R")

PAPER_EPISODES: dict[str, dict[str, dict[str, float]]] = {
    "FreeGrasp (paper, real robot)": {
        "SPM": dict(zip(PAPER_COLUMNS, (0.50, 0.80, 0.20, 0.20, 0.0, 0.10), strict=True)),
        "P": dict(zip(PAPER_COLUMNS, (0.90, 0.80, 0.60, 0.40, 0.20, 0.10), strict=True))},
    "ThinkGrasp (paper, real robot)": {
        "SPM": dict(zip(PAPER_COLUMNS, (0.60, 0.40, 0.0, 0.0, 0.0, 0.0), strict=True))},
}
"""SR of the paper's real-robot table (10 episodes per cell)."""


@dataclass(frozen=True)
class StepFacts:
    """What settling an episode needs of one step."""

    failure: str | None
    stage: str
    placed_target: bool
    decided: bool
    retried: bool = False  # the engine let this failure pass and tried the object again


@dataclass(frozen=True)
class Settled:
    """An episode under one stop setting: ``success``, ``picks`` taken, and the ending
    failure's ``kind`` / ``stage`` / ``step`` (None on success)."""

    success: bool
    picks: int
    kind: str | None = None
    stage: str | None = None
    step: int | None = None


def settle(steps: Sequence[StepFacts], stop_on: Sequence[str], end_kind: str = "limit",
           retries: bool = False) -> Settled:
    """The outcome of an episode run under ``(P)`` had it been stopped at ``stop_on``
    (see the module docstring); with ``retries`` a failure the engine retried does not
    end it. ``end_kind``: what ended the run when no listed failure did (the step limit,
    ...)."""
    for k, s in enumerate(steps):
        if s.placed_target:
            return Settled(True, k + 1)
        if not s.decided:
            return Settled(False, k, "R", "reason", k)
        if s.failure in stop_on and not (retries and s.retried):
            return Settled(False, k + 1, s.failure, s.stage, k)
    return Settled(False, len(steps), end_kind, None, None)


def failure_stage(failure: str | None, point_acceptable: bool, had_grasp: bool) -> str:
    if failure == "S":
        return "segment" if point_acceptable else "reason"
    if failure == "P":
        return "execute" if had_grasp else "grasp"
    if failure == "M":
        return "execute"
    return ""


@dataclass(frozen=True)
class EpisodeJob:
    root: str
    out: str
    choice: BackendChoice
    max_steps: int
    rows: dict[str, int] = field(default_factory=dict)


def _episode_worker(job: EpisodeJob) -> Callable[[str], dict[str, Any]]:
    from pipeline.episode import EpisodeConfig, run_episode
    from pipeline.records import StepRecord
    from pipeline.step import Proposal
    from pipeline.storage import EpisodeWriter
    from robots.world import SimWorld

    pipeline = job.choice.build()
    ds = FreeGraspDataset(Path(job.root))

    def run_one(key: str) -> dict[str, Any]:
        import time

        k = job.rows[key]
        row = ds[k]
        folder = Path(job.root) / "scenes" / f"scene{row.scene_id}"
        ep_dir = Path(job.out) / "episodes" / key
        writer = EpisodeWriter(ep_dir, {"row": k, "scene_id": row.scene_id,
                                        "instruction": row.annotation,
                                        "target": row.target_instance,
                                        "category": row.category, "split": row.split,
                                        "backends": pipeline.backends})
        facts: list[StepFacts] = []
        sheet: list[tuple[np.ndarray, list[str]]] = []

        def on_step(rec: StepRecord, p: Proposal) -> None:
            writer.write_step(rec, p)
            acceptable = set(rec.notes.get("acceptable", []))
            point_ok = False
            if p.obs.truth is not None and rec.decision.mark_id is not None:
                m = next((m for m in p.marks if m.id == rec.decision.mark_id), None)
                if m is not None:
                    instances = p.obs.truth.instances
                    point_ok = int(instances[m.pixel(instances.shape)]) in acceptable
            o = rec.outcome
            placed = bool(o.placed and o.held == row.target_instance)
            facts.append(StepFacts(rec.failure, failure_stage(rec.failure, point_ok,
                                                              bool(rec.grasps)),
                                   placed, rec.decision.ok, bool(rec.notes.get("retry"))))
            sheet.append((p.marked, _sheet_lines(rec, placed)))

        t0 = time.perf_counter()
        world = SimWorld.from_folder(folder)
        try:
            ep = run_episode(world, pipeline, row.annotation, row.target_instance,
                             EpisodeConfig(job.max_steps, SETTINGS["P"]), on_step=on_step)
        finally:
            world.close()
        writer.finish(ep)
        end = "limit" if "step limit" in ep.stop_reason else "other"
        settled = {name: settle(facts, kinds, end) for name, kinds in SETTINGS.items()}
        settled[RETRIES] = settle(facts, SETTINGS["P"], end, retries=True)
        if not settled["SPM"].success:
            from scenes.files import atomic_write_bytes

            atomic_write_bytes(ep_dir / "contact_sheet.png", contact_sheet_png(
                sheet, f"row {k} ({row.category}): {row.annotation}", ep.stop_reason))
        return {"row": k, "scene_id": row.scene_id, "category": row.category,
                "split": row.split, "oracle_picks": ep.oracle_steps,
                "steps": len(ep.steps), "stop_reason": ep.stop_reason,
                "seconds": time.perf_counter() - t0,
                "settled": {n: s.__dict__ for n, s in settled.items()},
                "failures": [f.failure for f in facts],
                "pushes": sum(bool(s.outcome.pushed) for s in ep.steps)}

    return run_one


def _sheet_lines(rec: Any, placed_target: bool) -> list[str]:
    d, o = rec.decision, rec.outcome
    what = f"mark {d.mark_id} ({d.class_name}, {'target' if d.is_target else 'obstacle'})" \
        if d.ok else f"{d.status}"
    got = "target placed" if placed_target else "pushed into the open" if o.pushed else (
        f"held {o.held}, placed {o.placed}" if o.executed else "no motion")
    lines = [f"step {rec.index}: {what}", f"{got}; failure {rec.failure or '-'}"]
    if d.ok and not rec.grasps and rec.grasp_funnel:
        lines.append(f"no grasp: {rec.grasp_funnel['line']}")
    return lines


def contact_sheet_png(steps: Sequence[tuple[np.ndarray, list[str]]], title: str,
                      ending: str, thumb_w: int = 320) -> bytes:
    """The marked image of each step side by side (``thumb_w`` px wide), its decision and
    outcome under it (and why there was no grasp), a title line and the episode's ending
    at the top."""
    import textwrap

    import cv2

    thumbs = []
    for img, lines in steps or [(np.full((240, 320, 3), 200, np.uint8), ["no step ran"])]:
        h = int(round(img.shape[0] * thumb_w / img.shape[1]))
        t = cv2.resize(np.ascontiguousarray(img[..., :3]), (thumb_w, h),
                       interpolation=cv2.INTER_AREA)
        wrapped = [part for line in lines for part in textwrap.wrap(_ascii(line), 52)][:6]
        panel = np.full((h + 8 + 18 * max(len(wrapped), 2), thumb_w, 3), 255, np.uint8)
        panel[:h] = t
        for n, line in enumerate(wrapped):
            cv2.putText(panel, line, (4, h + 16 + 18 * n),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.4, (20, 20, 20), 1, cv2.LINE_AA)
        thumbs.append(panel)
    hmax = max(t.shape[0] for t in thumbs)
    row = np.full((hmax, (thumb_w + 6) * len(thumbs), 3), 255, np.uint8)
    for k, t in enumerate(thumbs):
        row[:t.shape[0], k * (thumb_w + 6):k * (thumb_w + 6) + thumb_w] = t
    head = np.full((44, row.shape[1], 3), 255, np.uint8)
    for n, line in enumerate((title, f"ended: {ending}")):
        cv2.putText(head, _ascii(line)[:160], (4, 16 + 18 * n),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 20, 20), 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", cv2.cvtColor(np.vstack([head, row]), cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("OpenCV could not encode the contact sheet")
    return png.tobytes()


def _ascii(text: str) -> str:
    """``text`` as OpenCV's Hershey fonts can draw it (ASCII, no control characters)."""
    return "".join(c if 32 <= ord(c) < 127 else "?" for c in str(text))


def _setting_name(setting: str) -> str:
    """``(S,P,M)`` for a paper setting, ``(P) with retries`` for :data:`RETRIES`."""
    return "(P) with retries" if setting == RETRIES else f"({','.join(SETTINGS[setting])})"


def _cell(summary: dict[str, Any] | None, metric: str) -> str:
    """One table cell: the figure, with N after SR; "-" where there is no figure (no
    episode in the category, or PE without a success)."""
    value = summary.get(metric) if summary else None
    if value is None:
        return "-"
    return f"{value:.2f}" + (f" ({summary['N']})" if metric == "SR" else "")


@dataclass
class EpisodeResults:
    """An episode run: one entry per episode (see :func:`_episode_worker`), the spec."""

    episodes: list[dict[str, Any]]
    spec: dict[str, Any]
    name: str = ""

    @property
    def settings(self) -> tuple[str, ...]:
        """The paper's settings, and :data:`RETRIES` where every episode has it (runs
        before retries existed have not)."""
        has = bool(self.episodes) and all(RETRIES in e["settled"] for e in self.episodes)
        return (*SETTINGS, RETRIES) if has else tuple(SETTINGS)

    def table(self) -> dict[str, dict[str, dict[str, float]]]:
        """setting -> category (and "all") -> SR, PE, SPL, N."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for setting in self.settings:
            out[setting] = {}
            for cat in (*CATEGORY_NAMES, "all"):
                eps = [e for e in self.episodes if cat == "all" or e["category"] == cat]
                if eps:
                    out[setting][cat] = episode_summary([EpisodeResult(
                        e["settled"][setting]["success"], e["settled"][setting]["picks"],
                        e["oracle_picks"] or 1) for e in eps])
        return out

    def failures(self) -> dict[str, dict[str, int]]:
        """setting -> "kind/stage" -> count of episodes that ended so."""
        out: dict[str, dict[str, int]] = {}
        for setting in self.settings:
            counts: dict[str, int] = {}
            for e in self.episodes:
                s = e["settled"][setting]
                if not s["success"]:
                    key = f"{s['kind']}/{s['stage']}" if s["stage"] else str(s["kind"])
                    counts[key] = counts.get(key, 0) + 1
            out[setting] = dict(sorted(counts.items()))
        return out

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "spec": self.spec, "episodes": len(self.episodes),
                "table": self.table(), "failures": self.failures(), "paper": PAPER_EPISODES,
                "median_episode_s": float(np.median([e["seconds"] for e in self.episodes]))
                if self.episodes else 0.0,
                "per_episode": self.episodes}

    def markdown(self) -> str:
        head = "| setting | metric | " + " | ".join(
            c.replace(" ambiguity", "") for c in PAPER_COLUMNS) + " | all |"
        lines = [f"# Episode evaluation: {self.name}", "",
                 f"{len(self.episodes)} simulated episodes; SR, PE, SPL per category "
                 "(N per cell in brackets)", "", head,
                 "| --- " * (len(PAPER_COLUMNS) + 3) + "|"]
        t = self.table()
        for setting in self.settings:
            for metric in ("SR", "PE", "SPL"):
                cells = [_cell(t[setting].get(c), metric) for c in (*PAPER_COLUMNS, "all")]
                lines.append(f"| {_setting_name(setting)} | {metric} | "
                             + " | ".join(cells) + " |")
        for name, settings in PAPER_EPISODES.items():
            for setting, sr in settings.items():
                lines.append(f"| {name} ({','.join(SETTINGS[setting])}) | SR | "
                             + " | ".join(f"{sr[c]:.2f}" for c in PAPER_COLUMNS) + " | |")
        if RETRIES in self.settings:
            won = [e["settled"][RETRIES] for e in self.episodes
                   if e["settled"][RETRIES]["success"]]
            retried = sum(1 for e in self.episodes if e["settled"][RETRIES]["success"]
                          and not e["settled"]["P"]["success"])
            lines += ["", f"(P) with retries: a pick that closed on nothing or lost the object "
                      f"is tried again (not the paper's protocol); {retried} episodes won by a "
                      f"retry; {sum(w['picks'] for w in won) / max(len(won), 1):.2f} picks per "
                      "success."]
        pushed = [e for e in self.episodes if e.get("pushes")]
        if pushed:
            won = sum(1 for e in pushed if e["settled"]["P"]["success"])
            lines += ["", f"Pushes: {len(pushed)} episodes dragged an object no grasp reached "
                      f"into the open ({sum(e['pushes'] for e in pushed)} pushes, each a step); "
                      f"{won} of them succeeded under (P)."]
        lines += ["", "Failures that ended episodes (kind/stage: count):", ""]
        for setting, counts in self.failures().items():
            lines.append(f"- {_setting_name(setting)}: " + (", ".join(
                f"{k} {v}" for k, v in counts.items()) or "none"))
        return "\n".join(lines) + "\n"


def evaluate_episodes(root: Path, out: Path, choice: BackendChoice | None = None,
                      limit: int | None = None, workers: int = 1, max_steps: int = 8,
                      progress: Progress | None = None, name: str = "",
                      ray: str | None = None) -> EpisodeResults:
    """Run every chosen row of our dataset at ``root`` as a simulated episode into the run
    folder ``out`` (resumable; any worker count, or a Ray cluster at ``ray``, gives the
    same results)."""
    ds = FreeGraspDataset(root)
    if not (Path(root) / "scenes").exists():
        raise DatasetError(f"{root}: no scenes/ folder; episodes need our scene folders")
    if max_steps < 1:
        raise DatasetError(f"max_steps must be >= 1, got {max_steps}")
    choice = choice or BackendChoice()
    rows = chosen_rows(len(ds), limit)
    ds.check_rows(rows)
    spec = {"kind": "episodes", "dataset": str(Path(root).resolve()),
            "dataset_id": dataset_fingerprint(root),
            "backends": {**backends_record(choice), "grasper": choice.grasper},
            "rows": len(rows), "limit": limit, "max_steps": max_steps}
    check_run(Path(out), spec)
    keys = {f"row{k}": k for k in rows}
    job = EpisodeJob(str(root), str(out), choice, max_steps, keys)
    units = run_units(Path(out), list(keys), _episode_worker, job, workers, progress, ray)
    return EpisodeResults(units, spec, name or f"{choice}")


def write_episodes(out: Path, results: EpisodeResults,
                   meta: dict[str, Any] | None = None) -> list[str]:
    """``episodes.json`` (with ``meta``: command, machine, commit), ``episodes.md`` and
    ``episodes_sr.png`` in ``out``."""
    import json

    from pipeline.evaluation.chart import bar_chart_png
    from scenes.files import atomic_write_bytes

    out = Path(out)
    doc = {"kind": "episodes", "meta": dict(meta or {}), **results.to_json()}
    atomic_write_bytes(out / "episodes.json", (json.dumps(doc, indent=1) + "\n").encode())
    atomic_write_bytes(out / "episodes.md", results.markdown().encode())
    t = results.table()
    groups = [c.replace(" without ambiguity", "\nwithout amb.").replace(
        " with ambiguity", "\nwith amb.") for c in PAPER_COLUMNS]
    series: list[tuple[str, Sequence[float | None]]] = [
        (f"ours ({','.join(SETTINGS[s])})", [t[s][c]["SR"] if c in t[s] else None
                                             for c in PAPER_COLUMNS]) for s in ("SPM", "P")]
    for name, settings in PAPER_EPISODES.items():
        for s, sr in settings.items():
            series.append((f"{name} ({','.join(SETTINGS[s])})", [sr[c] for c in PAPER_COLUMNS]))
    atomic_write_bytes(out / "episodes_sr.png", bar_chart_png(
        "episode success rate per category: ours (simulated) and the paper's (real robot)",
        groups, series, y_label="SR"))
    return ["episodes.json", "episodes.md", "episodes_sr.png"]
