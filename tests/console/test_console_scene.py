"""The 3D scene's geometry: cloud, mark points, gripper outlines, robot configuration."""

from __future__ import annotations

import numpy as np
from console_fakes import FakeWorld, TopGrasper, fake_pipeline, fake_scene

from console.robot_view import cfg_from_joint_state
from console.scene_draw import (
    FINGER_BACK,
    STEM,
    cloud_points,
    gripper_outline,
    mark_points,
    recolour,
    wxyz_from_matrix,
)
from pipeline.records import Mark, Mask
from robots.assets import ARM_JOINT_NAMES


def _obs():
    return FakeWorld(fake_scene()).observe()


def test_cloud_points_are_the_depth_pixels_in_the_world() -> None:
    obs = _obs()
    pts, colours, uv = cloud_points(obs, stride=2)
    assert pts.dtype == np.float32 and colours.dtype == np.uint8
    assert len(pts) == len(colours) == len(uv) > 1000
    assert (uv % 2 == 0).all()
    back, _ = obs.camera.project(pts.astype(float))
    assert np.abs(back - uv).max() < 1e-2  # each point projects onto its pixel
    assert np.array_equal(colours, obs.rgb[uv[:, 1], uv[:, 0]])


def test_recolour_only_touches_the_mask() -> None:
    obs = _obs()
    _, colours, uv = cloud_points(obs)
    mask = obs.truth.instances == 4
    out = recolour(colours, uv, mask, (0, 255, 0), 1.0)
    sel = mask[uv[:, 1], uv[:, 0]]
    assert sel.any() and (out[sel] == (0, 255, 0)).all()
    assert np.array_equal(out[~sel], colours[~sel])


def test_mark_points_lie_on_the_objects() -> None:
    obs = _obs()
    p = fake_pipeline().propose(obs, "the mug")
    pts = mark_points(obs, p.marks)
    uv, depth = obs.camera.project(pts)
    for m, q, z in zip(p.marks, uv, depth):
        assert np.hypot(*(q - m.uv)) < 1.0
        assert abs(z - obs.depth[int(m.uv[1]), int(m.uv[0])]) < 0.02
    # a mark over a pixel without depth still gets a point
    hole = obs.depth.copy()
    hole[:, :] = np.nan
    from dataclasses import replace

    assert mark_points(replace(obs, depth=hole), [Mark(1, (5.0, 5.0))]).shape == (1, 3)


def test_gripper_outline_spans_width_and_depth() -> None:
    obs = _obs()
    g = TopGrasper().estimate(obs, Mask(obs.truth.instances == 4, 4))[1]
    segs, knob = gripper_outline(g)
    assert segs.shape == (5, 2, 3)
    T = g.T_world_grasp
    approach, closing = T[:3, 0], T[:3, 1]
    tips = segs[:2, 1]
    assert np.isclose(np.linalg.norm(tips[0] - tips[1]), g.width)
    assert np.allclose((tips - T[:3, 3]) @ approach, g.depth)
    assert np.allclose(abs((tips - T[:3, 3]) @ closing), g.width / 2)
    assert np.isclose((knob - T[:3, 3]) @ approach, -(FINGER_BACK + STEM))
    assert knob[2] > T[2, 3]  # a top grasp: the stem points up


def test_robot_configuration_follows_joint_names() -> None:
    actuated = ("wrist_3_joint", "finger_joint", *ARM_JOINT_NAMES[:5], "other")
    q = np.arange(6) * 0.1
    cfg = cfg_from_joint_state(actuated, q, 0.4)
    assert np.allclose(cfg, [0.5, 0.4, 0.0, 0.1, 0.2, 0.3, 0.4, 0.0])


def test_quaternion_is_wxyz() -> None:
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    w, x, y, z = wxyz_from_matrix(Rz)
    assert np.allclose([w, x, y, z], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])
