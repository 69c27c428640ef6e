"""The object catalog: class metadata, mesh validity, graspability, looks that can fail."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from scenes import catalog
from scenes.catalog import ObjectModel, assemble, class_index, class_names, get_class
from scenes.errors import CatalogError

REQUIRED = (
    "rubik's cube",
    "toy car",
    "screwdriver",
    "juice box",
    "banana",
    "apple",
    "mug",
    "tennis ball",
    "soda can",
    "marker",
    "book",
    "sponge",
    "spray bottle",
    "hammer",
    "toothbrush",
    "rubber duck",
    "teddy bear",
    "lego brick",
)
COLOUR_NAMES = {
    "red",
    "orange",
    "yellow",
    "green",
    "blue",
    "purple",
    "pink",
    "brown",
    "black",
    "white",
    "grey",
    "silver",
}
NAMES = class_names()
CASES = [
    (name, size, colour.name)
    for name in NAMES
    for size in get_class(name).size_range
    for colour in get_class(name).colours
]


def _hull(points: np.ndarray) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(points)


def test_catalog_has_at_least_30_classes() -> None:
    assert len(NAMES) >= 30
    assert len(set(NAMES)) == len(NAMES)


def test_required_classes_exist() -> None:
    missing = [n for n in REQUIRED if n not in NAMES]
    assert not missing


def test_lookup_is_case_and_space_insensitive() -> None:
    assert get_class("  Soda Can ").name == "soda can"


def test_unknown_class_raises_with_valid_options() -> None:
    with pytest.raises(CatalogError) as err:
        get_class("flux capacitor")
    msg = str(err.value)
    assert "flux capacitor" in msg
    assert "banana" in msg and "rubik's cube" in msg


def test_unknown_colour_raises_with_valid_options() -> None:
    cls = get_class("mug")
    with pytest.raises(CatalogError) as err:
        cls.build(0.1, "turquoise")
    msg = str(err.value)
    assert "turquoise" in msg
    for c in cls.colours:
        assert c.name in msg


def test_class_index_is_one_based_and_unique() -> None:
    idx = [class_index(n) for n in NAMES]
    assert sorted(idx) == list(range(1, len(NAMES) + 1))
    assert class_index(NAMES[0]) == 1
    with pytest.raises(CatalogError):
        class_index("no such thing")


@pytest.mark.parametrize("name", NAMES)
def test_class_metadata(name: str) -> None:
    cls = get_class(name)
    assert cls.name == name == name.lower()
    assert 3 <= len(cls.synonyms) <= 6
    assert all(s and s == s.lower() and s != name for s in cls.synonyms)
    assert 1 <= len(cls.descriptions) <= 3
    assert all(d.startswith("the ") and d == d.lower() for d in cls.descriptions)
    lo, hi = cls.size_range
    assert 0.01 <= lo <= hi <= 0.22
    mlo, mhi = cls.mass_range
    assert 0 < mlo <= mhi <= 1.0
    assert 0.4 <= cls.friction <= 0.9
    assert 2 <= len(cls.colours) <= 5
    names = [c.name for c in cls.colours]
    assert len(set(names)) == len(names)
    assert set(names) <= COLOUR_NAMES
    assert len({c.rgb for c in cls.colours}) == len(cls.colours)
    for c in cls.colours:
        assert all(0 <= v <= 255 for v in c.rgb)


def test_synonyms_are_unambiguous() -> None:
    seen: dict[str, str] = {}
    for name in NAMES:
        for s in get_class(name).synonyms:
            assert s not in NAMES, f"synonym {s!r} of {name!r} is another class name"
            assert s not in seen, f"synonym {s!r} used by {seen.get(s)!r} and {name!r}"
            seen[s] = name


@pytest.mark.parametrize(("name", "size", "colour"), CASES)
def test_build_is_valid(name: str, size: float, colour: str) -> None:
    m = get_class(name).build(size, colour)
    assert isinstance(m, ObjectModel)
    assert m.class_name == name and m.colour.name == colour
    v = np.asarray(m.mesh.vertices)
    assert np.isfinite(v).all()
    assert float(np.max(m.extents)) == pytest.approx(size, abs=1e-6)
    assert m.face_rgb.shape == (len(m.mesh.faces), 3)
    assert m.face_rgb.dtype == np.uint8
    assert len(m.mesh.faces) <= 4000
    assert m.collision_parts
    volumes, centres = [], []
    for part in m.collision_parts:
        assert part.ndim == 2 and part.shape[1] == 3 and len(part) >= 4
        assert np.isfinite(part).all()
        h = _hull(part)
        assert h.volume > 1e-10
        volumes.append(h.volume)
        centres.append(h.center_mass)
    vol = np.asarray(volumes)
    com = (vol[:, None] * np.asarray(centres)).sum(0) / vol.sum()
    assert np.linalg.norm(com) < 1e-3
    lo, hi = get_class(name).mass_range
    assert lo - 1e-9 <= m.mass <= hi + 1e-9
    # Collision pieces stay within the visual mesh's bounds (no stray hulls).
    allpts = np.vstack(m.collision_parts)
    assert (allpts.min(0) >= v.min(0) - 1e-6).all() and (allpts.max(0) <= v.max(0) + 1e-6).all()


@pytest.mark.parametrize("name", NAMES)
def test_graspable_at_largest_size(name: str) -> None:
    cls = get_class(name)
    for colour in cls.colours:
        assert cls.build(cls.size_range[1], colour).min_width() <= 0.080


@pytest.mark.parametrize("name", NAMES)
def test_build_is_deterministic(name: str) -> None:
    cls = get_class(name)
    size, colour = float(np.mean(cls.size_range)), cls.colours[-1]
    a, b = assemble(cls, size, colour), assemble(cls, size, colour)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert np.array_equal(a.face_rgb, b.face_rgb)
    assert len(a.collision_parts) == len(b.collision_parts)
    assert all(
        np.array_equal(p, q) for p, q in zip(a.collision_parts, b.collision_parts, strict=True)
    )


def test_build_accepts_colour_object_and_caches() -> None:
    cls = get_class("apple")
    a = cls.build(0.07, cls.colours[1])
    b = cls.build(0.07, cls.colours[1].name)
    assert a is b
    assert a.colour.name == cls.colours[1].name


def test_colour_variants_change_face_colours() -> None:
    cls = get_class("soda can")
    a = cls.build(0.12, cls.colours[0])
    b = cls.build(0.12, cls.colours[1])
    assert not np.array_equal(a.face_rgb, b.face_rgb)


def test_mass_scales_with_size() -> None:
    cls = get_class("hammer")
    small = cls.build(cls.size_range[0], cls.colours[0])
    big = cls.build(cls.size_range[1], cls.colours[0])
    assert small.mass == pytest.approx(cls.mass_range[0])
    assert big.mass == pytest.approx(cls.mass_range[1])


def _concavity(m: ObjectModel) -> float:
    parts = sum(_hull(p).volume for p in m.collision_parts)
    return m.mesh.convex_hull.volume / parts


@pytest.mark.parametrize("name", ["banana", "mug", "cup", "bowl", "tape roll", "scissors"])
def test_concave_objects_are_not_one_hull(name: str) -> None:
    cls = get_class(name)
    m = cls.build(cls.size_range[1], cls.colours[0])
    assert len(m.collision_parts) >= 4
    assert _concavity(m) > 1.3


def test_mug_is_hollow() -> None:
    cls = get_class("mug")
    m = cls.build(0.1, "white")
    # A ray straight down the mug's axis passes the rim height and hits the inside bottom.
    wall = np.vstack(m.collision_parts)
    top = float(wall[:, 2].max())
    bottom = float(wall[:, 2].min())
    # The axis: centre of the wall pieces' xy bounds, ignoring the handle (at +x).
    lo, hi = wall[:, :2].min(0), wall[:, :2].max(0)
    radius = (hi[1] - lo[1]) / 2
    axis = np.array([lo[0] + radius, (lo[1] + hi[1]) / 2])
    locs, _, _ = m.mesh.ray.intersects_location([[axis[0], axis[1], top + 0.05]], [[0, 0, -1]])
    first = float(np.max(locs[:, 2]))
    assert first < bottom + 0.25 * (top - bottom)


def test_rubiks_cube_top_face_is_colourful() -> None:
    cls = get_class("rubik's cube")
    for colour in cls.colours:
        m = cls.build(0.055, colour)
        normals = m.mesh.face_normals
        zmax = float(m.mesh.vertices[:, 2].max())
        centres_z = m.mesh.triangles_center[:, 2]
        top = (normals[:, 2] > 0.99) & (centres_z > zmax - 1e-4)
        colours = {tuple(c) for c in m.face_rgb[top]}
        assert len(colours) >= 6
        # The variant colour dominates the top face, so colour words still pick a cube.
        counts = {c: int(np.sum(np.all(m.face_rgb[top] == c, axis=1))) for c in colours}
        assert max(counts, key=counts.get) == colour.rgb


def test_banana_is_yellow_with_brown_tips() -> None:
    m = get_class("banana").build(0.18, "yellow")
    rgb = [tuple(c) for c in m.face_rgb]
    yellow = get_class("banana").colour("yellow").rgb
    assert rgb.count(yellow) > len(rgb) / 2
    assert any(c[0] < 130 and c[2] < 60 for c in rgb)  # dark brown tips


@pytest.mark.parametrize(
    ("name", "secondary"),
    [
        ("screwdriver", (195, 195, 200)),  # grey metal shaft
        ("soda can", (195, 195, 200)),  # silver top
        ("book", (245, 242, 230)),  # white page edges
        ("sponge", (30, 120, 50)),  # green scrub layer
        ("rubber duck", (245, 130, 10)),  # orange beak
    ],
)
def test_secondary_colours_present(name: str, secondary: tuple[int, int, int]) -> None:
    cls = get_class(name)
    for colour in cls.colours:
        m = cls.build(cls.size_range[0], colour)
        assert np.any(np.all(m.face_rgb == secondary, axis=1))


def test_builders_do_not_touch_global_random_state() -> None:
    np.random.seed(1234)
    before = np.random.random()
    np.random.seed(1234)
    for name in NAMES:
        cls = get_class(name)
        assemble(cls, cls.size_range[0], cls.colours[0])
    assert np.random.random() == before


def test_registry_rejects_duplicates() -> None:
    cls = get_class("banana")
    with pytest.raises(CatalogError):
        catalog.register(cls)


def test_collision_hulls_keep_the_shape_of_every_part() -> None:
    """Each collider is the hull of at most MAX_HULL_POINTS support points; it must keep
    most of the part's own convex hull (brute force: trimesh on all the part's vertices),
    on every side: a dice once collided as a 1.4 mm plate."""
    from scenes.catalog import MAX_HULL_POINTS, support_points

    for name in class_names():
        cls = get_class(name)
        for part in cls.builder(0.1, cls.colours[0]):
            if not part.collide:
                continue
            v = np.asarray(part.mesh.vertices)
            kept = support_points(v)
            assert len(kept) <= MAX_HULL_POINTS
            full = trimesh.convex.convex_hull(v)
            hull = trimesh.convex.convex_hull(kept)
            assert hull.volume > 0.85 * full.volume, name
            ext = np.ptp(v, axis=0)
            assert np.all(np.ptp(kept, axis=0) > 0.9 * ext), name
