"""``--ray``: the static evaluation and the dataset build on a local Ray cluster started
by the test give the same results as a local run."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.backends import BackendChoice
from pipeline.evaluation import evaluate_static
from scenes.distributed import RayError, connect

pytestmark = pytest.mark.ray  # starts a Ray cluster (make test-fast skips it)


@pytest.fixture(scope="module")
def ray_cluster():
    import ray  # make test installs the ray extra: a missing one fails here, never skips

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    yield ray
    ray.shutdown()


def _key(r):
    return [(x.row, x.predicted, x.rsr, x.ssr, x.status, x.mark_id, x.grounded) for x in r.rows]


def test_static_evaluation_on_ray_equals_a_local_run(ray_cluster, small_dataset,
                                                      tmp_path: Path) -> None:
    data, _ = small_dataset
    choice = BackendChoice()
    local = evaluate_static(data, tmp_path / "local", choice, limit=8)
    told: list[str] = []
    on_ray = evaluate_static(data, tmp_path / "ray", choice, limit=8, ray="local",
                             progress=lambda d, t, k: told.append(k))
    assert _key(on_ray) == _key(local) and on_ray.localization == local.localization
    assert sorted(told[1:]) == sorted({f"scene{r.scene_id}" for r in local.rows})


def test_dataset_build_on_ray_equals_a_local_build(ray_cluster, tmp_path: Path) -> None:
    from scenes.dataset_build import build_dataset
    from scenes.freegraspdata import read_parquet

    a = build_dataset(tmp_path / "local", 6, seed=11)
    b = build_dataset(tmp_path / "ray", 6, seed=11, ray="local")
    assert (a.scenarios, a.counts) == (b.scenarios, b.counts)
    rows_a = read_parquet(tmp_path / "local" / "freegraspdata.parquet")
    rows_b = read_parquet(tmp_path / "ray" / "freegraspdata.parquet")
    assert [(r.scene_id, r.target, r.annotation, r.ground_truth) for r in rows_a] == \
        [(r.scene_id, r.target, r.annotation, r.ground_truth) for r in rows_b]


def test_an_unreachable_cluster_is_a_clear_error(monkeypatch) -> None:
    import ray

    monkeypatch.setattr(ray, "is_initialized", lambda: False)

    def refuse(**kw):
        raise ConnectionError(f"could not find any running Ray instance at {kw['address']}")

    monkeypatch.setattr(ray, "init", refuse)
    with pytest.raises(RayError, match=r"cannot connect to Ray at 'ray://nowhere:10001'.*ray start"):
        connect("ray://nowhere:10001")
