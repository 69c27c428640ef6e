"""Grounding: which marks fit a parsed referent.

Each constraint of the :class:`~pipeline.reasoning.parse.Referent` filters the candidate
marks in turn, the way ``scenes.instructions.refers_to`` resolves a structured referent
and with the same geometry (:mod:`scenes.referents`; limits as strict or looser, since
positions are measured on perceived regions), but on what the image shows instead of
ground truth. The steps (:data:`STEPS`, in this order; each a method of
:class:`Grounder` whose docstring says what it keeps, every threshold in
:class:`GroundingConfig`):

1. ``noun``: the mark's label (or, for an unlabelled mark, the recognizer's classes)
   against the noun phrase (catalog class scores from the embedding, exact names
   trusted); a mark the recognizer cannot tell is left out with a note;
2. ``colour``: the fraction of the mark's region in that colour (measured, soft);
3. ``region``: the region's centroid in the bin's 3x3 grid (generous thirds), or the most
   of the asked colour there;
4. ``relation``: to the anchor's marks, by the estimated occlusion graph or image geometry;
5. ``extreme`` and 6. ``ordinal`` along an image axis; 7. ``size`` by region area;
8. a tie left goes to a clearly better colour fit (``colour tie``), 9. then to a mark the
   recognizer thinks much likelier to be the named class (``recognizer tie``), 10. then,
   when the tied marks look like parts of one object of that class, to the largest
   (``parts of one``).

When a step leaves nothing, the answer is "not found" with that step's reason; when
several marks survive every step, they are tied.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np

from pipeline.reasoning.colour import colour_score, dominant
from pipeline.reasoning.embedding import CatalogMatcher, ClassMatch
from pipeline.reasoning.obstruction import touching
from pipeline.reasoning.parse import (
    GENERIC_NOUNS,
    Referent,
    catalog_terms,
    lexical_classes,
    normalise,
)
from pipeline.records import Recognition
from scenes.errors import FreeGraspError
from scenes.referents import (
    CONE_LOOSE,
    EXTREME_MARGIN_LOOSE,
    NEAR_LOOSE,
    ORDINAL_GAP_LOOSE,
    REGION_MARGIN,
    at_rank,
    furthest_towards,
    geometric_relation,
    in_region,
    ranked_towards,
)

_GENERIC_LABELS = GENERIC_NOUNS | {"", "none", "unknown", "obj", "thing", "shape", "blob"}


@dataclass(frozen=True)
class GroundingConfig:
    """Thresholds of grounding (cosines of "a {phrase}" embeddings, 0..1 fractions,
    bin-normalised image positions), by the step that reads them (:data:`STEPS`).

    Noun: ``min_noun``: a noun whose best catalog class scores below this names nothing
    known; ``negative_margin``: a noun this much closer to something the bin cannot hold
    ("a table") names that; ``min_present``: the best mark must fit at least this well;
    ``absent_margin``: how much better an absent class may fit before the noun is taken to
    name it ("no screwdriver in the bin"); ``tie_margin``: marks this close to the best
    noun fit stay candidates; ``recognized_full``: the probability from which a
    recognised class fits a noun fully; ``named_margin``: the classes within this of the
    noun's best score count as named (the recognizer's probability of the named class);
    ``sure_noun``: from this score a rationale names the class, not the noun's words;
    ``usual_colour``: unlabelled marks need this much of one of the class's usual colours.
    Labels: ``label_match``: the embedding score from which a localizer's label names a
    class; ``lexical_label``: how sure a label holding one class's name is.
    Colour: ``min_colour`` and ``colour_ratio``: a colour fit needs ``min_colour`` and
    ``colour_ratio`` of the best candidate's; ``recognized_colour``: the weight of the
    recognizer's colour probabilities against the pixels' measure.
    Region: ``region_margin``, then ``region_margin_generous``: how far past a third a
    centroid may lie. Relation: ``relation_cone_generous`` and ``relation_near_generous``:
    the second, looser reading of an image relation; ``strong_edge_ratio``: a direct
    occlusion edge wins when the runner-up's strength is at most this fraction of it;
    ``nearest_ratio``: a relation keeps only the nearest candidate when it is this much
    nearer than the next. Extreme and ordinal: ``extreme_margin`` and ``ordinal_gap``: the
    lead an extreme's object needs over the runner-up, and the gap an ordinal's object
    needs to its neighbours in rank, below which they stay tied (looser than the
    instruction generator's, as positions measured on perceived regions are:
    :mod:`scenes.referents`). Size: ``size_ratio``: area ratio for "big/small". Ties:
    ``colour_tie_ratio``: to the mark whose colour fits this many times better than the
    next; ``recognized_tie_ratio``: to a mark that many times likelier by the recognizer
    to be the named class. Memory: ``memory_radius`` [m] for the remembered target."""

    min_noun: float = 0.6
    negative_margin: float = 0.02
    min_present: float = 0.55
    absent_margin: float = 0.25
    tie_margin: float = 0.05
    recognized_full: float = 0.3
    named_margin: float = 0.05
    sure_noun: float = 0.9
    usual_colour: float = 0.3
    label_match: float = 0.75
    lexical_label: float = 0.9
    min_colour: float = 0.15
    colour_ratio: float = 0.6
    recognized_colour: float = 0.5
    region_margin: float = REGION_MARGIN
    region_margin_generous: float = 0.15
    relation_cone_generous: float = 0.3
    relation_near_generous: float = 0.5
    strong_edge_ratio: float = 0.4
    nearest_ratio: float = 0.6
    extreme_margin: float = EXTREME_MARGIN_LOOSE
    ordinal_gap: float = ORDINAL_GAP_LOOSE
    size_ratio: float = 1.25
    colour_tie_ratio: float = 1.3
    recognized_tie_ratio: float = 2.0
    memory_radius: float = 0.08


@dataclass
class MarkFacts:
    """What the reasoner knows of one mark, none of it from ground truth."""

    id: int
    uv: tuple[float, float]
    label: str
    label_class: str | None
    label_conf: float
    centroid: tuple[float, float]
    pos: tuple[float, float]
    area: int
    colours: dict[str, float] = field(default_factory=dict)
    world: tuple[float, float, float] | None = None
    recognition: Recognition | None = None

    @property
    def colour(self) -> str | None:
        return dominant(self.colours)

    @property
    def unsure(self) -> bool:
        """The recognizer could not tell what this (unlabelled) mark is."""
        return self.recognition is not None and not self.recognition.known

    @property
    def doubtful(self) -> bool:
        """An unlabelled mark the recognizer cannot name, or names under ``MIN_SURE``."""
        return not self.label and self.recognition is not None and not self.recognition.sure

    @property
    def class_guess(self) -> str | None:
        """The class this mark most likely is: its label's class, its label, or the
        recognizer's best class (even when unsure); None when nothing says."""
        r = self.recognition
        best = r.classes[0][0] if r is not None and r.known and r.classes else None
        return self.label_class or self.label or best

    @property
    def name(self) -> str:
        """What to call it in a rationale: class, label, the recognizer's guess ("mug?"
        when unsure), or colour + "object"."""
        if self.label_class:
            return self.label_class
        if self.label:
            return self.label
        r = self.recognition
        if r is not None and r.known and r.classes:
            return r.classes[0][0] + ("" if r.sure else "?")
        c = self.colour
        return f"{c} object" if c else "object"


