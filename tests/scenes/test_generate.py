"""Scene generation: seeded, settled inside the bin, bounded retries with a named error."""

from __future__ import annotations

import numpy as np
import pytest

from scenes.catalog import class_names
from scenes.errors import SceneGenerationError
from scenes.generate import GenerationConfig, generate_scene, sample_objects
from scenes.physics import BinPhysics, random_quaternion
from scenes.transforms import quat_wxyz_to_matrix, wxyz_to_xyzw, xyzw_to_wxyz
from scenes.views import observe


@pytest.fixture(scope="module")
def scene():
    return generate_scene(7, n_objects=12)


@pytest.mark.slow
def test_same_seed_rebuilds_identically(scene) -> None:
    again = generate_scene(7, n_objects=12)
    assert again.objects == scene.objects and again.poses == scene.poses
    assert scene.seed == 7
    other = generate_scene(8, n_objects=12)
    assert other.poses != scene.poses


def test_objects_rest_inside_the_red_bin(scene) -> None:
    b = scene.workcell.red_bin
    assert len(scene.objects) == 12 and np.isfinite(scene.settle_time)
    for o in scene.objects:
        p = np.asarray(scene.poses[o.instance].position)
        assert b.contains_xy(p), o
        assert b.floor_z < p[2] < b.floor_z + 0.3, o
    # re-simulating the stored poses moves nothing: the scene really was at rest
    with BinPhysics(scene.workcell) as sim:
        for o in scene.objects:
            pose = scene.poses[o.instance]
            sim.add_object(o.instance, o.model(), np.asarray(pose.position), np.asarray(pose.quaternion))
        sim.step(0.5)
        for o in scene.objects:
            p, _ = sim.object_pose(o.instance)
            assert np.linalg.norm(p - scene.poses[o.instance].position) < 0.01, o


def test_support_graph_from_contacts(scene) -> None:
    lower_of = {}
    for c in scene.contacts:
        lower_of.setdefault(c.upper, set()).add(c.lower)
    # every object touches something, and something rests on the bin (id 0)
    assert set(lower_of) | {c.lower for c in scene.contacts} >= {o.instance for o in scene.objects}
    assert any(0 in v for v in lower_of.values())


def test_ambiguous_sampling_repeats_classes(rng: np.random.Generator) -> None:
    specs = sample_objects(rng, 10, ambiguity_prob=1.0)
    names = [s.class_name for s in specs]
    assert len(set(names)) < len(names)
    specs = sample_objects(rng, 10, ambiguity_prob=0.0)
    assert len({s.class_name for s in specs}) == 10
    assert all(s.class_name in class_names() for s in specs)
    assert [s.instance for s in specs] == list(range(1, 11))


def test_unsettled_scene_fails_with_named_error() -> None:
    cfg = GenerationConfig(settle_seconds=0.05, max_attempts=2)
    with pytest.raises(SceneGenerationError, match=r"after 2 attempts \(objects still moving"):
        generate_scene(3, cfg, n_objects=6)
    with pytest.raises(SceneGenerationError, match="min_objects"):
        GenerationConfig(min_objects=5, max_objects=4)


def test_quaternion_conversions(rng: np.random.Generator) -> None:
    import pybullet

    for _ in range(20):
        q = random_quaternion(rng)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(xyzw_to_wxyz(wxyz_to_xyzw(q)), q)
        R_pb = np.asarray(pybullet.getMatrixFromQuaternion(wxyz_to_xyzw(q).tolist())).reshape(3, 3)
        np.testing.assert_allclose(quat_wxyz_to_matrix(q), R_pb, atol=1e-9)


def test_generated_view_has_consistent_truth(scene) -> None:
    view = observe(scene)
    assert set(view.object_ids.tolist()) <= {o.instance for o in scene.objects}
    g = view.graph
    for i in g.ids:
        picks = g.first_picks(i)
        assert all(g.is_free(p) for p in picks)
        seq = g.grasp_sequence(i)
        assert seq[-1] == i and len(seq) == len(g.blockers(i)) + 1
