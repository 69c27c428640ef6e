"""A full episode in the PyBullet world with the embedded backends: a Medium scene (the
target lies under another object) ends with the target in the blue bin after exactly the
ground-truth number of picks."""

from __future__ import annotations

import pytest
from scene_builders import box_scene

from pipeline.backends import BackendChoice
from pipeline.episode import run_episode
from robots.world import SimWorld

pytestmark = pytest.mark.slow  # long physics or a dataset build (make test-fast skips it)


def test_medium_scene_episode_in_simulation() -> None:
    scene = box_scene([("toy block", 0.06, (0.5, 0.0, 0.04)),
                       ("sponge", 0.09, (0.51, 0.01, 0.1)),
                       ("tennis ball", 0.065, (0.42, -0.12, 0.045))])
    with SimWorld(scene) as world:
        g = world.observe().truth.graph
        assert g.difficulty(1).value == "Medium" and g.grasp_sequence(1) == [2, 1]
        pipeline = BackendChoice("oracle", "geometric", "watershed", "antipodal").build()
        ep = run_episode(world, pipeline, "the toy block under the sponge", target=1)
        assert ep.success, ep.stop_reason
        assert len(ep.steps) == ep.oracle_steps == 2
        first, second = ep.steps
        assert first.outcome.held == 2 and not first.decision.is_target
        assert second.outcome.held == 1 and second.decision.is_target
        assert world.in_blue_bin(1) and world.in_blue_bin(2)
        assert world.in_red_bin(3)