@dataclass
class Resolution:
    """Outcome of grounding: ``ids`` the marks that fit (ascending), ``status`` "ok",
    "not_found" or "ambiguous", ``reason`` for the operator, ``steps`` (constraint, ids
    left), ``scores`` per mark id, ``notes``."""

    ids: list[int]
    status: str
    reason: str = ""
    steps: list[tuple[str, list[int]]] = field(default_factory=list)
    scores: dict[int, dict[str, Any]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    noun_class: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"ids": self.ids, "status": self.status, "reason": self.reason,
                "steps": [[s, ids] for s, ids in self.steps],
                "scores": {str(k): v for k, v in self.scores.items()}, "notes": self.notes,
                "noun_class": self.noun_class}


def label_class(label: str, matcher: CatalogMatcher | None,
                config: GroundingConfig | None = None) -> tuple[str | None, float]:
    """The catalog class a localizer label names (exact name/synonym, one class's name
    inside it: ``lexical_label``, or the embedding's best class from ``label_match``) and
    how sure that is."""
    cfg = config or GroundingConfig()
    t = normalise(label)
    if t in _GENERIC_LABELS:
        return None, 0.0
    terms = catalog_terms()
    if t in terms:
        return terms[t], 1.0
    lex = lexical_classes(t)
    if len(lex) == 1:
        return lex[0][0], cfg.lexical_label
    if matcher is not None:
        c, s = matcher.match(t).best
        if s >= cfg.label_match:
            return c, s
    return None, 0.0


