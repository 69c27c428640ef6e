"""The learned occlusion estimator: its pairs, its graph, its weights file, its training,
and the shipped network on hand-built rendered scenes with a known answer.

The scenes are placed by hand (no physics) and perceived as a step is (oracle points,
watershed regions, without truth); the truth is read only to check the scene is what the
test says.
"""

from __future__ import annotations

import json
import os

import networkx as nx
import numpy as np
import pytest
from scene_builders import Put, stacked_scene

from pipeline.backend_errors import BackendError
from pipeline.backends import make
from pipeline.localize.oracle import OracleLocalizer
from pipeline.occlusion.estimator import (
    LearnedOcclusion,
    graph_from_probabilities,
    probabilities,
)
from pipeline.occlusion.model import OcclusionNet, OcclusionNetConfig
from pipeline.occlusion.pairs import CHANNELS, SCALAR_NAMES, WINDOW, PairInputs, pair_inputs
from pipeline.occlusion.train import OcclusionTrainConfig, pair_scores, train
from pipeline.occlusion.training_data import PairSet
from pipeline.occlusion.weights import (
    REBUILD,
    OcclusionCalibration,
    OcclusionWeights,
    OcclusionWeightsError,
    load_weights,
    save_weights,
)
from pipeline.segment.watershed import watershed_regions
from scenes.views import Observation, observe

os.environ.setdefault("HF_HUB_OFFLINE", "1")


# ----------------------------------------------------------------------------- pairs


def _flat_view(boxes: dict[int, tuple[int, int, int, int, float]], shape=(120, 160)):
    """Depth (floor at 1.0 m) with boxes (y0, y1, x0, x1, height [m]) and their regions."""
    depth = np.full(shape, 1.0, np.float32)
    regions = {}
    for i, (y0, y1, x0, x1, h) in boxes.items():
        depth[y0:y1, x0:x1] = 1.0 - h
        r = np.zeros(shape, bool)
        r[y0:y1, x0:x1] = True
        regions[i] = r
    return np.zeros((*shape, 3), np.uint8), depth, regions


def test_only_neighbouring_regions_are_scored_in_both_orders() -> None:
    rgb, depth, regions = _flat_view({1: (20, 60, 20, 60, 0.03), 2: (20, 60, 60, 100, 0.06),
                                      3: (90, 110, 130, 150, 0.02)})
    inputs = pair_inputs(rgb, depth, regions, fx=554.256)
    assert sorted(map(tuple, inputs.pairs.tolist())) == [(1, 2), (2, 1)]  # 3 is 30 px away
    assert inputs.images.shape == (2, CHANNELS, WINDOW, WINDOW)
    assert inputs.scalars.shape == (2, len(SCALAR_NAMES))
    k = inputs.pairs.tolist().index([2, 1])
    s = dict(zip(SCALAR_NAMES, inputs.scalars[k], strict=True))
    # 2 stands 3 cm above 1 along their border: the rules' vote says 2 lies on 1
    assert s["ab_pairs"] > 0 and s["ab_gap_cm"] == pytest.approx(3.0, abs=0.01)
    assert s["ba_pairs"] == 0
    assert s["a_height"] == pytest.approx(0.6, abs=1e-3) and s["b_height"] == pytest.approx(0.3, abs=1e-3)
    img = inputs.images[k]
    assert img[1].any() and img[2].any() and not img[3].any()  # a, b, no other region


def test_a_view_with_one_region_has_no_pairs() -> None:
    rgb, depth, regions = _flat_view({1: (20, 60, 20, 60, 0.03)})
    assert len(pair_inputs(rgb, depth, regions, fx=554.256)) == 0


# ----------------------------------------------------------------------------- graph


def _weights(threshold=0.5, low=0.3, high=0.7) -> OcclusionWeights:
    return OcclusionWeights(OcclusionNet(OcclusionNetConfig()).eval(),
                            OcclusionCalibration(1.0, threshold, low, high))


def _inputs(pairs: list[tuple[int, int]]) -> PairInputs:
    n = len(pairs)
    rules = nx.DiGraph()
    rules.graph["contact"] = {(1, 2): 5.0}
    rules.add_edge(1, 2, pairs=12.0, gap=0.02, border_fraction=0.1, slope=0.0)
    return PairInputs(np.array(pairs), np.zeros((n, CHANNELS, WINDOW, WINDOW), np.uint8),
                      np.zeros((n, len(SCALAR_NAMES)), np.float32), rules)


