"""How well a localizer marks a bin, judged against simulator truth (``freegrasp bench
localize``).

Grounding can only be as good as the marks: an object with no mark cannot be chosen, one
with two marks is "ambiguous", and a mark whose region also covers a neighbour is
recognised from a crop of two objects. This module counts those outcomes per object on
generated bins, with the pipeline's own perception (marks, watershed regions, learned
recognitions), so a change to the localizer is measured here, on scenes of its own seeds
or on the stored views of a dataset build (whose ambiguous scenarios put objects of one
class side by side, which random bins rarely do), and never tuned on the frozen
hand-written instructions (:mod:`pipeline.tools.handwritten`).

Truth is read only to judge, after perception ran behind the firewall.

Per object that should be marked (the oracle localizer's rule: at least
``OracleLocalizer.min_visible`` of it visible and ``min_pixels`` pixels):

* ``one``: exactly one mark's point lies on it;
* ``split``: two or more do;
* ``merged``: none does, and most of its visible pixels lie in another mark's region (the
  localizer took it and a neighbour for one object);
* ``missed``: none does and no region holds most of it (too small, too flat, or outside
  every segment).

A mark whose point lies on no object (the bin, the floor) is ``spurious``. For marks on an
object, the recognizer's class and colour are checked against the object's; ``usable``
objects have one mark and a correctly named class, which is what grounding a class name
needs.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.records import Mark, Recognition
from scenes.errors import DatasetError
from scenes.views import SceneView

OUTCOMES = ("one", "split", "merged", "missed")
VISIBILITY_BANDS = ((0.5, 1.01, ">= 50 %"), (0.2, 0.5, "20-50 %"), (0.0, 0.2, "< 20 %"))


@dataclass(frozen=True)
class ObjectJudgement:
    """One object of one view: ``visible`` fraction (modal / amodal area), the ``marks``
    whose point lies on it, the ``outcome`` (see the module docstring), and of its first
    mark the recognised class and colour (None without a mark or a sure recognition)."""

    scene_seed: int
    instance: int
    class_name: str
    colour: str
    visible: float
    marks: tuple[int, ...]
    outcome: str
    recognised_class: str | None = None
    recognised_colour: str | None = None

    @property
    def usable(self) -> bool:
        return self.outcome == "one" and self.recognised_class == self.class_name


@dataclass(frozen=True)
class ViewJudgement:
    objects: tuple[ObjectJudgement, ...]
    spurious: int  # marks on no object
    marks: int
    region_purity: tuple[float, ...]  # per mark on an object: its owner's share of the region


def mark_owners(view: SceneView, marks: Sequence[Mark]) -> dict[int, int]:
    """The object under each mark's point (0: none)."""
    inst = view.instances
    return {m.id: int(inst[m.pixel(inst.shape)]) for m in marks}


def judge_view(view: SceneView, marks: Sequence[Mark], regions: Mapping[int, np.ndarray],
               recognitions: Mapping[int, Recognition], min_visible: float = 0.05,
               min_pixels: int = 60) -> ViewJudgement:
    """Judge one view's perception against its truth (see the module docstring)."""
    inst = view.instances
    owner = mark_owners(view, marks)
    spec = {o.instance: o for o in view.scene.objects}
    purity = []
    for mid, o in owner.items():
        region = regions.get(mid)
        if o and region is not None and region.any():
            purity.append(float((inst[region] == o).mean()))
    judged = []
    for obj in view.object_ids.tolist():
        visible_px = inst == obj
        n_px = int(visible_px.sum())
        vis = view.visible_fraction(obj)
        if n_px < min_pixels or vis < min_visible:
            continue
        on = tuple(sorted(mid for mid, o in owner.items() if o == obj))
        if len(on) == 1:
            outcome = "one"
        elif on:
            outcome = "split"
        else:
            held = max((int((region & visible_px).sum()) for mid, region in regions.items()
                        if owner.get(mid, 0) != obj), default=0)
            outcome = "merged" if held > n_px / 2 else "missed"
        rec = recognitions.get(on[0]) if on else None
        o = spec[obj]
        judged.append(ObjectJudgement(
            view.scene.seed, obj, o.class_name, o.colour, vis, on, outcome,
            rec.class_name if rec is not None and rec.sure else None,
            rec.colours[0][0] if rec is not None and rec.known and rec.colours else None))
    return ViewJudgement(tuple(judged), sum(1 for o in owner.values() if o == 0), len(marks),
                         tuple(purity))


