"""Household items: mug, cup, bowl, spoon, marker, pen, glue stick, eraser, book, sponge,
spray bottle, toothbrush, remote control, water bottle, stapler."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from scenes.catalog import Colour, ObjectClass, Part, register
from scenes.objects.shapes import (
    band,
    box,
    cylinder,
    hull,
    lathe,
    mix,
    moved,
    rotated,
    rounded_box,
    scaled,
    shell,
    tube,
    variants,
)

STEEL = (195, 195, 200)
BLACK = (30, 30, 30)
WHITE = (240, 240, 240)
GREY = (128, 128, 128)
RGB = tuple[int, int, int]


def _along_x(parts: list[Part]) -> list[Part]:
    """Turn parts drawn along +z to lie along +x."""
    return [Part(rotated(p.mesh, np.pi / 2, (0, 1, 0)), p.rgb, p.collide) for p in parts]


def _contrast(colour: Colour, light: RGB = WHITE, dark: RGB = BLACK) -> RGB:
    """A detail colour that stands out against ``colour``."""
    r, g, b = colour.rgb
    return dark if 0.3 * r + 0.59 * g + 0.11 * b > 150 else light


# ----------------------------------------------------------------------------- mug


def _mug(size: float, colour: Colour) -> Sequence[Part]:
    """A hollow coffee mug standing on +z, 1 wide without handle [m, rescaled], handle +x."""
    c = colour.rgb
    wall = shell([(0.47, 0.0), (0.47, 1.0)], 0.06, segments=14)
    handle_line = np.array(
        [
            (0.44, 0, 0.84),
            (0.66, 0, 0.86),
            (0.84, 0, 0.72),
            (0.86, 0, 0.5),
            (0.8, 0, 0.3),
            (0.62, 0, 0.18),
            (0.44, 0, 0.2),
        ]
    )
    parts = [Part(w, c) for w in wall]
    parts.append(Part(cylinder(0.455, 0.07, at=(0, 0, 0.035), sections=24), c))
    parts.append(
        Part(
            cylinder(0.43, 0.003, at=(0, 0, 0.0715), sections=24), mix(c, BLACK, 0.2), collide=False
        )
    )
    parts += [Part(p, c) for p in tube(handle_line, 0.065, sections=10)]
    parts.append(
        Part(
            band(0.5, 0.35, 0.65, 2.4, 3.9, 0.004, steps=6),
            _contrast(colour, (200, 40, 40), (40, 80, 200)),
            collide=False,
        )
    )
    return parts


register(
    ObjectClass(
        name="mug",
        synonyms=("coffee mug", "tea mug", "coffee cup", "mug with handle", "ceramic mug"),
        descriptions=("the thing you drink coffee from", "the cup with a handle"),
        size_range=(0.09, 0.105),
        mass_range=(0.25, 0.35),
        friction=0.6,
        colours=variants("white", "red", "blue", "black", "yellow"),
        builder=_mug,
    )
)


# ----------------------------------------------------------------------------- cup


def _cup(size: float, colour: Colour) -> Sequence[Part]:
    """A tapered plastic tumbler standing on +z, 1 tall [m, rescaled], hollow."""
    c = colour.rgb
    prof = [(0.24, 0.0), (0.34, 1.0)]
    parts = [Part(w, c) for w in shell(prof, 0.03, segments=14)]
    parts.append(Part(cylinder(0.245, 0.05, at=(0, 0, 0.025), sections=24), c))
    liner = mix(c, (255, 255, 255), 0.55) if colour.name != "white" else (210, 210, 215)
    parts += [
        Part(w, liner, collide=False)
        for w in shell([(0.222, 0.05), (0.322, 0.985)], 0.004, segments=14, steps=1)
    ]
    rim = np.column_stack(
        [
            0.345 * np.cos(t := np.linspace(0, 2 * np.pi, 20, endpoint=False)),
            0.345 * np.sin(t),
            np.full(20, 0.995),
        ]
    )
    parts += [Part(p, liner, collide=False) for p in tube(rim, 0.018, sections=6, closed=True)]
    for z in (0.2, 0.3, 0.4):
        r = 0.24 + 0.1 * z + 0.0155
        parts.append(
            Part(
                band(r, z, z + 0.015, 0, 2 * np.pi, 0.004, steps=16),
                mix(c, BLACK, 0.15),
                collide=False,
            )
        )
    return parts


register(
    ObjectClass(
        name="cup",
        synonyms=("plastic cup", "tumbler", "party cup", "drinking cup", "beaker"),
        descriptions=("the thing you drink from", "the cup without a handle"),
        size_range=(0.08, 0.1),
        mass_range=(0.01, 0.05),
        friction=0.6,
        colours=variants("red", "white", "blue", "green", "yellow"),
        builder=_cup,
    )
)


# ----------------------------------------------------------------------------- bowl


def _bowl(size: float, colour: Colour) -> Sequence[Part]:
    """A round bowl standing on +z, about 1 wide [m, rescaled], hollow."""
    c = colour.rgb
    prof = [(0.2, 0.035), (0.35, 0.085), (0.46, 0.19), (0.52, 0.36)]
    parts = [Part(w, c) for w in shell(prof, 0.04, segments=10, steps=2)]
    parts.append(Part(cylinder(0.215, 0.055, at=(0, 0, 0.0275), sections=24), c))
    inner = mix(c, (255, 255, 255), 0.35) if colour.name != "white" else (215, 215, 220)
    parts.append(Part(cylinder(0.2, 0.003, at=(0, 0, 0.0565), sections=24), inner, collide=False))
    return parts


register(
    ObjectClass(
        name="bowl",
        synonyms=("cereal bowl", "soup bowl", "dish", "salad bowl", "small bowl"),
        descriptions=("the round dish for soup or cereal", "the thing you eat cereal from"),
        size_range=(0.12, 0.18),
        mass_range=(0.15, 0.4),
        friction=0.6,
        colours=variants("white", "blue", "red", "green"),
        builder=_bowl,
    )
)


# ----------------------------------------------------------------------------- spoon

_SPOON_BOWL = [
    (0, 0.0),
    (0.1, 0.008),
    (0.17, 0.03),
    (0.2, 0.06),
    (0.18, 0.066),
    (0.1, 0.045),
    (0, 0.04),
]


def _spoon(size: float, colour: Colour) -> Sequence[Part]:
    """A spoon lying on its back, bowl at +x, 1 long [m, rescaled]."""
    c = colour.rgb
    bowl = moved(scaled(lathe(_SPOON_BOWL, sections=20), (1.0, 0.62, 1.0)), (0.8, 0, 0))
    neck = hull(
        box(0.02, 0.04, 0.02, at=(0.62, 0, 0.05)), box(0.02, 0.06, 0.022, at=(0.32, 0, 0.045))
    )
    grip = hull(
        box(0.02, 0.06, 0.022, at=(0.32, 0, 0.045)),
        moved(scaled(cylinder(1.0, 0.022, sections=16), (0.06, 0.05, 1.0)), (0.06, 0, 0.03)),
    )
    return [Part(bowl, c), Part(neck, c), Part(grip, c)]


register(
    ObjectClass(
        name="spoon",
        synonyms=("teaspoon", "tablespoon", "soup spoon", "cutlery", "silverware"),
        descriptions=("the utensil for eating soup", "the utensil with a small bowl on a handle"),
        size_range=(0.13, 0.2),
        mass_range=(0.01, 0.06),
        friction=0.4,
        colours=variants("silver", "white", "black", "green"),
        builder=_spoon,
    )
)


# ----------------------------------------------------------------------------- marker


def _marker(size: float, colour: Colour) -> Sequence[Part]:
    """A felt-tip marker lying along +x (cap at +x), 1 long [m, rescaled]."""
    c = colour.rgb
    r = 0.068
    parts = [
        Part(cylinder(r, 0.62, at=(0, 0, 0.33), sections=18), WHITE),
        Part(cylinder(r * 0.9, 0.03, at=(0, 0, 0.005), sections=18), c),
        Part(
            lathe(
                [(0, 0.62), (r + 0.004, 0.62), (r + 0.004, 0.95), (0.055, 0.99), (0, 1.0)],
                sections=18,
            ),
            c,
        ),
        Part(box(0.03, 0.02, 0.26, at=(0, r + 0.012, 0.8)), c),
        Part(cylinder(r + 0.002, 0.24, at=(0, 0, 0.32), sections=18), c, collide=False),
    ]
    return _along_x(parts)


register(
    ObjectClass(
        name="marker",
        synonyms=(
            "felt pen",
            "felt-tip pen",
            "sharpie",
            "marker pen",
            "highlighter",
            "whiteboard marker",
        ),
        descriptions=("the thick pen with a cap", "the thing you draw on a whiteboard with"),
        size_range=(0.12, 0.15),
        mass_range=(0.01, 0.02),
        friction=0.5,
        colours=variants("black", "red", "blue", "green"),
        builder=_marker,
    )
)


# ----------------------------------------------------------------------------- pen

_PEN = [
    (0, 0.0),
    (0.008, 0.01),
    (0.03, 0.12),
    (0.034, 0.13),
    (0.034, 0.92),
    (0.028, 0.93),
    (0, 0.93),
]


def _pen(size: float, colour: Colour) -> Sequence[Part]:
    """A click ballpoint pen lying along +x (button at +x), 1 long [m, rescaled]."""
    c = colour.rgb
    parts = [
        Part(lathe(_PEN, sections=14), c),
        Part(
            lathe([(0, 0.0), (0.008, 0.01), (0.03, 0.12), (0.031, 0.13), (0, 0.13)], sections=14),
            STEEL,
            collide=False,
        ),
        Part(
            cylinder(0.037, 0.16, at=(0, 0, 0.22), sections=14), mix(c, BLACK, 0.5), collide=False
        ),
        Part(cylinder(0.02, 0.08, at=(0, 0, 0.96), sections=12), STEEL),
        Part(box(0.022, 0.012, 0.28, at=(0, 0.043, 0.76)), STEEL, collide=False),
    ]
    return _along_x(parts)


register(
    ObjectClass(
        name="pen",
        synonyms=("ballpoint", "ballpoint pen", "biro", "ink pen", "click pen"),
        descriptions=("the thin thing you write with", "the writing tool with a clip"),
        size_range=(0.13, 0.15),
        mass_range=(0.005, 0.015),
        friction=0.5,
        colours=variants("blue", "black", "red", "green"),
        builder=_pen,
    )
)


# ----------------------------------------------------------------------------- glue stick


def _glue_stick(size: float, colour: Colour) -> Sequence[Part]:
    """A glue stick standing on +z, 1 tall [m, rescaled]: white tube, coloured cap and base."""
    c = colour.rgb
    return [
        Part(cylinder(0.13, 0.05, at=(0, 0, 0.025), sections=20), c),
        Part(cylinder(0.14, 0.67, at=(0, 0, 0.385), sections=20), WHITE),
        Part(
            lathe([(0, 0.72), (0.148, 0.72), (0.148, 0.97), (0.13, 1.0), (0, 1.0)], sections=20), c
        ),
        Part(cylinder(0.1425, 0.32, at=(0, 0, 0.4), sections=20), c, collide=False),
        Part(band(0.1425, 0.45, 0.52, -1.0, 1.0, 0.003, steps=6), WHITE, collide=False),
    ]


register(
    ObjectClass(
        name="glue stick",
        synonyms=("glue", "gluestick", "glue stick tube", "pritt stick", "stick glue"),
        descriptions=("the stick of glue with a cap", "the thing you glue paper with"),
        size_range=(0.08, 0.11),
        mass_range=(0.015, 0.045),
        friction=0.5,
        colours=variants("purple", "red", "yellow", "blue"),
        builder=_glue_stick,
    )
)


# ----------------------------------------------------------------------------- eraser


def _eraser(size: float, colour: Colour) -> Sequence[Part]:
    """A block eraser lying flat along x, 1 long [m, rescaled], with a paper sleeve."""
    sleeve = WHITE if colour.name == "blue" else (40, 80, 190)
    return [
        Part(rounded_box(1.0, 0.45, 0.22, 0.05, subdivisions=1), colour.rgb),
        Part(box(0.6, 0.455, 0.225, at=(0.15, 0, 0)), sleeve, collide=False),
        Part(box(0.6, 0.46, 0.04, at=(0.15, 0, 0)), _contrast(Colour("", sleeve)), collide=False),
    ]


register(
    ObjectClass(
        name="eraser",
        synonyms=("rubber", "pencil eraser", "rubber eraser", "eraser block"),
        descriptions=(
            "the block you rub out pencil with",
            "the small rubber block with a paper sleeve",
        ),
        size_range=(0.04, 0.065),
        mass_range=(0.01, 0.03),
        friction=0.8,
        colours=variants("white", "pink", "blue", "green"),
        builder=_eraser,
    )
)


# ----------------------------------------------------------------------------- book


BOOK_WIDTH = 0.62
"""Cover width / height of the book: a pocket book (A7 is 74 x 105 mm), so that lying flat
it fits the 2F-85's 85 mm stroke across its width."""


