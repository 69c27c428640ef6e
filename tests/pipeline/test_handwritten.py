"""The hand-written grounding set's loader and its settled-positions check."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.tools.handwritten import (
    grounding_report,
    load_handwritten,
    load_settled,
    moved_objects,
    record_settled,
    settled_positions,
)
from scenes.errors import DatasetError
from scenes.generate import generate_scene


def test_moved_objects_names_what_lies_away_from_its_record() -> None:
    scene = generate_scene(3, n_objects=4)
    recorded = {i: list(xyz) for i, xyz in settled_positions(scene).items()}
    assert moved_objects(scene, recorded) == {}
    a, b, c = sorted(recorded)[:3]
    recorded[a] = list(np.add(recorded[a], [0.03, -0.04, 0.0]))  # 50 mm away
    recorded[b] = list(np.add(recorded[b], [0.0, 0.005, 0.0]))  # within the tolerance
    del recorded[c]
    moved = moved_objects(scene, recorded)
    assert set(moved) == {a, c}
    assert moved[a] == pytest.approx(0.05, abs=1e-9) and moved[c] == float("inf")


def test_corrupt_files_name_themselves(tmp_path: Path) -> None:
    bad = tmp_path / "settled.json"
    bad.write_text('{"scenes": [1, 2]}')
    with pytest.raises(DatasetError, match=r"settled\.json.*record_settled"):
        load_settled(bad)
    assert load_settled(tmp_path / "absent.json") == {}
    torn = tmp_path / "instructions.json"
    torn.write_text('{"scenes": [{"seed": 1}]')
    with pytest.raises(DatasetError, match=r"instructions\.json: not the hand-written"):
        load_handwritten(torn)


def test_recorded_positions_read_back_within_the_tolerance(tmp_path: Path) -> None:
    inst = tmp_path / "instructions.json"
    inst.write_text(json.dumps({"scenes": [{"seed": 7004, "objects": 9}], "instructions": []}))
    path = record_settled(tmp_path / "settled.json", inst)
    recorded = load_settled(path)
    scene = generate_scene(7004, n_objects=9)
    assert set(recorded) == {7004} and len(recorded[7004]) == 9
    assert moved_objects(scene, recorded[7004], tolerance=1e-4) == {}  # 5 decimals kept


@pytest.mark.slow
def test_report_lists_a_scene_that_settled_away_from_its_record(tmp_path: Path) -> None:
    """One scene of the set with one of its instructions: recorded as it settles here, the
    report lists nothing; with one object's record moved by 8 cm it lists that scene."""
    seed, n = 7004, 9
    inst = tmp_path / "instructions.json"
    inst.write_text(json.dumps({"scenes": [{"seed": seed, "objects": n}], "instructions": [
        {"scene": seed, "target": 3, "target_class": "mug", "text": "the black coffee mug"}]}))
    here = {str(i): list(xyz) for i, xyz in settled_positions(
        generate_scene(seed, n_objects=n)).items()}
    settled = tmp_path / "settled.json"
    settled.write_text(json.dumps({"scenes": {str(seed): here}}))
    report = grounding_report(path=inst, settled=settled)
    assert len(report.rows) == 1 and report.settled_otherwise == {}
    here["5"][0] += 0.08
    settled.write_text(json.dumps({"scenes": {str(seed): here}}))
    report = grounding_report(path=inst, settled=settled)
    assert set(report.settled_otherwise) == {seed}
    assert report.settled_otherwise[seed] == {5: pytest.approx(0.08, abs=1e-6)}
    assert report.to_json()["scenes_settled_otherwise"] == [seed]