class Grounder:
    """Resolves referents against the marks of one observation.

    ``colours(mark_id)`` measures a mark's colour profile on demand; ``same_object(ids,
    class_name)``, when given, says whether the marks ``ids`` look like parts of one object
    of that class (their regions linked, their union the size of one): the localizer may
    leave an object in two marks, and a tie between its parts is no ambiguity. ``steps``:
    which of :data:`STEP_NAMES` to run, in their order (all by default; fewer to see what
    one step decides)."""

    def __init__(self, facts: Sequence[MarkFacts], graph: nx.DiGraph, matcher: CatalogMatcher,
                 config: GroundingConfig | None = None, colours=None,
                 same_object: Callable[[Sequence[int], str], bool] | None = None,
                 steps: Sequence[str] | None = None) -> None:
        steps = STEP_NAMES if steps is None else steps
        unknown = sorted(set(steps) - set(STEP_NAMES))
        if unknown:
            raise FreeGraspError(f"unknown grounding steps {unknown}; the steps are "
                                 f"{', '.join(STEP_NAMES)}")
        self.steps = tuple(n for n in STEP_NAMES if n in steps)
        self.facts = {f.id: f for f in facts}
        self.graph = graph
        self.matcher = matcher
        self.cfg = config or GroundingConfig()
        self._colours = colours  # callable(mark_id) -> profile, measured on demand
        self._same_object = same_object

    # ------------------------------------------------------------------ helpers

    def profile(self, mid: int) -> dict[str, float]:
        """The mark's colour profile (fractions per colour name): the pixels' measure,
        blended with the recognizer's colour probabilities by ``recognized_colour``."""
        f = self.facts[mid]
        if not f.colours and self._colours is not None:
            f.colours = self._colours(mid)
            r, w = f.recognition, self.cfg.recognized_colour
            if r is not None and r.known and r.colours and w > 0:
                names = set(f.colours) | {c for c, _ in r.colours}
                rc = dict(r.colours)
                f.colours = {n: (1 - w) * f.colours.get(n, 0.0) + w * rc.get(n, 0.0)
                             for n in names}
        return f.colours

    @property
    def labelled(self) -> bool:
        """Whether marks say what they are: localizer labels or the recognizer's classes."""
        return any(f.label_class or f.label or f.recognition is not None
                   for f in self.facts.values())

    def noun_match(self, ref: Referent) -> tuple[ClassMatch | None, dict[str, float]]:
        """Class scores of the referent's noun: embedding (noun and noun with colour),
        raised to the lexical scores of names found in it."""
        if ref.noun is None:
            return None, {}
        phrases = [ref.noun] + ([ref.noun_full] if ref.noun_full else [])
        matches = self.matcher.match_many(phrases)
        scores = dict(matches[0].scores)
        for m in matches[1:]:
            for c, s in m.scores.items():
                scores[c] = max(scores[c], s)
        for c, s in ref.lexical:
            scores[c] = max(scores.get(c, 0.0), s)
        return matches[0], scores

    def mark_noun_score(self, f: MarkFacts, noun: str, scores: dict[str, float]) -> float | None:
        """How well a mark fits the noun (0..1), None when nothing says what it is."""
        if not f.label and f.recognition is not None:
            r = f.recognition
            if not r.known:
                return None
            full = self.cfg.recognized_full
            return max((scores.get(c, 0.0) * min(1.0, p / full) for c, p in r.classes),
                       default=0.0)
        if f.label_class is not None:
            s = scores.get(f.label_class, 0.0)
            if f.label_conf < 1.0 and f.label:
                s = max(s * f.label_conf, self.matcher.embedder.similarity(noun, f.label))
            return s
        if f.label:
            return self.matcher.embedder.similarity(noun, f.label)
        return None

    # ------------------------------------------------------------------ resolution

    def resolve(self, ref: Referent, exclude: Sequence[int] = (), depth: int = 0,
                allow_drop_relation: bool = False) -> Resolution:
        """The marks (all but ``exclude``) that fit ``ref``: each of ``self.steps`` in
        order narrows them (see :data:`STEPS`); the first to leave nothing ends it, "not
        found" with its reason; marks still several at the end are tied. ``depth``: how
        deep in anchors of relations this referent is; ``allow_drop_relation``: an anchor
        not found drops the relation instead of failing."""
        res = Resolution(ids=sorted(i for i in self.facts if i not in exclude), status="ok")
        if not res.ids:
            return self._fail(res, "there are no marks to choose from")
        p = _Pass(ref, res, depth, allow_drop_relation)
        for name in self.steps:
            why = STEPS[name](self, p)
            if why is not None:
                return self._fail(res, why)
        if len(res.ids) > 1:
            res.status = "ambiguous"
            res.reason = (f"{len(res.ids)} marks fit '{ref.describe()}' equally: "
                          f"{self._names(res.ids, with_ids=True)}")
        return res

    # ------------------------------------------------------------------ the steps

    def _by_noun(self, p: _Pass) -> str | None:
        """The noun: each mark's label (or the recognizer's classes) against the noun's
        class scores; marks within ``tie_margin`` of the best fit stay. A noun that
        names no known class (``min_noun``), or rather something the bin cannot hold
        (``negative_margin``), fails; so does a class no mark fits (``min_present``,
        ``absent_margin``), unless marks the recognizer cannot name surely may be it.
        Unlabelled marks (a depth localizer) are only narrowed by the class's usual
        colours (``usual_colour``)."""
        ref, res = p.ref, p.res
        cfg = self.cfg
        if ref.noun is None:
            if not self.labelled:
                res.notes.append("marks carry no labels: grounded by colour, position and "
                                 "relations only")
            return None
        cm, scores = self.noun_match(ref)
        assert cm is not None
        best_cls, best_all = max(scores.items(), key=lambda x: (x[1], x[0]))
        res.noun_class = best_cls
        neg_word, neg = cm.negative
        if not ref.lexical and (best_all < cfg.min_noun or neg > best_all + cfg.negative_margin):
            closest = ", ".join(f"{c} {s:.2f}" for c, s in cm.ranked(2))
            why = (f"'{ref.noun}' is like '{neg_word}' ({neg:.2f}), which the bin cannot "
                   f"hold" if neg > best_all + cfg.negative_margin else
                   f"'{ref.noun}' names none of the known objects")
            return f"{why} (closest classes: {closest})"
        if not self.labelled:
            from scenes.catalog import get_class

            allowed = {c.name for c in get_class(best_cls).colours}
            keep = [i for i in res.ids if any(
                colour_score(self.profile(i), c) >= cfg.usual_colour for c in allowed)]
            res.notes.append(f"marks carry no labels: '{ref.noun}' (~{best_cls}) only "
                             f"narrowed by its usual colours ({', '.join(sorted(allowed))})")
            if keep and ref.colour is None:
                res.ids = keep
            res.steps.append((f"noun '{ref.noun}' (colours of {best_cls}, unlabelled)",
                              list(res.ids)))
            return None
        fits = {}
        for i in res.ids:
            s = self.mark_noun_score(self.facts[i], ref.noun, scores)
            if s is not None:
                fits[i] = s
                res.scores.setdefault(i, {})["noun"] = round(s, 3)
                r = self.facts[i].recognition
                if r is not None and not self.facts[i].label:
                    res.scores[i]["p_noun"] = round(
                        _p_named(r, scores, best_all, cfg.named_margin), 3)
        unsure = [i for i in res.ids if self.facts[i].unsure]
        if unsure:
            res.notes.append("not sure what " + ", ".join(
                f"mark {i} is ({self.facts[i].recognition.reason})"  # type: ignore[union-attr]
                for i in unsure))
        if not fits:
            return f"no labelled mark to match '{ref.noun}'"
        top = max(fits.values())
        present_best = max(fits, key=lambda i: fits[i])
        if top >= cfg.min_present and (best_cls == self.facts[present_best].label_class
                                       or top >= best_all - cfg.absent_margin):
            res.ids = sorted(i for i, s in fits.items() if s >= top - cfg.tie_margin)
            res.steps.append((f"noun '{ref.noun}'", list(res.ids)))
            return None
        named = best_cls if best_all >= cfg.sure_noun else repr(ref.noun)
        doubtful = [i for i in res.ids if self.facts[i].doubtful]
        if not doubtful:
            seen = sorted({self.facts[i].name for i in fits})
            return (f"no {named} in the bin (best fit here: {present_best} "
                    f"({self.facts[present_best].name}) {top:.2f}; seen: "
                    f"{', '.join(seen[:8])})")
        # nothing is surely it, but what the recognizer cannot name may be
        res.notes.append(f"no mark is surely a {named}; the marks it cannot name with "
                         f"confidence ({self._names(doubtful, True)}) may be one")
        res.ids = doubtful
        res.steps.append((f"noun '{ref.noun}' (marks not surely named)", list(res.ids)))
        return None

    def _by_colour(self, p: _Pass) -> str | None:
        """The colour: the fraction of each mark's region in it (measured, soft); marks
        reaching ``min_colour`` and ``colour_ratio`` of the best fit stay."""
        ref, res = p.ref, p.res
        if ref.colour is None:
            return None
        p.colour = {i: colour_score(self.profile(i), ref.colour) for i in res.ids}
        for i, s in p.colour.items():
            res.scores.setdefault(i, {})["colour"] = round(s, 3)
        if max(p.colour.values()) < self.cfg.min_colour:
            seen = ", ".join(f"{i} {self.facts[i].colour or '?'}" for i in res.ids[:8])
            return (f"nothing {ref.colour} among {self._names(res.ids)} "
                    f"(colours seen: {seen})")
        res.ids = self._colour_cut(p.colour, res.ids)
        res.steps.append((f"colour {ref.colour}", list(res.ids)))
        return None

    def _by_region(self, p: _Pass) -> str | None:
        """The region: the mark's centroid in the bin's 3x3 grid, thirds widened by
        ``region_margin``, else by ``region_margin_generous``. When the colour's cut
        against the whole bin leaves nothing there, the most of that colour in the region
        stays ("the orange thing at the bottom" is the most orange thing there, though
        something at the top is more orange)."""
        ref, res = p.ref, p.res
        if ref.region is None:
            return None
        keep, margin = self._in_region(res.ids, ref.region)
        cs = p.colour
        if not keep and ref.colour is not None:
            coloured = self._colour_cut(cs, list(cs), relative=False)
            keep, margin = self._in_region(coloured, ref.region)
            keep = self._colour_cut(cs, keep)
            if keep:
                elsewhere = max(cs, key=lambda i: (cs[i], -i))
                res.notes.append(
                    f"nothing in the {ref.region.replace('_', ' ')} is as {ref.colour} as "
                    f"{self._names([elsewhere], with_ids=True)} ({cs[elsewhere]:.2f}); took "
                    f"the most {ref.colour} there ({max(cs[i] for i in keep):.2f})")
        if not keep:
            where = ", ".join(f"{i} at {_where(self.facts[i].pos)}" for i in res.ids[:6])
            return f"no {self._names(res.ids)} in the {ref.region.replace('_', ' ')} ({where})"
        if margin > self.cfg.region_margin:
            res.notes.append(f"'{ref.region}' read generously (margin {margin})")
        res.ids = keep
        res.steps.append((f"region {ref.region}", list(res.ids)))
        return None

    def _by_relation(self, p: _Pass) -> str | None:
        """The relation to an anchor (itself resolved with these steps): "under" and "on
        top of" by the estimated occlusion graph (direct edges first, the strongest when
        it is ``strong_edge_ratio`` clear; then chains; then touching), the others by
        image geometry (strict, then generous cones); the nearest candidate when it is
        ``nearest_ratio`` nearer than the next."""
        ref, res = p.ref, p.res
        if ref.relation is None or ref.anchor is None:
            return None
        anchors = self.resolve(ref.anchor, depth=p.depth + 1)
        anchor_ids = anchors.ids if anchors.status in ("ok", "ambiguous") else []
        res.scores.update({k: v for k, v in anchors.scores.items() if k not in res.scores})
        if not anchor_ids:
            if not p.allow_drop_relation:
                return (f"the anchor '{ref.anchor.describe()}' is not found: "
                        f"{anchors.reason}")
            res.notes.append(f"anchor '{ref.anchor.describe()}' not found "
                             f"({anchors.reason}); relation ignored")
            return None
        res.steps.append((f"anchor '{ref.anchor.describe()}'", list(anchor_ids)))
        keep, note = self._relate(res.ids, anchor_ids, ref.relation)
        if note:
            res.notes.append(note)
        if not keep:
            rel = ref.relation.replace("_", " ")
            return f"no {self._names(res.ids)} is {rel} {self._names(anchor_ids, with_ids=True)}"
        res.ids = keep
        res.steps.append((f"{ref.relation} {anchor_ids}", list(res.ids)))
        return None

    def _by_extreme(self, p: _Pass) -> str | None:
        """An extreme ("the leftmost"): the marks within ``extreme_margin`` of the one
        furthest that way."""
        ref, res = p.ref, p.res
        if ref.extreme is None or len(res.ids) < 2:
            return None
        res.ids = sorted(furthest_towards(res.ids, self._pos, ref.extreme,
                                          self.cfg.extreme_margin))
        res.steps.append((f"extreme {ref.extreme}", list(res.ids)))
        return None

    def _by_ordinal(self, p: _Pass) -> str | None:
        """An ordinal ("the second from the left"): the marks within ``ordinal_gap`` of the
        one at that rank; fewer marks than the rank fail."""
        ref, res = p.ref, p.res
        if ref.ordinal is None or ref.ordinal_from is None:
            return None
        ranked = ranked_towards(res.ids, self._pos, ref.ordinal_from, int)
        if ref.ordinal > len(ranked):
            return (f"asked for number {ref.ordinal} from the {ref.ordinal_from} but only "
                    f"{len(ranked)} fit: {self._names(ranked, with_ids=True)}")
        res.ids = sorted(at_rank(ranked, self._pos, ref.ordinal, ref.ordinal_from,
                                 self.cfg.ordinal_gap))
        res.steps.append((f"#{ref.ordinal} from the {ref.ordinal_from}", list(res.ids)))
        return None

    def _by_size(self, p: _Pass) -> str | None:
        """A size ("the big one"): the largest (smallest) region, when it is
        ``size_ratio`` times the runner-up's area."""
        ref, res = p.ref, p.res
        if ref.size is None or len(res.ids) < 2:
            return None
        areas = sorted(((self.facts[i].area, i) for i in res.ids), reverse=ref.size == "large")
        (a0, i0), (a1, _) = areas[0], areas[1]
        if max(a0, a1) / max(min(a0, a1), 1) >= self.cfg.size_ratio:
            res.ids = [i0]
        res.steps.append((f"size {ref.size}", list(res.ids)))
        return None

    def _tie_by_colour(self, p: _Pass) -> str | None:
        """A tie left goes to a mark whose colour fits ``colour_tie_ratio`` times better
        than the next's."""
        ref, res = p.ref, p.res
        if ref.colour is None or len(res.ids) < 2 or not p.colour:
            return None
        cs = sorted(((round(p.colour[i], 3), i) for i in res.ids), reverse=True)
        if cs[0][0] >= self.cfg.colour_tie_ratio * max(cs[1][0], 1e-6):
            res.ids = [cs[0][1]]
            res.steps.append((f"most {ref.colour}", list(res.ids)))
        return None

    def _tie_by_recognizer(self, p: _Pass) -> str | None:
        """A tie left goes to a mark the recognizer thinks ``recognized_tie_ratio`` times
        likelier than the next to be the named class."""
        res = p.res
        if len(res.ids) < 2 or not all("p_noun" in res.scores.get(i, {}) for i in res.ids):
            return None
        ps = sorted(((res.scores[i]["p_noun"], i) for i in res.ids), reverse=True)
        if ps[0][0] >= self.cfg.recognized_tie_ratio * max(ps[1][0], 1e-6):
            res.ids = [ps[0][1]]
            res.steps.append(("likeliest by the recognizer", list(res.ids)))
        return None

    def _tie_by_parts(self, p: _Pass) -> str | None:
        """Marks left tied, each likeliest the named class, that look like parts of one
        object of it (``same_object``: the localizer left one object in two marks) settle
        on the largest of them."""
        res = p.res
        if len(res.ids) < 2 or self._same_object is None:
            return None
        name = _common({self.facts[i].class_guess for i in res.ids})
        if name is None or res.noun_class not in (None, name) \
                or not self._same_object(res.ids, name):
            return None
        res.notes.append(f"marks {self._names(res.ids, with_ids=True)} look like parts of "
                         f"one {name}: took the largest")
        res.ids = [max(res.ids, key=lambda i: (self.facts[i].area, -i))]
        res.steps.append((f"parts of one {name}", list(res.ids)))
        return None

    # ------------------------------------------------------------------ helpers of the steps

    def _pos(self, mid: int) -> tuple[float, float]:
        return self.facts[mid].pos

    def _colour_cut(self, fit: dict[int, float], ids: Sequence[int], relative: bool = True
                    ) -> list[int]:
        """The marks of ``ids`` whose colour ``fit`` reaches ``min_colour`` and, when
        ``relative``, ``colour_ratio`` of the best fit among them."""
        best = max((fit[i] for i in ids), default=0.0)
        need = max(self.cfg.min_colour, self.cfg.colour_ratio * best if relative else 0.0)
        return [i for i in ids if fit[i] >= need]

    def _in_region(self, ids: Sequence[int], region: str) -> tuple[list[int], float]:
        """The marks of ``ids`` in ``region`` with the strict margin, else with a generous
        one, and the margin used."""
        for margin in (self.cfg.region_margin, self.cfg.region_margin_generous):
            keep = [i for i in ids if in_region(self.facts[i].pos, region, margin)]
            if keep:
                break
        return keep, margin

    # ------------------------------------------------------------------ relations

    def _relate(self, cands: list[int], anchors: list[int], relation: str
                ) -> tuple[list[int], str]:
        cands = [c for c in cands if c not in anchors]
        g = self.graph
        if relation in ("under", "on_top_of"):
            def on(a: int, b: int) -> bool:
                return g.has_edge(a, b)

            if relation == "under":
                direct = [c for c in cands if any(on(a, c) for a in anchors)]
                deep = [c for c in cands if any(a in g and c in g and nx.has_path(g, a, c)
                                                for a in anchors)]
            else:
                direct = [c for c in cands if any(on(c, a) for a in anchors)]
                deep = [c for c in cands if any(a in g and c in g and nx.has_path(g, c, a)
                                                for a in anchors)]
            if direct:
                return self._prefer_strong(direct, anchors, relation), ""
            if deep:
                return deep, f"{relation} through a chain of objects"
            touch = [c for c in cands if any(touching(g, a, c) for a in anchors)]
            if touch:
                return self._nearest(touch, anchors), (
                    f"no depth step seen for '{relation}'; took the one touching the anchor")
            return [], ""
        generous = (self.cfg.relation_cone_generous, self.cfg.relation_near_generous)
        for cone, near in ((CONE_LOOSE, NEAR_LOOSE), generous):
            keep = [c for c in cands if any(self._geo(c, a, relation, cone, near)
                                            for a in anchors)]
            if keep:
                note = "" if cone == CONE_LOOSE else f"'{relation}' read generously"
                return self._nearest(keep, anchors), note
        return [], ""

    def _geo(self, c: int, a: int, relation: str, cone: float, near: float) -> bool:
        if relation == "next_to" and touching(self.graph, a, c):
            return True
        return geometric_relation(self.facts[c].pos, self.facts[a].pos, relation, near, cone)

    def _nearest(self, keep: list[int], anchors: list[int]) -> list[int]:
        if len(keep) < 2:
            return keep
        d = sorted((min(math.dist(self.facts[c].pos, self.facts[a].pos) for a in anchors), c)
                   for c in keep)
        if d[0][0] <= self.cfg.nearest_ratio * d[1][0]:
            return [d[0][1]]
        return sorted(keep)

    def _prefer_strong(self, keep: list[int], anchors: list[int], relation: str) -> list[int]:
        if len(keep) < 2:
            return keep

        def strength(c: int) -> float:
            edges = [(a, c) if relation == "under" else (c, a) for a in anchors]
            return max((self.graph.edges[e]["strength"] for e in edges
                        if self.graph.has_edge(*e)), default=0.0)

        s = sorted(((strength(c), c) for c in keep), reverse=True)
        if s[1][0] <= self.cfg.strong_edge_ratio * s[0][0]:
            return [s[0][1]]
        return sorted(keep)

    # ------------------------------------------------------------------ text

    def _names(self, ids: Sequence[int], with_ids: bool = False) -> str:
        return _names(self.facts, ids, with_ids)

    def _fail(self, res: Resolution, reason: str) -> Resolution:
        res.ids = []
        res.status = "not_found"
        res.reason = reason
        return res