@dataclass
class LocalizationReport:
    """The judgements of ``n_scenes`` generated bins, and the summary figures."""

    backends: dict[str, str]
    views: list[ViewJudgement] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)  # perception per view

    @property
    def objects(self) -> list[ObjectJudgement]:
        return [o for v in self.views for o in v.objects]

    def summary(self) -> dict[str, Any]:
        objs = self.objects
        n = max(len(objs), 1)
        count = Counter(o.outcome for o in objs)
        marked = [o for o in objs if o.marks]
        purity = [p for v in self.views for p in v.region_purity]
        out: dict[str, Any] = {
            "scenes": len(self.views), "objects": len(objs),
            "marks": sum(v.marks for v in self.views),
            **{k: count[k] / n for k in OUTCOMES},
            "spurious_marks": sum(v.spurious for v in self.views),
            "usable": sum(o.usable for o in objs) / n,
            "class_top1_on_marked": (sum(o.recognised_class == o.class_name for o in marked)
                                     / max(len(marked), 1)),
            "colour_top1_on_marked": (sum(o.recognised_colour == o.colour for o in marked)
                                      / max(len(marked), 1)),
            "region_purity_median": float(np.median(purity)) if purity else 0.0,
            "perceive_s_median": float(np.median(self.seconds)) if self.seconds else 0.0,
        }
        return out

    def by_visibility(self) -> list[dict[str, Any]]:
        rows = []
        for lo, hi, name in VISIBILITY_BANDS:
            objs = [o for o in self.objects if lo <= o.visible < hi]
            c = Counter(o.outcome for o in objs)
            n = max(len(objs), 1)
            rows.append({"visible": name, "objects": len(objs),
                         **{k: c[k] / n for k in OUTCOMES},
                         "usable": sum(o.usable for o in objs) / n})
        return rows

    def worst_classes(self, k: int = 8) -> list[dict[str, Any]]:
        """The classes least often ``usable``, with their outcome counts."""
        per: dict[str, list[ObjectJudgement]] = {}
        for o in self.objects:
            per.setdefault(o.class_name, []).append(o)
        rows = [{"class": c, "objects": len(v), "usable": sum(o.usable for o in v) / len(v),
                 **{k2: sum(o.outcome == k2 for o in v) for k2 in OUTCOMES},
                 "misnamed": sum(o.outcome == "one" and not o.usable for o in v)}
                for c, v in per.items()]
        return sorted(rows, key=lambda r: (r["usable"], -r["objects"]))[:k]

    def markdown(self) -> str:
        s = self.summary()
        lines = [f"localizer {self.backends.get('localizer')}, recognizer "
                 f"{self.backends.get('recognizer')}: {s['scenes']} scenes, {s['objects']} "
                 f"objects to mark, {s['marks']} marks ({s['spurious_marks']} on no object)",
                 "", "| visible | objects | one | split | merged | missed | usable |",
                 "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in [{"visible": "all", "objects": s["objects"], **s}] + self.by_visibility():
            lines.append(f"| {r['visible']} | {r['objects']} | " + " | ".join(
                f"{r[k]:.3f}" for k in (*OUTCOMES, "usable")) + " |")
        lines += ["", f"class top-1 on marked objects {s['class_top1_on_marked']:.3f}, colour "
                  f"{s['colour_top1_on_marked']:.3f}; median region purity "
                  f"{s['region_purity_median']:.3f}; perception {s['perceive_s_median']:.3f} s "
                  "per view (median)", "", "least usable classes:", "",
                  "| class | objects | usable | one | split | merged | missed | misnamed |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in self.worst_classes():
            lines.append(f"| {r['class']} | {r['objects']} | {r['usable']:.2f} | " + " | ".join(
                str(r[k]) for k in (*OUTCOMES, "misnamed")) + " |")
        return "\n".join(lines)


def dataset_views(root: Path, n_scenes: int) -> Iterator[SceneView]:
    """``n_scenes`` stored views of a dataset build of ours (``freegrasp scenes build``),
    spread evenly over its scene ids (a build's scenes hold what its scenarios need: the
    same-class neighbours of the ambiguous ones included)."""
    from scenes.freegraspdata import FreeGraspDataset
    from scenes.scene_store import load_view

    root = Path(root)
    if not (root / "scenes").is_dir():
        raise DatasetError(f"{root}: no scenes/ folder; bench localize --dataset needs a "
                           "build of ours (freegrasp scenes build --out DIR), whose scenes "
                           "hold depth, camera and truth (the published FreeGraspData has "
                           "none of them)")
    ids = FreeGraspDataset(root).scene_ids
    step = max(1, len(ids) // n_scenes)
    for sid in ids[::step][:n_scenes]:
        yield load_view(root / "scenes" / f"scene{sid}")


def localization_reports(localizers: Sequence[str] = ("depth", "oracle"), n_scenes: int = 20,
                         seed: int = 9000, n_objects: int | None = 20,
                         base: BackendChoice | None = None, dataset: Path | None = None
                         ) -> dict[str, LocalizationReport]:
    """Perceive ``n_scenes`` bins with each of ``localizers`` and the other backends of
    ``base`` (default: the defaults), and judge every view. The bins are generated (seeds
    ``seed``, ``seed + 1``, ...; ``n_objects`` each, None for the generator's 4-20), or
    with ``dataset`` the stored views of that build (:func:`dataset_views`). ``base``'s
    localizer options go to the first of ``localizers`` (the one judged); the others run
    with none. Each view is perceived by every localizer."""
    from pipeline.localize.oracle import OracleLocalizer
    from scenes.generate import generate_scene
    from scenes.views import Observation, observe

    base = base or BackendChoice()
    others = {s: o for s, o in base.options.items() if s != "localizer"}
    pipelines = {name: replace(base, localizer=name,
                               options=base.options if k == 0 else others).build()
                 for k, name in enumerate(localizers)}
    reports = {name: LocalizationReport(dict(p.backends)) for name, p in pipelines.items()}
    rule = OracleLocalizer()
    views = (dataset_views(dataset, n_scenes) if dataset is not None else
             (observe(generate_scene(seed + k, n_objects=n_objects)) for k in range(n_scenes)))
    for view in views:
        obs = Observation.from_view(view)
        for name, pipeline in pipelines.items():
            t0 = time.perf_counter()
            seen = pipeline.perceive(obs)
            reports[name].seconds.append(time.perf_counter() - t0)
            reports[name].views.append(judge_view(view, seen.marks, seen.regions,
                                                  seen.recognitions, rule.min_visible,
                                                  rule.min_pixels))
    return reports
