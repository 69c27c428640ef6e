"""The ``antipodal`` grasp estimator on hand-built, rendered bin scenes with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from grasp_scenes import (
    angle_deg,
    extents,
    gripper_hits,
    gripper_hulls,
    observation_and_mask,
    resting,
    view_of,
    world_points,
)

from pipeline.grasping import AntipodalConfig, AntipodalGrasper, GripperModel, plan_grasps
from pipeline.records import GraspCandidate, Mask
from pipeline.stages import GraspEstimator
from pipeline.tools.bench_grasp_estimate import benchmark_grasping
from scenes.errors import FreeGraspError

DOWN = np.array([0.0, 0.0, -1.0])
SPONGE = 0.095  # sponge size [m]: 95 x 62 x 36 mm, one side under the stroke, one over


def _check_filters(grasps: list[GraspCandidate], mask: Mask, obs) -> None:
    """The paper's filters, on every candidate: approach within 30 degrees of straight
    down, the grasp's centre (somewhere between the TCP and the fingertips, on the
    approach axis) projecting inside the mask; and a proper graspnet frame."""
    for g in grasps:
        R = g.T_world_grasp[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0.999
        assert angle_deg(R[:, 0], DOWN, unsigned=False) <= 30.0 + 1e-6
        axis = g.T_world_grasp[:3, 3] + np.linspace(0.0, g.depth, 20)[:, None] * R[:, 0]
        uv, _ = obs.camera.project(axis)
        ui, vi = np.rint(uv).astype(int).T
        assert mask.mask[vi, ui].any()
        assert np.allclose(g.T_cam_grasp, obs.camera.T_cam_world @ g.T_world_grasp)
        assert 0 < g.width <= 0.085 + 1e-9
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)


@pytest.fixture(scope="module")
def sponge_view():
    return view_of(resting(1, "sponge", SPONGE, (0.03, -0.02), 30.0))


@pytest.mark.parametrize("yaw", [0.0, 30.0, 112.0])
def test_box_is_grasped_across_its_short_side(yaw: float) -> None:
    ext = extents("sponge", SPONGE)
    short, long_ = float(ext[1]), float(ext[0])
    assert short < 0.085 - 0.008 < 0.085 < long_  # the scene is what the test claims
    view = view_of(resting(1, "sponge", SPONGE, (0.03, -0.02), yaw))
    obs, mask = observation_and_mask(view)
    grasps = AntipodalGrasper().estimate(obs, mask)
    assert grasps
    _check_filters(grasps, mask, obs)
    best = grasps[0]
    short_axis = np.array([-np.sin(np.radians(yaw)), np.cos(np.radians(yaw)), 0.0])
    assert angle_deg(best.T_world_grasp[:3, 1], short_axis) <= 10.0
    assert short <= best.width < 0.085
    assert best.object_id == 1


def test_box_with_depth_noise_and_dropout() -> None:
    rng = np.random.default_rng(7)
    view = view_of(resting(1, "sponge", SPONGE, (-0.02, 0.04), 60.0), rng=rng,
                   depth_noise=0.002, dropout=0.02)
    obs, mask = observation_and_mask(view)
    grasps = AntipodalGrasper().estimate(obs, mask)
    assert grasps
    _check_filters(grasps, mask, obs)
    short_axis = np.array([-np.sin(np.radians(60.0)), np.cos(np.radians(60.0)), 0.0])
    assert angle_deg(grasps[0].T_world_grasp[:3, 1], short_axis) <= 10.0


@pytest.mark.slow
def test_mug_candidates_are_collision_free() -> None:
    view = view_of(resting(1, "mug", 0.095, (0.02, 0.03), 20.0))
    obs, mask = observation_and_mask(view)
    grasper = AntipodalGrasper()
    grasps = grasper.estimate(obs, mask)
    assert grasps
    _check_filters(grasps, mask, obs)
    scene = world_points(view)  # full resolution, not the estimator's voxels
    not_mug = world_points(view, (0,))  # bin, table
    for g in grasps:
        hits = gripper_hits(g, scene)
        assert hits["fingers"] == 0 and hits["linkage"] == 0, hits
        assert gripper_hits(g, not_mug)["closing"] == 0
        assert gripper_hits(g, world_points(view, (1,)))["closing"] > 0


@pytest.mark.parametrize(("cls", "size", "yaw"), [("book", 0.16, 15.0), ("bowl", 0.15, 0.0)])
def test_object_wider_than_the_stroke_gets_no_candidate(cls: str, size: float, yaw: float) -> None:
    ext = extents(cls, size)
    assert min(ext[0], ext[1]) > 0.09  # wider than the stroke in every horizontal direction
    view = view_of(resting(1, cls, size, (0.0, 0.0), yaw))
    obs, mask = observation_and_mask(view)
    assert AntipodalGrasper().estimate(obs, mask) == []


def test_candidates_sorted_and_deterministic(sponge_view) -> None:
    obs, mask = observation_and_mask(sponge_view)
    a = AntipodalGrasper(seed=3).estimate(obs, mask)
    b = AntipodalGrasper(AntipodalConfig(seed=3)).estimate(obs, mask)
    assert len(a) > 1 and len(a) == len(b)
    assert [g.score for g in a] == sorted((g.score for g in a), reverse=True)
    for ga, gb in zip(a, b):
        assert ga.score == gb.score and ga.width == gb.width
        assert np.array_equal(ga.T_world_grasp, gb.T_world_grasp)
    # deduplicated: no two candidates at the same place with the same axes (the slabs'
    # closing directions are 15 degrees apart, the suppression's own angle: test below it)
    for i, gi in enumerate(a):
        for gj in a[i + 1:]:
            same_place = np.linalg.norm(gi.T_world_grasp[:3, 3] - gj.T_world_grasp[:3, 3]) < 0.01
            same_axes = (angle_deg(gi.T_world_grasp[:3, 1], gj.T_world_grasp[:3, 1]) < 14
                         and angle_deg(gi.T_world_grasp[:3, 0], gj.T_world_grasp[:3, 0]) < 14)
            assert not (same_place and same_axes)


def test_graspnet_row_round_trip(sponge_view) -> None:
    obs, mask = observation_and_mask(sponge_view)
    g = AntipodalGrasper().estimate(obs, mask)[0]
    row = g.to_graspnet_row()
    assert row.shape == (17,)
    back = GraspCandidate.from_graspnet_row(row, obs.T_world_cam)
    assert np.allclose(back.T_world_grasp, g.T_world_grasp, atol=1e-12)
    assert np.allclose(back.T_cam_grasp, g.T_cam_grasp, atol=1e-12)
    assert (back.width, back.depth, back.score, back.height, back.object_id) == (
        g.width, g.depth, g.score, g.height, g.object_id)
    # the executor's TCP: z along the approach, x along the closing axis, same origin
    tcp = g.T_world_tcp
    assert np.allclose(tcp[:3, 2], g.T_world_grasp[:3, 0])
    assert np.allclose(tcp[:3, 0], g.T_world_grasp[:3, 1])


def test_neighbours_never_inside_the_gripper() -> None:
    """A sponge touching a lower book along one long side and a taller cube at one end:
    fingers may go above the book but into neither neighbour."""
    e, eb, ec = extents("sponge", SPONGE), extents("book", 0.14), extents("rubik's cube", 0.055)
    sponge = resting(1, "sponge", SPONGE, (0.0, 0.0), 0.0)
    book = resting(2, "book", 0.14, (0.0, -(e[1] + eb[1]) / 2 - 0.001), 0.0)
    cube = resting(3, "rubik's cube", 0.055, ((e[0] + ec[0]) / 2 + 0.001, 0.0), 0.0)
    view = view_of(sponge, book, cube)
    obs, mask = observation_and_mask(view)
    grasper = AntipodalGrasper()
    grasps = grasper.estimate(obs, mask)
    assert grasps
    _check_filters(grasps, mask, obs)
    neighbours = world_points(view, (2, 3))
    book_top = float(world_points(view, (2,))[:, 2].max())
    for g in grasps:
        hits = gripper_hits(g, neighbours)
        assert hits == {"fingers": 0, "linkage": 0, "closing": 0}, hits
    # the best grasps close across the short side, towards the book: their fingertips
    # stop above it
    best = grasps[0]
    assert angle_deg(best.T_world_grasp[:3, 1], np.array([0.0, 1.0, 0.0])) <= 10.0
    tip = best.T_world_grasp[:3, 3] + best.depth * best.T_world_grasp[:3, 0]
    assert tip[2] > book_top


@pytest.mark.slow
def test_pair_generator_alone_gives_valid_grasps() -> None:
    """Two-contact pairs (no top-down slabs) on a ball: horizontal-ish closing axes
    through the ball, collision free."""
    view = view_of(resting(1, "tennis ball", 0.066, (0.06, 0.05), 0.0))
    obs, mask = observation_and_mask(view)
    grasper = AntipodalGrasper(generators=("pairs",))
    grasps = grasper.estimate(obs, mask)
    assert grasps
    _check_filters(grasps, mask, obs)
    scene = world_points(view)
    centre = world_points(view, (1,)).mean(axis=0)
    for g in grasps[:10]:
        closing = g.T_world_grasp[:3, 1]
        assert abs(closing[2]) <= np.sin(np.radians(30.0)) + 1e-9
        offset = g.T_world_grasp[:3, 3] - centre
        assert np.linalg.norm(offset - (offset @ closing) * closing) < 0.04
        hits = gripper_hits(g, scene)
        assert hits["fingers"] == 0 and hits["linkage"] == 0


def test_empty_mask_and_missing_depth_give_no_grasp(sponge_view) -> None:
    obs, mask = observation_and_mask(sponge_view)
    grasper = AntipodalGrasper()
    assert grasper.estimate(obs, Mask(np.zeros_like(mask.mask), 1)) == []
    depth = np.where(mask.mask, np.nan, obs.depth).astype(np.float32)
    assert plan_grasps(depth, obs.camera, mask.mask).grasps == ()


def test_protocol_config_and_backend() -> None:
    from pipeline.backends import make

    grasper = make("grasper", "antipodal", n_samples=64)
    assert isinstance(grasper, AntipodalGrasper) and isinstance(grasper, GraspEstimator)
    assert grasper.name == "antipodal" and grasper.config.n_samples == 64
    with pytest.raises(FreeGraspError, match="unknown AntipodalConfig"):
        AntipodalGrasper(stroke=0.1)
    with pytest.raises(FreeGraspError, match="friction"):
        AntipodalConfig(friction=0.0)
    with pytest.raises(FreeGraspError, match="generators"):
        AntipodalConfig(generators=("graspnet",))


def test_gripper_model_tips_follow_the_urdf() -> None:
    """The fingertips' reach past the TCP at each opening is the URDF's (pinocchio's pad
    boxes, robots.gripper_geometry): 12 mm open, 14 mm more shut."""
    from robots.gripper_geometry import pad_reach

    g = GripperModel()
    widths = np.linspace(0.0, g.stroke, 12)
    tips = g.tip_offset(widths)
    assert np.allclose(tips, [pad_reach(w) for w in widths], atol=5e-4)
    assert tips[0] - tips[-1] > 0.012  # the pads dip as they close
    assert 0.011 < tips[-1] < 0.013 and 0.025 < tips[0] < 0.027


@pytest.mark.parametrize("width", [0.02, 0.055, 0.085])
def test_gripper_model_holds_the_urdf_hulls(width: float) -> None:
    """Every point inside the executor's collision hulls (yourdfpy, independently of the
    banded envelope) is in the model's body, to half a millimetre; points between the
    pads are its closing region, and a point beside a pad along the binormal is free."""
    from pipeline.records import R_GRASPNET_TCP

    hulls = gripper_hulls(width)
    rng = np.random.default_rng(7)
    tcp = rng.uniform([-0.08, -0.05, -0.2], [0.08, 0.05, 0.03], size=(40000, 3))
    inside = np.zeros(len(tcp), dtype=bool)
    for _, hull in hulls:
        inside |= hull.find_simplex(tcp) >= 0
    local = tcp @ R_GRASPNET_TCP.T  # tcp axes (z approach, x closing) to grasp axes
    g = GripperModel()
    body, closing = g.part_masks(local, width, approach_distance=0.0, margin=0.0005)
    assert inside.sum() > 1000 and not (inside & ~body).any()
    tip = float(g.tip_offset(width))
    probes = np.array([[tip - 0.01, 0.0, 0.0],  # between the pads
                       [tip - 0.01, width / 2 + 0.003, 0.0],  # in a pad
                       [tip - 0.01, width / 2 + 0.003, 0.03],  # beside it (binormal)
                       [-0.08, 0.0, 0.0],  # the gripper's base
                       [tip + 0.005, 0.0, 0.0]])  # beyond the fingertips
    body, closing = g.part_masks(probes, width, approach_distance=0.05)
    assert body.tolist() == [False, True, False, True, False]
    assert closing.tolist() == [True, False, False, False, False]


def test_shipped_envelope_matches_the_urdf() -> None:
    from pipeline.grasping.gripper_envelope import build_envelope, gripper_envelope

    shipped, fresh = gripper_envelope(), build_envelope()
    assert np.allclose(shipped.tip, fresh.tip, atol=1e-6)
    for part in ("fingers", "linkage"):
        a, b = getattr(shipped, part), getattr(fresh, part)
        for k in ("y_lo", "y_hi", "z_half"):
            x, y = getattr(a, k), getattr(b, k)
            assert np.array_equal(np.isfinite(x), np.isfinite(y))
            assert np.allclose(x[np.isfinite(x)], y[np.isfinite(y)], atol=5e-4), (part, k)


def test_benchmark_reports_its_figures() -> None:
    r = benchmark_grasping(n_points=2000, repeats=1)
    assert r["n_points"] == 2000 and r["n_grasps"] > 0
    assert r["median_s"] > 0 and r["target_s"] == 0.1
    assert {"stage_clouds_s", "stage_collision_s"} <= set(r)


def test_an_object_against_the_wall_is_grasped_leaning_away_from_it() -> None:
    """A 23 mm die 1 mm from the red bin's +x wall: no top-down slab gets down beside it
    (the 75 mm gripper base meets the wall); leaning about the closing axis, which then
    runs along the wall, fingertips towards the wall and body away, does, and none of its
    grasps puts the executor's gripper into the wall or the floor."""
    from grasp_scenes import BIN

    e = extents("dice", 0.023)
    view = view_of(resting(1, "dice", 0.023, (BIN.inner_x / 2 - e[0] / 2 - 0.001, 0.0), 0.0))
    obs, mask = observation_and_mask(view)
    assert AntipodalGrasper(tilts_deg=(), generators=("slabs",)).estimate(obs, mask) == []
    grasps = AntipodalGrasper(generators=("slabs",)).estimate(obs, mask)
    assert grasps
    bin_points = world_points(view, (0,))
    for g in grasps:
        approach, closing = g.T_world_grasp[:3, 0], g.T_world_grasp[:3, 1]
        assert 10.0 <= np.degrees(np.arccos(-approach[2])) <= 30.0 + 1e-6
        assert abs(closing[0]) < 0.05 and approach[0] > 0  # along the wall; tips towards it
        hits = gripper_hits(g, bin_points)
        assert hits["fingers"] == 0 and hits["linkage"] == 0, hits