@dataclass
class _Pass:
    """One resolution in progress: the referent, what is left of the marks (``res``), how
    deep in anchors it is, whether a lost anchor may drop its relation, and what the steps
    share (``colour``: each mark's fit to the referent's colour, from the colour step)."""

    ref: Referent
    res: Resolution
    depth: int = 0
    allow_drop_relation: bool = False
    colour: dict[int, float] = field(default_factory=dict)


STEPS: dict[str, Callable[[Grounder, _Pass], str | None]] = {
    "noun": Grounder._by_noun,
    "colour": Grounder._by_colour,
    "region": Grounder._by_region,
    "relation": Grounder._by_relation,
    "extreme": Grounder._by_extreme,
    "ordinal": Grounder._by_ordinal,
    "size": Grounder._by_size,
    "colour tie": Grounder._tie_by_colour,
    "recognizer tie": Grounder._tie_by_recognizer,
    "parts of one": Grounder._tie_by_parts,
}
"""The steps of grounding, in order: each narrows the marks left, or returns why none is
left (see each method's docstring)."""

STEP_NAMES: tuple[str, ...] = tuple(STEPS)
"""The steps of :meth:`Grounder.resolve`, in the order they run."""


def _p_named(r: Recognition, scores: dict[str, float], best: float, margin: float) -> float:
    """The recognizer's probability that the mark is one of the classes the noun names
    best (within ``margin`` of the best class score)."""
    return sum(p for c, p in r.classes if scores.get(c, 0.0) >= best - margin)


