"""Static evaluation on a small built dataset: oracle stages give perfect scores, real
stages give rates in [0, 1], the table has the paper's shape."""

from __future__ import annotations

import pytest

from pipeline.evaluate import evaluate_dataset
from scenes.errors import DatasetError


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
