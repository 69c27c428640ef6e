"""The ``geometric`` reasoner: grounding by words, measured colour and image geometry, and
obstruction from an occlusion graph estimated from depth (no VLM, no ground truth).

One decision:

1. parse the instruction (``parse_instruction``); an unusable one (empty, too long,
   injection, not English, asking for everything, naming nothing) -> "invalid_instruction";
2. find the bin floor (positions are normalised to it), take a region per mark (the
   segmenter's ``context.regions`` when given, else a watershed estimate);
3. estimate the occlusion graph from depth along shared region borders;
4. ground the referent (noun by embedding, colour from pixels, position, relation,
   ordinal, size): none fits -> "not_found" with the reason; several tie -> "ambiguous"
   with ``tied`` (the target remembered from an earlier step breaks ties);
5. the target when nothing lies on it, else the free object at the top of its occluder
   chain, with a rationale an operator can check.

``obs.truth`` is never read.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import networkx as nx
import numpy as np

from pipeline.localize.merge_parts import parts_of_one
from pipeline.reasoning.colour import colour_profile
from pipeline.reasoning.embedding import CatalogMatcher, shared_matcher
from pipeline.reasoning.grounding import (
    Grounder,
    GroundingConfig,
    MarkFacts,
    Resolution,
    label_class,
    nearest_to,
)
from pipeline.reasoning.obstruction import (
    OcclusionConfig,
    PickPlan,
    check_estimator,
    learned_estimator,
    perceived_occlusion,
    plan_pick,
)
from pipeline.reasoning.parse import MAX_CHARS, Referent, normalise, parse_instruction
from pipeline.reasoning.regions import BinFrame, estimate_bin, estimate_regions, label_image
from pipeline.records import Decision, Mark, Recognition
from pipeline.stages import ReasonContext
from scenes.views import Observation

MIN_REGION_PIXELS = 20


@dataclass(frozen=True)
class GeometricConfig:
    """Knobs of the geometric reasoner: grounding thresholds, occlusion estimation, the
    longest instruction accepted, and whether the target remembered from earlier steps
    may settle ties or a missing anchor."""

    grounding: GroundingConfig = field(default_factory=GroundingConfig)
    occlusion: OcclusionConfig = field(default_factory=OcclusionConfig)
    max_chars: int = MAX_CHARS
    use_memory: bool = True


@lru_cache(maxsize=256)
def _parse(text: str, max_chars: int) -> Referent:
    return parse_instruction(text, max_chars)


class GeometricReasoner:
    """Chooses the next object to grasp without a VLM (see the module docstring)."""

    name = "geometric"

    def __init__(self, config: GeometricConfig | None = None,
                 matcher: CatalogMatcher | None = None) -> None:
        self.config = config or GeometricConfig()
        check_estimator(self.config.occlusion)
        self._matcher = matcher
        self.last: dict[str, Any] = {}

    @property
    def matcher(self) -> CatalogMatcher:
        if self._matcher is None:
            self._matcher = shared_matcher()
        return self._matcher

    def warm_up(self) -> None:
        """Load the embedding model and embed the catalog now (about 1 s after import),
        and the occlusion network when it is the estimator."""
        self.matcher.warm_up()
        if self.config.occlusion.estimator == "learned":
            learned_estimator(self.config.occlusion).weights  # noqa: B018 (loads them)

    # ------------------------------------------------------------------ decide

    def decide(self, obs: Observation, marked: np.ndarray, marks: Sequence[Mark],
               instruction: str, context: ReasonContext) -> Decision:
        t0 = time.perf_counter()
        ref = _parse(instruction if isinstance(instruction, str) else str(instruction),
                     self.config.max_chars)
        raw: dict[str, Any] = {"reasoner": self.name, "parse": ref.to_json()}
        if not ref.ok:
            return self._finish(raw, t0, Decision(
                None, "", False, f"invalid instruction: {ref.problem}; nothing is grasped",
                status="invalid_instruction"))
        if not marks:
            return self._finish(raw, t0, Decision(None, "", False, "no marks: the localizer "
                                                  "found no objects", status="not_found"))
        rgb, depth = obs.rgb, obs.depth
        frame = estimate_bin(rgb, depth, marks)
        regions, region_source = self._regions(obs, marks, context, frame)
        t_regions = time.perf_counter()
        graph = self.occlusion_graph(obs, marks, regions)
        t_graph = time.perf_counter()
        facts = self._facts(obs, marks, regions, frame, context.recognitions)

        def same_object(ids: Sequence[int], name: str) -> bool:
            return parts_of_one(obs, [regions[i] for i in ids], name)

        grounder = Grounder(facts, graph, self.matcher, self.config.grounding,
                            colours=lambda mid: colour_profile(rgb, regions[mid]),
                            same_object=same_object)
        memory = self.config.use_memory and context.remembered_target is not None
        res = grounder.resolve(ref, allow_drop_relation=bool(
            memory or context.step > 0 or context.removed))
        res = self._use_memory(res, facts, context) if memory else res
        t_ground = time.perf_counter()
        raw.update({
            "bin": {"rect": [round(x, 1) for x in frame.rect], "source": frame.source,
                    "floor_depth": frame.floor_depth},
            "regions": region_source,
            "grounding": res.to_json(),
            "marks": {str(f.id): {"label": f.label, "class": f.label_class,
                                  "pos": [round(p, 3) for p in f.pos], "area": f.area,
                                  **({"colour": f.colour} if f.colours else {}),
                                  **({"recognized": f.recognition.describe()}
                                     if f.recognition is not None else {})}
                      for f in facts},
            "occlusion": [[a, b, round(d["pairs"], 1), round(d["gap"], 4),
                           *([round(d["probability"], 3)] if "probability" in d else [])]
                          for a, b, d in sorted(graph.edges(data=True))],
            **({"doubtful": [[a, b, round(q, 3)] for (a, b), q in
                             sorted(graph.graph["doubtful"].items())]}
               if graph.graph.get("doubtful") else {}),
            "times_ms": {"regions": round(1e3 * (t_regions - t0), 1),
                         "occlusion": round(1e3 * (t_graph - t_regions), 1),
                         "grounding": round(1e3 * (t_ground - t_graph), 1)},
        })
        by_id = {f.id: f for f in facts}
        quote = _quote(instruction)
        trail = _trail(res)
        if res.status == "not_found":
            return self._finish(raw, t0, Decision(
                None, res.noun_class or "", False,
                f"not found: {res.reason} ({quote}){trail}", status="not_found"))
        if res.status == "ambiguous":
            return self._finish(raw, t0, Decision(
                None, res.noun_class or by_id[res.ids[0]].name, False,
                f"ambiguous: {res.reason} ({quote}); say which one{trail}",
                status="ambiguous", tied=tuple(res.ids)))
        target = res.ids[0]
        plan, why = self.plan(graph, target, obs, context)
        raw["plan"] = {"target": plan.target, "pick": plan.pick, "chain": list(plan.chain),
                       "alternatives": list(plan.alternatives), "policy": self.name}
        tf = by_id[target]
        target_name = tf.label_class or tf.label or res.noun_class or tf.name
        pick = by_id[plan.pick]
        class_name = target_name if plan.free else pick.class_guess or pick.name
        rationale = (why or _rationale(plan, graph, by_id, target_name, quote)) + trail
        return self._finish(raw, t0, Decision(plan.pick, class_name, plan.free, rationale,
                                              target_id=target))

    # ------------------------------------------------------------------ policy hooks

    def occlusion_graph(self, obs: Observation, marks: Sequence[Mark],
                        regions: Mapping[int, np.ndarray]) -> nx.DiGraph:
        """The occlusion graph over mark ids (edge a -> b: a lies on b): by the rules, from
        depth along shared region borders, or by the learned estimator from the RGB-D
        around each neighbouring pair (``config.occlusion.estimator``)."""
        return perceived_occlusion(obs, regions, self.config.occlusion)

    def plan(self, graph: nx.DiGraph, target: int, obs: Observation,
             context: ReasonContext) -> tuple[PickPlan, str]:
        """What to grasp for the grounded ``target`` mark, and a rationale ("" for the
        standard one): the target when free, else the most certain free obstacle."""
        return plan_pick(graph, target), ""

    # ------------------------------------------------------------------ pieces

    def _finish(self, raw: dict[str, Any], t0: float, d: Decision) -> Decision:
        raw.setdefault("times_ms", {})["total"] = round(1e3 * (time.perf_counter() - t0), 1)
        raw["decision"] = {"mark_id": d.mark_id, "status": d.status, "is_target": d.is_target,
                           "tied": list(d.tied)}
        self.last = raw
        from dataclasses import replace

        return replace(d, raw=json.dumps(raw, default=_json_default))

    def _regions(self, obs: Observation, marks: Sequence[Mark], context: ReasonContext,
                 frame: BinFrame) -> tuple[dict[int, np.ndarray], str]:
        given = context.regions
        shape = obs.depth.shape
        out: dict[int, np.ndarray] = {}
        if isinstance(given, Mapping):
            for m in marks:
                r = given.get(m.id)
                if r is not None:
                    r = np.asarray(r, dtype=bool)
                    if r.shape == shape and r.sum() >= MIN_REGION_PIXELS:
                        out[m.id] = r
        if len(out) == len(marks):
            return out, "context"
        given_ok = bool(out)
        est = estimate_regions(obs.rgb, obs.depth, marks, frame)
        for m in marks:
            if m.id not in out:
                out[m.id] = est[m.id]
        return out, "mixed" if given_ok else "estimated"

    def _facts(self, obs: Observation, marks: Sequence[Mark], regions: Mapping[int, np.ndarray],
               frame: BinFrame, recognitions: Mapping[int, Recognition]) -> list[MarkFacts]:
        facts = []
        H, W = obs.depth.shape
        L = label_image({m.id: regions[m.id] for m in marks if m.id in regions}, (H, W))
        flat = L.ravel()
        n = int(L.max()) + 1
        area_of = np.bincount(flat, minlength=n)
        uu = np.tile(np.arange(W, dtype=np.float64), H)
        vv = np.repeat(np.arange(H, dtype=np.float64), W)
        su, sv = np.bincount(flat, uu, minlength=n), np.bincount(flat, vv, minlength=n)
        for m in marks:
            label = normalise(m.label or "")
            cls, conf = label_class(label, self.matcher if label else None,
                                    self.config.grounding)
            area = int(area_of[m.id]) if 0 < m.id < n else 0
            if area >= MIN_REGION_PIXELS:
                c = (float(su[m.id] / area), float(sv[m.id] / area))
            else:
                c = (float(m.uv[0]), float(m.uv[1]))
            u, v = int(round(m.uv[0])), int(round(m.uv[1]))
            world = None
            if 0 <= u < W and 0 <= v < H:
                patch = obs.depth[max(0, v - 2):v + 3, max(0, u - 2):u + 3]
                z = float(np.nanmedian(patch)) if np.isfinite(patch).any() else float("nan")
                if np.isfinite(z) and z > 0:
                    world = tuple(float(x) for x in obs.camera.deproject(
                        np.array([[m.uv[0], m.uv[1]]]), np.array([z]))[0])
            rec = recognitions.get(m.id) if not label else None
            if rec is not None and rec.sure:
                cls, conf = rec.class_name, rec.confidence
            facts.append(MarkFacts(m.id, (float(m.uv[0]), float(m.uv[1])), label, cls, conf, c,
                                   frame.normalise(c), area, world=world, recognition=rec))
        return facts

    def _use_memory(self, res: Resolution, facts: Sequence[MarkFacts],
                    context: ReasonContext) -> Resolution:
        """Settle a tie, or a target no longer described by its relation, with the target
        remembered from an earlier step (its 3D position and class)."""
        if res.status == "ok" or context.remembered_target is None:
            return res
        point = np.asarray(context.remembered_target, dtype=float)
        if res.status == "ambiguous":
            pool = [f for f in facts if f.id in res.ids]
        elif context.remembered_class:
            want = normalise(context.remembered_class)
            pool = [f for f in facts if f.label_class == want or f.label == want] or list(facts)
        else:
            pool = list(facts)
        mid = nearest_to(pool, point, self.config.grounding.memory_radius)
        if mid is None:
            return res
        res.notes.append(f"{res.status} ({res.reason}); took {mid}, nearest to the target "
                         f"remembered from an earlier step")
        res.steps.append(("remembered target", [mid]))
        res.ids, res.status, res.reason = [mid], "ok", ""
        return res


# ----------------------------------------------------------------------------- text


def _quote(instruction: str) -> str:
    t = " ".join(str(instruction).split())
    return "'" + (t if len(t) <= 60 else t[:57] + "...") + "'"


def _trail(res: Resolution) -> str:
    bits = [f"{s}: {ids}" for s, ids in res.steps]
    bits += res.notes
    return f" [{'; '.join(bits)}]" if bits else ""


def _rationale(plan: PickPlan, g: nx.DiGraph, facts: Mapping[int, MarkFacts], target_name: str,
               quote: str) -> str:
    """The decision in words. Where the graph carries probabilities (the learned
    estimator), each link of the chain gives its own, an unsure link is named and so is a
    decision resting on one; a free target that may lie under something says so."""
    t = plan.target
    head = f"target {t} ({target_name}, {quote})"

    def name(i: int) -> str:
        return f"{i} ({facts[i].name})"

    if plan.free:
        doubt = sorted((q, a) for (a, b), q in g.graph.get("doubtful", {}).items() if b == t)
        maybe = (f" (possibly under {', '.join(f'{name(a)}, p {q:.2f}' for q, a in doubt[::-1])}"
                 "; unsure)") if doubt else ""
        return f"{head} is free{maybe} -> pick {t}"

    def link(a: int, b: int) -> str:
        d = g.edges[a, b]
        if "probability" not in d:
            return ""
        return f", p {d['probability']:.2f}" + (", unsure" if d.get("unsure") else "")

    parts = []
    chain = list(plan.chain)  # pick ... target
    lower = t
    unsure = False
    for upper in reversed(chain[:-1]):
        occ = sorted(g.predecessors(lower), key=lambda a: (a != upper, a))
        others = [a for a in occ if a != upper]
        extra = f" (also under {', '.join(name(a) for a in others)})" if others else ""
        subj = head if lower == t else str(lower)
        p = link(upper, lower)
        unsure = unsure or bool(g.edges[upper, lower].get("unsure"))
        parts.append(f"{subj} is under {name(upper)[:-1]}{p}){extra}" if p else
                     f"{subj} is under {name(upper)}{extra}")
        lower = upper
    parts.append(f"{plan.pick} is free -> remove obstacle {plan.pick}")
    if unsure:
        parts.append("this pick rests on an unsure estimate of what lies on what")
    return "; ".join(parts)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
