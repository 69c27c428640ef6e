"""The recognizer: crops against hand-computed geometry, a tiny model that learns and
trains reproducibly, its weights file (round trip, missing, corrupt, wrong vocabulary),
and the answers it gives when it cannot tell."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.recognize.crop_store import crop_cache, split_scenes
from pipeline.recognize.crops import CHANNELS, dihedral, make_crop, to_tensor
from pipeline.recognize.labels import COLOURS, class_list
from pipeline.recognize.recognizer import TOO_SMALL, LearnedRecognizer
from pipeline.recognize.train import TrainConfig, train_recognizer
from pipeline.recognize.training_data import CropSet, view_crops
from pipeline.recognize.weights import RecognizerError, load_weights, save_weights
from pipeline.records import Mark
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.views import Observation, observe

pytestmark = pytest.mark.training  # trains tiny recognizers (make test-fast skips it)

TINY = dict(channels=(8, 16, 24), hidden=24, epochs=10, batch=32, lr=1e-2, threads=1,
            held_out=0.3)
CLASSES = ("tennis ball", "banana", "rubik's cube", "mug")


# ----------------------------------------------------------------------------- crops


def test_crop_sizes_match_the_geometry() -> None:
    """A 40 x 20 px rectangle 5 cm above a floor at 0.55 m, seen at 0.5 m with fx 500:
    40 mm by 20 mm, 800 mm^2, top 0.05 m above the floor."""
    H, W = 120, 160
    depth = np.full((H, W), 0.55, np.float32)
    region = np.zeros((H, W), bool)
    region[50:70, 60:100] = True
    depth[region] = 0.5
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[region] = (200, 30, 30)
    crop = make_crop(rgb, depth, region, fx=500.0, floor_depth=0.55, size=32)
    assert crop is not None and crop.image.shape == (CHANNELS, 32, 32)
    long_m, short_m, area_m2, top = math.exp(crop.scalars[0]), math.exp(crop.scalars[1]), \
        math.exp(crop.scalars[2]), crop.scalars[3] / 10
    assert long_m == pytest.approx(0.040, rel=0.03) and short_m == pytest.approx(0.020, rel=0.06)
    assert area_m2 == pytest.approx(800 * 0.001**2, rel=1e-6)
    assert top == pytest.approx(0.05, abs=1e-6)
    # the region fills the crop's middle; height channel reads 0.05 / 0.15 of full scale
    mask, height = crop.image[3] > 127, crop.image[4]
    assert mask[16, 16] and not mask[1, 1]
    assert int(height[16, 16]) == round(0.05 / 0.15 * 255)
    assert crop.image[0][16, 16] > 150 and crop.image[1][16, 16] < 60


def test_crop_sizes_follow_the_principal_axes_of_a_turned_region() -> None:
    """The same 40 x 20 px rectangle turned by 30 degrees: its extents along its own axes
    (not the image's, which span 45 x 37 px) and the unchanged area."""
    H, W = 120, 160
    v, u = np.mgrid[0:H, 0:W].astype(float)
    a = math.radians(30)
    along = (u - 80) * math.cos(a) + (v - 60) * math.sin(a)
    across = -(u - 80) * math.sin(a) + (v - 60) * math.cos(a)
    region = (np.abs(along) < 20) & (np.abs(across) < 10)
    depth = np.where(region, 0.5, 0.55).astype(np.float32)
    crop = make_crop(np.zeros((H, W, 3), np.uint8), depth, region, fx=500.0, floor_depth=0.55)
    assert crop is not None
    long_m, short_m = math.exp(crop.scalars[0]), math.exp(crop.scalars[1])
    assert long_m == pytest.approx(0.040, rel=0.05) and short_m == pytest.approx(0.020, rel=0.1)
    assert math.exp(crop.scalars[2]) == pytest.approx(region.sum() * 0.001**2, rel=1e-6)
    # the crop is centred on the region: its mask is symmetric under a half turn
    mask = crop.image[3].astype(int)
    assert np.abs(mask - mask[::-1, ::-1]).mean() < 8


def test_nothing_to_crop_and_the_eight_symmetries() -> None:
    depth = np.full((50, 50), 0.5, np.float32)
    tiny = np.zeros((50, 50), bool)
    tiny[10, 10:13] = True
    assert make_crop(np.zeros((50, 50, 3), np.uint8), depth, tiny, 500.0, 0.55) is None
    x = np.arange(2 * 5 * 4 * 4).reshape(2, 5, 4, 4)
    views = {dihedral(x, k).tobytes() for k in range(8)}
    assert len(views) == 8 and all(dihedral(x, k).sum() == x.sum() for k in range(8))
    t = to_tensor(np.full((1, 5, 2, 2), 255, np.uint8))
    assert t[0, 0, 0, 0] == pytest.approx(0.5) and t[0, 3, 0, 0] == pytest.approx(1.0)


# ----------------------------------------------------------------------------- a tiny model


def _hand_placed(k: int, rng: np.random.Generator) -> Scene:
    """Three objects of CLASSES on the bin floor, random places, yaws and colours."""
    from scenes.catalog import get_class

    objects, poses = [], {}
    spots = rng.permutation([(x, y) for x in (0.42, 0.5, 0.58) for y in (-0.12, 0.0, 0.12)])[:3]
    for i, (x, y) in enumerate(spots, 1):
        cls = get_class(CLASSES[int(rng.integers(len(CLASSES)))])
        size = float(rng.uniform(*cls.size_range))
        colour = cls.colours[int(rng.integers(len(cls.colours)))].name
        yaw = float(rng.uniform(0, 2 * np.pi))
        model = cls.build(size, colour)
        z = 0.01 - float(model.mesh.bounds[0][2])
        objects.append(ObjectSpec(i, cls.name, colour, size))
        poses[i] = Pose((float(x), float(y), z), (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))
    return Scene(k, tuple(objects), poses)


@pytest.fixture(scope="module")
def tiny_crops() -> CropSet:
    rng = np.random.default_rng(5)
    parts = [view_crops(observe(_hand_placed(k, rng)), k, rng) for k in range(30)]
    return CropSet.concat([p for p in parts if p is not None])


@pytest.fixture(scope="module")
def tiny_trained(tiny_crops: CropSet):
    return train_recognizer(tiny_crops, TrainConfig(scenes=30, seed=3, **TINY))


def test_a_tiny_recognizer_learns(tiny_crops: CropSet, tiny_trained) -> None:
    _, report = tiny_trained
    assert report.crops["test"] >= 20 and report.crops["train"] >= 100
    # chance among the four classes present is 0.25 (0.025 over the 40 outputs)
    assert report.class_top1 >= 0.7, report.class_top1
    assert report.history[-1]["loss"] < report.history[0]["loss"]
    present = {class_list()[c] for c in np.unique(tiny_crops.classes)}
    assert present == set(CLASSES)


def test_training_is_reproducible_from_the_seed(tiny_crops: CropSet, tiny_trained) -> None:
    w1, r1 = tiny_trained
    w2, r2 = train_recognizer(tiny_crops, TrainConfig(scenes=30, seed=3, **TINY))
    s1, s2 = w1.net.state_dict(), w2.net.state_dict()
    assert all(torch.equal(s1[k], s2[k]) for k in s1)
    assert r1.class_top1 == r2.class_top1 and r1.temperature == r2.temperature


def test_training_leaves_the_process_torch_settings_as_it_found_them(tiny_crops: CropSet) -> None:
    """Training runs on ``threads`` threads with deterministic algorithms; afterwards (and
    after a failed run) the process computes as before: a Molmo2 image processor's output,
    checked bit for bit against transformers', changed when training left them set."""
    before = (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled())
    config = TrainConfig(scenes=30, seed=3, **{**TINY, "epochs": 1, "threads": 2})
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(False)
    try:
        train_recognizer(tiny_crops, config)
        assert (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()) == (1, False)
        with pytest.raises(_Stop):
            train_recognizer(tiny_crops, config, progress=_stop_at_once)
        assert (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()) == (1, False)
    finally:
        torch.set_num_threads(before[0])
        torch.use_deterministic_algorithms(before[1])


class _Stop(Exception):
    pass


def _stop_at_once(done: int, total: int, text: str) -> None:
    raise _Stop


def test_a_stopped_training_resumes_to_the_same_weights(tiny_crops: CropSet, tiny_trained,
                                                        tmp_path: Path) -> None:
    """Stopped after epoch 4 of 10 and run again with the same folder, training goes on
    from its checkpoint and ends with the uninterrupted run's weights, to the bit."""
    from dataclasses import replace

    from pipeline.recognize.checkpoint import CHECKPOINT

    config = TrainConfig(scenes=30, seed=3, **TINY)

    def stop_after_4(done: int, total: int, text: str) -> None:
        if done == 4:
            raise _Stop

    with pytest.raises(_Stop):
        train_recognizer(tiny_crops, config, tmp_path, stop_after_4)
    assert (tmp_path / CHECKPOINT).exists() and not (tmp_path / "recognizer.safetensors").exists()

    # a checkpoint of other settings or other crops is refused, and kept
    with pytest.raises(RecognizerError, match=r"other settings \(lr 0.01 -> 0.02\)"):
        train_recognizer(tiny_crops, replace(config, lr=2e-2), tmp_path)
    fewer = tiny_crops.subset(np.arange(len(tiny_crops.classes)) % 7 != 0)
    with pytest.raises(RecognizerError, match="other crops"):
        train_recognizer(fewer, config, tmp_path)
    assert (tmp_path / CHECKPOINT).exists()

    told: list[tuple[int, str]] = []
    w, report = train_recognizer(tiny_crops, config, tmp_path, lambda d, t, x: told.append((d, x)))
    assert told[0] == (4, "resumed after epoch 4") and [d for d, _ in told[1:]] == list(range(5, 11))
    w0, r0 = tiny_trained
    s0, s1 = w0.net.state_dict(), w.net.state_dict()
    assert all(torch.equal(s0[k], s1[k]) for k in s0)
    assert [h["loss"] for h in report.history] == [h["loss"] for h in r0.history]
    assert report.class_top1 == r0.class_top1
    assert not (tmp_path / CHECKPOINT).exists() and (tmp_path / "recognizer.safetensors").exists()


def test_fine_tuning_starts_from_the_given_weights(tiny_crops: CropSet, tiny_trained,
                                                  tmp_path: Path) -> None:
    """--init: at a learning rate too small to move them, the weights stay those of the
    file (a run from a random start stays random); the card names where they came from;
    a file trained on this seed with another scene count (itself or any run it was
    fine-tuned from), other bytes, another shape or none at all is refused; one of another
    seed is not. Before training, the file is scored on the run's test crops, and the card
    gives that figure beside the file's own held-out ones."""
    from dataclasses import replace

    from pipeline.recognize.calibration import predict
    from pipeline.recognize.model_card import model_card
    from pipeline.recognize.weights import file_sha256

    w0, r0 = tiny_trained
    init = save_weights(tmp_path / "init.safetensors", w0)
    still = dict(TINY, epochs=1, lr=1e-9)
    config = TrainConfig(scenes=30, seed=3, init=str(init), init_sha256=file_sha256(init), **still)
    w, report = train_recognizer(tiny_crops, config)
    scratch, r_scratch = train_recognizer(tiny_crops, TrainConfig(scenes=30, seed=3, **still))
    s0, s1, s2 = w0.net.state_dict(), w.net.state_dict(), scratch.net.state_dict()
    learned = [k for k in s0 if k.endswith("weight") and s0[k].dim() > 1]
    assert learned and all(torch.allclose(s0[k], s1[k], atol=1e-6) for k in learned)
    assert not any(torch.allclose(s0[k], s2[k], atol=1e-2) for k in learned)
    assert report.class_top1 >= r0.class_top1 - 0.1 > r_scratch.class_top1
    assert report.init_training["sha256"] == file_sha256(init)
    assert w.training["init"]["epochs"] == TINY["epochs"]
    card = model_card(report)
    assert "- Fine-tuned from `" + str(init) + "`" in card
    # the start scored by hand on the test scenes of this run's split
    _, _, test = split_scenes(tiny_crops.scene, config.held_out, config.seed)
    lc, lk, _ = predict(w0.net, tiny_crops.subset(test), config.views)
    by_hand = float((lc.argmax(1) == tiny_crops.classes[test]).mean())
    assert report.init_test["crops"] == int(test.sum()) > 0
    assert report.init_test["class_top1"] == pytest.approx(by_hand)
    assert report.init_test["colour_top1"] == pytest.approx(float((lk.argmax(1) == tiny_crops.colours[test]).mean()))
    assert (f"on their own run's test crops (the same seed); on this run's test crops, before "
            f"fine-tuning, {by_hand:.3f} on classes") in card

    with pytest.raises(RecognizerError, match="not the weights this run started from"):
        train_recognizer(tiny_crops, replace(config, init_sha256="0" * 64))
    # the same seed with another scene count would hold out other scenes, some trained on
    with pytest.raises(RecognizerError, match="--seed 3 --scenes 30; fine-tune it with the same"):
        train_recognizer(tiny_crops, replace(config, scenes=31, init_sha256=""))
    # so would the seed of any run in the file's lineage, not only its last one
    assert w.training["init"]["seed"] == 3
    child = save_weights(tmp_path / "child.safetensors",
                         replace(w, training={**w.training, "seed": 4}))
    with pytest.raises(RecognizerError, match="--seed 3 --scenes 30"):
        train_recognizer(tiny_crops, replace(config, init=str(child), scenes=31, init_sha256=""))
    # another seed's scenes were never seen: fine-tuning on them is allowed
    _, r_other = train_recognizer(tiny_crops, replace(config, seed=4, init_sha256=""))
    assert r_other.init_training["seed"] == 3
    assert "on their own run's test crops (seed 3); on this run's" in model_card(r_other)
    assert "not measured on this run's test crops" in model_card(replace(r_other, init_test={}))
    with pytest.raises(RecognizerError, match="another shape"):
        train_recognizer(tiny_crops, replace(config, hidden=16, init_sha256=""))
    with pytest.raises(RecognizerError, match="no weights file to fine-tune from"):
        train_recognizer(tiny_crops, replace(config, init=str(tmp_path / "none.safetensors")))


def test_a_damaged_checkpoint_is_a_clear_error(tiny_crops: CropSet, tmp_path: Path) -> None:
    from pipeline.recognize.checkpoint import CHECKPOINT

    (tmp_path / CHECKPOINT).write_bytes(b"PK\x03\x04 not a checkpoint")
    with pytest.raises(RecognizerError, match=r"damaged checkpoint .*delete it to train from the start"):
        train_recognizer(tiny_crops, TrainConfig(scenes=30, seed=3, **TINY), tmp_path)


def test_the_crop_cache_records_the_recognizer_that_joined_its_parts(
        tiny_crops: CropSet, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The depth parts in training crops are joined by the shipped recognizer, so the cache
    names those weights' sha256 (computed here by hashlib), and a later run that reads the
    cache reports the weights of the render, not the ones shipped by then."""
    import hashlib

    from pipeline.recognize import crop_store
    from pipeline.recognize import train as train_module
    from pipeline.recognize import weights as weights_module
    from pipeline.recognize.weights import WEIGHTS_NAME

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / WEIGHTS_NAME).write_bytes(b"the weights shipped at render time")
    monkeypatch.setattr(weights_module, "SHIPPED_DIR", shipped)
    monkeypatch.setattr(crop_store, "build_crops", lambda *a, **k: tiny_crops)
    config = TrainConfig(scenes=30, seed=3, **{**TINY, "epochs": 1})
    first = train_module.train_command(tmp_path / "w1", config, tmp_path / "data")
    digest = hashlib.sha256(b"the weights shipped at render time").hexdigest()
    assert first.crops_joined_by == digest
    assert f"sha256 {digest[:12]}" in (tmp_path / "w1" / "MODEL_CARD.md").read_text()

    (shipped / WEIGHTS_NAME).write_bytes(b"newer weights")
    monkeypatch.setattr(crop_store, "build_crops",
                        lambda *a, **k: pytest.fail("the cached crops were rendered again"))
    second = train_module.train_command(tmp_path / "w2", config, tmp_path / "data")
    assert second.crops_joined_by == digest
    assert f"sha256 {digest[:12]}" in (tmp_path / "w2" / "MODEL_CARD.md").read_text()


def test_held_out_scenes_are_never_trained_on() -> None:
    scenes = np.repeat(np.arange(20), 5)
    train, cal, test = split_scenes(scenes, 0.2, seed=0)
    assert not (train & cal).any() and not (train & test).any() and not (cal & test).any()
    assert set(scenes[cal | test]).isdisjoint(set(scenes[train]))
    assert len(set(scenes[cal | test])) == 4


def test_several_seeds_keep_their_own_held_out_scenes() -> None:
    """Joined, the second seed's scene ids move up by the scene count, and each seed's
    crops split exactly as that seed's alone do (checked against ``split_scenes`` per
    seed), so a seed's test scenes stay out whichever seeds it is trained beside."""
    from pipeline.recognize.crop_store import join_seeds, split_seeds

    def crops(scene: np.ndarray) -> CropSet:
        n = len(scene)
        return CropSet(np.zeros((n, 1, 2, 2), np.uint8), np.zeros((n, 4), np.float32),
                       np.zeros(n, np.int16), np.zeros(n, np.int8), scene.astype(np.int32),
                       np.zeros(n, np.int8), np.ones(n, np.float32), ("a",), ("red",))

    a, b = np.repeat(np.arange(20), 3), np.repeat(np.arange(20), 2)
    joined = join_seeds([crops(a), crops(b)], scenes=20)
    assert joined.scene.tolist() == a.tolist() + (b + 20).tolist()
    masks = split_seeds(joined.scene, 20, (7, 9), 0.3)
    for got, alone_a, alone_b in zip(masks, split_scenes(a, 0.3, 7), split_scenes(b, 0.3, 9)):
        assert got.tolist() == alone_a.tolist() + alone_b.tolist()
    train, cal, test = masks
    assert set(joined.scene[train]).isdisjoint(joined.scene[cal | test])
    # one seed is the split it always was
    assert all((m == n).all() for m, n in zip(split_seeds(a, 20, (7,), 0.3), split_scenes(a, 0.3, 7)))
    with pytest.raises(RecognizerError, match="scene 20 in the cache of 20 scenes of the run's seed number 2"):
        join_seeds([crops(a), crops(b + 1)], scenes=20)
    with pytest.raises(RecognizerError, match=r"seeds \[7, 9, 7\]: each seed once"):
        TrainConfig(seed=7, add_seeds=(9, 7))


def test_a_run_on_two_seeds_reads_both_caches_and_records_both(
        tiny_crops: CropSet, tiny_trained, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``--add-seed``: the crops of both seeds' caches, each seed's held-out scenes kept
    out; the record and card name both seeds and who joined each one's parts; weights so
    made are refused for fine-tuning with either seed at another scene count, and
    ``--calibrate-only`` asks for both seeds."""
    import json
    from dataclasses import replace

    from pipeline.recognize import crop_store
    from pipeline.recognize.train import read_init, recalibrate_command, train_command

    data = tmp_path / "data"
    data.mkdir()
    for seed, sha in ((3, "a" * 64), (5, "b" * 64)):
        tiny_crops.save(crop_cache(data, 30, seed))
        crop_cache(data, 30, seed).with_suffix(".json").write_text(
            json.dumps({"render_s": 10.0 * seed, "joined_by_sha256": sha}))
    monkeypatch.setattr(crop_store, "build_crops",
                        lambda *a, **k: pytest.fail("the cached crops were rendered again"))
    w0, alone = tiny_trained  # trained on seed 3 alone: fine-tuned here on seeds 3 and 5
    parent = save_weights(tmp_path / "parent.safetensors", w0)
    config = TrainConfig(scenes=30, seed=3, add_seeds=(5,), init=str(parent),
                         **{**TINY, "epochs": 2})
    report = train_command(tmp_path / "w", config, data)
    assert report.crops["total"] == 2 * len(tiny_crops)
    # seed 3's test crops are those of the run on seed 3 alone; seed 5 adds its own
    _, _, test5 = split_scenes(tiny_crops.scene, config.held_out, 5)
    assert report.crops["test"] == alone.crops["test"] + int(test5.sum())
    assert report.crops["held_out_scenes"] == 2 * alone.crops["held_out_scenes"]
    assert report.seconds["render"] == 80.0
    assert report.crops_joined_by_seed == {"3": "a" * 64, "5": "b" * 64}
    card = (tmp_path / "w" / "MODEL_CARD.md").read_text()
    assert "Seeds 3 and 5, each its own held-out scenes; 30 generated scenes each (60)" in card
    assert "seed 3's sha256 aaaaaaaaaaaa, seed 5's sha256 bbbbbbbbbbbb" in card
    # the parent is scored on both seeds' test crops, and the card says whose its own were
    assert report.init_test["crops"] == report.crops["test"]
    assert "on their own run's test crops (seed 3); on this run's test crops" in card
    weights = load_weights(tmp_path / "w")
    assert weights.training["seed"] == 3 and weights.training["add_seeds"] == [5]
    init = str(tmp_path / "w" / "recognizer.safetensors")
    with pytest.raises(RecognizerError, match="--seed 5 --scenes 30"):
        read_init(TrainConfig(scenes=31, seed=5, init=init))
    read_init(TrainConfig(scenes=31, seed=6, init=init))  # another seed: never seen

    again = recalibrate_command(tmp_path / "w", replace(config, epochs=1, init=""), data)
    assert again.class_top1 == report.class_top1 and again.config.add_seeds == (5,)
    assert again.crops_joined_by_seed == report.crops_joined_by_seed
    with pytest.raises(RecognizerError, match=r"trained with --scenes 30 --seed 3 --add-seed 5"):
        recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=3), data)
    crop_cache(data, 30, 5).unlink()
    with pytest.raises(RecognizerError, match=r"crops-30-seed5\.npz: no cached crops"):
        recalibrate_command(tmp_path / "w", replace(config, init=""), data)


# ----------------------------------------------------------------------------- the file


def test_weights_round_trip_and_bad_files(tiny_trained, tmp_path: Path) -> None:
    w, _ = tiny_trained
    path = save_weights(tmp_path / "w.safetensors", w)
    back = load_weights(path)
    x = torch.zeros(2, CHANNELS, 48, 48)
    s = torch.zeros(2, 4)
    with torch.inference_mode():
        a, b = w.net.eval()(x, s), back.net(x, s)
    assert all(torch.allclose(p, q) for p, q in zip(a, b))
    assert back.classes == class_list() and back.colours == COLOURS
    assert back.calibration.threshold == pytest.approx(w.calibration.threshold)
    with pytest.raises(RecognizerError, match=r"missing; rebuild it with `freegrasp train recognizer"):
        load_weights(tmp_path / "nope.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{notjson")
    with pytest.raises(RecognizerError, match=f"{bad}: not a readable recognizer weights file"):
        load_weights(bad)
    half = tmp_path / "half.safetensors"
    half.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(RecognizerError, match="not a readable"):
        load_weights(half)


def test_weights_for_another_catalog_are_refused(tiny_trained, tmp_path: Path) -> None:
    from dataclasses import replace

    w, _ = tiny_trained
    other = replace(w, classes=(*w.classes[:-1], "unicorn"))
    path = save_weights(tmp_path / "other.safetensors", other)
    with pytest.raises(RecognizerError, match="another vocabulary"):
        LearnedRecognizer(path).warm_up()


def test_a_mark_on_nothing_is_not_recognised(tiny_trained, tmp_path: Path) -> None:
    w, _ = tiny_trained
    path = save_weights(tmp_path / "w.safetensors", w)
    scene = _hand_placed(0, np.random.default_rng(1))
    v = observe(scene)
    obs = Observation(v.rgb, v.depth, v.camera)
    sliver = np.zeros(v.depth.shape, bool)
    sliver[5, 5:8] = True
    marks = [Mark(1, (6.0, 5.0)), Mark(2, (100.0, 100.0)), Mark(3, (200.0, 200.0))]
    regions = {1: sliver, 3: v.instances == 1}
    out = LearnedRecognizer(path).recognize(obs, marks, regions)
    assert not out[1].known and out[1].reason == TOO_SMALL and out[1].class_name is None
    assert not out[2].known  # no region at all
    assert out[3].classes and abs(sum(p for _, p in out[3].classes) - 1) < 0.05


def test_the_inference_net_with_fused_batch_norms_computes_the_same_function() -> None:
    import torch

    from pipeline.recognize.model import fused_for_inference
    from pipeline.recognize.weights import load_weights

    net = load_weights().net
    fused = fused_for_inference(net)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())  # untouched
    g = torch.Generator().manual_seed(0)
    x, s = torch.rand(16, 5, 48, 48, generator=g), torch.randn(16, 4, generator=g)
    with torch.inference_mode():
        for a, b in zip(net(x, s), fused(x, s)):
            assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)


def test_mahalanobis_distance_to_the_nearest_mean_matches_a_brute_force_loop() -> None:
    from pipeline.recognize.recognizer import mahalanobis_to_nearest

    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    precision = a @ a.T + 6 * np.eye(6)  # symmetric positive definite
    features, means = rng.normal(size=(9, 6)), rng.normal(size=(4, 6)) * 3
    brute = [min(float((f - m) @ precision @ (f - m)) for m in means) for f in features]
    assert np.allclose(mahalanobis_to_nearest(features, means, precision), brute, rtol=1e-9)


# ----------------------------------------------------------------------------- test-time views


def test_test_time_views_average_the_net_over_turned_crops() -> None:
    """views=2 is the mean of the net on each crop and on its half turn (turned here by
    numpy, not torch); with 4 views a crop and its quarter turn get the same answer."""
    from pipeline.recognize.model import forward_views

    net = load_weights().net
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, size=(3, CHANNELS, 48, 48), dtype=np.uint8)
    images[:, :, :, ::4] = 255  # vertical stripes: a turn makes them horizontal
    x, s = torch.from_numpy(to_tensor(images)), torch.randn(3, 4)
    half = torch.from_numpy(to_tensor(np.ascontiguousarray(dihedral(images, 2))))
    quarter = torch.from_numpy(to_tensor(np.ascontiguousarray(dihedral(images, 1))))
    with torch.inference_mode():
        by_hand = [(a + b) / 2 for a, b in zip(net(x, s), net(half, s))]
        for a, b in zip(forward_views(net, x, s, 2), by_hand):
            assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)
        for a, b in zip(forward_views(net, x, s, 1), net(x, s)):
            assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)
        plain = net(x, s)[0]
        assert not torch.allclose(plain, net(quarter, s)[0], atol=0.05)  # the net alone is not
        assert torch.allclose(forward_views(net, x, s, 4)[0], forward_views(net, quarter, s, 4)[0],
                              atol=1e-4, rtol=1e-4)
    with pytest.raises(ValueError, match=r"views must be one of \[1, 2, 4\], not 3"):
        forward_views(net, x, s, 3)


def test_recalibrating_with_other_views_keeps_the_training_record(tiny_crops: CropSet, tiny_trained,
                                                                  tmp_path: Path) -> None:
    """--calibrate-only with the training run's views gives back its calibration; with
    --views 4 the weights file says 4 views and its thresholds are fitted on other
    outputs; the settings, command and fine-tuning record stay the training run's; other
    scenes or seed, or a folder without a report, are refused."""
    from dataclasses import replace

    from pipeline.recognize.model_card import write_outputs
    from pipeline.recognize.train import recalibrate_command

    w0, r0 = tiny_trained
    trained = replace(r0, command="freegrasp train recognizer --out w --scenes 30 --seed 3",
                      init_training={"path": "earlier.safetensors", "sha256": "ab" * 32})
    write_outputs(tmp_path / "w", w0, trained)
    data = tmp_path / "data"
    data.mkdir()
    tiny_crops.save(crop_cache(data, 30, 3))
    assert w0.calibration.views == r0.config.views == TrainConfig.views == 2
    again = recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=3, views=2), data)
    assert again.temperature == r0.temperature and again.class_top1 == r0.class_top1
    assert again.ood_threshold == pytest.approx(r0.ood_threshold, abs=1e-5)
    report = recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=3, views=4), data)
    assert report.ood_threshold != pytest.approx(r0.ood_threshold, abs=1e-3)
    back = load_weights(tmp_path / "w")
    assert back.calibration.views == report.config.views == 4
    assert report.config == replace(r0.config, views=4) and report.recalibrated
    assert report.command == trained.command and report.init_training == trained.init_training
    assert "redone later with the same arguments and `--calibrate-only`" in (
        tmp_path / "w" / "MODEL_CARD.md").read_text()
    assert report.class_top1 >= 0.7

    assert report.init_test == {}  # the file fine-tuned from was not given

    # with --init, the file fine-tuned from is scored on the test crops again (here the
    # same weights, so the same figure as the report's own), once its digest matches
    from pipeline.recognize.weights import file_sha256

    parent = save_weights(tmp_path / "parent.safetensors", w0)
    write_outputs(tmp_path / "w", w0, replace(trained, init_training={
        "path": str(parent), "sha256": file_sha256(parent)}))
    scored = recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=3, views=2,
                                                             init=str(parent)), data)
    assert scored.init_test["class_top1"] == pytest.approx(scored.class_top1)
    assert scored.init_test["crops"] == scored.crops["test"]
    assert f"before fine-tuning, {scored.class_top1:.3f} on classes" in (
        tmp_path / "w" / "MODEL_CARD.md").read_text()
    kept = recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=3, views=2), data)
    assert kept.init_test == scored.init_test  # a later run without --init keeps it
    other = save_weights(tmp_path / "other.safetensors",
                         replace(w0, training={**w0.training, "note": "other bytes"}))
    with pytest.raises(RecognizerError, match="not the weights they were fine-tuned from"):
        recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=3, init=str(other)), data)
    write_outputs(tmp_path / "w", w0, replace(trained, init_training={}))
    with pytest.raises(RecognizerError, match=r"records no --init\); leave --init out"):
        recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=3, init=str(parent)), data)

    with pytest.raises(RecognizerError, match=r"trained with --scenes 30 --seed 3; calibrate it "
                       r"with the same \(given --scenes 30 --seed 4\)"):
        recalibrate_command(tmp_path / "w", TrainConfig(scenes=30, seed=4), data)
    with pytest.raises(RecognizerError, match=r"report\.json: missing or damaged"):
        recalibrate_command(tmp_path / "data", TrainConfig(scenes=30, seed=3), data)


def test_weights_without_a_views_record_use_one_view(tiny_trained, tmp_path: Path) -> None:
    """A file written before test-time views has no ``views``: it is read as 1 (what its
    calibration was fitted on); a number of views the recognizer cannot average is refused."""
    from dataclasses import replace

    from safetensors import safe_open
    from safetensors.torch import save

    w, _ = tiny_trained
    path = save_weights(tmp_path / "w.safetensors", replace(w, calibration=replace(w.calibration, views=2)))
    assert load_weights(path).calibration.views == 2
    with safe_open(str(path), framework="pt") as f:
        meta, tensors = dict(f.metadata()), {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    assert meta.pop("views") == "2"
    (tmp_path / "old.safetensors").write_bytes(save(tensors, metadata=meta))
    assert load_weights(tmp_path / "old.safetensors").calibration.views == 1
    (tmp_path / "odd.safetensors").write_bytes(save(tensors, metadata={**meta, "views": "3"}))
    with pytest.raises(RecognizerError, match=r"odd.safetensors: not a readable .*3 test-time views"):
        load_weights(tmp_path / "odd.safetensors")
