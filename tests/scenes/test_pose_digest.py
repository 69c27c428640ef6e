"""Per-scene pose digests: which scenes of two builds of one seed settled otherwise."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from scenes.errors import DatasetError
from scenes.pose_digest import (
    DIGESTS_KEY,
    build_digests,
    compare_builds,
    recorded_digests,
    scene_pose_digest,
)

OBJECTS = [{"id": 1, "class_name": "mug", "colour": "red", "position_m": [0.5, -0.1, 0.04]},
           {"id": 2, "class_name": "apple", "colour": "green", "position_m": [0.61, 0.02, 0.03]}]


def _moved(objects: list[dict], k: int, dx_m: float) -> list[dict]:
    out = json.loads(json.dumps(objects))
    out[k]["position_m"][0] += dx_m
    return out


def test_a_digest_ignores_float_noise_and_order_but_not_a_shift() -> None:
    d = scene_pose_digest(OBJECTS)
    assert scene_pose_digest(OBJECTS[::-1]) == d
    assert scene_pose_digest(_moved(OBJECTS, 1, 1e-7)) == d
    assert scene_pose_digest(_moved(OBJECTS, 1, 0.005)) != d
    swapped = json.loads(json.dumps(OBJECTS))
    swapped[0]["class_name"] = "cup"
    assert scene_pose_digest(swapped) != d


def test_a_build_records_the_digests_of_the_scenes_it_consumed(small_dataset) -> None:
    out, report = small_dataset
    meta = json.loads((out / "dataset.json").read_text())
    assert meta[DIGESTS_KEY] == build_digests(out, range(report.scenes))
    assert len(meta[DIGESTS_KEY]) == report.scenes - report.failed


def test_the_scene_that_settled_otherwise_is_found_with_its_displacement(
        small_dataset, tmp_path: Path) -> None:
    out, _ = small_dataset
    other = tmp_path / "other"
    shutil.copytree(out, other)
    assert compare_builds(out, other).same
    scene = other / "scenes" / "scene3" / "scene.json"
    doc = json.loads(scene.read_text())
    before = np.array([o["position_m"] for o in doc["objects"]])
    doc["objects"][0]["position_m"][1] += 0.004
    doc["objects"][0]["position_m"][2] += 0.003
    scene.write_text(json.dumps(doc))
    (other / "dataset.json").write_text(json.dumps(  # as a build there would record it
        {**json.loads((other / "dataset.json").read_text()), DIGESTS_KEY: build_digests(other)}))

    r = compare_builds(out, other)
    assert [d.scene_id for d in r.differ] == [3]
    after = np.array([o["position_m"] for o in doc["objects"]])
    brute = max(float(np.sqrt(((a - b) ** 2).sum())) for a, b in zip(before, after)) * 1000
    assert r.differ[0].max_mm == pytest.approx(brute) and r.differ[0].max_mm == pytest.approx(5.0)
    assert (r.differ[0].moved, r.differ[0].objects) == (1, len(doc["objects"]))
    assert r.common == len(recorded_digests(out)) and not r.only_a and not r.only_b

    alone = tmp_path / "copied" / "dataset.json"  # the other machine's file only
    alone.parent.mkdir()
    shutil.copy(other / "dataset.json", alone)
    r = compare_builds(out, alone)
    assert [(d.scene_id, d.max_mm) for d in r.differ] == [(3, None)]


def test_the_command_lists_the_scenes_and_ends_with_json(small_dataset, tmp_path: Path,
                                                          capsys) -> None:
    from console.cli import main

    out, _ = small_dataset
    other = tmp_path / "other"
    shutil.copytree(out, other)
    scene = other / "scenes" / "scene0" / "scene.json"
    doc = json.loads(scene.read_text())
    doc["objects"][-1]["position_m"][0] -= 0.012
    scene.write_text(json.dumps(doc))
    meta = json.loads((other / "dataset.json").read_text())
    del meta[DIGESTS_KEY]  # a build made before digests were recorded: its folders say
    (other / "dataset.json").write_text(json.dumps(meta))
    assert main(["scenes", "compare", str(out), str(other)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert "1 settled otherwise" in lines[0]
    assert "scene 0: 1 of" in lines[1] and "the farthest 12.0 mm" in lines[1]
    assert json.loads(lines[-1])["differ"] == 1


def test_other_seeds_and_damaged_files_are_refused(small_dataset, tmp_path: Path) -> None:
    out, _ = small_dataset
    other = tmp_path / "other" / "dataset.json"
    other.parent.mkdir()
    meta = json.loads((out / "dataset.json").read_text())
    other.write_text(json.dumps({**meta, "seed": meta["seed"] + 1}))
    with pytest.raises(DatasetError, match="other seeds"):
        compare_builds(out, other)
    other.write_text("{not json")
    with pytest.raises(DatasetError, match="not valid JSON"):
        compare_builds(out, other)
    other.write_text(json.dumps({"seed": meta["seed"], DIGESTS_KEY: [1, 2]}))
    with pytest.raises(DatasetError, match="not a map"):
        compare_builds(out, other)
    other.write_text(json.dumps({"seed": meta["seed"]}))
    with pytest.raises(DatasetError, match="records no scene_digests"):
        compare_builds(out, other)
    with pytest.raises(DatasetError, match="missing"):
        compare_builds(out, tmp_path / "nowhere")
