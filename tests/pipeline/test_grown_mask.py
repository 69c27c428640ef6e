"""The decided mask grows over the object's own surface (``grow_over_surface``, with
``WatershedConfig.grow_px`` set): checked against the renderer's instance image on a
hand-built scene."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.grasping.push import PushPlannerConfig, plan_pushes
from pipeline.localize import OracleLocalizer
from pipeline.localize.depth import DepthLocalizerConfig, foreground
from pipeline.records import Decision
from pipeline.segment import WatershedSegmenter, watershed_regions
from pipeline.segment.watershed import WatershedConfig, grow_over_surface
from scenes.views import Observation, observe
from tests.scene_builders import Put, stacked_scene

GROWN = WatershedSegmenter(WatershedConfig(grow_px=20))


@pytest.fixture(scope="module")
def cube_in_corner():
    """A 55 mm Rubik's cube 3 mm from two walls of the red bin, alone."""
    scene = stacked_scene([Put("rubik's cube", (0.15 - 0.0305, -0.2 + 0.0305), size=0.055)])
    view = observe(scene)
    obs = Observation.from_view(view)
    loc = OracleLocalizer()
    marks = loc.locate(obs)
    assert len(marks) == 1
    return scene, view, obs, marks, view.instances == loc.last_instances[marks[0].id]


def test_the_grown_mask_covers_the_side_faces_the_region_misses(cube_in_corner) -> None:
    _, _, obs, marks, truth = cube_in_corner
    region = watershed_regions(obs, marks)[marks[0].id]
    mask = GROWN.segment(obs, Decision(marks[0].id, "", True, ""), marks).mask
    assert (region & truth).sum() / truth.sum() < 0.95  # the watershed's loss, to be mended
    assert not (region & ~mask).any()
    seen = truth & foreground(obs, DepthLocalizerConfig())  # above the floor band, off the walls
    assert (mask & seen).sum() / seen.sum() >= 0.98
    assert (mask & truth).sum() / mask.sum() >= 0.99  # nothing but the cube


def test_growth_stops_at_grow_px_and_at_claimed_pixels(cube_in_corner) -> None:
    _, _, obs, marks, _ = cube_in_corner
    region = watershed_regions(obs, marks)[marks[0].id]
    assert np.array_equal(grow_over_surface(obs, region, region, WatershedConfig(grow_px=0)),
                          region)
    one = grow_over_surface(obs, region, region, WatershedConfig(grow_px=1))
    ring = region.copy()
    ring[1:] |= region[:-1]
    ring[:-1] |= region[1:]
    ring[:, 1:] |= region[:, :-1]
    ring[:, :-1] |= region[:, 1:]
    assert not (one & ~ring).any() and (one & ~region).any()  # one 4-connected step
    everything = np.ones_like(region)  # every pixel claimed by some mark: nothing to take
    assert np.array_equal(grow_over_surface(obs, region, everything, GROWN.config), region)


def test_a_cube_in_a_corner_gets_a_drag_once_its_sides_are_its_own(cube_in_corner) -> None:
    """Its sides are its own when the mask covers them (grown, or the truth) and, for the
    push planner, when they lie within ``own_band`` of the region's footprint."""
    scene, _, obs, marks, truth = cube_in_corner
    cfg = PushPlannerConfig(bin=scene.workcell.red_bin)
    blind = PushPlannerConfig(bin=scene.workcell.red_bin, own_band=0.0)
    region = watershed_regions(obs, marks)[marks[0].id]
    mask = GROWN.segment(obs, Decision(marks[0].id, "", True, ""), marks).mask
    assert plan_pushes(obs.depth, obs.camera, truth, blind).pushes  # the reference: truth
    assert not plan_pushes(obs.depth, obs.camera, region, blind).pushes  # its sides block it
    assert plan_pushes(obs.depth, obs.camera, mask, blind).pushes
    assert plan_pushes(obs.depth, obs.camera, region, cfg).pushes
