"""The grasp funnel: "no grasp" always says why, counted candidate by candidate."""

from __future__ import annotations

import numpy as np
from grasp_scenes import BIN, extents, observation_and_mask, resting, view_of

from pipeline.grasping import AntipodalGrasper, plan_grasps
from pipeline.grasping.antipodal import AntipodalConfig, obstacle_labels
from pipeline.grasping.funnel import FunnelBuilder, GraspFunnel

MARKER = ("marker", 0.15)  # 15 cm long, 2.4 cm wide: only across it fits the 85 mm stroke


def _plan(dx: float):
    view = view_of(resting(1, *MARKER, (dx, 0.0), 90.0))  # its length along the wall (y)
    obs, mask = observation_and_mask(view)
    return plan_grasps(obs.depth, obs.camera, mask.mask)


def _accounted(f: GraspFunnel) -> None:
    """Every generated candidate is kept or removed exactly once."""
    assert f.total == f.kept + sum(n for _, n in f.removed), f


def test_a_marker_flush_against_the_wall_has_no_grasp_and_the_funnel_names_the_wall() -> None:
    free = _plan(0.0)
    assert free.grasps and free.funnel.kept == len(free.grasps)
    _accounted(free.funnel)
    wall_side = BIN.inner_x / 2 - extents(*MARKER)[1] / 2 - 0.0005
    blocked = _plan(wall_side)
    f = blocked.funnel
    assert blocked.grasps == () and f.kept == 0
    _accounted(f)
    # the grasps that fit the stroke (across the marker) all need a finger where the wall is
    walls = sum(n for reason, n in f.removed if "bin wall" in reason)
    fitting = f.total - dict(f.removed).get("wider than the gripper's stroke", 0) \
        - dict(f.removed).get("contact faces outside the friction cone", 0)
    assert walls == fitting > 50, f.removed
    assert f.line().startswith(f"0 of {f.total}: ") and "bin wall" in f.line()
    # in the middle of the bin the same marker loses none to the wall
    assert not any("bin wall" in reason for reason, _ in free.funnel.removed)


def test_the_funnel_does_not_change_what_is_returned() -> None:
    """The funnel only counts: the grasper returns the plan's grasps and keeps its funnel."""
    plan = _plan(0.0)
    g = AntipodalGrasper()
    view = view_of(resting(1, *MARKER, (0.0, 0.0), 90.0))
    obs, mask = observation_and_mask(view)
    assert [c.score for c in g.estimate(obs, mask)] == [c.score for c in plan.grasps]
    assert g.last_funnel == plan.funnel


def test_obstacle_labels_follow_the_bin_geometry() -> None:
    cfg = AntipodalConfig()
    cx, cy = BIN.centre
    pts = np.array([[cx, cy, BIN.floor_z + 0.001],  # on the floor
                    [cx, cy, BIN.floor_z + 0.03],  # an object in the middle
                    [cx + BIN.inner_x / 2 - 0.001, cy, 0.05],  # the inner face of a wall
                    [cx, cy + BIN.inner_y / 2 + 0.005, 0.09],  # on top of a wall
                    [cx + BIN.inner_x / 2 - 0.02, cy, 0.05]])  # an object 2 cm from a wall
    assert obstacle_labels(pts, cfg).tolist() == [1, 2, 0, 0, 2]


def test_a_funnel_line_reads_as_the_issue_asks() -> None:
    b = FunnelBuilder(object_points=900)
    b.made("slabs", 200)
    b.made("pairs", 12)
    b.drop("fingers hit the bin wall", 180)
    b.drop("too few object points between the jaws", 32)
    b.drop("nothing", 0)  # zero counts are left out
    f = b.finish(0)
    assert f.line() == "0 of 212: 180 fingers hit the bin wall, 32 too few object points " \
                       "between the jaws"
    assert GraspFunnel.from_json(f.to_json()) == f
    assert GraspFunnel(object_points=0).line() == "0 candidates: no depth under the mask"


def test_a_plan_keeps_the_best_candidates_the_collision_check_refused() -> None:
    """For the console's grey outlines: a glue stick against the wall has candidates that
    hit it; the plan keeps the best few of them, best first, none of them returned."""
    e = extents("glue stick", 0.1)
    view = view_of(resting(1, "glue stick", 0.1, (BIN.inner_x / 2 - e[1] / 2 - 0.0005, 0.0),
                           90.0))
    obs, mask = observation_and_mask(view)
    plan = plan_grasps(obs.depth, obs.camera, mask.mask)
    assert 0 < len(plan.refused) <= 3
    scores = [g.score for g in plan.refused]
    assert scores == sorted(scores, reverse=True)
    kept = {tuple(np.round(g.T_world_grasp[:3].ravel(), 6)) for g in plan.grasps}
    assert not any(tuple(np.round(g.T_world_grasp[:3].ravel(), 6)) in kept for g in plan.refused)
    collided = sum(n for reason, n in plan.funnel.removed
                   if reason.startswith(("fingers hit", "linkage", "points outside",
                                         "too few")))
    assert len(plan.refused) == min(3, collided)


def test_the_fallback_grasper_asks_contact_graspnet_only_where_antipodal_finds_nothing(
        monkeypatch) -> None:
    from pipeline.backends import make

    g = make("grasper", "antipodal-cgn")
    asked: list[int] = []

    def fallback(obs, mask):
        asked.append(int(mask.mask.sum()))
        return []

    monkeypatch.setattr(g.fallback, "estimate", fallback)
    free = view_of(resting(1, *MARKER, (0.0, 0.0), 90.0))
    assert g.estimate(*observation_and_mask(free)) and g.last_source == "antipodal"
    assert asked == []
    wall_side = BIN.inner_x / 2 - extents(*MARKER)[1] / 2 - 0.0005
    blocked = view_of(resting(1, *MARKER, (wall_side, 0.0), 90.0))
    obs, mask = observation_and_mask(blocked)
    assert g.estimate(obs, mask) == [] and g.last_source == "contact-graspnet"
    assert asked == [int(mask.mask.sum())]
    assert "bin wall" in g.last_funnel.line()  # why antipodal found nothing, still said
