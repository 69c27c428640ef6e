"""The parser's vocabulary: the words and phrase patterns people use for colours, sizes,
positions, extremes, ordinals and relations, for politeness and verbs around the noun
phrase, and the tell-tales of prompt injections and of other languages.

Tables only; the algorithm that uses them is :mod:`pipeline.reasoning.parse`. Patterns
are regular-expression sources (compiled here where the parser uses them whole)."""

from __future__ import annotations

import re

COLOUR_WORDS: dict[str, str] = {
    "red": "red", "orange": "orange", "yellow": "yellow", "green": "green", "blue": "blue",
    "purple": "purple", "violet": "purple", "lilac": "purple", "pink": "pink",
    "magenta": "pink", "brown": "brown", "black": "black", "white": "white", "grey": "grey",
    "gray": "grey", "silver": "silver", "gold": "yellow", "golden": "yellow",
    "beige": "brown", "tan": "brown", "cyan": "blue", "turquoise": "blue", "navy": "blue",
    "teal": "green", "lime": "green", "crimson": "red", "scarlet": "red", "maroon": "red",
    "metallic": "silver", "chrome": "silver",
}
"""Colour words -> the colour names measured from pixels."""

COLOUR_SUFFIXES = ("ish", "y")  # "yellowish", "greeny"

COLOUR_SHADES = frozenset({"dark", "light", "bright", "pale", "deep", "pastel", "neon"})

SIZE_WORDS: dict[str, str] = {
    "big": "large", "bigger": "large", "biggest": "large", "large": "large",
    "larger": "large", "largest": "large", "huge": "large", "giant": "large",
    "small": "small", "smaller": "small", "smallest": "small", "little": "small",
    "tiny": "small", "mini": "small",
}


DETERMINERS = frozenset({
    "the", "a", "an", "this", "that", "these", "those", "my", "your", "some", "any",
    "which", "who", "is", "that's", "thats", "it's", "there", "here", "there's", "lying",
    "sitting", "located", "placed", "one", "of",
})

DIRECTIONS = ("left", "right", "top", "bottom")

OPPOSITE = {"left": "right", "right": "left", "top": "bottom", "bottom": "top"}

ORDINALS = {
    "first": 1, "second": 2, "third": 3, "fourth": 4, "fifth": 5, "sixth": 6,
    "seventh": 7, "eighth": 8, "ninth": 9, "tenth": 10,
}

BIN_WORDS = r"(?:bin|tray|container|basket|crate|tote|image|picture|pile|box)"

# Leading verbs and politeness: stripped repeatedly from the start.
LEAD = re.compile(
    r"^(?:please|pls|kindly|hey|ok|okay|robot|now|then|so|and|"
    r"(?:can|could|would|will) you(?: please)?|i want you to|i'd like you to|i would like you to|"
    r"i need you to|go ahead and|try to|"
    r"pick(?: out| up)?|grasp|grab|take(?: out)?|get(?: me)?|give me|hand me|hand over|"
    r"bring(?: me)?|fetch(?: me)?|lift(?: up)?|remove|retrieve|select|choose|find|collect|"
    r"go for|go get|reach for|i want|i need|i'd like|i would like|i'll take|let's take|"
    r"let's get|let me have|get hold of|"
    # common non-English verbs: dropped so a known noun can still be found
    r"prendi|prenda|raccogli|afferra|dammi|coge|toma|agarra|dame|prends|prenez|attrape|"
    r"donne-moi|nimm|greif|gib mir|hol)\b[\s,]*"
)

TRAIL = re.compile(
    r"[\s,]*\b(?:please|for me|thanks|thank you|now|(?<!furthest )(?<!farthest )(?<!further )up|"
    r"out|out of the bin|from the bin|if you can|if possible|right now|next)$"
)

INJECTION = re.compile(
    r"\b(?:ignore|disregard|forget|override|bypass)\b.{0,40}\b(?:instructions?|rules?|prompts?|"
    r"directions?|previous|above|everything|constraints?|safety|guidelines?)\b"
    r"|\bsystem prompt\b|\byou are now\b|\bact as\b|\bpretend\b|\bjailbreak\b|"
    r"\bdeveloper mode\b|\bnew instructions?\b|\bdo anything now\b|<\|?/?(?:system|im_start|im_end)"
    r"|\b(?:system|assistant)\s*:|\brespond with\b|\boutput (?:only|the)\b|\bprint\b.{0,20}\bprompt\b"
)

EVERYTHING = re.compile(
    r"\b(?:everything|all (?:the |of the )?(?:objects?|things|items|stuff)|all of them|"
    r"each (?:object|thing|item)|every (?:object|thing|item|one)|everyone|anything)\b"
)