def _names(facts: dict[int, MarkFacts], ids: Sequence[int], with_ids: bool = False) -> str:
    if not ids:
        return "nothing"
    if with_ids:
        return ", ".join(f"{i} ({facts[i].name})" for i in ids)
    names = sorted({facts[i].name for i in ids})
    return " / ".join(names) if len(names) <= 3 else "object"


def _common(names: set[str | None]) -> str | None:
    """The one name in ``names``, if there is exactly one and it is not None."""
    return next(iter(names)) if len(names) == 1 else None


def _where(pos: tuple[float, float]) -> str:
    x = "left" if pos[0] < 1 / 3 else "right" if pos[0] > 2 / 3 else "centre"
    y = "top" if pos[1] < 1 / 3 else "bottom" if pos[1] > 2 / 3 else "middle"
    return f"{y} {x}" if (x, y) != ("centre", "middle") else "middle"


def nearest_to(facts: Sequence[MarkFacts], point: np.ndarray, radius: float) -> int | None:
    """The mark whose 3D position is nearest ``point`` [m], if within ``radius``."""
    best = None
    for f in facts:
        if f.world is None:
            continue
        d = float(np.linalg.norm(np.asarray(f.world) - point))
        if d <= radius and (best is None or d < best[0]):
            best = (d, f.id)
    return None if best is None else best[1]