def _book(size: float, colour: Colour) -> Sequence[Part]:
    """A hardcover book lying flat, 1 tall along y [m, rescaled]: covers, spine, white pages."""
    c = colour.rgb
    w = BOOK_WIDTH
    label = BLACK if colour.name == "yellow" else (245, 235, 200)
    parts = [
        Part(box(w, 1.0, 0.02, at=(0, 0, 0.07)), c),
        Part(box(w, 1.0, 0.02, at=(0, 0, -0.07)), c),
        Part(box(0.025, 1.0, 0.16, at=(-w / 2 + 0.0125, 0, 0)), mix(c, BLACK, 0.15)),
        Part(box(w - 0.03, 0.97, 0.12, at=(0.0, 0, 0)), (245, 242, 230)),
        Part(box(0.6 * w, 0.14, 0.004, at=(0.03, 0.24, 0.081)), label, collide=False),
        Part(box(0.4 * w, 0.03, 0.004, at=(0.03, 0.06, 0.081)), label, collide=False),
        Part(box(0.004, 0.3, 0.05, at=(-w / 2 - 0.001, 0.15, 0)), label, collide=False),
        Part(box(0.28 * w, 0.1, 0.004, at=(0.25 * w, -0.38, -0.081)), WHITE, collide=False),
    ]
    for y in np.linspace(-0.4, 0.4, 5):
        parts.append(
            Part(box(0.004, 0.15, 0.104, at=(w / 2 - 0.0145, y, 0)), (225, 222, 210), collide=False)
        )
    return parts


