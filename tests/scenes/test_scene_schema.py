"""scene.json is checked on load: every damaged field is a DatasetError that names the
file, the object and the field (each case below was a traceback, or silently accepted,
before the schema)."""

from __future__ import annotations

import copy
import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from scenes.errors import DatasetError
from scenes.limits import MAX_SCENE_OBJECTS
from scenes.scene_store import load_scene, scene_from_json, scene_to_json, write_scene_folder


@pytest.fixture(scope="module")
def scene_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from scenes.generate import generate_scene
    from scenes.views import observe

    scene = generate_scene(3, n_objects=6)
    return write_scene_folder(tmp_path_factory.mktemp("scene"), 3, scene, [observe(scene)])


@pytest.fixture
def doc(scene_folder: Path) -> dict[str, Any]:
    return json.loads((scene_folder / "scene.json").read_text())


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def apply(d: dict[str, Any]) -> None:
        node: Any = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return apply


DAMAGE = {  # case -> (change, words the message must hold)
    "position text": (_set(("objects", 2, "position_m"), "abc"), ["objects[2]", "position_m"]),
    "class number": (_set(("objects", 2, "class_name"), 123), ["objects[2]", "class_name"]),
    "camera text": (_set(("views", 0, "camera"), "x"), ["views[0]", "camera"]),
    "position 2-vector": (_set(("objects", 2, "position_m"), [1, 2]), ["objects[2]", "position_m"]),
    "duplicate id": (_set(("objects", 2, "id"), 1), ["objects[2]", "id 1", "unique"]),
    "negative size": (_set(("objects", 2, "size_m"), -1), ["objects[2]", "size_m"]),
    "huge size": (_set(("objects", 2, "size_m"), 50), ["objects[2]", "size_m", "range"]),
    "NaN position": (_set(("objects", 2, "position_m"), [math.nan, 0.5, 0.1]),
                     ["objects[2]", "position_m[0]", "finite"]),
    "inf position": (_set(("objects", 2, "position_m"), [0.5, math.inf, 0.1]),
                     ["objects[2]", "position_m[1]", "finite"]),
    "zero quaternion": (_set(("objects", 2, "quaternion_wxyz"), [0, 0, 0, 0]),
                        ["objects[2]", "quaternion_wxyz", "unit"]),
    "unknown class": (_set(("objects", 2, "class_name"), "unicorn"), ["objects[2]", "unicorn"]),
    "unknown colour": (_set(("objects", 2, "colour"), "plaid"), ["objects[2]", "plaid"]),
    "negative seed": (_set(("seed",), -1), ["seed"]),
    "boolean id": (_set(("objects", 0, "id"), True), ["objects[0]", "id"]),
    "id as text": (_set(("objects", 0, "id"), "1"), ["objects[0]", "id"]),
    "camera not rigid": (_set(("views", 0, "camera", "T_world_cam"),
                              [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
                         ["views[0]", "rigid"]),
    "fractions not square": (_set(("views", 0, "occlusion_fractions"), [[0.0]]),
                             ["views[0]", "occlusion_fractions"]),
    "view of a missing object": (_set(("views", 0, "object_ids"), [1, 2, 3, 4, 5, 99]),
                                 ["views[0]", "99"]),
    "contact with a missing object": (_set(("contacts",), [{"upper": 42, "lower": 0,
                                                            "normal_z": 1.0, "force_n": 1.0}]),
                                      ["contacts[0]", "42"]),
    "newer version": (_set(("version",), 99), ["version"]),
    "no objects": (_set(("objects",), []), ["objects"]),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_a_damaged_field_is_named(case: str, doc: dict[str, Any]) -> None:
    change, words = DAMAGE[case]
    bad = copy.deepcopy(doc)
    change(bad)
    with pytest.raises(DatasetError) as err:
        scene_from_json(bad, "copy/scene.json")
    text = str(err.value)
    assert text.startswith("copy/scene.json: "), text
    for w in words:
        assert w in text, (w, text)


def test_the_object_is_named_by_its_id(doc: dict[str, Any]) -> None:
    bad = copy.deepcopy(doc)
    bad["objects"][4]["position_m"] = "abc"
    with pytest.raises(DatasetError, match=r"objects\[4\] \(id 5\)\.position_m"):
        scene_from_json(bad)


def test_too_many_objects_fail_at_once(doc: dict[str, Any]) -> None:
    big = copy.deepcopy(doc)
    big["objects"] = [dict(doc["objects"][0], id=k + 1) for k in range(10_000)]
    with pytest.raises(DatasetError, match=f"10000 objects; a scene holds at most {MAX_SCENE_OBJECTS}"):
        scene_from_json(big)


def test_a_good_scene_round_trips(doc: dict[str, Any], scene_folder: Path) -> None:
    scene, cams = load_scene(scene_folder)
    again = scene_to_json(scene)
    assert [o["id"] for o in again["objects"]] == [o["id"] for o in doc["objects"]]
    for a, b in zip(again["objects"], doc["objects"]):
        assert a["class_name"] == b["class_name"] and a["size_m"] == b["size_m"]
        assert a["position_m"] == pytest.approx(b["position_m"])
        assert a["quaternion_wxyz"] == pytest.approx(b["quaternion_wxyz"], abs=1e-5)
    assert len(cams) == 1 and cams[0].T_world_cam.shape == (4, 4)


def test_nan_written_into_the_file_is_refused_with_the_file_named(scene_folder: Path,
                                                                   tmp_path: Path) -> None:
    folder = tmp_path / "scene3"
    shutil.copytree(scene_folder, folder)
    d = json.loads((folder / "scene.json").read_text())
    d["objects"][1]["position_m"] = [math.nan, 0.0, 0.1]
    (folder / "scene.json").write_text(json.dumps(d))  # json writes NaN as a bare token
    with pytest.raises(DatasetError, match=rf"{folder}/scene.json: objects\[1\] \(id 2\)"):
        load_scene(folder)


def test_run_on_a_damaged_copy_exits_2_naming_the_field(scene_folder: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    from console.cli import main

    folder = tmp_path / "scene3"
    shutil.copytree(scene_folder, folder)
    d = json.loads((folder / "scene.json").read_text())
    d["objects"][0]["size_m"] = 50
    (folder / "scene.json").write_text(json.dumps(d))
    assert main(["run", "--scene", str(folder), "--instruction", "the cup"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"freegrasp: error: {folder}/scene.json: objects[0] (id 1)"), err
    assert "size_m" in err


def test_truncated_file_is_a_dataset_error(scene_folder: Path, tmp_path: Path) -> None:
    folder = tmp_path / "scene3"
    shutil.copytree(scene_folder, folder)
    text = (folder / "scene.json").read_bytes()
    (folder / "scene.json").write_bytes(text[: len(text) // 2])
    with pytest.raises(DatasetError, match="not valid JSON"):
        load_scene(folder)
