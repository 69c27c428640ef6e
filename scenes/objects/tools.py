"""Tools: screwdriver, hammer, wrench, pliers, scissors, tape roll, padlock, battery."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

from scenes.catalog import Colour, ObjectClass, Part, register
from scenes.objects.shapes import (
    arc,
    box,
    cylinder,
    hull,
    lathe,
    mix,
    moved,
    prism,
    ring,
    rotated,
    rounded_box,
    segment,
    sphere,
    tube,
    variants,
)

STEEL = (195, 195, 200)
DARK_STEEL = (120, 120, 128)
BLACK = (30, 30, 30)
WHITE = (240, 240, 240)


def _along_x(parts: list[Part]) -> list[Part]:
    """Turn parts drawn along +z to lie along +x."""
    return [Part(rotated(p.mesh, np.pi / 2, (0, 1, 0)), p.rgb, p.collide) for p in parts]


# ----------------------------------------------------------------------------- screwdriver

_HANDLE = [
    (0, 0),
    (0.05, 0),
    (0.064, 0.025),
    (0.068, 0.2),
    (0.062, 0.32),
    (0.048, 0.37),
    (0.034, 0.4),
    (0, 0.4),
]


def _screwdriver(size: float, colour: Colour) -> Sequence[Part]:
    """A flat-blade screwdriver lying along +x (tip at +x), 1 long [m, rescaled]."""
    grip = (60, 60, 60) if colour.name != "black" else (235, 200, 30)
    tip = hull(
        cylinder(0.016, 0.002, at=(0, 0, 0.93), sections=12),
        box(0.045, 0.007, 0.002, at=(0, 0, 1.0)),
    )
    parts = [
        Part(lathe(_HANDLE, sections=8), colour.rgb),
        Part(
            lathe([(0, 0.1), (0.07, 0.1), (0.071, 0.27), (0, 0.27)], sections=8),
            grip,
            collide=False,
        ),
        Part(cylinder(0.032, 0.04, at=(0, 0, 0.41), sections=12), (40, 40, 40)),
        Part(cylinder(0.016, 0.51, at=(0, 0, 0.675), sections=12), STEEL),
        Part(tip, STEEL),
    ]
    return _along_x(parts)


register(
    ObjectClass(
        name="screwdriver",
        synonyms=("screw driver", "flathead", "flat screwdriver", "driver", "turnscrew"),
        descriptions=("the tool for turning screws", "the tool with a handle and a metal shaft"),
        size_range=(0.15, 0.22),
        mass_range=(0.05, 0.15),
        friction=0.6,
        colours=variants("red", "yellow", "blue", "black", "green"),
        builder=_screwdriver,
    )
)


# ----------------------------------------------------------------------------- hammer


def _hammer(size: float, colour: Colour) -> Sequence[Part]:
    """A claw hammer lying flat: handle along +x, head across y, 1 long [m, rescaled]."""
    handle = lathe(
        [(0, 0), (0.042, 0), (0.048, 0.03), (0.046, 0.35), (0.034, 0.62), (0.03, 0.86), (0, 0.86)],
        sections=12,
    )
    head_c = 0.905
    claw = []
    for z in (-0.022, 0.022):
        line = arc(
            0.2, np.pi / 2 + 0.35, np.pi / 2 + 1.45, 5, centre=(head_c - 0.2 + 0.02, -0.1, z)
        )
        line = np.column_stack(
            [line[:, 0] - (line[0, 0] - head_c), line[:, 1] - (line[0, 1] + 0.08), line[:, 2]]
        )
        claw += tube(line, np.linspace(0.032, 0.012, 5), sections=8)
    parts = [
        Part(_along_x_mesh(handle), colour.rgb),
        Part(
            _along_x_mesh(
                lathe([(0, -0.005), (0.05, -0.005), (0.05, 0.06), (0, 0.06)], sections=12)
            ),
            BLACK,
            collide=False,
        ),
        Part(box(0.11, 0.2, 0.075, at=(head_c, 0.02, 0)), DARK_STEEL),
        Part(cylinder(0.05, 0.09, at=(head_c, 0.16, 0), axis="y", sections=16), DARK_STEEL),
        Part(
            cylinder(0.052, 0.008, at=(head_c, 0.205, 0), axis="y", sections=16),
            STEEL,
            collide=False,
        ),
    ]
    parts += [Part(c, DARK_STEEL) for c in claw]
    return parts


def _along_x_mesh(m: trimesh.Trimesh) -> trimesh.Trimesh:
    """Turn a mesh drawn along +z to lie along +x."""
    return rotated(m, np.pi / 2, (0, 1, 0))


register(
    ObjectClass(
        name="hammer",
        synonyms=("claw hammer", "mallet", "small hammer", "tack hammer"),
        descriptions=("the tool for hitting nails", "the tool with a heavy metal head"),
        size_range=(0.18, 0.22),
        mass_range=(0.2, 0.35),
        friction=0.6,
        colours=variants(("brown", (170, 115, 60)), "red", "black", "yellow", "blue"),
        builder=_hammer,
    )
)


# ----------------------------------------------------------------------------- wrench


def _wrench(size: float, colour: Colour) -> Sequence[Part]:
    """A combination spanner lying flat along +x (open end at +x), 1 long [m, rescaled]."""
    metal = (60, 60, 65) if colour.name == "black" else STEEL
    t = 0.032
    shaft = hull(
        rounded_box(0.02, 0.085, t, 0.01, at=(0.16, 0, 0)),
        rounded_box(0.02, 0.07, t, 0.01, at=(0.8, 0, 0)),
    )
    jaw_up = np.array([(-0.03, 0.045), (0.1, 0.045), (0.1, 0.075), (0.02, 0.1), (-0.05, 0.09)])
    jaw_dn = jaw_up * [1, -1]
    palm = np.vstack(
        [
            arc(0.1, np.pi / 2 + 0.3, 3 * np.pi / 2 - 0.3, 9)[:, :2],
            [(-0.03, 0.045), (-0.03, -0.045)],
        ]
    )
    head = [prism(p, -t / 2, t / 2) for p in (jaw_up, jaw_dn, palm)]
    head = [moved(rotated(h, 0.26), (0.9, 0, 0)) for h in head]
    parts = [Part(shaft, metal)] + [Part(h, metal) for h in head]
    parts += [Part(w, metal) for w in ring(0.045, 0.082, t * 1.1, at=(0.085, 0, 0), segments=10)]
    if colour.name not in ("silver", "black"):
        parts.append(
            Part(
                rounded_box(0.4, 0.09, t + 0.012, 0.012, at=(0.45, 0, 0)), colour.rgb, collide=False
            )
        )
    return parts


register(
    ObjectClass(
        name="wrench",
        synonyms=("spanner", "combination wrench", "open-end wrench", "box wrench"),
        descriptions=(
            "the tool for turning nuts and bolts",
            "the flat metal tool with jaws at one end",
        ),
        size_range=(0.12, 0.22),
        mass_range=(0.05, 0.2),
        friction=0.5,
        colours=variants("silver", "black", "red", "blue"),
        builder=_wrench,
    )
)


# ----------------------------------------------------------------------------- pliers


def _pliers(size: float, colour: Colour) -> Sequence[Part]:
    """Combination pliers lying flat, jaws at +x, 1 long [m, rescaled], grips in colour."""
    t = 0.06
    jaw = np.array([(0.55, 0.0), (0.55, 0.075), (0.7, 0.065), (0.98, 0.016), (1.0, 0.0)])
    parts = [
        Part(prism(jaw + np.array([0, 0.003]), -t / 2, t / 2), STEEL),
        Part(prism(jaw * np.array([1, -1]) - np.array([0, 0.003]), -t / 2, t / 2), STEEL),
        Part(cylinder(0.06, t * 1.1, at=(0.58, 0, 0), sections=16), DARK_STEEL),
        Part(
            cylinder(0.025, 0.006, at=(0.58, 0, t * 0.55 + 0.003), sections=12),
            STEEL,
            collide=False,
        ),
        Part(box(0.4, 0.006, t * 1.02, at=(0.78, 0, 0)), (60, 60, 64), collide=False),
    ]
    for s in (-1, 1):
        parts.append(
            Part(segment((0.56, 0.03 * s, 0), (0.44, 0.055 * s, 0), 0.03, 0.03, sections=10), STEEL)
        )
        grip = np.array(
            [(0.45, 0.055 * s, 0), (0.3, 0.085 * s, 0), (0.15, 0.11 * s, 0), (0.03, 0.125 * s, 0)]
        )
        pieces = tube(grip, [0.037, 0.036, 0.034, 0.032], sections=10)
        pieces[-1] = hull(pieces[-1], sphere(0.032, tuple(grip[-1]), 1))
        parts += [Part(p, colour.rgb) for p in pieces]
    return parts


register(
    ObjectClass(
        name="pliers",
        synonyms=("plier", "pincers", "combination pliers", "gripping pliers", "linesman pliers"),
        descriptions=("the tool with two handles and gripping jaws", "the gripping tool"),
        size_range=(0.14, 0.22),
        mass_range=(0.1, 0.3),
        friction=0.6,
        colours=variants("red", "blue", "yellow", "black"),
        builder=_pliers,
    )
)


# ----------------------------------------------------------------------------- scissors


def _scissors(size: float, colour: Colour) -> Sequence[Part]:
    """Closed scissors lying flat, blades toward +x, 1 long [m, rescaled], loops in colour."""
    blade_a = np.array([(0.36, -0.005), (0.4, 0.05), (0.6, 0.035), (1.0, 0.008), (0.99, -0.008)])
    parts = [
        Part(prism(blade_a, 0.0, 0.014), STEEL),
        Part(prism(blade_a * [1, -1], -0.014, 0.0), mix(STEEL, (90, 90, 100), 0.25)),
        Part(cylinder(0.028, 0.034, at=(0.45, 0, 0), sections=12), DARK_STEEL),
    ]
    loops = (((0.17, 0.095), 0.12, 0.06), ((0.18, -0.11), 0.15, 0.075))
    for (cx, cy), a, b in loops:
        t = np.linspace(0, 2 * np.pi, 11, endpoint=False)
        loop = np.column_stack([cx + a * np.cos(t), cy + b * np.sin(t), np.zeros_like(t)])
        parts += [Part(p, colour.rgb) for p in tube(loop, 0.026, sections=8, closed=True)]
        s = np.sign(cy)
        parts.append(
            Part(
                segment(
                    (cx + a * 0.8, cy - s * b * 0.5, 0),
                    (0.44, 0.012 * s, 0),
                    0.026,
                    0.022,
                    sections=8,
                ),
                colour.rgb,
            )
        )
    return parts


register(
    ObjectClass(
        name="scissors",
        synonyms=("shears", "pair of scissors", "scissor", "paper scissors", "cutters"),
        descriptions=("the tool for cutting paper", "the cutting tool with two finger loops"),
        size_range=(0.13, 0.21),
        mass_range=(0.03, 0.1),
        friction=0.5,
        colours=variants("black", "red", "blue", "orange"),
        builder=_scissors,
    )
)


# ----------------------------------------------------------------------------- tape roll


def _tape_roll(size: float, colour: Colour) -> Sequence[Part]:
    """A roll of tape lying flat (axis +z), outer diameter 1 [m, rescaled], cardboard core."""
    h = 0.48
    parts = [Part(w, colour.rgb) for w in ring(0.38, 0.5, h, segments=12)]
    parts += [Part(w, (170, 130, 80)) for w in ring(0.345, 0.382, h * 1.02, segments=12)]
    parts.append(
        Part(
            box(0.012, 0.14, h * 0.98, at=(0.5, 0.05, 0)),
            mix(colour.rgb, BLACK, 0.2),
            collide=False,
        )
    )
    return parts


register(
    ObjectClass(
        name="tape roll",
        synonyms=(
            "tape",
            "roll of tape",
            "duct tape",
            "masking tape",
            "sticky tape",
            "adhesive tape",
        ),
        descriptions=("the ring-shaped roll of tape", "the sticky roll with a cardboard core"),
        size_range=(0.07, 0.11),
        mass_range=(0.05, 0.2),
        friction=0.7,
        colours=variants("silver", "black", "blue", ("yellow", (235, 215, 140)), "red"),
        builder=_tape_roll,
    )
)


# ----------------------------------------------------------------------------- padlock


def _padlock(size: float, colour: Colour) -> Sequence[Part]:
    """A padlock lying on its face: body with keyhole, shackle toward +y, [m, rescaled]."""
    hole = (150, 150, 155) if colour.name == "black" else BLACK
    parts = [Part(rounded_box(0.5, 0.45, 0.22, 0.05, at=(0, 0.225, 0)), colour.rgb)]
    line = np.vstack(
        [
            [(-0.15, 0.4, 0), (-0.15, 0.55, 0)],
            arc(0.15, np.pi, 0, 9, centre=(0, 0.62, 0)),
            [(0.15, 0.55, 0), (0.15, 0.4, 0)],
        ]
    )
    parts += [Part(p, STEEL) for p in tube(line, 0.04, sections=10)]
    for s in (-1, 1):
        parts.append(
            Part(cylinder(0.04, 0.006, at=(0, 0.2, s * 0.11), sections=12), hole, collide=False)
        )
        parts.append(Part(box(0.026, 0.09, 0.006, at=(0, 0.15, s * 0.11)), hole, collide=False))
    return parts


register(
    ObjectClass(
        name="padlock",
        synonyms=("lock", "pad lock", "combination lock", "security lock", "keyed lock"),
        descriptions=("the lock with a metal shackle", "the thing you lock a locker with"),
        size_range=(0.05, 0.09),
        mass_range=(0.05, 0.25),
        friction=0.5,
        colours=variants("silver", ("yellow", (200, 160, 60)), "red", "blue", "black"),
        builder=_padlock,
    )
)


# ----------------------------------------------------------------------------- battery

_TOP = {"black": (200, 120, 50), "silver": (30, 30, 30)}


def _battery(size: float, colour: Colour) -> Sequence[Part]:
    """A cylindrical AA-type cell lying along +x (plus pole at +x), 1 long [m, rescaled]."""
    top = _TOP.get(colour.name, STEEL)
    sign = BLACK if colour.name == "silver" else WHITE
    parts = [
        Part(cylinder(0.14, 0.68, at=(0, 0, 0.34), sections=20), colour.rgb),
        Part(cylinder(0.14, 0.28, at=(0, 0, 0.82), sections=20), top),
        Part(cylinder(0.05, 0.04, at=(0, 0, 0.98), sections=12), STEEL),
        Part(cylinder(0.11, 0.004, at=(0, 0, -0.001), sections=16), STEEL, collide=False),
        Part(box(0.004, 0.05, 0.012, at=(0.141, 0, 0.84)), sign, collide=False),
        Part(box(0.004, 0.012, 0.05, at=(0.141, 0, 0.84)), sign, collide=False),
    ]
    return _along_x(parts)


register(
    ObjectClass(
        name="battery",
        synonyms=("aa battery", "cell", "batteries", "double a battery", "alkaline battery"),
        descriptions=("the small cylinder that powers devices", "the power cell with a plus end"),
        size_range=(0.044, 0.062),
        mass_range=(0.011, 0.045),
        friction=0.5,
        colours=variants("black", "blue", "green", "silver"),
        builder=_battery,
    )
)