register(
    ObjectClass(
        name="book",
        synonyms=("hardcover", "novel", "pocket book", "notebook", "hardback book"),
        descriptions=("the thing you read", "the rectangular thing with pages"),
        size_range=(0.10, 0.12),
        mass_range=(0.1, 0.25),
        friction=0.6,
        colours=variants("red", "blue", "green", "black", "yellow"),
        builder=_book,
    )
)


# ----------------------------------------------------------------------------- sponge

_PORES = (
    (-0.35, -0.2),
    (-0.1, 0.15),
    (0.2, -0.1),
    (0.38, 0.18),
    (0.05, -0.22),
    (-0.3, 0.12),
    (0.3, -0.25),
    (-0.15, -0.05),
)


def _sponge(size: float, colour: Colour) -> Sequence[Part]:
    """A kitchen sponge lying flat, 1 long [m, rescaled]: foam with a green scrub layer on top."""
    foam = colour.rgb
    parts = [
        Part(rounded_box(1.0, 0.64, 0.3, 0.06), foam),
        Part(rounded_box(0.93, 0.57, 0.09, 0.02, at=(0, 0, 0.185)), (30, 120, 50)),
    ]
    pore = mix(foam, BLACK, 0.25)
    for x, y in _PORES:
        parts.append(
            Part(cylinder(0.025, 0.006, at=(x, y, -0.151), sections=8), pore, collide=False)
        )
        parts.append(
            Part(
                cylinder(0.02, 0.006, at=(x, 0.321, y * 0.4), axis="y", sections=8),
                pore,
                collide=False,
            )
        )
        parts.append(
            Part(
                cylinder(0.02, 0.006, at=(-x, -0.321, y * 0.4), axis="y", sections=8),
                pore,
                collide=False,
            )
        )
    return parts


