"""The instruction generator's phrasebook: how its stand-in annotators word regions,
extremes, relations and ordinals, the verbs and politeness around a noun phrase, and the
words that never make a noun.

Tables only; the generator (:mod:`scenes.instructions`) composes them, and the geometry
deciding what a phrase may claim is :mod:`scenes.referents`."""

from __future__ import annotations

GENERIC_NOUNS = frozenset({
    "thing", "things", "one", "ones", "object", "objects", "item", "items", "something",
    "it", "stuff", "piece",
})
"""Words that stand for an object without naming its class: the parser reads them as no
noun (:mod:`pipeline.reasoning.parse`), the generator writes some of them."""

WRITTEN_GENERIC_NOUNS = ("thing", "one", "object")
"""The generic nouns the generator's annotators use ("the red thing")."""

REGION_PHRASES: dict[str, tuple[str, ...]] = {
    "top_left": ("in the top left corner", "in the top-left corner", "in the upper left corner",
                 "at the top left"),
    "top": ("at the top", "near the top", "at the top of the bin", "in the upper part of the bin"),
    "top_right": ("in the top right corner", "in the top-right corner",
                  "in the upper right corner", "at the top right"),
    "left": ("on the left", "on the left side", "on the left side of the bin", "over on the left"),
    "middle": ("in the middle", "in the center", "in the centre", "in the middle of the bin",
               "in the center of the bin"),
    "right": ("on the right", "on the right side", "on the right side of the bin",
              "over on the right"),
    "bottom_left": ("in the bottom left corner", "in the bottom-left corner",
                    "in the lower left corner", "at the bottom left"),
    "bottom": ("at the bottom", "near the bottom", "at the bottom of the bin",
               "in the lower part of the bin"),
    "bottom_right": ("in the bottom right corner", "in the bottom-right corner",
                     "in the lower right corner", "at the bottom right"),
}

REGION_ADJECTIVES: dict[str, tuple[str, ...]] = {
    "top_left": ("top-left", "top left", "upper left"), "top": ("top", "upper"),
    "top_right": ("top-right", "top right", "upper right"), "left": ("left",),
    "middle": ("middle", "central"), "right": ("right",),
    "bottom_left": ("bottom-left", "bottom left", "lower left"), "bottom": ("bottom", "lower"),
    "bottom_right": ("bottom-right", "bottom right", "lower right"),
}

EXTREME_ADJECTIVES: dict[str, tuple[str, ...]] = {
    "left": ("leftmost", "left-most"), "right": ("rightmost", "right-most"),
    "top": ("topmost", "uppermost"), "bottom": ("bottommost", "lowest"),
}

EXTREME_PHRASES: dict[str, tuple[str, ...]] = {
    "left": ("furthest to the left", "on the far left", "farthest left"),
    "right": ("furthest to the right", "on the far right", "farthest right"),
    "top": ("closest to the top", "furthest up", "at the very top"),
    "bottom": ("closest to the bottom", "furthest down", "at the very bottom"),
}

RELATION_PHRASES: dict[str, tuple[str, ...]] = {
    "left_of": ("left of", "to the left of", "on the left of", "just left of"),
    "right_of": ("right of", "to the right of", "on the right of", "just right of"),
    "above": ("above", "just above", "a bit above"),
    "below": ("below", "just below", "a bit below"),
    "next_to": ("next to", "beside", "near", "by", "close to"),
    "under": ("under", "underneath", "beneath", "covered by", "buried under", "that's under",
              "stuck under"),
    "on_top_of": ("on top of", "lying on", "sitting on", "resting on", "that's on top of"),
}

ORDINAL_WORDS = ("first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth",
                  "ninth", "tenth")

# (template, is a question)
WRAPPERS: tuple[tuple[str, bool], ...] = (
    ("{np}", False), ("{np}", False), ("{np}", False), ("pick up {np}", False),
    ("pick {np}", False), ("grasp {np}", False), ("grab {np}", False), ("take {np}", False),
    ("get {np}", False), ("please pick up {np}", False), ("pick up {np}, please", False),
    ("I want {np}", False), ("I need {np}", False), ("I'd like {np}", False),
    ("give me {np}", False), ("hand me {np}", False), ("bring me {np}", False),
    ("I want you to grasp {np}", False), ("can you get me {np}", True),
    ("could you grab {np}", True), ("can you pick up {np}", True),
    ("could you hand me {np}", True),
)

BASIC_COLOURS = frozenset({
    "red", "green", "blue", "yellow", "orange", "purple", "pink", "brown", "black", "white",
    "grey", "gray", "silver", "gold", "beige", "cyan", "violet", "turquoise",
})

STOPWORDS = frozenset({
    "the", "a", "an", "you", "your", "with", "on", "it", "its", "that", "of", "for", "in",
    "to", "from", "and", "is", "thing", "things", "one", "object",
})
