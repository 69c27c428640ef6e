"""Food and drink: banana, apple, orange, lemon, pear, carrot, juice box, soda can, ketchup bottle."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from scenes.catalog import Colour, ObjectClass, Part, register
from scenes.objects.shapes import (
    band,
    box,
    cylinder,
    ellipsoid,
    hull,
    lathe,
    mix,
    moved,
    rotated,
    rounded_box,
    scaled,
    segment,
    sphere,
    tube,
    variants,
)

BROWN_TIP = (75, 50, 25)
STEM = (95, 70, 35)
LEAF = (60, 140, 40)
SILVER = (195, 195, 200)
WHITE = (245, 245, 240)
BLACK = (30, 30, 30)


# ----------------------------------------------------------------------------- banana


def _banana(size: float, colour: Colour) -> Sequence[Part]:
    """A curved banana lying in the xy plane, about 1 long [m, rescaled], faceted skin."""
    n = 9
    ang = np.linspace(-0.95, 0.95, n)
    radius = 0.58
    centre = np.column_stack([radius * np.sin(ang), radius * np.cos(ang) - radius, np.zeros(n)])
    t = np.linspace(0, 1, n)
    radii = 0.02 + 0.085 * np.sin(np.pi * t) ** 0.7
    body = tube(centre, radii, sections=7)
    parts = [Part(p, colour.rgb) for p in body[1:-1]]
    parts += [
        Part(body[0], mix(colour.rgb, BROWN_TIP, 0.45)),
        Part(body[-1], mix(colour.rgb, BROWN_TIP, 0.45)),
    ]
    # Stalk continuing from the first point; dark nub at the blossom end.
    d0 = centre[0] - centre[1]
    d0 /= np.linalg.norm(d0)
    parts.append(
        Part(
            segment(tuple(centre[0]), tuple(centre[0] + 0.1 * d0), 0.028, 0.022, sections=7),
            BROWN_TIP,
        )
    )
    d1 = centre[-1] - centre[-2]
    d1 /= np.linalg.norm(d1)
    parts.append(
        Part(
            segment(tuple(centre[-1]), tuple(centre[-1] + 0.018 * d1), 0.02, 0.01, sections=7),
            BROWN_TIP,
        )
    )
    return parts


register(
    ObjectClass(
        name="banana",
        synonyms=("bananas", "plantain", "banana fruit"),
        descriptions=("the curved yellow fruit", "the fruit you peel"),
        size_range=(0.15, 0.21),
        mass_range=(0.10, 0.20),
        friction=0.6,
        colours=variants(
            ("yellow", (245, 210, 40)), ("green", (150, 190, 50)), ("brown", (175, 130, 50))
        ),
        builder=_banana,
    )
)


# ----------------------------------------------------------------------------- apple

_APPLE = [
    (0, 0.06),
    (0.12, 0.025),
    (0.25, 0.0),
    (0.36, 0.05),
    (0.45, 0.16),
    (0.5, 0.32),
    (0.5, 0.5),
    (0.47, 0.65),
    (0.4, 0.77),
    (0.3, 0.85),
    (0.18, 0.875),
    (0.08, 0.84),
    (0, 0.8),
]


def _apple(size: float, colour: Colour) -> Sequence[Part]:
    """An apple 1 wide [m, rescaled] with dimples, a stem and a leaf."""
    skin = colour.rgb
    leaf = rotated(
        ellipsoid(0.13, 0.055, 0.012, at=(0.14, 0, 0.89), subdivisions=2),
        0.25,
        (0, 1, 0),
        (0.02, 0, 0.89),
    )
    return [
        Part(lathe(_APPLE, sections=24), skin),
        Part(segment((0, 0, 0.8), (0.03, 0, 0.95), 0.018, 0.014, sections=8), STEM, collide=False),
        Part(leaf, LEAF, collide=False),
    ]


register(
    ObjectClass(
        name="apple",
        synonyms=("apples", "red apple", "green apple", "granny smith"),
        descriptions=("the round fruit with a stem", "the fruit that keeps the doctor away"),
        size_range=(0.065, 0.078),
        mass_range=(0.12, 0.22),
        friction=0.6,
        colours=variants(
            ("red", (190, 25, 30)), ("green", (140, 200, 60)), ("yellow", (230, 200, 70))
        ),
        builder=_apple,
    )
)


# ----------------------------------------------------------------------------- orange


def _orange(size: float, colour: Colour) -> Sequence[Part]:
    """An orange 1 wide [m, rescaled], slightly flattened, with its stem scar on top."""
    return [
        Part(ellipsoid(0.5, 0.5, 0.47, subdivisions=3), colour.rgb),
        Part(cylinder(0.045, 0.02, at=(0, 0, 0.468), sections=10), (110, 120, 40), collide=False),
        Part(
            cylinder(0.03, 0.015, at=(0, 0, -0.466), sections=8),
            mix(colour.rgb, BROWN_TIP, 0.4),
            collide=False,
        ),
    ]


register(
    ObjectClass(
        name="orange",
        synonyms=("oranges", "mandarin", "tangerine", "clementine", "navel orange"),
        descriptions=("the round orange fruit", "the citrus fruit you peel"),
        size_range=(0.06, 0.075),
        mass_range=(0.12, 0.2),
        friction=0.7,
        colours=variants(("orange", (245, 140, 20)), ("green", (130, 170, 40))),
        builder=_orange,
    )
)


# ----------------------------------------------------------------------------- lemon


def _lemon(size: float, colour: Colour) -> Sequence[Part]:
    """A lemon 1 long along x [m, rescaled] with pointed ends."""
    skin = colour.rgb
    body = hull(
        ellipsoid(0.44, 0.34, 0.33, subdivisions=3),
        sphere(0.07, (0.43, 0, 0), 1),
        sphere(0.07, (-0.43, 0, 0), 1),
    )
    return [
        Part(body, skin),
        Part(
            segment((0.49, 0, 0), (0.505, 0, 0), 0.03, 0.015, sections=8),
            mix(skin, (90, 110, 30), 0.5),
            collide=False,
        ),
    ]


register(
    ObjectClass(
        name="lemon",
        synonyms=("lemons", "lime", "citrus fruit"),
        descriptions=("the sour yellow fruit", "the oval citrus fruit"),
        size_range=(0.07, 0.1),
        mass_range=(0.06, 0.13),
        friction=0.6,
        colours=variants(("yellow", (245, 220, 40)), ("green", (130, 190, 50))),
        builder=_lemon,
    )
)


# ----------------------------------------------------------------------------- pear

_PEAR_LOW = [
    (0, 0.02),
    (0.15, 0.0),
    (0.26, 0.05),
    (0.32, 0.15),
    (0.33, 0.28),
    (0.3, 0.42),
    (0.24, 0.54),
    (0, 0.54),
]
_PEAR_TOP = [
    (0, 0.54),
    (0.24, 0.54),
    (0.19, 0.64),
    (0.16, 0.74),
    (0.13, 0.82),
    (0.07, 0.875),
    (0, 0.885),
]


def _pear(size: float, colour: Colour) -> Sequence[Part]:
    """A pear standing 1 tall [m, rescaled]: round bottom, narrow neck, stem."""
    skin = colour.rgb
    return [
        Part(lathe(_PEAR_LOW, sections=22), skin),
        Part(lathe(_PEAR_TOP, sections=22), skin),
        Part(segment((0, 0, 0.87), (0.05, 0, 1.0), 0.02, 0.015, sections=8), STEM, collide=False),
    ]


register(
    ObjectClass(
        name="pear",
        synonyms=("pears", "green pear", "bosc pear"),
        descriptions=("the fruit with a narrow top", "the bell-shaped fruit"),
        size_range=(0.085, 0.11),
        mass_range=(0.13, 0.22),
        friction=0.6,
        colours=variants(
            ("green", (170, 200, 60)),
            ("yellow", (225, 200, 70)),
            ("brown", (165, 115, 55)),
            ("red", (170, 45, 35)),
        ),
        builder=_pear,
    )
)


# ----------------------------------------------------------------------------- carrot

_CARROT = [
    (0, 0.0),
    (0.012, 0.01),
    (0.03, 0.12),
    (0.05, 0.3),
    (0.07, 0.5),
    (0.085, 0.68),
    (0.09, 0.78),
    (0.075, 0.8),
    (0, 0.805),
]


def _carrot(size: float, colour: Colour) -> Sequence[Part]:
    """A carrot lying along +x (tip at -x), 1 long [m, rescaled] with short green tops."""
    root = colour.rgb
    prof = np.asarray(_CARROT)
    parts = [Part(lathe(_CARROT, sections=16), root)]
    for z in (0.22, 0.38, 0.52, 0.64):
        r = float(np.interp(z, prof[1:-2, 1], prof[1:-2, 0]))
        parts.append(
            Part(
                cylinder(r * 1.04, 0.008, at=(0, 0, z), sections=16),
                mix(root, BROWN_TIP, 0.3),
                collide=False,
            )
        )
    parts.append(Part(segment((0, 0, 0.79), (0, 0, 0.87), 0.045, 0.04, sections=10), LEAF))
    for a in (-0.35, 0.0, 0.35):
        stalk = segment(
            (0, 0, 0.86), (0.14 * np.sin(a), 0, 0.86 + 0.14 * np.cos(a)), 0.014, 0.009, sections=6
        )
        parts.append(Part(rotated(stalk, np.pi / 2, (1, 0, 0), (0, 0, 0.86)), LEAF, collide=False))
    out = []
    for p in parts:
        m = rotated(p.mesh, np.pi / 2, (0, 1, 0))
        out.append(Part(m, p.rgb, p.collide))
    return out


register(
    ObjectClass(
        name="carrot",
        synonyms=("carrots", "vegetable", "root vegetable", "veggie"),
        descriptions=("the long orange vegetable", "the root vegetable with green leaves"),
        size_range=(0.14, 0.2),
        mass_range=(0.05, 0.12),
        friction=0.6,
        colours=variants(
            ("orange", (240, 120, 20)), ("purple", (110, 40, 110)), ("yellow", (240, 200, 50))
        ),
        builder=_carrot,
    )
)


# ----------------------------------------------------------------------------- juice box (refill pouch)


def _juice_box(size: float, colour: Colour) -> Sequence[Part]:
    """A flat drink pouch lying face up, 1 tall along +y with a capped spout [m, rescaled]."""
    pouch = colour.rgb
    body = hull(box(0.7, 1.0, 0.015), rounded_box(0.58, 0.82, 0.2, 0.07, at=(0, -0.02, 0)))
    parts = [
        Part(body, pouch),
        Part(cylinder(0.055, 0.1, at=(0.16, 0.54, 0), axis="y", sections=14), WHITE),
        Part(cylinder(0.08, 0.1, at=(0.16, 0.63, 0), axis="y", sections=14), _cap_colour(colour)),
        Part(
            box(0.66, 0.05, 0.018, at=(0, 0.47, 0)),
            mix(pouch, (255, 255, 255), 0.35),
            collide=False,
        ),
    ]
    for s in (-1, 1):
        parts.append(Part(box(0.4, 0.34, 0.004, at=(0, -0.06, s * 0.101)), WHITE, collide=False))
        parts.append(
            Part(
                cylinder(0.1, 0.004, at=(-0.03, -0.06, s * 0.104), sections=16),
                mix(pouch, BLACK, 0.15),
                collide=False,
            )
        )
        parts.append(
            Part(
                moved(
                    scaled(sphere(1.0, subdivisions=1), (0.06, 0.03, 0.002)),
                    (0.09, 0.06, s * 0.104),
                ),
                LEAF,
                collide=False,
            )
        )
    return parts


def _cap_colour(colour: Colour) -> tuple[int, int, int]:
    """Spout cap colour of a juice pouch: a contrasting plastic."""
    return (30, 90, 200) if colour.name in ("orange", "yellow", "red") else (240, 130, 20)


register(
    ObjectClass(
        name="juice box",
        synonyms=("refill pouch", "juice", "drink pouch", "juice pouch", "pouch", "capri sun"),
        descriptions=("the flat drink pouch with a spout", "the bag of juice"),
        # a 200 ml pouch: 59-77 mm wide, so lying flat it fits the 2F-85's 85 mm stroke
        size_range=(0.10, 0.13),
        mass_range=(0.1, 0.22),
        friction=0.6,
        colours=variants("orange", "red", "purple", "green", "silver"),
        builder=_juice_box,
    )
)


# ----------------------------------------------------------------------------- soda can

_CAN_TOP = [
    (0, 0.108),
    (0.033, 0.108),
    (0.033, 0.111),
    (0.0275, 0.119),
    (0.0268, 0.122),
    (0.024, 0.1215),
    (0, 0.1205),
]
_CAN_BOTTOM = [(0, 0.004), (0.024, 0.0), (0.031, 0.004), (0.033, 0.011), (0.033, 0.012), (0, 0.012)]


def _soda_can(size: float, colour: Colour) -> Sequence[Part]:
    """A 330 ml drink can standing on +z, drawn in [m] (rescaled): silver ends, printed body."""
    body, stripe = colour.rgb, (245, 245, 245) if colour.name != "silver" else (200, 30, 30)
    return [
        Part(cylinder(0.033, 0.096, at=(0, 0, 0.06), sections=24), body),
        Part(lathe(_CAN_TOP, sections=24), SILVER),
        Part(lathe(_CAN_BOTTOM, sections=24), SILVER),
        Part(band(0.033, 0.05, 0.064, -1.2, 1.6, 0.0006, steps=10), stripe, collide=False),
        Part(band(0.033, 0.066, 0.072, 1.9, 4.4, 0.0006, steps=10), stripe, collide=False),
        Part(
            rounded_box(0.02, 0.011, 0.001, 0.003, at=(0.004, 0, 0.1212)),
            (160, 160, 165),
            collide=False,
        ),
        Part(
            rounded_box(0.012, 0.009, 0.001, 0.003, at=(0.015, 0, 0.1208)),
            (90, 90, 95),
            collide=False,
        ),
    ]


register(
    ObjectClass(
        name="soda can",
        synonyms=("can", "coke can", "drink can", "pop can", "soda", "tin can"),
        descriptions=("the metal drink can", "the fizzy drink"),
        size_range=(0.115, 0.135),
        mass_range=(0.33, 0.4),
        friction=0.5,
        colours=variants("red", "silver", "blue", "green", "black"),
        builder=_soda_can,
    )
)


# ----------------------------------------------------------------------------- ketchup bottle

_KETCHUP = [
    (0, 0.025),
    (0.022, 0.025),
    (0.03, 0.05),
    (0.032, 0.075),
    (0.032, 0.15),
    (0.028, 0.17),
    (0.018, 0.18),
    (0, 0.183),
]


def _ketchup_bottle(size: float, colour: Colour) -> Sequence[Part]:
    """An upside-down squeeze bottle standing on its flip cap, drawn in [m] (rescaled)."""
    sy = 0.7
    body = scaled(lathe(_KETCHUP, sections=24), (1, sy, 1))
    cap = scaled(
        lathe([(0, 0), (0.026, 0), (0.028, 0.004), (0.026, 0.027), (0, 0.027)], sections=24),
        (1, 0.85, 1),
    )
    parts = [Part(body, colour.rgb), Part(cap, WHITE)]
    for a in (np.pi / 2, -np.pi / 2):
        label = scaled(band(0.0321, 0.085, 0.135, a - 0.9, a + 0.9, 0.0006, steps=8), (1, sy, 1))
        parts.append(Part(label, (245, 240, 225), collide=False))
        stripe = scaled(band(0.0327, 0.1, 0.112, a - 0.7, a + 0.7, 0.0006, steps=8), (1, sy, 1))
        parts.append(Part(stripe, (40, 130, 50), collide=False))
    return parts


register(
    ObjectClass(
        name="ketchup bottle",
        synonyms=(
            "ketchup",
            "sauce bottle",
            "squeeze bottle",
            "condiment bottle",
            "tomato sauce",
            "mustard",
        ),
        descriptions=("the squeezy sauce bottle", "the bottle of sauce for fries"),
        size_range=(0.15, 0.2),
        mass_range=(0.3, 0.6),
        friction=0.6,
        colours=variants(
            ("red", (195, 25, 20)), ("yellow", (235, 190, 20)), ("brown", (110, 55, 30))
        ),
        builder=_ketchup_bottle,
    )
)
