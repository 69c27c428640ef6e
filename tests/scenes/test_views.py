"""Rendering and ground truth on hand-built scenes with known answers, checked against an
independent renderer (PyBullet's TinyRenderer) for the occlusion fractions."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest
from scene_builders import box_scene

from scenes.camera import Camera, Intrinsics
from scenes.generate import Scene
from scenes.ground_truth import Difficulty
from scenes.transforms import wxyz_to_xyzw
from scenes.views import default_camera, observe

S = 0.06  # cube size [m]
FLOOR = 0.01  # red bin floor height [m]


def cube(x: float, y: float, layer: int = 0) -> tuple[str, float, tuple[float, float, float]]:
    return ("rubik's cube", S, (x, y, FLOOR + S / 2 + layer * S * 1.05))


def test_floor_depth_is_camera_height() -> None:
    view = observe(box_scene([cube(0.45, 0.1)]))
    # a pixel on the red bin floor far from the cube
    uv, z = view.camera.project(np.array([[0.6, -0.15, FLOOR]]))
    u, v = np.round(uv[0]).astype(int)
    assert view.instances[v, u] == 0
    assert view.depth[v, u] == pytest.approx(z[0], abs=1e-5)
    assert tuple(view.rgb[v, u]) != (0, 0, 0)


def test_modal_inside_amodal_and_areas() -> None:
    view = observe(box_scene([cube(0.5, 0.0), cube(0.52, 0.02, layer=1), cube(0.4, -0.1)]))
    for row, i in enumerate(view.object_ids):
        modal = view.instances == i
        assert not (modal & ~view.amodal[row]).any(), "modal mask leaks outside the amodal mask"
    # the lower cube is partly hidden, the others are fully visible
    assert 0.05 < view.visible_fraction(1) < 0.95
    assert view.visible_fraction(2) == pytest.approx(1.0, abs=1e-3)
    assert view.visible_fraction(3) == pytest.approx(1.0, abs=1e-3)


def test_box_on_box_lower_is_medium() -> None:
    view = observe(box_scene([cube(0.5, 0.0), cube(0.52, 0.02, layer=1)]))
    g = view.graph
    assert g.edges()[0][:2] == (2, 1)
    assert g.difficulty(1) is Difficulty.MEDIUM and g.difficulty(2) is Difficulty.EASY
    assert g.first_picks(1) == [2] and g.grasp_sequence(1) == [2, 1]


def test_chain_of_three_is_hard() -> None:
    view = observe(box_scene([cube(0.5, 0.0), cube(0.53, 0.0, 1), cube(0.56, 0.0, 2)]))
    g = view.graph
    assert g.difficulty(1) is Difficulty.HARD
    assert g.difficulty(2) is Difficulty.MEDIUM
    assert g.first_picks(1) == [3]
    assert g.grasp_sequence(1) == [3, 2, 1]


def test_two_apart_are_easy_and_same_class_is_ambiguous() -> None:
    scene = box_scene([cube(0.42, -0.1), cube(0.58, 0.1)])
    g = observe(scene).graph
    assert g.edges() == []
    assert [g.difficulty(i) for i in (1, 2)] == [Difficulty.EASY, Difficulty.EASY]
    from scenes.ground_truth import is_ambiguous

    assert is_ambiguous(scene.class_names, 1)


def _pybullet_masks(scene: Scene, camera: Camera, only: set[int]) -> np.ndarray:
    """Segmentation of the objects in ``only`` alone, by PyBullet's TinyRenderer."""
    k = camera.intrinsics
    c = pybullet.connect(pybullet.DIRECT)
    try:
        for o in scene.objects:
            if o.instance not in only:
                continue
            m = o.model()
            vis = pybullet.createVisualShape(pybullet.GEOM_MESH, vertices=m.mesh.vertices.tolist(),
                                             indices=m.mesh.faces.reshape(-1).tolist(), physicsClientId=c)
            pose = scene.poses[o.instance]
            pybullet.createMultiBody(0, -1, vis, basePosition=pose.position,
                                     baseOrientation=wxyz_to_xyzw(pose.quaternion).tolist(),
                                     physicsClientId=c)
        # OpenGL view: camera looks down -z with y up = OpenCV frame flipped in y and z
        view = (np.diag([1.0, -1.0, -1.0, 1.0]) @ camera.T_cam_world).T.reshape(-1).tolist()
        fov_y = np.degrees(2 * np.arctan(k.height / 2 / k.fy))
        proj = pybullet.computeProjectionMatrixFOV(fov_y, k.width / k.height, 0.05, 2.0)
        _, _, _, _, seg = pybullet.getCameraImage(k.width, k.height, view, proj,
                                                  renderer=pybullet.ER_TINY_RENDERER, physicsClientId=c)
        return np.asarray(seg).reshape(k.height, k.width)
    finally:
        pybullet.disconnect(c)


def test_occlusion_fractions_match_brute_force_pair_renders() -> None:
    scene = box_scene([cube(0.5, 0.0), cube(0.525, 0.02, 1), ("banana", 0.18, (0.5, -0.03, 0.16))])
    camera = default_camera(intrinsics=Intrinsics(320, 240, 277.1, 277.1, 160.0, 120.0))
    view = observe(scene, camera)
    ids = view.object_ids.tolist()
    checked = 0
    for ia, a in enumerate(ids):
        for ib, b in enumerate(ids):
            if a == b:
                continue
            alone = (_pybullet_masks(scene, camera, {b}) >= 0).sum()
            with_a = _pybullet_masks(scene, camera, {a, b})
            # body ids follow creation order: b is body 0 if b < a, else body 1
            b_body = 0 if b < a else 1
            hidden = 1.0 - (with_a == b_body).sum() / alone
            assert view.fractions[ia, ib] == pytest.approx(hidden, abs=0.03), (a, b)
            checked += hidden > 0.05
    assert checked >= 2  # the scene really has occlusions to compare


def test_depth_noise_leaves_truth_exact(rng: np.random.Generator) -> None:
    scene = box_scene([cube(0.5, 0.0), cube(0.52, 0.02, 1)])
    clean = observe(scene)
    noisy = observe(scene, rng=rng, depth_noise=0.002)
    assert not np.allclose(clean.depth, noisy.depth)
    np.testing.assert_array_equal(clean.instances, noisy.instances)
    with pytest.raises(ValueError, match="rng"):
        observe(scene, depth_noise=0.001)
