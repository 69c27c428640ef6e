"""The object catalog: bin-picking classes with procedural meshes, colours and physics.

Every class is built from coloured *parts* (small trimesh meshes). The catalog joins the
parts into one visual mesh with a colour per face (what the camera renders) and keeps
the convex hull of each part as a collision piece (what PyBullet simulates), so concave
shapes such as a banana or a mug behave like themselves.

Frames and units: an object's frame has its origin at the centre of mass of its
collision pieces (uniform density), axes as the builder drew them; all lengths in [m],
masses in [kg]. ``size`` is the class's characteristic length (its longest extent) in [m].

A builder is deterministic in ``(size, colour)``: a scene stores both and rebuilds the
same mesh from them, no random state needed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import trimesh

from scenes.errors import CatalogError

MAX_HULL_POINTS = 48  # vertices per convex collision piece


@dataclass(frozen=True)
class Colour:
    """A named colour variant. ``rgb`` is sRGB in 0-255."""

    name: str
    rgb: tuple[int, int, int]


@dataclass(frozen=True)
class Part:
    """One coloured piece of an object, in the builder's frame [m].

    ``collide``: whether the part's convex hull is a collision piece (decals, facelets
    and thin details are visual only).
    """

    mesh: trimesh.Trimesh
    rgb: tuple[int, int, int]
    collide: bool = True


Builder = Callable[[float, Colour], Sequence[Part]]


@dataclass(frozen=True)
class ObjectModel:
    """A built object instance, ready for rendering and physics.

    ``mesh`` vertices are in the object frame [m]; ``face_rgb`` holds one sRGB colour per
    face of ``mesh``; ``collision_parts`` are vertex arrays (k, 3) of convex pieces in the
    same frame.
    """

    class_name: str
    colour: Colour
    size: float
    mesh: trimesh.Trimesh
    face_rgb: np.ndarray
    collision_parts: tuple[np.ndarray, ...]
    mass: float
    friction: float

    @property
    def extents(self) -> np.ndarray:
        """Axis-aligned extents (3,) of the mesh in the object frame [m]."""
        return np.asarray(self.mesh.extents, dtype=float)

    def min_width(self) -> float:
        """Smallest extent of the minimum-volume oriented box [m]: the narrowest grip."""
        _, ext = trimesh.bounds.oriented_bounds(self.mesh)
        return float(np.min(ext))


@dataclass(frozen=True)
class ObjectClass:
    """A catalog entry.

    ``name`` is the canonical class name as a person would say it ("rubik's cube");
    ``synonyms`` other names people use; ``descriptions`` part or use phrases that refer to
    it without its name ("the thing you drink from"). ``size_range`` bounds the longest
    extent [m]; ``mass_range`` [kg] is scaled with size; ``friction`` is PyBullet's lateral
    friction coefficient. ``colours`` are the variants; the first is the most typical.
    """

    name: str
    synonyms: tuple[str, ...]
    descriptions: tuple[str, ...]
    size_range: tuple[float, float]
    mass_range: tuple[float, float]
    friction: float
    colours: tuple[Colour, ...]
    builder: Builder = field(repr=False, compare=False)

    def colour(self, name: str) -> Colour:
        """The colour variant called ``name``."""
        for c in self.colours:
            if c.name == name:
                return c
        valid = ", ".join(c.name for c in self.colours)
        raise CatalogError(f"class {self.name!r} has no colour {name!r}; valid: {valid}")

    def sample(self, rng: np.random.Generator) -> tuple[float, Colour]:
        """Draw a (size [m], colour) pair for a new instance."""
        lo, hi = self.size_range
        return float(rng.uniform(lo, hi)), self.colours[int(rng.integers(len(self.colours)))]

    def build(self, size: float, colour: Colour | str) -> ObjectModel:
        """Build the instance of longest extent ``size`` [m] in ``colour``."""
        if isinstance(colour, str):
            colour = self.colour(colour)
        return _build_cached(self.name, round(float(size), 6), colour)


# ----------------------------------------------------------------------------- assembly


def assemble(cls: ObjectClass, size: float, colour: Colour) -> ObjectModel:
    """Join a builder's parts into an ObjectModel, scaled so the longest extent is ``size``."""
    parts = list(cls.builder(size, colour))
    if not parts:
        raise CatalogError(f"builder of {cls.name!r} returned no parts")
    joined = trimesh.util.concatenate([p.mesh for p in parts])
    scale = size / float(np.max(joined.extents))
    colliders = [p for p in parts if p.collide] or parts
    hulls = [trimesh.convex.convex_hull(support_points(np.asarray(p.mesh.vertices) * scale))
             for p in colliders]
    volumes = np.array([max(h.volume, 1e-12) for h in hulls])
    centres = np.array([h.center_mass for h in hulls])
    com = (volumes[:, None] * centres).sum(0) / volumes.sum()

    meshes, colours = [], []
    for p in parts:
        m = p.mesh.copy()
        m.apply_scale(scale)
        m.apply_translation(-com)
        meshes.append(m)
        colours.append(np.tile(np.asarray(p.rgb, dtype=np.uint8), (len(m.faces), 1)))
    mesh = trimesh.util.concatenate(meshes)
    face_rgb = np.concatenate(colours)
    collision = tuple(np.asarray(h.vertices) - com for h in hulls)

    lo, hi = cls.size_range
    t = 0.0 if hi <= lo else (size - lo) / (hi - lo)
    mass = cls.mass_range[0] + t * (cls.mass_range[1] - cls.mass_range[0])
    return ObjectModel(
        class_name=cls.name,
        colour=colour,
        size=float(size),
        mesh=mesh,
        face_rgb=face_rgb,
        collision_parts=collision,
        mass=float(mass),
        friction=cls.friction,
    )