def test_a_leaning_slab_holds_the_object_on_its_row() -> None:
    """A slab leaning 15 or 25 degrees about its closing axis: the stretch of the pads'
    centre line below the object's top (sampled from the TCP to the fingertips) is
    centred on the slab's row, and the candidate's centre lies on that stretch; an
    upright TCP above the row would put the stretch depth x sin(lean), 5-9 mm, off it."""
    from pipeline.grasping.antipodal import _tilted_slabs

    cfg = AntipodalConfig()
    g = cfg.gripper
    mid, top, width = np.array([[0.5, 0.02]]), np.array([0.06]), np.array([0.05])
    depth = np.atleast_1d(g.tip_offset(width))
    cand = _tilted_slabs(cfg, mid, np.array([[1.0, 0.0]]), top, width, depth, np.ones(1))
    assert len(cand) == 2 * len(cfg.tilts_deg) * len(cfg.tilt_insertions)
    for k in range(len(cand)):
        a = cand.R[k][:, 0]
        line = cand.origin[k] + np.linspace(0.0, cand.depth[k], 2001)[:, None] * a
        below = line[line[:, 2] < top[0]]
        assert len(below) > 0
        assert np.linalg.norm(below[:, :2].mean(axis=0) - mid[0]) < 5e-4
        assert np.linalg.norm(cand.centre[k] - below.mean(axis=0)) < 5e-4


def test_a_thin_object_by_the_far_wall_is_judged_where_the_pads_hold_it() -> None:
    """A 14 mm battery 3 mm from the -y wall, 0.19 m off the camera's axis: its leaning
    candidates hold it a few millimetres under its top, but their TCPs lie above it and
    project beside its 14 px wide mask. The in-mask filter tests the grasp's centre, so
    none is removed for its centre lying outside the mask (all 128 were, with the TCP)."""
    view = view_of(resting(1, "battery", 0.05, (0.0, -0.19), 0.0))
    obs, mask = observation_and_mask(view)
    plan = plan_grasps(obs.depth, obs.camera, mask.mask)
    assert dict(plan.funnel.generated)["tilted slabs"] > 0
    assert "centre outside the mask" not in dict(plan.funnel.removed)
