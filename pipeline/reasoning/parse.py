"""Instruction parsing: free-form text -> the structured referent it describes.

``parse_instruction(text)`` is pure (no model, no image): it splits the instruction into
the target's noun phrase and its modifiers, the way ``scenes.instructions`` composes
them and the way people phrase them:

- noun phrase: "banana", "refill pouch", "thing you drink from"; generic words ("thing",
  "one", "object") leave it empty;
- colour ("the blue mug", "the orange one"; "the orange" stays a noun) and size ("the
  big mug");
- absolute position: a region of the bin's 3x3 grid ("top left", "in the middle", "on the
  right side of the bin", "the upper right cup");
- extremes ("the leftmost mug", "the one furthest to the right", "closest to the robot");
- ordinals ("the second banana from the left", "3rd from the top", "last from the left");
- one relation to an anchor, itself a referent ("next to / left of / above / under / on
  top of the X", "the X with the Y on it").

Catalog class names and synonyms found in the noun phrase are recorded (``lexical``) so
grounding can trust an exact name more than an embedding. Instructions that cannot be
acted on get a ``problem``: empty, too long, a prompt injection, asking for everything,
not English, or naming nothing.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Any

from pipeline.reasoning.vocabulary import (
    BIN_WORDS,
    COLOUR_SHADES,
    COLOUR_SUFFIXES,
    COLOUR_WORDS,
    DETERMINERS,
    EVERYTHING,
    EXTREME_PATTERNS,
    FOREIGN,
    FROM_DIR,
    INJECTION,
    LEAD,
    OPPOSITE,
    ORD_WORD,
    ORDINALS,
    REGION_WORD,
    REL_PATTERNS,
    RISKY,
    SIZE_WORDS,
    TRAIL,
)
from scenes.instruction_words import GENERIC_NOUNS
from scenes.referents import Referent

MAX_CHARS = 300
"""Longest instruction accepted [characters]; people write 2-15 words."""


# ----------------------------------------------------------------------------- normalising


def normalise(text: str) -> str:
    """Lower case, ASCII quotes, letters/digits/apostrophes/spaces only, hyphens as spaces
    (so "top-left" and "left-most" read like "top left", "left most")."""
    t = text.lower().replace("\u2019", "'").replace("\u2018", "'").replace("`", "'")
    t = re.sub(r"[\"\u201c\u201d]", " ", t)
    t = t.replace("-", " ").replace("_", " ")
    t = re.sub(r"[^\w' ]+", " ", t)  # punctuation
    t = re.sub(r"(?<!\w)'|'(?!\w)", " ", t)  # quotes, not apostrophes
    return " ".join(t.split())


@lru_cache(maxsize=1)
def catalog_terms() -> dict[str, str]:
    """Normalised catalog names, synonyms and simple plurals -> class name."""
    from scenes.catalog import class_names, get_class

    terms: dict[str, str] = {}
    for name in class_names():
        cls = get_class(name)
        for phrase in (cls.name, *cls.synonyms):
            t = normalise(phrase)
            for form in (t, _plural(t)):
                terms.setdefault(form, cls.name)
    return terms


def _plural(t: str) -> str:
    if t.endswith(("s", "x", "ch", "sh")):
        return t + "es" if not t.endswith("s") else t
    if t.endswith("y") and len(t) > 2 and t[-2] not in "aeiou":
        return t[:-1] + "ies"
    return t + "s"


def lexical_classes(noun: str) -> tuple[tuple[str, float], ...]:
    """Catalog classes named in ``noun``: 1.0 when the whole phrase is a name or synonym,
    0.9 for the longest terms found inside it (non-overlapping, longest first)."""
    terms = catalog_terms()
    words = noun.split()
    if not words:
        return ()
    if noun in terms:
        return ((terms[noun], 1.0),)
    found: dict[str, float] = {}
    used = [False] * len(words)
    for n in range(min(4, len(words)), 0, -1):
        for i in range(len(words) - n + 1):
            if any(used[i:i + n]):
                continue
            t = " ".join(words[i:i + n])
            if t in terms:
                found.setdefault(terms[t], 0.9)
                for j in range(i, i + n):
                    used[j] = True
    return tuple(found.items())


# ----------------------------------------------------------------------------- relations

_REL_RE = [(rel, re.compile(r"\b" + p + r"\s+")) for rel, p in REL_PATTERNS]
# what follows a relation word when it is really a region ("near the top", "on the left")
_NOT_ANCHOR = re.compile(
    r"^(?:the\s+)?(?:very\s+|far\s+)?(?:top|bottom|left|right|middle|center|centre|upper|lower|"
    r"corner|edge|side|end|front|back|rest|" + BIN_WORDS + r"|it|them|me|you|the robot|"
    r"the camera|its|their)\b")
# "the mug with the pen on it / on top" -> target under the pen
_WITH_ON_IT = re.compile(r"\b(?:with|that has|which has|having)\s+(.+?)\s+(?:on it|on top of it|"
                         r"on top|lying on it|sitting on it|over it|covering it)$")


def _split_relation(t: str) -> tuple[str, str | None, str | None]:
    """(target part, relation key, anchor part) of a normalised phrase."""
    m = _WITH_ON_IT.search(t)
    if m and m.group(1).strip():
        return t[:m.start()].strip(), "under", m.group(1).strip()
    best: tuple[int, int, str] | None = None
    for rel, rx in _REL_RE:
        for m in rx.finditer(t):
            if m.start() == 0:
                continue  # a relation needs a target before it
            rest = t[m.end():]
            if not rest.strip() or _NOT_ANCHOR.match(rest):
                continue
            key = (m.start(), -(m.end() - m.start()), rel)
            if best is None or key < best:
                best = key
            break
    if best is None:
        return t, None, None
    start, neg_len, rel = best
    return t[:start].strip(), rel, t[start - neg_len:].strip()


# ----------------------------------------------------------------------------- modifiers

_ORD_RE = re.compile(r"\b" + ORD_WORD + r"\b")
_FROM_RE = re.compile(r"\b" + FROM_DIR + r"\b")
_ORD_FROM_BEFORE = re.compile(r"\b" + FROM_DIR + r"\s+(?:the\s+)?" + ORD_WORD + r"\b")

_EXTREME_RE = [(d, re.compile(r"\b(?:" + p + r")\b")) for d, p in EXTREME_PATTERNS]

_REGION_RE = re.compile(
    r"(?:\b(?:in|at|on|near|towards|toward|to|over on|over|by|from)\s+)?(?:\bthe\s+)?(?:\bvery\s+)?"
    r"\b(top|upper|bottom|lower|left|right|middle|center|centre|central|centred|centered)"
    r"(?:\s+(left|right|top|bottom|middle|center|centre|hand))?"
    r"(?:\s+(?:hand\s+)?(?:corner|side|part|edge|area|half|end|region|section|quadrant))?"
    r"(?:\s+(?:of|in)\s+the\s+" + BIN_WORDS + r")?\b"
)


def _take_ordinal(t: str) -> tuple[str, int | None, str | None]:
    m = _ORD_FROM_BEFORE.search(t)  # "from the left, the second banana"
    if m:
        direction, word = m.group(1), m.group(2)
        t = (t[:m.start()] + " " + t[m.end():]).strip()
        return _ordinal_result(t, word, direction)
    m = _ORD_RE.search(t)
    if not m:
        return t, None, None
    word = m.group(1)
    t = (t[:m.start()] + " " + t[m.end():]).strip()
    f = _FROM_RE.search(t)
    direction = None
    if f:
        direction = f.group(1)
        t = (t[:f.start()] + " " + t[f.end():]).strip()
    return _ordinal_result(t, word, direction)


def _ordinal_result(t: str, word: str, direction: str | None) -> tuple[str, int | None, str | None]:
    direction = {"upper": "top", "lower": "bottom"}.get(direction or "", direction)
    if word == "last":
        return t, 1, OPPOSITE[direction] if direction else "right"
    rank = ORDINALS.get(word) or int(re.sub(r"\D", "", word))
    return t, rank, direction or "left"


def _take_extreme(t: str) -> tuple[str, str | None]:
    for d, rx in _EXTREME_RE:
        m = rx.search(t)
        if m:
            return (t[:m.start()] + " " + t[m.end():]).strip(), d
    return t, None


def _take_region(t: str) -> tuple[str, str | None]:
    v = h = None
    mid = False
    spans = []
    for m in _REGION_RE.finditer(t):
        for w in (m.group(1), m.group(2)):
            if w is None or w == "hand":
                continue
            k = REGION_WORD[w]
            if k.startswith("v_"):
                v = k[2:]
            elif k.startswith("h_"):
                h = k[2:]
            else:
                mid = True
        spans.append((m.start(), m.end()))
    if not spans:
        return t, None
    for s, e in reversed(spans):
        t = t[:s] + " " + t[e:]
    t = " ".join(t.split())
    if v and h:
        return t, f"{v}_{h}"
    if v or h:
        return t, v or h
    return t, "middle" if mid else None


def _colour_of(word: str) -> str | None:
    if word in COLOUR_WORDS:
        return COLOUR_WORDS[word]
    for suf in COLOUR_SUFFIXES:
        if word.endswith(suf) and word[: -len(suf)] in COLOUR_WORDS:
            return COLOUR_WORDS[word[: -len(suf)]]
    return None


def _take_colour_size(words: list[str]) -> tuple[list[str], str | None, str | None, list[str]]:
    """Remove colour and size words. A colour word that ends the phrase and is a class name
    ("the orange", "a lime", "the orange orange") stays the noun; before a generic noun
    ("the orange one") it is a colour. Returns (words, colour, size, words with colour and
    size kept)."""
    terms = catalog_terms()
    last = len(words) - 1
    while last >= 0 and words[last] in DETERMINERS and words[last] not in GENERIC_NOUNS:
        last -= 1
    colour = size = None
    keep: list[str] = []
    full: list[str] = []
    for i, w in enumerate(words):
        c = _colour_of(w)
        head = i == last and w in terms
        if c is not None and not head:
            colour = colour or c
            full.append(w)
            continue
        if w in COLOUR_SHADES and i + 1 < len(words) and _colour_of(words[i + 1]):
            continue
        if w in SIZE_WORDS and not head:
            size = size or SIZE_WORDS[w]
            full.append(w)
            continue
        if w == "and" and colour is not None and i + 1 < len(words) and _colour_of(words[i + 1]):
            continue  # "red and white": the first colour counts
        keep.append(w)
        full.append(w)
    return keep, colour, size, full


@lru_cache(maxsize=1)
def protected_phrases() -> tuple[str, ...]:
    """Catalog descriptions and synonyms whose words would read as modifiers ("the cube with
    letters on it", "the thing you draw on a whiteboard with"), longest first; they are kept
    whole as noun phrases. Phrases with colour words are not protected ("red apple")."""
    from scenes.catalog import class_names, get_class

    out = set()
    for name in class_names():
        cls = get_class(name)
        for phrase in (*cls.synonyms, *cls.descriptions):
            t = _strip_article(normalise(phrase))
            words = t.split()
            if len(words) < 2 or any(_colour_of(w) for w in words):
                continue
            if set(words) & RISKY:
                out.add(t)
    return tuple(sorted(out, key=lambda x: (-len(x), x)))


def _strip_article(t: str) -> str:
    for a in ("the ", "a ", "an "):
        if t.startswith(a):
            return t[len(a):]
    return t


def _protect(t: str) -> tuple[str, dict[str, str]]:
    saved: dict[str, str] = {}
    for k, phrase in enumerate(protected_phrases()):
        if phrase in t:
            token = f"zzprot{k}zz"
            new = re.sub(r"\b" + re.escape(phrase) + r"\b", token, t)
            if new != t:
                saved[token] = phrase
                t = new
    return t, saved


def _restore(t: str | None, saved: dict[str, str]) -> str | None:
    if t is None:
        return None
    for token, phrase in saved.items():
        t = t.replace(token, phrase)
    return t


def _clean_noun(words: list[str]) -> str | None:
    while words and words[0] in DETERMINERS:
        words = words[1:]
    while words and words[-1] in DETERMINERS and words[-1] not in GENERIC_NOUNS:
        words = words[:-1]
    if not words or all(w in GENERIC_NOUNS or w in DETERMINERS for w in words):
        return None
    if len(words) > 1 and words[-1] in ("ones", "one"):
        words = words[:-1]
    return " ".join(words) or None


def _parse_phrase(t: str, depth: int) -> Referent:
    """Parse one normalised noun phrase (with at most ``depth`` nested relations)."""
    t, saved = _protect(t)
    notes: list[str] = []
    rel = anchor = None
    if depth > 0:
        t, rel, anchor_text = _split_relation(t)
        if rel is not None and anchor_text:
            anchor = _parse_phrase(_restore(anchor_text, saved) or "", depth - 1)
    had_from = bool(_FROM_RE.search(t))
    t, ordinal, ordinal_from = _take_ordinal(t)
    if ordinal is not None and not had_from:
        notes.append(f"ordinal without a direction: counted from the {ordinal_from}")
    t, extreme = _take_extreme(t)
    t, region = _take_region(t)
    words, colour, size, full = _take_colour_size(t.split())
    noun = _restore(_clean_noun(words), saved)
    noun_full = _restore(_clean_noun(full), saved) if noun else None
    lex = lexical_classes(noun) if noun else ()
    if not lex and noun_full and noun_full != noun:
        lex = tuple((c, s * 0.95) for c, s in lexical_classes(noun_full))
    return Referent(text=_restore(t, saved) or "", noun=noun,
                    noun_full=noun_full if noun_full != noun else None, lexical=lex,
                    colour=colour, size=size, region=region, extreme=extreme, ordinal=ordinal,
                    ordinal_from=ordinal_from, relation=rel, anchor=anchor, notes=tuple(notes))


def _strip_wrappers(t: str) -> str:
    prev = None
    while prev != t:
        prev = t
        t = LEAD.sub("", t).strip()
        t = TRAIL.sub("", t).strip()
    return t


def parse_instruction(text: str, max_chars: int = MAX_CHARS) -> Referent:
    """Parse a grasp instruction into its :class:`Referent`. Never raises: an instruction
    that cannot be acted on comes back with ``problem`` set."""
    if not isinstance(text, str):
        return Referent(text="", problem=f"the instruction is not text ({type(text).__name__})")
    raw = text.strip()
    if not raw:
        return Referent(text="", problem="the instruction is empty")
    if len(raw) > max_chars:
        return Referent(text=raw[:60] + "...", problem=(
            f"the instruction has {len(raw)} characters (at most {max_chars}): "
            "describe one object in a few words"))
    t = normalise(raw)
    if INJECTION.search(t) or INJECTION.search(raw.lower()):
        return Referent(text=t, problem=(
            "the instruction looks like a prompt injection, not a description of an object; "
            "nothing will be grasped"))
    letters = [c for c in raw if c.isalpha()]
    if letters and sum(1 for c in letters if not c.isascii()) > 0.3 * len(letters):
        return Referent(text=t, problem="the instruction is not in English: describe the object "
                                        "in English")
    if not letters:
        return Referent(text=t, problem="the instruction has no words")
    if EVERYTHING.search(t):
        return Referent(text=t, problem="the instruction asks for several objects; one object "
                                        "is grasped at a time: name one")
    words = t.split()
    terms = catalog_terms()
    foreign = [w for w in words if w in FOREIGN and w not in terms]
    body = _strip_wrappers(t)
    ref = _parse_phrase(body, depth=2)
    notes = list(ref.notes)
    if len(foreign) >= max(2, len(words) // 2):
        if ref.lexical:
            notes.append(f"looks non-English ({' '.join(foreign)}): grounded on the known "
                         "words only")
            ref = _replace(ref, noun=" ".join(w for w in (ref.noun or "").split()
                                              if w not in FOREIGN) or ref.noun)
        else:
            return Referent(text=t, problem="the instruction does not look like English: "
                                            "describe the object in English")
    if ref.noun is None and not ref.has_constraints:
        return _replace(ref, problem="the instruction names no object (no noun, colour, "
                                     "position or relation)")
    return _replace(ref, notes=tuple(notes))


def _replace(ref: Referent, **kw: Any) -> Referent:
    from dataclasses import replace

    return replace(ref, **kw)
