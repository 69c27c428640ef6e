"""Free-form grasp instructions, standing in for the human annotators of FreeGraspData.

FreeGraspData has three instructions per scenario, written by different people. Here a
generator plays those people: given what is visible of each object in the top-down image
(:class:`ObjectFacts`) and the ground-truth occlusion graph, it writes ``n`` instructions
for one target, each in a different *style* when the scene allows:

- ``"name"``: the class name or a synonym ("the banana", "grab the refill pouch");
- ``"description"``: a part or use phrase of the class ("the thing you drink from");
- ``"colour"``: colour and class, or just colour ("the red mug", "the blue one");
- ``"position"``: class (or "thing") and where it lies ("the mug on the right", "the
  leftmost banana");
- ``"colour_position"``: colour and position ("the yellow thing in the top left corner");
- ``"relation"``: relation to a neighbour ("the duck right of the screwdriver", "the juice
  box under the screwdriver", "the cube on top of the sponge");
- ``"ordinal"``: rank along an image axis ("the second banana from the left").

Every instruction carries its structured referent next to its text, and
:func:`refers_to` resolves that referent against a scene, so uniqueness is checked by the
same code that a reader of the dataset can run: each generated instruction satisfies
``refers_to(instr, objects, occluders) == [target]``.

Geometry: centroids are normalised to the bin's image region, x in [0, 1] left to right,
y in [0, 1] top to bottom ("top" is the top of the image). Generation describes the target
with *strict* boundaries (image thirds, 45° direction cones, distance <= ``NEAR``), while
:func:`refers_to` matches with *generous* ones (thirds widened by ``REGION_MARGIN``, wider
cones, distance <= ``NEAR_LOOSE``), so an instruction is only produced when no other object
is even close to fitting it.

Words: synonyms and descriptions come from the catalog class, filtered per scene so
they cannot mislead (no plurals, no colour words that would add or contradict a colour,
none shared with another class present, e.g. "fruit" beside an apple); descriptions are
only used when the target's class is unique in the scene.

Region words: a corner ("top left corner") and "middle" constrain both axes; an edge word
("top", "left", ...) constrains only its own axis ("the mug at the top" is any mug in the
top band), which is how people read it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from scenes.catalog import ObjectClass, get_class
from scenes.errors import FreeGraspError
from scenes.instruction_words import (
    BASIC_COLOURS,
    EXTREME_ADJECTIVES,
    EXTREME_PHRASES,
    ORDINAL_WORDS,
    REGION_ADJECTIVES,
    REGION_PHRASES,
    RELATION_PHRASES,
    STOPWORDS,
    WRAPPERS,
    WRITTEN_GENERIC_NOUNS,
)
from scenes.referents import (
    CONE,
    CONE_LOOSE,
    DIRECTIONS,
    EXTREME_MARGIN,
    NEAR,
    NEAR_LOOSE,
    ORDINAL_GAP,
    REGION_MARGIN,
    REGIONS,
    RELATIONS,
    Referent,
    at_rank,
    furthest_towards,
    geometric_relation,
    in_region,
    ranked_towards,
)

__all__ = ["DIRECTIONS", "REGIONS", "RELATIONS", "Instruction", "ObjectFacts",
           "generate_instructions", "refers_to"]

STYLES: tuple[str, ...] = (
    "name", "description", "colour", "position", "colour_position", "relation", "ordinal",
)
"""All instruction styles, in a fixed order."""

ANCHOR_MIN_VISIBLE = 0.2
"""Visible fraction an anchor needs to be named in a relation."""

_STYLE_WEIGHTS: dict[str, float] = {
    "name": 1.0, "description": 0.7, "colour": 0.8, "position": 1.0,
    "colour_position": 1.0, "relation": 1.0, "ordinal": 0.8,
}


@dataclass(frozen=True)
class ObjectFacts:
    """What a person sees of one object in the top-down image."""

    instance: int
    """1-based instance id."""
    class_name: str
    """Catalog canonical class name."""
    colour: str
    """Colour name of its variant ("red", "yellow", ...)."""
    centroid: tuple[float, float]
    """Visible-mask centroid normalised to the bin's image region: x in [0, 1] left to
    right, y in [0, 1] top to bottom."""
    visible_fraction: float
    """0..1 of the object not hidden."""
    area: int
    """Visible pixels."""


@dataclass(frozen=True)
class Instruction:
    """One grasp instruction: its text and the structured referent the text expresses.

    The referent is a conjunction of the fields that are set; :func:`refers_to` resolves
    it. ``class_name`` None means the words drop the class ("the red thing").

    - ``noun``: the words used for the target ("banana", "refill pouch", "thing", or the
      whole description phrase for style "description");
    - ``colour``: colour word, matched against :attr:`ObjectFacts.colour`;
    - ``region``: a key of :data:`REGIONS`;
    - ``extreme``: a key of :data:`DIRECTIONS`, "the leftmost ..." among the matches;
    - ``ordinal`` / ``ordinal_from``: 1-based rank among the matches counted from a
      direction of :data:`DIRECTIONS` ("the second ... from the left");
    - ``relation`` / ``anchor`` / ``anchor_noun``: a key of :data:`RELATIONS`, the anchor's
      instance id and the words used for it.
    """

    text: str
    style: str
    target: int | None = None
    class_name: str | None = None
    noun: str = ""
    colour: str | None = None
    region: str | None = None
    extreme: str | None = None
    ordinal: int | None = None
    ordinal_from: str | None = None
    relation: str | None = None
    anchor: int | None = None
    anchor_noun: str | None = None

    def referent(self) -> Referent:
        """The referent in the type the parser reads from words: the target's noun (None
        when the words drop the class), its modifiers, and the anchor named by its noun."""
        anchor = None
        if self.relation is not None and self.anchor_noun is not None:
            anchor = Referent(self.anchor_noun, noun=self.anchor_noun)
        return Referent(self.text, noun=self.noun if self.class_name is not None else None,
                        colour=self.colour, region=self.region, extreme=self.extreme,
                        ordinal=self.ordinal, ordinal_from=self.ordinal_from,
                        relation=self.relation, anchor=anchor)


# ----------------------------------------------------------------------------- resolution


class _Scene:
    """Objects indexed for repeated referent resolution."""

    def __init__(self, objects: Sequence[ObjectFacts],
                 occluders: Mapping[int, Sequence[int]]) -> None:
        self.objects = tuple(objects)
        self.by_id: dict[int, ObjectFacts] = {}
        for o in self.objects:
            if o.instance in self.by_id:
                raise FreeGraspError(
                    f"object id {o.instance} appears twice in the facts; give every object "
                    "a distinct instance id")
            self.by_id[o.instance] = o
        self.cls = {o.instance: _norm(o.class_name) for o in self.objects}
        self.col = {o.instance: _norm(o.colour) for o in self.objects}
        self.occ = {int(k): frozenset(int(v) for v in vs) for k, vs in occluders.items()}

    def occludes(self, a: int, b: int) -> bool:
        """Whether object ``a`` lies on top of object ``b``."""
        return a in self.occ.get(b, ())

    def resolve(self, ins: Instruction) -> list[int]:
        """Ids matching the referent of ``ins``, ascending."""
        cands = list(self.objects)
        if ins.class_name is not None:
            key = _norm(ins.class_name)
            cands = [o for o in cands if self.cls[o.instance] == key]
        if ins.colour is not None:
            key = _norm(ins.colour)
            cands = [o for o in cands if self.col[o.instance] == key]
        if ins.region is not None:
            cands = [o for o in cands if in_region(o.centroid, ins.region, REGION_MARGIN)]
        if ins.relation is not None:
            if ins.anchor is None:
                raise FreeGraspError(
                    f"relation {ins.relation!r} needs an anchor id; set Instruction.anchor")
            anchor = self.by_id.get(ins.anchor)
            if anchor is None:
                return []
            cands = [o for o in cands if o.instance != anchor.instance
                     and self.relation_holds(o, anchor, ins.relation, loose=True)]
        if ins.extreme is not None:
            cands = _extreme(cands, ins.extreme)
        if ins.ordinal is not None or ins.ordinal_from is not None:
            if ins.ordinal is None or ins.ordinal_from is None:
                raise FreeGraspError("an ordinal needs both Instruction.ordinal and "
                                     "Instruction.ordinal_from")
            cands = _ordinal(cands, ins.ordinal, ins.ordinal_from)
        return sorted(o.instance for o in cands)

    def relation_holds(self, o: ObjectFacts, anchor: ObjectFacts, relation: str,
                       loose: bool) -> bool:
        """Whether ``o`` stands in ``relation`` to ``anchor``: geometry with the generous
        (``loose``) or the strict limits, "under"/"on_top_of" from the occlusion graph."""
        if relation == "under":
            return self.occludes(anchor.instance, o.instance)
        if relation == "on_top_of":
            return self.occludes(o.instance, anchor.instance)
        if relation not in RELATIONS:
            raise FreeGraspError(f"unknown relation {relation!r}; valid: {', '.join(RELATIONS)}")
        return geometric_relation(o.centroid, anchor.centroid, relation,
                                  NEAR_LOOSE if loose else NEAR, CONE_LOOSE if loose else CONE)


def refers_to(instruction: Instruction, objects: Sequence[ObjectFacts],
              occluders: Mapping[int, Sequence[int]]) -> list[int]:
    """Ids (ascending) of the objects that satisfy ``instruction``'s structured referent.

    ``occluders[i]`` lists the ids lying on top of object ``i``. The text is not parsed;
    an instruction singles out its target when the result is ``[target]``. Boundaries are
    the generous ones (see the module docstring); an extreme or ordinal whose object is
    not clearly ahead of its neighbours returns all the objects it cannot tell apart.
    """
    return _Scene(objects, occluders).resolve(instruction)


def _norm(word: str) -> str:
    return " ".join(word.strip().lower().split())


def _centroid(o: ObjectFacts) -> tuple[float, float]:
    return o.centroid


def _extreme(cands: list[ObjectFacts], direction: str) -> list[ObjectFacts]:
    return furthest_towards(cands, _centroid, direction, EXTREME_MARGIN)


def _ordinal(cands: list[ObjectFacts], rank: int, direction: str) -> list[ObjectFacts]:
    ranked = ranked_towards(cands, _centroid, direction, lambda o: o.instance)
    return at_rank(ranked, _centroid, rank, direction, ORDINAL_GAP)


# ----------------------------------------------------------------------------- wording


def _words(phrase: str) -> list[str]:
    """Lower-case words of ``phrase``; hyphens split, apostrophes kept ("rubik's")."""
    return _norm(phrase.replace("-", " ").replace(",", " ")).split()


def _is_plural(word: str, forms: set[str]) -> bool:
    """Whether ``word`` is the plural of one of ``forms`` ("bananas", "batteries")."""
    if not word.endswith("s"):
        return False
    stems = {word[:-1], word[:-2] if word.endswith("es") else word[:-1]}
    if word.endswith("ies"):
        stems.add(word[:-3] + "y")
    return bool(stems & forms)


class _Lexicon:
    """The words people can use for the objects of one scene.

    Catalog synonyms and descriptions are class-level and some would mislead in a given
    scene, so a phrase is kept only when it fits: no plural synonym ("bananas"), no colour
    word in a synonym ("red apple"), none but the object's own colour in a description
    ("the curved yellow fruit" only for a yellow banana), and no synonym or
    description whose content words all belong to another class present ("fruit" for a
    banana beside an apple, "building block" for a lego brick beside a toy block).
    """

    def __init__(self, scene: _Scene) -> None:
        self.scene = scene
        self.classes = {c: get_class(c) for c in sorted(set(scene.cls.values()))}
        colours = set(BASIC_COLOURS)
        for cls in self.classes.values():
            colours.update(_norm(c.name) for c in cls.colours)
        colours.update(scene.col.values())
        self.colour_words = frozenset(colours)
        self.vocab = {name: self._class_words(cls) for name, cls in self.classes.items()}
        self._nouns: dict[tuple[str, str, bool], tuple[str, ...]] = {}

    @staticmethod
    def _class_words(cls: ObjectClass) -> frozenset[str]:
        words: set[str] = set()
        for phrase in (cls.name, *cls.synonyms, *cls.descriptions):
            words.update(_words(phrase))
        return frozenset(words)

    def _others(self, cls_name: str) -> list[frozenset[str]]:
        return [v for c, v in self.vocab.items() if c != cls_name]

    def _fits(self, phrase: str, cls_name: str, colour: str) -> bool:
        words = _words(phrase)
        if any(w in self.colour_words and w != colour for w in words):
            return False
        content = [w for w in words if w not in STOPWORDS]
        return not any(content and all(w in v for w in content) for v in self._others(cls_name))

    def nouns(self, cls_name: str, colour: str, coloured: bool) -> tuple[str, ...]:
        """Names for an object of class ``cls_name`` and colour ``colour``, canonical first.
        ``coloured``: the colour word goes in front (so not "the orange orange")."""
        key = (cls_name, colour, coloured)
        if key not in self._nouns:
            cls = self.classes[cls_name]
            forms = {_norm(cls.name), *(_norm(s) for s in cls.synonyms)}
            out = [cls.name]
            for syn in cls.synonyms:
                low = _norm(syn)
                if low == _norm(cls.name) or syn in out:
                    continue
                if _is_plural(low, forms):
                    continue
                if any(w in self.colour_words for w in _words(low)):
                    continue  # "yellow fruit": the words would add a colour constraint
                if self._fits(syn, cls_name, colour):
                    out.append(syn)
            if coloured and _norm(cls.name) == colour and len(out) > 1:
                out = out[1:]  # not "the orange orange"
            self._nouns[key] = tuple(out)
        return self._nouns[key]

    def descriptions(self, cls_name: str, colour: str) -> tuple[str, ...]:
        """Descriptions of the class that fit an object of colour ``colour`` here."""
        return tuple(d for d in self.classes[cls_name].descriptions if d.strip()
                     and self._fits(d, cls_name, colour))

    def generic_colour_ok(self, colour: str) -> bool:
        """Whether "the <colour> thing" cannot be misread as a class name present."""
        return not any(colour in {_norm(c.name), *(_norm(s) for s in c.synonyms)}
                       for c in self.classes.values())


# ----------------------------------------------------------------------------- generation


def _candidates(scene: _Scene, lex: _Lexicon, t: ObjectFacts, style: str
                ) -> list[Instruction]:
    """Referents of ``style`` that describe target ``t`` (strict geometry), not yet
    checked for uniqueness; text left empty."""
    tc = scene.cls[t.instance]
    base = Instruction(text="", style=style, target=t.instance)
    both = (tc, None)
    out: list[Instruction] = []
    if style == "name":
        out.append(replace(base, class_name=tc))
    elif style == "description":
        if lex.descriptions(tc, scene.col[t.instance]):
            out.append(replace(base, class_name=tc))
    elif style in ("colour", "colour_position", "position"):
        colour = scene.col[t.instance] if style != "position" else None
        nouns = both if colour is None or lex.generic_colour_ok(colour) else (tc,)
        if style == "colour":
            out.extend(replace(base, class_name=c, colour=colour) for c in nouns)
        else:
            for region in REGIONS:
                if in_region(t.centroid, region, 0.0):
                    out.extend(replace(base, class_name=c, colour=colour, region=region)
                               for c in nouns)
            out.extend(replace(base, class_name=c, colour=colour, extreme=d)
                       for d in DIRECTIONS for c in nouns)
    elif style == "relation":
        counts: dict[str, int] = {}
        for c in scene.cls.values():
            counts[c] = counts.get(c, 0) + 1
        for a in scene.objects:
            acls = scene.cls[a.instance]
            if (a.instance == t.instance or counts[acls] != 1 or acls == tc
                    or a.visible_fraction < ANCHOR_MIN_VISIBLE):
                continue
            for rel in RELATIONS:
                if scene.relation_holds(t, a, rel, loose=False):
                    out.extend(replace(base, class_name=c, relation=rel, anchor=a.instance)
                               for c in both)
    elif style == "ordinal":
        same = [o for o in scene.objects if scene.cls[o.instance] == tc]
        if len(same) >= 2:
            for d in DIRECTIONS:
                ranked = ranked_towards(same, _centroid, d, lambda o: o.instance)
                rank = ranked.index(t) + 1
                out.append(replace(base, class_name=tc, ordinal=rank, ordinal_from=d))
    return out


def _singles_out(scene: _Scene, ins: Instruction, t: ObjectFacts) -> bool:
    """Whether ``ins`` resolves to exactly ``t``, with a superlative only among several."""
    if scene.resolve(ins) != [t.instance]:
        return False
    return ins.extreme is None or len(scene.resolve(replace(ins, extreme=None))) >= 2


def _pick(rng: np.random.Generator, options: Sequence[str]) -> str:
    return options[int(rng.integers(len(options)))]


def _class_noun(nouns: Sequence[str], rng: np.random.Generator) -> str:
    """The canonical name (first) about half the time, else a synonym."""
    if len(nouns) == 1 or rng.random() < 0.55:
        return nouns[0]
    return _pick(rng, nouns[1:])


def _the(np_: str, rng: np.random.Generator, drop: float) -> str:
    return np_ if rng.random() < drop else f"the {np_}"


def _ordinal_word(rank: int) -> str:
    if rank <= len(ORDINAL_WORDS):
        return ORDINAL_WORDS[rank - 1]
    suffix = "th" if 10 <= rank % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(rank % 10, "th")
    return f"{rank}{suffix}"


def _description(descriptions: Sequence[str], rng: np.random.Generator) -> str:
    d = " ".join(_pick(rng, descriptions).split())
    low = d.lower()
    if low.startswith(("the ", "a ", "an ", "this ", "that ")):
        return d
    return f"the {d}"


def _noun_phrase(ins: Instruction, scene: _Scene, lex: _Lexicon, rng: np.random.Generator,
                 bare: bool) -> tuple[str, str, str | None]:
    """(noun phrase, noun, anchor noun) for a referent. ``bare``: the phrase is the whole
    instruction (no verb), where people drop the article more often."""
    generic = ins.class_name is None
    t = scene.by_id[ins.target] if ins.target is not None else None
    colour = scene.col[t.instance] if t is not None else _norm(ins.colour or "")
    if ins.style == "description" and ins.class_name is not None:
        noun = _description(lex.descriptions(_norm(ins.class_name), colour), rng)
        return noun, noun, None
    if ins.class_name is None:
        noun = _pick(rng, WRITTEN_GENERIC_NOUNS)
    else:
        noun = _class_noun(lex.nouns(_norm(ins.class_name), colour, ins.colour is not None), rng)
    drop = 0.0 if generic else 0.3 if bare else 0.12 if ins.style == "name" else 0.0
    anchor_noun: str | None = None
    if ins.ordinal is not None and ins.ordinal_from is not None:
        word = _ordinal_word(ins.ordinal)
        tail = _pick(rng, (f"from the {ins.ordinal_from}",
                           f"counting from the {ins.ordinal_from}"))
        return _the(f"{word} {noun} {tail}", rng, 0.2 if bare else 0.0), noun, None
    head = f"{ins.colour} {noun}" if ins.colour is not None else noun
    if ins.relation is not None and ins.anchor is not None:
        anchor = scene.by_id[ins.anchor]
        anchor_noun = _class_noun(
            lex.nouns(scene.cls[anchor.instance], scene.col[anchor.instance], False), rng)
        rel = _pick(rng, RELATION_PHRASES[ins.relation])
        return _the(f"{head} {rel} the {anchor_noun}", rng, drop), noun, anchor_noun
    if ins.region is not None:
        awkward = ins.colour is not None and ins.region in ("left", "right")  # "the left red mug"
        if awkward or rng.random() < 0.7:
            np_ = f"{head} {_pick(rng, REGION_PHRASES[ins.region])}"
        else:
            np_ = f"{_pick(rng, REGION_ADJECTIVES[ins.region])} {head}"
        return _the(np_, rng, drop), noun, None
    if ins.extreme is not None:
        if rng.random() < 0.5:
            np_ = f"{_pick(rng, EXTREME_ADJECTIVES[ins.extreme])} {head}"
        else:
            np_ = f"{head} {_pick(rng, EXTREME_PHRASES[ins.extreme])}"
        return f"the {np_}", noun, None
    return _the(head, rng, drop), noun, None


def _render(ins: Instruction, scene: _Scene, lex: _Lexicon, rng: np.random.Generator
            ) -> Instruction:
    """Fill in the text (and the words used) of a referent, in a random casual phrasing."""
    template, question = WRAPPERS[int(rng.integers(len(WRAPPERS)))]
    np_, noun, anchor_noun = _noun_phrase(ins, scene, lex, rng, bare=template == "{np}")
    text = template.format(np=np_)
    if question:
        if rng.random() < 0.85:
            text += "?"
    else:
        u = rng.random()
        text += "." if u < 0.35 else "!" if u < 0.4 else ""
    if rng.random() < 0.55:
        text = text[0].upper() + text[1:]
    return replace(ins, text=text, noun=noun, anchor_noun=anchor_noun)


def _why_not(scene: _Scene, t: ObjectFacts) -> str:
    tc = scene.cls[t.instance]
    same = [o for o in scene.objects if scene.cls[o.instance] == tc and o is not t]
    same_col = [o for o in same if scene.col[o.instance] == scene.col[t.instance]]
    return (f"{len(same)} other {tc!r} object(s) in the scene, {len(same_col)} of them "
            f"{t.colour}, none separated from it by region, rank or a clear margin, and no "
            f"unique-class neighbour within {NEAR} or in the occlusion graph to relate it to")


def generate_instructions(objects: Sequence[ObjectFacts], target: int,
                          occluders: Mapping[int, Sequence[int]], rng: np.random.Generator,
                          n: int = 3) -> list[Instruction]:
    """``n`` instructions singling out object ``target``, in distinct styles where possible.

    ``occluders[i]``: ids of the objects lying on top of object ``i`` (missing: none).
    Every result satisfies ``refers_to(instr, objects, occluders) == [target]``. Styles
    are drawn at random (weighted) among those that can single the target out; when fewer
    than ``n`` styles can, styles repeat with other referents or phrasings. Deterministic
    given the state of ``rng``.

    Raises FreeGraspError when the target is not among ``objects``, when a class is not in
    the catalog, or when no style singles it out (callers skip such targets).
    """
    if n < 0:
        raise FreeGraspError(f"n must be >= 0 instructions, got {n}")
    scene = _Scene(objects, occluders)
    t = scene.by_id.get(int(target))
    if t is None:
        raise FreeGraspError(f"target {target} is not among the object ids "
                             f"{sorted(scene.by_id)}; pass the id of a visible object")
    lex = _Lexicon(scene)  # unknown classes raise CatalogError

    weights = np.array([_STYLE_WEIGHTS[s] for s in STYLES])
    order = rng.choice(len(STYLES), size=len(STYLES), replace=False, p=weights / weights.sum())
    valid: dict[str, list[Instruction]] = {}
    for i in order:
        style = STYLES[int(i)]
        ok = [c for c in _candidates(scene, lex, t, style) if _singles_out(scene, c, t)]
        if ok:
            valid[style] = ok
            if len(valid) >= n:
                break
    if not valid:
        raise FreeGraspError(f"cannot single out object {t.instance} ({t.colour} "
                             f"{t.class_name}) in words: {_why_not(scene, t)}; skip this target")

    styles = list(valid)
    chosen: list[tuple[str, Instruction]] = []
    for style in styles[:n]:
        pool = valid[style]
        chosen.append((style, pool[int(rng.integers(len(pool)))]))
    k = 0
    while len(chosen) < n:  # fewer usable styles than n: repeat, preferring unused referents
        style = styles[k % len(styles)]
        k += 1
        used = [c for s, c in chosen if s == style]
        pool = [c for c in valid[style] if c not in used] or valid[style]
        chosen.append((style, pool[int(rng.integers(len(pool)))]))

    out: list[Instruction] = []
    texts: set[str] = set()
    for _, ins in chosen:
        rendered = _render(ins, scene, lex, rng)
        for _retry in range(4):
            if rendered.text.lower() not in texts:
                break
            rendered = _render(ins, scene, lex, rng)
        texts.add(rendered.text.lower())
        out.append(rendered)
    return out