register(
    ObjectClass(
        name="sponge",
        synonyms=("kitchen sponge", "scrub sponge", "dish sponge", "scrubber", "scouring pad"),
        descriptions=("the thing you wash dishes with", "the soft block with a scrubby side"),
        size_range=(0.09, 0.13),
        mass_range=(0.01, 0.03),
        friction=0.9,
        colours=variants(("yellow", (245, 215, 60)), "pink", "blue", "orange"),
        builder=_sponge,
    )
)


# ----------------------------------------------------------------------------- spray bottle

_SPRAY = [
    (0, 0.0),
    (0.18, 0.0),
    (0.2, 0.03),
    (0.2, 0.52),
    (0.17, 0.6),
    (0.1, 0.65),
    (0.075, 0.67),
    (0, 0.67),
]
_SPRAY_BODY_SCALE = (0.75, 0.5)
"""Body cross-section scale (x, y) of the lathe: an oval 0.3 x 0.2 of the 0.875 tall model,
62-75 x 41-50 mm at 18-22 cm (a 300 ml plant mister), so that lying flat its body fits the
2F-85's 85 mm stroke (a 0.4-wide body, 82-101 mm, could only be taken by the head)."""


def _spray_bottle(size: float, colour: Colour) -> Sequence[Part]:
    """A trigger spray bottle standing on +z, 1 tall [m, rescaled], nozzle toward +x."""
    c = colour.rgb
    head = (40, 110, 200) if colour.name == "white" else WHITE
    sx, sy = _SPRAY_BODY_SCALE
    parts = [
        Part(scaled(lathe(_SPRAY, sections=24), (sx, sy, 1)), c),
        Part(cylinder(0.085, 0.07, at=(0, 0, 0.695), sections=16), head),
        Part(
            hull(
                box(0.3, 0.13, 0.08, at=(0.04, 0, 0.77)), box(0.14, 0.11, 0.03, at=(0.0, 0, 0.86))
            ),
            head,
        ),
        Part(cylinder(0.04, 0.12, at=(0.24, 0, 0.79), axis="x", sections=12), head),
        Part(box(0.03, 0.07, 0.07, at=(0.315, 0, 0.79)), BLACK),
        Part(
            hull(
                box(0.05, 0.07, 0.03, at=(0.15, 0, 0.72)), box(0.04, 0.06, 0.03, at=(0.22, 0, 0.57))
            ),
            head,
        ),
    ]
    for a in (np.pi / 2, -np.pi / 2):
        parts.append(
            Part(
                scaled(band(0.2005, 0.12, 0.4, a - 0.8, a + 0.8, 0.004, steps=8), (sx, sy, 1)),
                WHITE if colour.name != "white" else (40, 110, 200),
                collide=False,
            )
        )
        parts.append(
            Part(
                scaled(band(0.2045, 0.25, 0.3, a - 0.6, a + 0.6, 0.003, steps=8), (sx, sy, 1)),
                mix(c, BLACK, 0.3),
                collide=False,
            )
        )
    return parts