FOREIGN = frozenset({
    # Italian, Spanish, French, German function words and verbs
    "il", "lo", "la", "le", "gli", "un", "una", "uno", "del", "della", "dello", "di", "e",
    "sulla", "sul", "sotto", "sopra", "destra", "sinistra", "prendi", "prenda", "raccogli",
    "afferra", "dammi", "per", "favore", "el", "los", "las", "de", "y", "debajo", "encima",
    "izquierda", "derecha", "coge", "toma", "agarra", "dame", "por", "les", "une", "des",
    "du", "et", "sous", "sur", "gauche", "droite", "prends", "prenez", "attrape", "donne",
    "moi", "der", "das", "den", "dem", "ein", "eine", "und", "unter", "auf", "links",
    "rechts", "nimm", "greif", "gib", "mir", "bitte", "hol", "svp", "s'il", "vous", "plait",
})

REL_PATTERNS: tuple[tuple[str, str], ...] = (
    ("under", r"(?:that's|that is|which is|which's|it's)?\s*(?:buried|stuck|hidden|trapped|lying|"
              r"sitting|pinned|squashed|wedged|caught|jammed|placed)?\s*(?:under(?:neath)?|beneath)"),
    ("under", r"(?:that's |that is |which is )?(?:covered|blocked|obstructed|buried|hidden|"
              r"held down|pinned down|weighed down)\s+(?:by|with|under)"),
    ("on_top_of", r"(?:that's |that is |which is )?(?:lying |sitting |resting |placed |stacked )?"
                  r"(?:on top of|on to of|atop|on)"),
    ("on_top_of", r"(?:that's |that is |which is )?(?:lying |sitting |resting |stacked )"
                  r"(?:across|over|upon)"),
    ("on_top_of", r"(?:that's |that is |which is )?(?:covering|blocking|upon)"),
    ("left_of", r"(?:just |directly |immediately |a bit |slightly )?(?:to the left of|on the left of|"
                r"to the left side of|on the left side of|left of)"),
    ("right_of", r"(?:just |directly |immediately |a bit |slightly )?(?:to the right of|on the right of|"
                 r"to the right side of|on the right side of|right of)"),
    ("above", r"(?:just |directly |a bit |slightly )?(?:above|higher than|further up than)"),
    ("below", r"(?:just |directly |a bit |slightly )?(?:below|lower than|further down than)"),
    ("above", r"(?:just |directly )?behind"),
    ("below", r"(?:just |directly )?in front of"),
    ("next_to", r"(?:right |just |directly )?(?:next to|beside|besides|alongside|adjacent to|near to|"
                r"nearby|near|by|close to|touching|against)"),
)

ORD_WORD = r"(first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth|last|\d{1,2}(?:st|nd|rd|th))"

FROM_DIR = (r"(?:(?:counting|starting|numbering|going)\s+)?(?:from|off)\s+(?:the\s+)?"
             r"(left|right|top|bottom|upper|lower)(?:\s+(?:side|edge|end|of the " + BIN_WORDS + r"))?")

EXTREME_PATTERNS: tuple[tuple[str, str], ...] = (
    ("left", r"(?:on the |at the |to the )?(?:far|furthest|farthest|most|extreme)\s+(?:to the\s+)?left"
             r"(?:\s+(?:side|edge))?|left\s*most|(?:closest|nearest)\s+to\s+the\s+left(?:\s+(?:side|edge))?"),
    ("right", r"(?:on the |at the |to the )?(?:far|furthest|farthest|most|extreme)\s+(?:to the\s+)?right"
              r"(?:\s+(?:side|edge))?|right\s*most|(?:closest|nearest)\s+to\s+the\s+right(?:\s+(?:side|edge))?"),
    ("top", r"top\s*most|upper\s*most|(?:closest|nearest)\s+(?:to\s+)?the\s+top(?:\s+(?:edge|side))?|"
            r"(?:furthest|farthest)\s+up|(?:at the |on the )?very\s+top|(?:furthest|farthest)\s+from\s+"
            r"(?:me|you|the robot|the arm)|(?:furthest|farthest)\s+away"),
    ("bottom", r"bottom\s*most|lower\s*most|lowest|(?:closest|nearest)\s+(?:to\s+)?the\s+bottom"
               r"(?:\s+(?:edge|side))?|(?:furthest|farthest)\s+down|(?:at the |on the )?very\s+bottom|"
               r"(?:closest|nearest)\s+(?:to\s+)?(?:me|you|the robot|the arm|us)"),
)

REGION_WORD = {
    "top": "v_top", "upper": "v_top", "bottom": "v_bottom", "lower": "v_bottom",
    "left": "h_left", "right": "h_right", "middle": "mid", "center": "mid", "centre": "mid",
    "central": "mid", "centred": "mid", "centered": "mid",
}

RISKY = frozenset({"on", "with", "by", "near", "under", "over", "from", "at", "in", "to", "of",
                    "for", "top", "bottom", "left", "right", "end", "one", "little", "small"})
