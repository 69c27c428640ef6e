"""Camera model: presets, projection round trips, point clouds."""

from __future__ import annotations

import numpy as np
import pytest

from scenes.camera import Camera, Intrinsics, add_depth_noise
from scenes.errors import FreeGraspError


def test_presets_match_reference() -> None:
    d415 = Intrinsics.realsense_d415_1280x720()
    assert (d415.width, d415.height) == (1280, 720)
    assert d415.fx == pytest.approx(912.481) and d415.cy == pytest.approx(353.497)
    k = Intrinsics.default_640x480()
    assert (k.width, k.height, k.cx, k.cy) == (640, 480, 320.0, 240.0)
    # 60 degree horizontal field of view
    assert 2 * np.degrees(np.arctan(k.cx / k.fx)) == pytest.approx(60.0)
    with pytest.raises(FreeGraspError, match="valid: 640x480, d415"):
        Intrinsics.preset("kinect")


@pytest.mark.parametrize("preset", ["640x480", "d415"])
def test_pixel_point_pixel_round_trip(preset: str, rng: np.random.Generator) -> None:
    cam = Camera.looking_down(Intrinsics.preset(preset), np.array([0.5, 0.0, 0.0]), 0.55)
    k = cam.intrinsics
    uv = rng.uniform([0, 0], [k.width - 1, k.height - 1], size=(200, 2))
    depth = rng.uniform(0.2, 0.6, size=200)
    p = cam.deproject(uv, depth)
    uv2, depth2 = cam.project(p)
    np.testing.assert_allclose(uv2, uv, atol=1e-9)
    np.testing.assert_allclose(depth2, depth, atol=1e-12)


def test_looking_down_frame() -> None:
    cam = Camera.looking_down(Intrinsics.default_640x480(), np.array([0.5, 0.0, 0.0]), 0.55)
    R = cam.T_world_cam[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1])  # optical axis straight down
    # the principal point sees the target point, at depth = height
    uv, z = cam.project(np.array([[0.5, 0.0, 0.0]]))
    np.testing.assert_allclose(uv[0], [320, 240])
    assert z[0] == pytest.approx(0.55)
    # image up (smaller v) is +x in the world: away from the robot at the origin
    uv_far, _ = cam.project(np.array([[0.6, 0.0, 0.0]]))
    assert uv_far[0, 1] < 240


def test_depth_image_to_coloured_cloud() -> None:
    cam = Camera.looking_down(Intrinsics(8, 6, 10.0, 10.0, 4.0, 3.0), np.zeros(3), 1.0)
    depth = np.full((6, 8), 1.0, np.float32)
    depth[0, 0] = np.nan  # no measurement
    depth[1, 1] = 0.0
    rgb = np.zeros((6, 8, 3), np.uint8)
    rgb[2, 3] = (255, 0, 0)
    pcd = cam.point_cloud(rgb, depth)
    pts, cols = np.asarray(pcd.points), np.asarray(pcd.colors)
    assert len(pts) == 46
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-12)  # the plane 1 m below the camera
    red = cols[:, 0] == 1.0
    assert red.sum() == 1
    uv, _ = cam.project(pts[red])
    np.testing.assert_allclose(uv[0], [3, 2], atol=1e-9)


def test_bad_camera_inputs() -> None:
    with pytest.raises(FreeGraspError, match="sizes and focal lengths"):
        Intrinsics(0, 480, 500, 500, 320, 240)
    with pytest.raises(FreeGraspError, match="finite 4x4"):
        Camera(Intrinsics.default_640x480(), np.full((4, 4), np.nan))
    cam = Camera.looking_down(Intrinsics.default_640x480(), np.zeros(3), 1.0)
    with pytest.raises(FreeGraspError, match="camera expects"):
        cam.depth_to_points(np.ones((10, 10)))


def test_depth_noise_grows_with_depth(rng: np.random.Generator) -> None:
    near = np.full((200, 200), 0.5, np.float32)
    far = np.full((200, 200), 1.0, np.float32)
    sn = np.std(add_depth_noise(near, rng, sigma=0.002) - near)
    sf = np.std(add_depth_noise(far, rng, sigma=0.002) - far)
    assert sf == pytest.approx(0.002, rel=0.05) and sn == pytest.approx(0.0005, rel=0.05)
    dropped = add_depth_noise(far, rng, sigma=0.0, dropout=0.1)
    assert np.isnan(dropped).mean() == pytest.approx(0.1, abs=0.01)