register(
    ObjectClass(
        name="spray bottle",
        synonyms=("spray", "cleaner", "cleaning spray", "trigger bottle", "mister", "plant mister"),
        descriptions=("the bottle with a trigger nozzle", "the cleaning spray"),
        size_range=(0.18, 0.22),
        mass_range=(0.1, 0.5),
        friction=0.6,
        colours=variants("white", "blue", "green", "pink"),
        builder=_spray_bottle,
    )
)


# ----------------------------------------------------------------------------- toothbrush


def _toothbrush(size: float, colour: Colour) -> Sequence[Part]:
    """A toothbrush lying on its back, head at +x with bristles up, 1 long [m, rescaled]."""
    c = colour.rgb
    grip = (235, 235, 235) if colour.name != "white" else (40, 110, 200)
    parts = [
        Part(
            hull(
                rounded_box(0.04, 0.085, 0.055, 0.02, at=(0.02, 0, 0)),
                rounded_box(0.04, 0.05, 0.04, 0.015, at=(0.68, 0, 0)),
            ),
            c,
        ),
        Part(
            hull(
                rounded_box(0.04, 0.05, 0.04, 0.015, at=(0.68, 0, 0)),
                rounded_box(0.04, 0.03, 0.028, 0.01, at=(0.8, 0, 0.005)),
            ),
            c,
        ),
        Part(rounded_box(0.19, 0.065, 0.03, 0.012, at=(0.9, 0, 0.005)), c),
        Part(box(0.16, 0.05, 0.06, at=(0.9, 0, 0.05)), WHITE),
        Part(box(0.16, 0.02, 0.004, at=(0.9, 0, 0.081)), (40, 150, 220), collide=False),
        Part(
            moved(scaled(cylinder(1.0, 0.01, sections=14), (0.16, 0.025, 1.0)), (0.25, 0, 0.026)),
            grip,
            collide=False,
        ),
    ]
    return parts


