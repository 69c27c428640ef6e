"""Static evaluation on a small built dataset: oracle stages give perfect scores, real
stages give rates in [0, 1], the table has the paper's shape; bad datasets are errors
before any row runs."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from pipeline.backends import BackendChoice
from pipeline.evaluation import StaticResults, evaluate_static
from scenes.errors import DatasetError

_runs = itertools.count()


def evaluate_dataset(root: Path, localizer: str = "oracle", reasoner: str = "geometric",
                     segmenter: str = "watershed", limit: int | None = None) -> StaticResults:
    """One static run of these backends into a fresh folder beside the dataset."""
    out = Path(root).parent / f"run{next(_runs)}"
    return evaluate_static(root, out, BackendChoice(localizer, reasoner, segmenter), limit)


def test_oracle_everything_scores_one(small_dataset) -> None:
    out, _ = small_dataset
    r = evaluate_dataset(out, "oracle", "oracle", "oracle")
    assert len(r.rows) == 36
    table = r.table()
    assert len(table) == 6
    for metrics in table.values():
        assert metrics["rsr"] == (1.0, 0.0) and metrics["ssr"] == (1.0, 0.0)
    assert r.localization["AP"] == 1.0
    assert "Hard with ambiguity" in r.format()


@pytest.mark.slow
def test_depth_localizer_and_watershed_are_imperfect_but_sane(small_dataset) -> None:
    out, _ = small_dataset
    r = evaluate_dataset(out, "depth", "oracle", "watershed", limit=18)
    assert 0 < len(r.rows) <= 18
    rsr = sum(x.rsr for x in r.rows) / len(r.rows)
    ssr = sum(x.ssr for x in r.rows) / len(r.rows)
    assert 0.4 <= rsr <= 1.0 and 0.3 <= ssr <= 1.0
    assert 0.3 <= r.localization["AR"] <= 1.0


def test_needs_our_scene_folders(small_dataset, tmp_path) -> None:
    out, _ = small_dataset
    (tmp_path / "freegraspdata.parquet").write_bytes((out / "freegraspdata.parquet").read_bytes())
    with pytest.raises(DatasetError, match="no scenes/ folder"):
        evaluate_dataset(tmp_path)


# ----------------------------------------------------------------------------- bad datasets


def _copy(small_dataset, tmp_path):
    import shutil

    out, _ = small_dataset
    root = tmp_path / "ds"
    shutil.copytree(out, root)
    return root


def _rewrite_rows(root, change) -> None:
    from scenes.freegraspdata import read_parquet, write_parquet

    rows = read_parquet(root / "freegraspdata.parquet")
    write_parquet(root / "freegraspdata.parquet", [change(k, r) for k, r in enumerate(rows)])


def test_an_empty_dataset_is_an_error_and_exit_2(small_dataset, tmp_path, capsys) -> None:
    from console.cli import main
    from scenes.freegraspdata import write_parquet

    root = _copy(small_dataset, tmp_path)
    write_parquet(root / "freegraspdata.parquet", [])
    with pytest.raises(DatasetError, match="holds no rows"):
        evaluate_dataset(root)
    assert main(["eval", "static", "--dataset", str(root), "--out", str(tmp_path / "o")]) == 2
    assert "holds no rows" in capsys.readouterr().err


def test_a_null_annotation_is_reported_not_evaluated_as_none(small_dataset, tmp_path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = _copy(small_dataset, tmp_path)
    path = root / "freegraspdata.parquet"
    t = pq.read_table(path)
    notes = t.column("annotation").to_pylist()
    notes[4] = None
    t = t.set_column(t.column_names.index("annotation"), "annotation", pa.array(notes, pa.string()))
    pq.write_table(t, path)
    with pytest.raises(DatasetError, match=r"row 4 is malformed \(annotation .* is None"):
        evaluate_dataset(root)


def test_a_target_outside_the_scene_is_reported_before_any_row_runs(small_dataset, tmp_path) -> None:
    from dataclasses import replace

    root = _copy(small_dataset, tmp_path)
    _rewrite_rows(root, lambda k, r: replace(r, target=57) if k == 7 else r)
    with pytest.raises(DatasetError, match=r"row 7 \(scene \d+\): objects \[57\] \(0-based\) are "
                                           r"not in the scene"):
        evaluate_dataset(root, "oracle", "oracle", "oracle")


def test_eval_reads_the_dataset_s_own_masks(small_dataset, tmp_path) -> None:
    root = _copy(small_dataset, tmp_path)
    first = sorted((root / "npz_file").iterdir())[0]
    first.unlink()
    with pytest.raises(DatasetError, match=f"{first}: file is missing"):
        evaluate_dataset(root, "oracle", "oracle", "oracle")


def test_rows_are_judged_against_npz_file(small_dataset, tmp_path) -> None:
    """Blank one scene's instance map in npz_file/: only that scene's rows stop scoring."""
    import numpy as np

    root = _copy(small_dataset, tmp_path)
    from scenes.freegraspdata import FreeGraspDataset

    scene = FreeGraspDataset(root)[0].scene_id
    path = root / "npz_file" / f"{scene}.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["instances_objects"] = np.zeros_like(arrays["instances_objects"])
    np.savez_compressed(path, **arrays)
    r = evaluate_dataset(root, "oracle", "oracle", "oracle")
    assert not any(x.rsr or x.ssr for x in r.rows if x.scene_id == scene)
    assert all(x.rsr and x.ssr for x in r.rows if x.scene_id != scene)