def support_points(points: np.ndarray, max_points: int = MAX_HULL_POINTS) -> np.ndarray:
    """At most ``max_points`` extreme points of a cloud: the farthest point along each of
    a fixed set of well-spread directions (a Fibonacci sphere). Their hull approximates
    the cloud's convex hull and keeps PyBullet's collision checks cheap."""
    pts = np.unique(np.asarray(points, dtype=float), axis=0)
    if len(pts) <= max_points:
        return pts
    k = np.arange(4 * max_points) + 0.5
    phi = np.arccos(1 - 2 * k / len(k))
    theta = np.pi * (1 + 5**0.5) * k
    dirs = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)
    cand = pts[np.unique(np.argmax(pts @ dirs.T, axis=0))]
    if len(cand) <= max_points:
        return cand
    # too many supports: keep a well-spread subset (farthest-point order from the point
    # farthest from the centre). Cutting the sorted list instead once kept one side only.
    chosen = [int(np.argmax(np.linalg.norm(cand - cand.mean(0), axis=1)))]
    dist = np.linalg.norm(cand - cand[chosen[0]], axis=1)
    for _ in range(max_points - 1):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(cand - cand[nxt], axis=1))
    return cand[np.sort(chosen)]


@lru_cache(maxsize=512)
def _build_cached(name: str, size: float, colour: Colour) -> ObjectModel:
    return assemble(get_class(name), size, colour)


# ----------------------------------------------------------------------------- registry

_REGISTRY: dict[str, ObjectClass] = {}
_LOADED: list[bool] = []


def register(cls: ObjectClass) -> ObjectClass:
    """Add a class to the catalog (called by ``scenes.objects`` at import)."""
    if cls.name in _REGISTRY:
        raise CatalogError(f"object class {cls.name!r} registered twice")
    _REGISTRY[cls.name] = cls
    return cls


_LOAD_LOCK = threading.RLock()


def _ensure_loaded() -> None:
    """Import ``scenes.objects`` once; the lock keeps a thread from seeing a half-filled
    registry while another thread is importing it."""
    with _LOAD_LOCK:
        if not _LOADED:
            from scenes import objects  # noqa: F401  (registers the classes)

            _LOADED.append(True)


def class_names() -> tuple[str, ...]:
    """All class names, in registration order."""
    _ensure_loaded()
    return tuple(_REGISTRY)


def get_class(name: str) -> ObjectClass:
    """The class called ``name`` (canonical name, case-insensitive)."""
    _ensure_loaded()
    key = name.strip().lower()
    if key in _REGISTRY:
        return _REGISTRY[key]
    raise CatalogError(
        f"unknown object class {name!r}; valid classes: {', '.join(sorted(_REGISTRY))}"
    )


def class_index(name: str) -> int:
    """1-based semantic id of a class (0 is background), from the fixed table
    :data:`scenes.class_ids.CLASS_IDS` (not from registration order)."""
    from scenes.class_ids import CLASS_IDS

    cls = get_class(name)
    if cls.name not in CLASS_IDS:
        raise CatalogError(f"class {cls.name!r} has no semantic id: add it to "
                           "scenes/class_ids.py with the next free number")
    return CLASS_IDS[cls.name]