register(
    ObjectClass(
        name="toothbrush",
        synonyms=("tooth brush", "brush", "dental brush", "toothbrushes"),
        descriptions=(
            "the brush you clean your teeth with",
            "the small brush with bristles at one end",
        ),
        size_range=(0.17, 0.2),
        mass_range=(0.012, 0.025),
        friction=0.5,
        colours=variants("blue", "green", "pink", "purple", "white"),
        builder=_toothbrush,
    )
)


# ----------------------------------------------------------------------------- remote control


def _remote_control(size: float, colour: Colour) -> Sequence[Part]:
    """A TV remote lying face up, 1 long along x (top end at +x) [m, rescaled], with buttons."""
    c = colour.rgb
    key = (110, 110, 115) if colour.name in ("black", "grey") else (70, 70, 75)
    top = 0.05
    parts = [
        Part(rounded_box(1.0, 0.26, 0.1, 0.04), c),
        Part(cylinder(0.03, 0.012, at=(0.4, 0.07, top), sections=14), (210, 30, 30), collide=False),
        Part(cylinder(0.065, 0.008, at=(0.13, 0, top), sections=16), key, collide=False),
        Part(cylinder(0.03, 0.014, at=(0.13, 0, top), sections=14), (200, 200, 205), collide=False),
        Part(box(0.06, 0.03, 0.012, at=(0.26, -0.06, top)), key, collide=False),
        Part(box(0.06, 0.03, 0.012, at=(0.26, 0.06, top)), key, collide=False),
    ]
    for i in range(4):
        for j in (-1, 0, 1):
            parts.append(
                Part(
                    box(0.045, 0.045, 0.012, at=(-0.08 - 0.09 * i, 0.07 * j, top)),
                    key,
                    collide=False,
                )
            )
    return parts


