"""``freegrasp scenes build`` end to end on a small dataset: quotas, formats, resume."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from scenes.dataset_build import CATEGORIES, build_dataset, quotas
from scenes.errors import DatasetError
from scenes.freegraspdata import FreeGraspDataset
from scenes.instructions import ObjectFacts
from scenes.metagraspnet import read_view
from scenes.scene_store import load_scene
from scenes.views import observe

N = 12  # two scenarios per category


@pytest.fixture(scope="module")
def built(small_dataset) -> tuple[Path, object]:
    return small_dataset


def test_quotas_split_evenly() -> None:
    assert set(quotas(300).values()) == {50}
    assert sum(quotas(13).values()) == 13
    with pytest.raises(DatasetError, match="must be positive"):
        quotas(0)


@pytest.mark.slow
def test_every_category_is_filled_with_consistent_ground_truth(built) -> None:
    out, report = built
    ds = FreeGraspDataset(out)
    assert len(ds) == 3 * N and report.scenarios == N
    assert set(ds.counts().values()) == {6}  # 2 scenarios x 3 instructions
    for row in ds:
        view = read_view(out / "scenes" / f"scene{row.scene_id}", 0)
        g = view.graph
        t = row.target_instance
        assert g.difficulty(t).value == row.difficulty
        assert tuple(g.first_picks(t)) == row.first_pick_instances
        scene, _ = load_scene(out / "scenes" / f"scene{row.scene_id}")
        names = scene.class_names
        assert row.ambiguous == (list(names.values()).count(names[t]) > 1)
        np.testing.assert_array_equal(ds.masks(row.scene_id).instances, view.instances)
        assert row.image().shape == (480, 640, 3)
    splits = {}
    for row in ds:
        splits.setdefault((row.scene_id, row.target), []).append(row)
    for rows in splits.values():
        assert sorted(r.split for r in rows) == ["0", "1", "2"]
        assert len({r.annotation for r in rows}) == 3


def test_candidates_rebuild_and_instructions_single_out_the_target(built) -> None:
    from scenes.dataset_build import object_facts, scenario_candidates
    from scenes.instructions import generate_instructions, refers_to
    from scenes.scene_store import read_scene_json

    out, _ = built
    folder = out / "scenes" / "scene0"
    stored = read_scene_json(folder)
    scene, cams = load_scene(folder)
    view = observe(scene, cams[0])
    # the stored candidates are what the rebuilt scene gives with the scene's own rng
    again = scenario_candidates(view, np.random.default_rng([scene.seed, 1]))
    assert again == stored["scenarios"] and again
    facts: list[ObjectFacts] = object_facts(view)
    occluders = {i: view.graph.occluders(i) for i in view.graph.ids}
    for cand in again:
        for instr in generate_instructions(facts, cand["target"], occluders, np.random.default_rng(0)):
            assert refers_to(instr, facts, occluders) == [cand["target"]], instr.text


def test_stored_scene_rebuilds_same_view(built) -> None:
    out, _ = built
    folder = out / "scenes" / "scene0"
    scene, cams = load_scene(folder)
    np.testing.assert_array_equal(observe(scene, cams[0]).instances, read_view(folder).instances)


def test_resume_reuses_finished_scenes(built, tmp_path: Path) -> None:
    out, report = built
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "freegraspdata.parquet").unlink()   # as if interrupted before the end
    shutil.rmtree(copy / "scenes" / "scene1")   # a scene never finished
    (copy / "scenes" / "scene2.partial-999").mkdir()  # a half-written one
    again = build_dataset(copy, N, seed=5, workers=1)
    assert again.resumed == report.scenes - 1
    assert (copy / "freegraspdata.parquet").read_bytes() == (out / "freegraspdata.parquet").read_bytes()


def test_resume_refuses_other_settings(built) -> None:
    out, _ = built
    with pytest.raises(DatasetError, match="holds a build with seed 5"):
        build_dataset(out, N, seed=6)


def test_categories_cover_the_paper() -> None:
    assert [(d, a) for d, a in CATEGORIES] == [
        ("Easy", False), ("Medium", False), ("Hard", False),
        ("Easy", True), ("Medium", True), ("Hard", True)]
