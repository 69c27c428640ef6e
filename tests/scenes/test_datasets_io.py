"""Dataset formats: write/read round trips and clear errors on bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scene_builders import box_scene

from scenes.errors import DatasetError
from scenes.freegraspdata import COLUMNS, FreeGraspDataset, Scenario, read_parquet, write_parquet
from scenes.metagraspnet import read_view, scene_folders
from scenes.scene_store import load_scene, write_scene_folder
from scenes.views import observe


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("mgn")
    scene = box_scene([("rubik's cube", 0.06, (0.5, 0.0, 0.04)),
                       ("rubik's cube", 0.06, (0.52, 0.02, 0.103)),
                       ("banana", 0.18, (0.42, -0.1, 0.04))], seed=77)
    view = observe(scene)
    folder = write_scene_folder(root, 5, scene, [view])
    return folder, scene, view


def test_view_round_trip(written) -> None:
    folder, _, view = written
    back = read_view(folder, 0)
    np.testing.assert_array_equal(back.instances, view.instances)
    np.testing.assert_allclose(back.depth, view.depth, rtol=1e-6)
    np.testing.assert_array_equal(back.rgb, view.rgb)
    np.testing.assert_array_equal(back.amodal, view.amodal)
    np.testing.assert_array_equal(back.semantic, view.semantic)
    assert back.graph.edges() != [] and [e[:2] for e in back.graph.edges()] == [e[:2] for e in view.graph.edges()]
    np.testing.assert_allclose(back.camera.T_world_cam, view.camera.T_world_cam)
    assert back.camera.intrinsics == view.camera.intrinsics
    assert back.visible_fraction(1) == pytest.approx(view.visible_fraction(1))


def test_order_files_follow_metagraspnet_schema(written) -> None:
    folder, _, view = written
    M = np.loadtxt(folder / "0_order.csv", delimiter=",")
    assert M[0, 1] == -1 and M[1, 0] == 0  # object 2 occludes object 1
    d = json.loads((folder / "0_order.json").read_text())
    assert set(d) == {"1", "2", "3"}
    one = d["1"]
    assert set(one) == {"id", "occlusion", "children", "parents", "total_covered_edge", "layer"}
    assert [p["id"] for p in one["parents"]] == [2]
    assert one["parents"][0]["edge_size"] > 0 and one["parents"][0]["depth_diff"] > 0
    assert d["2"]["parents"] == [{"id": 0, "depth_diff": 0.0, "edge_size": 0.0}]
    assert d["2"]["total_covered_edge"] == one["parents"][0]["edge_size"]
    assert one["occlusion"] == pytest.approx(1 - view.visible_fraction(1), abs=1e-6)


def test_scene_json_rebuilds_scene(written) -> None:
    folder, scene, view = written
    back, cams = load_scene(folder)
    assert back.seed == 77 and back.objects == scene.objects
    assert back.poses == scene.poses
    np.testing.assert_array_equal(observe(back, cams[0]).instances, view.instances)
    d = json.loads((folder / "scene.json").read_text())
    assert np.asarray(d["views"][0]["occlusion_fractions"]).shape == (3, 3)


def test_half_written_scene_is_ignored(written) -> None:
    folder = written[0]
    (folder.parent / "scene9.partial-123").mkdir()
    assert [p.name for p in scene_folders(folder.parent)] == ["scene5"]


def test_missing_and_corrupt_npz(written, tmp_path: Path) -> None:
    folder, _, _ = written
    with pytest.raises(DatasetError, match=r"3\.npz: file is missing"):
        read_view(folder, 3)
    bad = tmp_path / "scene1"
    bad.mkdir()
    for f in folder.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    (bad / "0.npz").write_bytes(b"PK\x03\x04 definitely not a zip")
    with pytest.raises(DatasetError, match=r"0\.npz: corrupt"):
        read_view(bad, 0)


def test_order_ids_must_match_masks(written, tmp_path: Path) -> None:
    folder, _, _ = written
    bad = tmp_path / "scene2"
    bad.mkdir()
    for f in folder.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    d = json.loads((bad / "0_order.json").read_text())
    del d["3"]
    (bad / "0_order.json").write_text(json.dumps(d))
    np.savetxt(bad / "0_order.csv", np.loadtxt(bad / "0_order.csv", delimiter=",")[:2, :2], delimiter=",")
    with pytest.raises(DatasetError, match="don't match the masks"):
        read_view(bad, 0)
    (bad / "0_order.csv").write_text("1,2\n3\n")
    with pytest.raises(DatasetError, match=r"0_order\.csv"):
        read_view(bad, 0)


def _rows() -> list[Scenario]:
    return [Scenario(b"\x89PNG fake", 3, 0, "the banana", (1, 2), "Medium", True, "0"),
            Scenario(b"\x89PNG fake", 3, 4, "grab the yellow cube", (4,), "Easy", False, "1")]


def test_parquet_round_trip_has_exact_columns(tmp_path: Path) -> None:
    path = tmp_path / "freegraspdata.parquet"
    write_parquet(path, _rows())
    assert pq.read_schema(path).names == list(COLUMNS)
    assert pq.read_table(path).column("groundTruthObjIds").to_pylist() == ["1,2", "4"]
    assert read_parquet(path) == _rows()


def test_published_parquet_variants_are_read(tmp_path: Path) -> None:
    # published: image as a {"bytes", "path"} struct, ids as strings, under data/
    (tmp_path / "data").mkdir()
    (tmp_path / "npz_file").mkdir()
    table = pa.table({
        "image": [{"bytes": b"img", "path": None}], "sceneId": [12], "queryObjId": [2],
        "annotation": ["the juice box under the screwdriver"], "groundTruthObjIds": ["5, 7"],
        "difficulty": ["Hard"], "ambiguious": [False], "split": ["2"]})
    pq.write_table(table, tmp_path / "data" / "test-00000.parquet")
    inst = np.zeros((4, 5), np.uint8)
    inst[1:3, 1:3] = 3
    np.savez(tmp_path / "npz_file" / "12.npz", instances_objects=inst)
    ds = FreeGraspDataset(tmp_path)
    r = ds[0]
    assert (r.image_png, r.ground_truth, r.target_instance, r.split) == (b"img", (5, 7), 3, "2")
    assert ds.masks(12).mask(3).sum() == 4
    assert ds.counts() == {"Hard without ambiguity": 1}
    with pytest.raises(IndexError, match="has 1 rows"):
        ds[5]


def test_parquet_missing_columns_and_garbage(tmp_path: Path) -> None:
    path = tmp_path / "x.parquet"
    pq.write_table(pa.table({"image": [b""], "sceneId": [1]}), path)
    with pytest.raises(DatasetError, match=r"x\.parquet: missing columns \['queryObjId'"):
        read_parquet(path)
    path.write_bytes(b"not parquet")
    with pytest.raises(DatasetError, match="not a readable parquet"):
        read_parquet(path)
    (tmp_path / "no-parquet-here").mkdir()
    with pytest.raises(DatasetError, match="no FreeGraspData parquet"):
        FreeGraspDataset(tmp_path / "no-parquet-here")
    with pytest.raises(DatasetError, match="does not exist"):
        FreeGraspDataset(tmp_path / "nowhere")


def test_load_view_without_rerendering(written) -> None:
    from scenes.scene_store import load_view

    folder, _, view = written
    back = load_view(folder)
    np.testing.assert_array_equal(back.instances, view.instances)
    np.testing.assert_allclose(back.fractions, view.fractions, atol=1e-6)
    assert [e[:2] for e in back.graph.edges()] == [e[:2] for e in view.graph.edges()]
    assert back.visible_fraction(1) == pytest.approx(view.visible_fraction(1))