def test_the_graph_keeps_the_likelier_direction_and_breaks_cycles_at_the_least_likely_edge() -> None:
    pairs = [(1, 2), (2, 1), (2, 3), (3, 1), (3, 4), (4, 3)]
    p = np.array([0.9, 0.6, 0.8, 0.55, 0.2, 0.4])
    g = graph_from_probabilities([1, 2, 3, 4], _inputs(pairs), p, _weights())
    # 1 -> 2 beats 2 -> 1; 1 -> 2 -> 3 -> 1 is a cycle: 3 -> 1 (0.55) goes; 3 <-> 4 below 0.5
    assert set(g.edges) == {(1, 2), (2, 3)}
    assert nx.is_directed_acyclic_graph(g)
    assert g.edges[1, 2]["probability"] == pytest.approx(0.9)
    assert g.edges[1, 2]["strength"] == pytest.approx(0.9)
    assert g.edges[1, 2]["pairs"] == 12.0 and g.edges[2, 3]["pairs"] == 0.0  # the rules' votes
    assert not g.edges[1, 2]["unsure"] and not g.edges[2, 3]["unsure"]
    assert g.graph["doubtful"] == {(2, 1): pytest.approx(0.6), (3, 1): pytest.approx(0.55),
                                   (4, 3): pytest.approx(0.4)}
    assert g.graph["contact"] == {(1, 2): 5.0}


def test_an_edge_below_the_unsure_bound_is_marked_unsure() -> None:
    g = graph_from_probabilities([1, 2], _inputs([(1, 2)]), np.array([0.6]), _weights())
    assert g.edges[1, 2]["unsure"]


# ----------------------------------------------------------------------------- weights


def test_weights_round_trip_to_the_same_probabilities(tmp_path) -> None:
    w = _weights(0.62, 0.4, 0.8)
    rng = np.random.default_rng(0)
    inputs = PairInputs(np.array([[1, 2], [2, 1]]),
                        rng.integers(0, 255, (2, CHANNELS, WINDOW, WINDOW), dtype=np.uint8),
                        rng.normal(size=(2, len(SCALAR_NAMES))).astype(np.float32), nx.DiGraph())
    save_weights(tmp_path / "occlusion.safetensors", w)
    back = load_weights(tmp_path)
    assert back.calibration == w.calibration
    np.testing.assert_allclose(probabilities(back, inputs), probabilities(w, inputs), atol=1e-7)


