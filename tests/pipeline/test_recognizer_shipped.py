"""The shipped recognizer (pipeline/recognize/weights) on renders it was never trained on:
a generated bin judged against the simulator's classes, and objects outside the catalog,
which it must not name with confidence."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pipeline.recognize.recognizer import LearnedRecognizer
from pipeline.records import Mark, Recognition
from scenes.generate import generate_scene
from scenes.render import RenderItem, render
from scenes.views import Observation, default_camera, observe
from scenes.workcell import Workcell

UNKNOWN = 99  # instance id of an object outside the catalog


@pytest.fixture(scope="module")
def recognizer() -> LearnedRecognizer:
    r = LearnedRecognizer()
    r.warm_up()
    return r


def _recognize_regions(recognizer: LearnedRecognizer, obs: Observation,
                       regions: dict[int, np.ndarray]) -> dict[int, Recognition]:
    marks = []
    for i, region in regions.items():
        vs, us = np.nonzero(region)
        marks.append(Mark(i, (float(us.mean()), float(vs.mean()))))
    return recognizer.recognize(obs, marks, regions)


@pytest.mark.slow
def test_it_names_most_objects_of_a_bin_it_never_saw(recognizer: LearnedRecognizer) -> None:
    """Seeds 5001-5002 (plain scene seeds; training draws its scenes from its own seed
    stream): the top class of every object at least half visible, against the simulator's
    class names."""
    right = total = 0
    for seed in (5001, 5002):
        view = observe(generate_scene(seed, n_objects=12))
        obs = Observation.from_view(view)
        regions = {int(i): view.instances == i for i in view.object_ids
                   if view.visible_fraction(int(i)) >= 0.5}
        got = _recognize_regions(recognizer, obs.without_truth(), regions)
        for i in regions:
            total += 1
            right += got[i].class_name == view.scene.spec(i).class_name
    assert total >= 12
    assert right / total >= 0.7, f"{right} of {total} objects named right"


def _unknown_objects() -> dict[str, trimesh.Trimesh]:
    torus = trimesh.creation.torus(major_radius=0.05, minor_radius=0.018)
    bar = trimesh.creation.box(extents=[0.14, 0.03, 0.03])
    cross = trimesh.util.concatenate([bar, bar.copy().apply_transform(
        trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]))])
    cone = trimesh.creation.cone(radius=0.045, height=0.09)
    return {"torus": torus, "cross": cross, "cone": cone}


@pytest.mark.parametrize("shape", ["torus", "cross", "cone"])
def test_an_object_outside_the_catalog_is_not_named_with_confidence(
        recognizer: LearnedRecognizer, shape: str) -> None:
    """A checkered torus, a striped plus-shaped cross and a teal cone alone on the red bin's floor:
    the answer is "unlike any object it was trained on" or a best class under 50 %."""
    mesh = _unknown_objects()[shape]
    mesh.apply_translation([0, 0, -mesh.bounds[0, 2]])
    wc = Workcell.default()
    T = np.eye(4)
    T[:3, 3] = [wc.red_bin.centre[0], wc.red_bin.centre[1], wc.red_bin.floor_z]
    n = len(mesh.faces)
    palette = {"torus": [(230, 20, 200), (20, 220, 230)], "cross": [(250, 220, 0), (10, 10, 10)],
               "cone": [(0, 150, 140), (0, 150, 140)]}[shape]
    face_rgb = np.array([palette[k % 2] for k in range(n)], np.uint8)
    items = [RenderItem.from_mesh(0, m, rgb) for m, rgb in wc.static_meshes()]
    items.append(RenderItem.from_mesh(UNKNOWN, mesh, face_rgb, T))
    camera = default_camera(wc)
    r = render(camera, items)
    obs = Observation(r.rgb, r.depth.astype(np.float32), camera)
    region = r.instances == UNKNOWN
    assert region.sum() > 500  # it is in view
    rec = _recognize_regions(recognizer, obs, {UNKNOWN: region})[UNKNOWN]
    assert not rec.sure, f"a {shape} was called a {rec.classes[0][0] if rec.classes else None} ({rec.confidence:.2f})"