register(
    ObjectClass(
        name="remote control",
        synonyms=("remote", "tv remote", "controller", "clicker", "remote controller"),
        descriptions=("the thing you change tv channels with", "the handheld device with buttons"),
        size_range=(0.14, 0.22),
        mass_range=(0.08, 0.18),
        friction=0.6,
        colours=variants("black", "grey", "white"),
        builder=_remote_control,
    )
)


# ----------------------------------------------------------------------------- water bottle

_BOTTLE = [(0, 0.0), (0.15, 0.0), (0.16, 0.02), (0.16, 0.7), (0.13, 0.78), (0.1, 0.81), (0, 0.81)]


def _water_bottle(size: float, colour: Colour) -> Sequence[Part]:
    """A reusable water bottle standing on +z, 1 tall [m, rescaled], with a screw cap and loop."""
    c = colour.rgb
    cap = (120, 120, 125) if colour.name == "black" else BLACK
    loop = np.column_stack(
        [0.06 * np.cos(t := np.linspace(0, np.pi, 6)), np.zeros(6), 0.95 + 0.05 * np.sin(t)]
    )
    parts = [
        Part(lathe(_BOTTLE, sections=24), c),
        Part(
            lathe([(0, 0.8), (0.105, 0.8), (0.105, 0.93), (0.09, 0.955), (0, 0.955)], sections=20),
            cap,
        ),
        Part(band(0.1605, 0.3, 0.5, -0.8, 0.8, 0.003, steps=8), _contrast(colour), collide=False),
    ]
    parts += [Part(p, cap) for p in tube(loop, 0.018, sections=6)]
    return parts


register(
    ObjectClass(
        name="water bottle",
        synonyms=("bottle", "drinking bottle", "sports bottle", "flask", "reusable bottle"),
        descriptions=("the bottle you drink water from", "the tall bottle with a screw cap"),
        size_range=(0.18, 0.22),
        mass_range=(0.1, 0.35),
        friction=0.5,
        colours=variants("blue", "silver", "black", "green", "pink"),
        builder=_water_bottle,
    )
)


# ----------------------------------------------------------------------------- stapler


def _stapler(size: float, colour: Colour) -> Sequence[Part]:
    """A desk stapler, 1 long along x (nose at +x) [m, rescaled]: base, coloured top arm."""
    c = colour.rgb
    base = (40, 40, 40) if colour.name != "black" else (90, 90, 95)
    plate = (150, 150, 155) if colour.name == "black" else mix(c, BLACK, 0.35)
    arm = hull(
        rounded_box(0.2, 0.22, 0.12, 0.04, at=(0.1, 0, 0.27)),
        rounded_box(0.2, 0.2, 0.1, 0.045, at=(0.89, 0, 0.26)),
    )
    return [
        Part(rounded_box(1.0, 0.24, 0.06, 0.02, at=(0.5, 0, 0.03)), base),
        Part(box(0.12, 0.2, 0.18, at=(0.07, 0, 0.15)), base),
        Part(box(0.82, 0.14, 0.08, at=(0.5, 0, 0.16)), STEEL),
        Part(arm, c),
        Part(box(0.1, 0.12, 0.006, at=(0.87, 0, 0.063)), STEEL, collide=False),
        Part(box(0.25, 0.12, 0.006, at=(0.82, 0, 0.333)), plate, collide=False),
    ]


register(
    ObjectClass(
        name="stapler",
        synonyms=("staple gun", "desk stapler", "paper stapler", "office stapler"),
        descriptions=("the office tool that staples paper", "the thing that joins sheets of paper"),
        size_range=(0.12, 0.18),
        mass_range=(0.15, 0.35),
        friction=0.6,
        colours=variants("black", "red", "blue", "grey"),
        builder=_stapler,
    )
)
