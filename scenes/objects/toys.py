"""Toys: Rubik's cube, toy car, tennis ball, rubber duck, teddy bear, lego brick, dice, toy block."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

from scenes.catalog import Colour, ObjectClass, Part, register
from scenes.objects.shapes import (
    box,
    capsule_between,
    cylinder,
    ellipsoid,
    hull,
    mix,
    moved,
    on_sphere,
    rounded_box,
    segment,
    sphere,
    tube,
    variants,
)

BLACK = (20, 20, 20)
SILVER = (195, 195, 200)
ORANGE = (245, 130, 10)
RUBIK_FACES = (
    (200, 20, 20),
    (240, 120, 0),
    (20, 60, 200),
    (20, 150, 40),
    (240, 220, 0),
    (240, 240, 240),
)


# A fixed scramble: sticker (i, j) of a face shows palette entry _SCRAMBLE[f][i][j], where
# entry 0 is the face's own colour. Every face shows all six colours, its own the most.
_SCRAMBLE = (
    ((0, 1, 0), (2, 0, 3), (4, 0, 5)),
    ((5, 0, 1), (0, 0, 2), (3, 4, 0)),
    ((0, 3, 4), (1, 0, 0), (0, 5, 2)),
    ((2, 0, 5), (0, 0, 4), (1, 0, 3)),
    ((0, 4, 1), (3, 0, 5), (0, 2, 0)),
    ((3, 0, 2), (5, 0, 0), (4, 1, 0)),
)


def _rubiks_cube(size: float, colour: Colour) -> Sequence[Part]:
    """A scrambled 3x3 puzzle cube of side 1 [m, rescaled] on a black core.

    The top (+z) face is mostly the variant's colour (centre and three more stickers) so
    colour words can single out a cube; every face still shows all six colours.
    """
    s = 1.0
    parts = [Part(box(s, s, s), BLACK)]
    cell = s / 3.0
    sticker = cell * 0.82
    thick = 0.02 * s
    classic = [c for c in RUBIK_FACES if c != colour.rgb]
    base = [colour.rgb, *classic][:6]
    faces = (("+z", 0), ("+x", 1), ("-x", 2), ("+y", 3), ("-y", 4), ("-z", 5))
    for (key, f), pattern in zip(faces, _SCRAMBLE, strict=True):
        ax = "xyz".index(key[1])
        sign = 1.0 if key[0] == "+" else -1.0
        own = [base[f], *(c for c in base if c != base[f])]
        for i in (-1, 0, 1):
            for j in (-1, 0, 1):
                c = [0.0, 0.0, 0.0]
                c[ax] = sign * (s / 2 + thick / 2)
                others = [k for k in range(3) if k != ax]
                c[others[0]] = i * cell
                c[others[1]] = j * cell
                ext = [sticker, sticker, sticker]
                ext[ax] = thick
                rgb = own[pattern[i + 1][j + 1]]
                parts.append(Part(box(*ext, at=(c[0], c[1], c[2])), rgb, collide=False))
    return parts


register(
    ObjectClass(
        name="rubik's cube",
        synonyms=("rubiks cube", "puzzle cube", "magic cube", "cube puzzle", "speed cube"),
        descriptions=("the colourful puzzle cube", "the cube you twist to solve"),
        size_range=(0.05, 0.06),
        mass_range=(0.07, 0.09),
        friction=0.6,
        colours=(
            Colour("white", (240, 240, 240)),
            Colour("yellow", (240, 220, 0)),
            Colour("red", (200, 20, 20)),
            Colour("blue", (20, 60, 200)),
        ),
        builder=_rubiks_cube,
    )
)


# ----------------------------------------------------------------------------- toy car


def _toy_car(size: float, colour: Colour) -> Sequence[Part]:
    """A small die-cast car along +x (front), drawn 1 long [m, rescaled]."""
    body, glass = colour.rgb, (60, 80, 100)
    parts = [
        Part(rounded_box(1.0, 0.42, 0.17, 0.05, at=(0, 0, 0.17)), body),
        Part(
            hull(
                box(0.52, 0.38, 0.01, at=(-0.06, 0, 0.25)),
                box(0.32, 0.32, 0.01, at=(-0.08, 0, 0.37)),
            ),
            glass,
        ),
        Part(box(0.3, 0.33, 0.02, at=(-0.08, 0, 0.38)), body),
    ]
    for x in (-0.31, 0.31):
        for y in (-0.2, 0.2):
            parts.append(Part(cylinder(0.12, 0.09, at=(x, y, 0.12), axis="y", sections=18), BLACK))
            sy = 0.2465 if y > 0 else -0.2465
            parts.append(
                Part(
                    cylinder(0.06, 0.005, at=(x, sy, 0.12), axis="y", sections=12),
                    SILVER,
                    collide=False,
                )
            )
    for y in (-0.13, 0.13):
        parts.append(
            Part(box(0.006, 0.08, 0.04, at=(0.5, y, 0.19)), (250, 240, 170), collide=False)
        )
        parts.append(Part(box(0.006, 0.08, 0.04, at=(-0.5, y, 0.19)), (220, 20, 20), collide=False))
    return parts


register(
    ObjectClass(
        name="toy car",
        synonyms=("car", "model car", "toy vehicle", "little car", "matchbox car"),
        descriptions=("the small car with wheels", "the toy vehicle"),
        size_range=(0.08, 0.15),
        mass_range=(0.03, 0.12),
        friction=0.6,
        colours=variants("red", "blue", "yellow", "green", "white"),
        builder=_toy_car,
    )
)


# ----------------------------------------------------------------------------- tennis ball


def _tennis_ball(size: float, colour: Colour) -> Sequence[Part]:
    """A felt ball of radius 0.5 [m, rescaled] with its white curved seam as a decal."""
    r = 0.5
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    a, b = 0.68, 0.32
    seam = (
        np.column_stack(
            [
                a * np.cos(t) + b * np.cos(3 * t),
                a * np.sin(t) - b * np.sin(3 * t),
                2 * np.sqrt(a * b) * np.sin(2 * t),
            ]
        )
        * r
        * 1.004
    )
    line = trimesh.util.concatenate(tube(seam, 0.022, sections=6, closed=True))
    return [Part(sphere(r, subdivisions=3), colour.rgb), Part(line, (245, 245, 240), collide=False)]


register(
    ObjectClass(
        name="tennis ball",
        synonyms=("ball", "fuzzy ball", "felt ball", "yellow ball", "dog ball"),
        descriptions=("the fuzzy ball", "the ball you hit with a racket"),
        size_range=(0.064, 0.068),
        mass_range=(0.056, 0.059),
        friction=0.8,
        colours=variants(("yellow", (215, 235, 60)), "orange", "pink"),
        builder=_tennis_ball,
    )
)


# ----------------------------------------------------------------------------- rubber duck


def _rubber_duck(size: float, colour: Colour) -> Sequence[Part]:
    """A bath duck facing +x, about 1 long [m, rescaled]."""
    body = colour.rgb
    head_c, head_r = (0.2, 0.0, 0.62), 0.22
    parts = [
        Part(ellipsoid(0.42, 0.31, 0.26, at=(0, 0, 0.26)), body),
        Part(segment((-0.25, 0, 0.3), (-0.47, 0, 0.5), 0.12, 0.03), body),
        Part(sphere(head_r, at=head_c, subdivisions=2), body),
        Part(ellipsoid(0.14, 0.1, 0.045, at=(0.42, 0, 0.57), subdivisions=2), ORANGE),
        Part(ellipsoid(0.11, 0.08, 0.03, at=(0.4, 0, 0.52), subdivisions=2), ORANGE),
    ]
    for s in (-1, 1):
        parts.append(
            Part(
                sphere(0.032, on_sphere(head_c, head_r - 0.012, (0.55, 0.5 * s, 0.45)), 1),
                BLACK,
                collide=False,
            )
        )
        parts.append(
            Part(
                ellipsoid(0.2, 0.03, 0.1, at=(-0.05, 0.285 * s, 0.33), subdivisions=1),
                mix(body, BLACK, 0.12),
                collide=False,
            )
        )
    return parts


register(
    ObjectClass(
        name="rubber duck",
        synonyms=("duck", "bath duck", "rubber ducky", "toy duck", "duckie"),
        descriptions=("the bath toy with a beak", "the little yellow bird"),
        size_range=(0.07, 0.11),
        mass_range=(0.02, 0.06),
        friction=0.7,
        colours=variants(("yellow", (250, 215, 20)), "pink", "blue", ("white", (240, 240, 235))),
        builder=_rubber_duck,
    )
)


# ----------------------------------------------------------------------------- teddy bear


def _teddy_bear(size: float, colour: Colour) -> Sequence[Part]:
    """A sitting bear facing +x, about 1 tall [m, rescaled]."""
    fur = colour.rgb
    light = mix(fur, (240, 220, 190), 0.55)
    head_c, head_r = (0.0, 0.0, 0.71), 0.19
    parts = [
        Part(ellipsoid(0.17, 0.24, 0.27, at=(-0.03, 0, 0.3), subdivisions=2), fur),
        Part(sphere(head_r, at=head_c, subdivisions=2), fur),
        Part(ellipsoid(0.085, 0.09, 0.07, at=(0.16, 0, 0.67), subdivisions=2), light),
        Part(sphere(0.03, on_sphere((0.16, 0, 0.67), 0.075, (1, 0, 0.6)), 1), BLACK, collide=False),
        Part(ellipsoid(0.02, 0.15, 0.17, at=(0.13, 0, 0.3), subdivisions=2), light, collide=False),
    ]
    for s in (-1, 1):
        parts += [
            Part(sphere(0.07, at=(-0.02, 0.15 * s, 0.87), subdivisions=2), fur),
            Part(
                ellipsoid(0.02, 0.04, 0.04, at=(0.035, 0.15 * s, 0.87), subdivisions=1),
                light,
                collide=False,
            ),
            Part(
                sphere(0.024, on_sphere(head_c, head_r - 0.008, (0.75, 0.42 * s, 0.45)), 1),
                BLACK,
                collide=False,
            ),
            Part(capsule_between((-0.01, 0.21 * s, 0.46), (0.09, 0.3 * s, 0.26), 0.065), fur),
            Part(capsule_between((0.0, 0.13 * s, 0.1), (0.16, 0.17 * s, 0.085), 0.085), fur),
            Part(
                ellipsoid(0.012, 0.058, 0.058, at=(0.247, 0.17 * s, 0.085), subdivisions=1),
                light,
                collide=False,
            ),
        ]
    return parts


register(
    ObjectClass(
        name="teddy bear",
        synonyms=("teddy", "bear", "stuffed bear", "plush bear", "stuffed animal", "soft toy"),
        descriptions=("the cuddly stuffed toy", "the plush animal with round ears"),
        size_range=(0.10, 0.125),
        mass_range=(0.04, 0.09),
        friction=0.9,
        colours=variants(
            ("brown", (150, 95, 50)), ("white", (235, 228, 210)), "pink", ("grey", (140, 140, 140))
        ),
        builder=_teddy_bear,
    )
)


# ----------------------------------------------------------------------------- lego brick


def _lego_brick(size: float, colour: Colour) -> Sequence[Part]:
    """A 2x4 building brick with 8 studs, drawn in [mm] (rescaled)."""
    c = colour.rgb
    parts = [Part(box(31.8, 15.8, 9.6, at=(0, 0, 4.8)), c)]
    for i in range(4):
        for j in range(2):
            parts.append(
                Part(
                    cylinder(2.4, 1.8, at=(-12 + 8 * i, -4 + 8 * j, 10.5), sections=16),
                    mix(c, (255, 255, 255), 0.08),
                )
            )
    return parts


register(
    ObjectClass(
        name="lego brick",
        synonyms=("lego", "brick", "building block", "toy brick", "lego piece"),
        descriptions=("the plastic brick with studs", "the building toy piece"),
        size_range=(0.032, 0.064),
        mass_range=(0.0025, 0.012),
        friction=0.5,
        colours=variants("red", "blue", "yellow", "green", "white"),
        builder=_lego_brick,
    )
)


# ----------------------------------------------------------------------------- dice

# Face frames (normal axis, sign, u axis, u sign, v axis, v sign) with u x v = outward
# normal, so a letter reads upright on the sides.
_FACES = (
    (2, 1, 0, 1, 1, 1),
    (2, -1, 0, 1, 1, -1),
    (0, 1, 1, 1, 2, 1),
    (0, -1, 1, -1, 2, 1),
    (1, 1, 0, -1, 2, 1),
    (1, -1, 0, 1, 2, 1),
)
_PIPS = {
    1: ((0, 0),),
    2: ((-1, -1), (1, 1)),
    3: ((-1, -1), (0, 0), (1, 1)),
    4: ((-1, -1), (-1, 1), (1, -1), (1, 1)),
    5: ((-1, -1), (-1, 1), (0, 0), (1, -1), (1, 1)),
    6: ((-1, -1), (-1, 0), (-1, 1), (1, -1), (1, 0), (1, 1)),
}


def _on_face(
    face: tuple[int, ...], u: float, v: float, ext: tuple[float, float, float], half: float = 0.5
) -> trimesh.Trimesh:
    """Box decal on a cube face of half side ``half``: centre (u, v), extents (u, v, normal)."""
    ax, sign, au, su, av, sv = face
    centre, size = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    centre[ax], centre[au], centre[av] = sign * (half + ext[2] / 2 - 0.004), su * u, sv * v
    size[ax], size[au], size[av] = ext[2], ext[0], ext[1]
    return box(*size, at=(centre[0], centre[1], centre[2]))


def _dice(size: float, colour: Colour) -> Sequence[Part]:
    """A six-sided die with rounded edges, side 1 [m, rescaled]; opposite faces sum to 7."""
    pip = BLACK if colour.name in ("white", "yellow") else (245, 245, 245)
    parts = [Part(rounded_box(1, 1, 1, 0.12, subdivisions=2), colour.rgb)]
    for face, n in zip(_FACES, (1, 6, 2, 5, 3, 4), strict=True):
        ax, sign, au, _, av, _ = face
        for u, v in _PIPS[n]:
            c = [0.0, 0.0, 0.0]
            c[ax], c[au], c[av] = sign * 0.501, 0.26 * u, 0.26 * v
            disc = cylinder(0.085, 0.012, axis="xyz"[ax], sections=12)
            parts.append(Part(moved(disc, (c[0], c[1], c[2])), pip, collide=False))
    return parts


register(
    ObjectClass(
        name="dice",
        synonyms=("die", "game die", "cube with dots", "gaming dice", "six-sided die"),
        descriptions=("the small cube with dots", "the thing you roll in board games"),
        size_range=(0.016, 0.03),
        mass_range=(0.004, 0.02),
        friction=0.5,
        colours=variants("white", "red", "black", "green", "blue"),
        builder=_dice,
    )
)


# ----------------------------------------------------------------------------- toy block

# Letters as bars (u centre, v centre, u extent, v extent) on a face of side 1.
_S = 0.13
_LETTERS = {
    "E": ((-0.2, 0, _S, 0.66), (0.05, 0.265, 0.5, _S), (0.0, 0, 0.4, _S), (0.05, -0.265, 0.5, _S)),
    "H": ((-0.22, 0, _S, 0.66), (0.22, 0, _S, 0.66), (0, 0, 0.44, _S)),
    "T": ((0, 0.265, 0.6, _S), (0, -0.06, _S, 0.52)),
    "L": ((-0.2, 0, _S, 0.66), (0.05, -0.265, 0.5, _S)),
    "F": ((-0.2, 0, _S, 0.66), (0.05, 0.265, 0.5, _S), (0.0, 0, 0.4, _S)),
    "I": ((0, 0, _S, 0.66), (0, 0.265, 0.38, _S), (0, -0.265, 0.38, _S)),
}


def _toy_block(size: float, colour: Colour) -> Sequence[Part]:
    """A wooden alphabet block of side 1 [m, rescaled] with a raised letter on each face."""
    ink = (200, 30, 30) if colour.name == "yellow" else (245, 240, 225)
    parts = [Part(rounded_box(1, 1, 1, 0.06, subdivisions=1), colour.rgb)]
    for face, letter in zip(_FACES, "EHTLFI", strict=True):
        for u, v, eu, ev in _LETTERS[letter]:
            parts.append(Part(_on_face(face, u, v, (eu, ev, 0.012)), ink, collide=False))
    return parts


register(
    ObjectClass(
        name="toy block",
        synonyms=("block", "wooden block", "alphabet block", "letter block", "abc block"),
        descriptions=("the cube with letters on it", "the wooden letter cube"),
        size_range=(0.03, 0.05),
        mass_range=(0.01, 0.04),
        friction=0.6,
        colours=variants("red", "blue", "green", "yellow"),
        builder=_toy_block,
    )
)