def test_a_missing_damaged_or_foreign_weights_file_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(OcclusionWeightsError, match=r"missing.*estimator = \"rules\""):
        load_weights(tmp_path / "none.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(OcclusionWeightsError) as err:
        load_weights(bad)
    assert str(bad) in str(err.value) and REBUILD in str(err.value)
    from pipeline.recognize.weights import weights_file

    with pytest.raises(OcclusionWeightsError, match="format 'freegrasp-recognizer-1'"):
        load_weights(weights_file())  # the recognizer's: another network


def test_an_unknown_estimator_name_is_refused() -> None:
    with pytest.raises(BackendError, match=r"estimator = 'bogus'.*rules, learned"):
        make("reasoner", "geometric", occlusion={"estimator": "bogus"})


# ----------------------------------------------------------------------------- training


def _toy_pairs(n_scenes: int = 40, per: int = 24, seed: int = 0) -> PairSet:
    """Pairs whose label is visible: a lies on b exactly when region a's window is tall."""
    rng = np.random.default_rng(seed)
    n = n_scenes * per
    images = rng.integers(0, 60, (n, CHANNELS, WINDOW, WINDOW), dtype=np.uint8)
    on = rng.random(n) < 0.4
    images[:, 1, 12:36, 4:24] = 255
    images[on, 0, 12:36, 4:24] = 220  # a tall where it lies on b
    scalars = rng.normal(size=(n, len(SCALAR_NAMES))).astype(np.float32)
    fraction = np.where(on, rng.uniform(0.05, 0.6, n), 0.0).astype(np.float32)
    scene = np.repeat(np.arange(n_scenes), per).astype(np.int32)
    return PairSet(images, scalars, fraction, scene, np.zeros(n, np.int8), scene)


def test_training_on_a_tiny_set_learns_a_separable_toy_case() -> None:
    config = OcclusionTrainConfig(scenes=40, seed=1, epochs=4, batch=64, held_out=0.3, threads=1)
    w, figures = train(_toy_pairs(), config)
    t = figures["test"]["all"]
    assert t["precision"] >= 0.95 and t["recall"] >= 0.95, t
    assert 0.2 <= w.calibration.threshold <= 0.9


def test_a_stopped_run_resumes_to_the_same_weights(tmp_path) -> None:
    data = _toy_pairs(12, 16, seed=2)
    config = OcclusionTrainConfig(scenes=12, seed=3, epochs=2, batch=64, held_out=0.3, threads=1)
    whole, _ = train(data, config)

    def stop_after_one(done: int, total: int, text: str) -> None:
        if done == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(data, config, tmp_path, stop_after_one)
    assert (tmp_path / "checkpoint.pt").exists()
    resumed, figures = train(data, config, tmp_path)
    assert [h["epoch"] for h in figures["history"]] == [1, 2]
    for (k, a), b in zip(whole.net.state_dict().items(), resumed.net.state_dict().values(),
                         strict=True):
        assert np.array_equal(a.numpy(), b.numpy()), k


def test_pair_scores_count_as_the_occlusion_bench_does() -> None:
    p = np.array([0.9, 0.8, 0.7, 0.2, 0.1])
    fraction = np.array([0.3, 0.01, 0.0, 0.2, 0.0])
    s = pair_scores(p, fraction, 0.5)
    # chosen: 3; right (hides anything): 2; due (>= 5 %): 2, of which 1 chosen
    assert (s["precision"], s["recall"], s["chosen"], s["due"]) == (2 / 3, 0.5, 3, 2)


# ----------------------------------------------------------------------------- shipped model


def _perceived(puts: list[Put]):
    view = observe(stacked_scene(puts))
    obs = Observation.from_view(view)
    loc = OracleLocalizer()
    marks = loc.locate(obs)
    blind = obs.without_truth()
    regions = watershed_regions(blind, marks)
    mark_of = {inst: m for m, inst in loc.last_instances.items()}
    return view, blind, regions, mark_of


SCENES = {
    # name: (objects, (upper, lower) instance pairs that must be edges, pairs that must not);
    # the neighbours of the two scenes without an edge are 2 px apart in the image
    "box on a book": ([Put("book", (0.0, 0.0)), Put("toy block", (0.02, 0.01), on=0)],
                      [(2, 1)], [(1, 2)]),
    "ball beside a taller can": ([Put("tennis ball", (0.0, 0.062)),
                                  Put("soda can", (0.0, -0.01))], [], [(1, 2), (2, 1)]),
    "spoon under a teddy bear": ([Put("spoon", (0.0, 0.0), yaw=90.0),
                                  Put("teddy bear", (0.0, 0.035), on=0)], [(2, 1)], [(1, 2)]),
    "low rim beside a tall neighbour": ([Put("bowl", (0.0, 0.06)),
                                         Put("spray bottle", (0.0, -0.04))],
                                        [], [(1, 2), (2, 1)]),
}


@pytest.fixture(scope="module")
def shipped() -> LearnedOcclusion:
    return LearnedOcclusion()


@pytest.mark.parametrize("name", list(SCENES))
def test_the_shipped_estimator_on_hand_built_scenes(shipped: LearnedOcclusion, name: str) -> None:
    puts, edges, not_edges = SCENES[name]
    view, blind, regions, mark_of = _perceived(puts)
    truth = {(a, b) for a, b, _ in view.graph.edges()}
    assert set(edges) <= truth and not set(not_edges) & truth  # the scene is what it says
    g = shipped.estimate(blind.rgb, blind.depth, regions, blind.camera.intrinsics.fx)
    found = {(a, b) for a, b in g.edges}
    for a, b in edges:
        assert (mark_of[a], mark_of[b]) in found, (name, g.edges(data="probability"))
    for a, b in not_edges:
        assert (mark_of[a], mark_of[b]) not in found, (name, g.edges(data="probability"))


def test_the_reasoner_names_the_probability_and_an_unsure_link(monkeypatch) -> None:
    from pipeline.reasoning import GeometricReasoner
    from pipeline.stages import ReasonContext

    view, blind, regions, mark_of = _perceived(SCENES["box on a book"][0])
    reasoner = GeometricReasoner()
    book, block = mark_of[1], mark_of[2]

    def unsure_graph(obs, marks, regs):
        g = nx.DiGraph()
        g.add_nodes_from(regs)
        g.graph["contact"] = {}
        g.add_edge(block, book, probability=0.55, strength=0.55, unsure=True, pairs=0.0,
                   gap=0.0, border_fraction=0.0, slope=0.0, fraction=0.0)
        return g

    monkeypatch.setattr(reasoner, "occlusion_graph", unsure_graph)
    marks = OracleLocalizer(labelled=True).locate(Observation.from_view(view))
    d = reasoner.decide(blind, blind.rgb, marks, "the book", ReasonContext(regions=regions))
    assert d.mark_id == block and d.target_id == book
    assert "p 0.55, unsure" in d.rationale and "rests on an unsure estimate" in d.rationale
    raw = json.loads(d.raw)
    assert raw["occlusion"] == [[block, book, 0.0, 0.0, 0.55]]


def test_the_train_command_writes_weights_a_report_and_a_card_from_cached_pairs(
        tmp_path, capsys) -> None:
    from console.cli import main

    data = tmp_path / "data"
    data.mkdir()
    _toy_pairs(20, 16, seed=4).save(data / "pairs-20-seed5.npz")
    out = tmp_path / "run"
    assert main(["train", "occlusion", "--out", str(out), "--scenes", "20", "--seed", "5",
                 "--epochs", "1", "--threshold", "0.55", "--data", str(data)]) in (0, None)
    w = load_weights(out)
    assert w.calibration.threshold == 0.55
    assert w.training["command"].endswith("--epochs 1 --threshold 0.55")
    report = json.loads((out / "report.json").read_text())
    assert report["pairs"]["scenes"] == 20 and len(report["history"]) == 1
    card = (out / "MODEL_CARD.md").read_text()
    assert "set by --threshold" in card and "pairs read from the --data cache" in card
    assert not (out / "checkpoint.pt").exists()
    (data / "pairs-20-seed6.npz").write_bytes(b"damaged")
    capsys.readouterr()
    assert main(["train", "occlusion", "--out", str(tmp_path / "r2"), "--scenes", "20",
                 "--seed", "6", "--epochs", "1", "--data", str(data)]) == 2
    err = capsys.readouterr().err
    assert "pairs-20-seed6.npz: damaged cache of training pairs" in err and "delete it" in err
