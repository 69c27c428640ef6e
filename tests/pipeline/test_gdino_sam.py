"""The ``gdino-sam`` segmenter (GroundingDINO + SAM on transformers, the paper's LangSAM).

Tiny random GroundingDINO and SAM models are built here, saved with their processors to a
temporary folder and loaded back through the segmenter's own loading code: that checks
loading and the whole call path end to end (random weights give random boxes, so only the
shapes are checked there). The instance-choice rules are checked with known answers by
injecting the detector's boxes and SAM's masks through the two seams (``detect`` and
``masks_for``). No network: nothing is downloaded and no hub id is ever resolved."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # before huggingface_hub reads it

import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.backend_errors import BackendError
from pipeline.records import Decision, Mark, Mask
from pipeline.segment.gdino_sam import (
    Detections,
    GdinoSamConfig,
    GdinoSamSegmenter,
    text_prompt,
)
from pipeline.segment.instance import choose_instance
from pipeline.stages import Segmenter
from scenes.camera import Camera, Intrinsics
from scenes.views import Observation

W, H = 80, 60
VOCAB = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "red", "mug", "blue", "box", "can"]


def observation() -> Observation:
    rgb = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.5, np.float32)
    cam = Camera.looking_down(Intrinsics(W, H, 60.0, 60.0, W / 2, H / 2), np.zeros(3), 0.5)
    return Observation(rgb, depth, cam)


def decision(mark_id: int | None = 2, class_name: str = "Red Mug") -> Decision:
    return Decision(mark_id, class_name, True, "test")


MARKS = [Mark(1, (10.0, 10.0), "box"), Mark(2, (60.0, 40.0), "mug")]


# ----------------------------------------------------------------------------- tiny models


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A random GroundingDINO (Swin + BERT, 2 decoder layers) and a random SAM, saved with
    their processors (small image sizes) the way ``save_pretrained`` / the hub lay them out."""
    import torch
    from transformers import (
        BertTokenizer,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoProcessor,
        SamConfig,
        SamModel,
        SamProcessor,
        SwinConfig,
    )
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import (
        GroundingDinoImageProcessorPil,
    )
    from transformers.models.sam.image_processing_pil_sam import SamImageProcessorPil

    torch.manual_seed(0)
    root = tmp_path_factory.mktemp("gdino_sam")
    tokenizer = BertTokenizer(vocab={w: i for i, w in enumerate(VOCAB)})  # vocab_file= is ignored
    swin = SwinConfig(window_size=7, embed_dim=8, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1],
                      image_size=64, out_features=["stage2", "stage3", "stage4"],
                      out_indices=[2, 3, 4])
    bert = dict(model_type="bert", vocab_size=len(VOCAB), hidden_size=8, num_hidden_layers=1,
                num_attention_heads=2, intermediate_size=8, max_position_embeddings=32)
    config = GroundingDinoConfig(
        d_model=32, encoder_layers=1, decoder_layers=2, encoder_attention_heads=2,
        decoder_attention_heads=2, encoder_ffn_dim=16, decoder_ffn_dim=16, num_queries=10,
        num_feature_levels=4, encoder_n_points=2, decoder_n_points=2, backbone_config=swin,
        text_config=bert, max_text_len=16)
    detector = root / "grounding-dino"
    GroundingDinoForObjectDetection(config).save_pretrained(detector)
    GroundingDinoProcessor(
        image_processor=GroundingDinoImageProcessorPil(size={"shortest_edge": 64,
                                                             "longest_edge": 96}),
        tokenizer=tokenizer).save_pretrained(detector)

    sam_config = SamConfig(
        vision_config=dict(hidden_size=16, output_channels=8, num_hidden_layers=2,
                           num_attention_heads=2, image_size=64, patch_size=8, window_size=4,
                           global_attn_indexes=[1], mlp_dim=16, num_pos_feats=4),
        prompt_encoder_config=dict(hidden_size=8, image_size=64, patch_size=8,
                                   mask_input_channels=4),
        mask_decoder_config=dict(hidden_size=8, mlp_dim=16, num_hidden_layers=2,
                                 num_attention_heads=2, iou_head_hidden_dim=8))
    sam = root / "sam"
    SamModel(sam_config).save_pretrained(sam)
    SamProcessor(image_processor=SamImageProcessorPil(
        size={"longest_edge": 64}, pad_size={"height": 64, "width": 64})).save_pretrained(sam)
    return detector, sam


@pytest.fixture(scope="module")
def loaded(tiny_weights: tuple[Path, Path]) -> GdinoSamSegmenter:
    """The tiny models loaded through ``from_options`` with thresholds 0 (every query is a
    box, so SAM always runs)."""
    detector, sam = tiny_weights
    seg = GdinoSamSegmenter.from_options(detector=str(detector), sam=str(sam),
                                         box_threshold=0.0, text_threshold=0.0)
    seg.warm_up()
    return seg


def test_tiny_models_load_from_their_folders_on_cpu_in_float32(
        loaded: GdinoSamSegmenter) -> None:
    import torch

    assert loaded.loaded and isinstance(loaded, Segmenter)
    models = loaded._models
    assert models is not None
    assert type(models.detector).__name__ == "GroundingDinoForObjectDetection"
    assert type(models.sam).__name__ == "SamModel"
    for model in (models.detector, models.sam):
        assert {p.dtype for p in model.parameters()} == {torch.float32}
        assert {p.device.type for p in model.parameters()} == {"cpu"}
    # without torchvision both processors run on PIL
    assert hasattr(models.detector_processor, "post_process_grounded_object_detection")
    assert hasattr(models.sam_processor, "post_process_masks")


def test_end_to_end_returns_a_mask_of_the_image_shape(loaded: GdinoSamSegmenter) -> None:
    mask = loaded.segment(observation(), decision(), MARKS)
    assert isinstance(mask, Mask) and mask.mark_id == 2
    assert mask.mask.shape == (H, W) and mask.mask.dtype == bool
    assert 0.0 <= mask.score <= 1.0
    trace = loaded.last
    assert trace is not None and trace.prompt == "red mug."
    n = len(trace.detections)
    assert n >= 1 and loaded.last_boxes.shape == (n, 4) and loaded.last_scores.shape == (n,)
    assert np.all(loaded.last_boxes[:, [0, 2]] <= W) and np.all(loaded.last_boxes >= 0)
    assert trace.mask_scores.shape == (n,) and len(trace.mask_areas) == n
    assert trace.choice is not None and trace.choice.rule in ("contains", "nearest")
    assert loaded.last_reason.startswith("'red mug.'")
    if mask.area:  # the chosen mask is SAM's mask of the chosen box
        assert mask.area == trace.mask_areas[trace.choice.index]


def test_end_to_end_with_the_papers_thresholds(tiny_weights: tuple[Path, Path]) -> None:
    detector, sam = tiny_weights
    seg = GdinoSamSegmenter(GdinoSamConfig(str(detector), str(sam)))
    assert (seg.config.box_threshold, seg.config.text_threshold) == (0.25, 0.2)
    assert not seg.loaded  # lazily, on the first call
    mask = seg.segment(observation(), decision(), MARKS)
    assert seg.loaded and mask.mask.shape == (H, W)
    assert np.all(seg.last_scores > 0.25)
    if mask.score == 0.0:
        assert not mask.mask.any() and seg.last_reason


def test_problems_of_usable_folders_is_empty_and_loads_nothing(
        tiny_weights: tuple[Path, Path]) -> None:
    detector, sam = tiny_weights
    seg = GdinoSamSegmenter(GdinoSamConfig(str(detector), str(sam)))
    assert seg.problems() == [] and not seg.loaded


def test_a_sam_folder_given_as_the_detector_is_refused_clearly(
        tiny_weights: tuple[Path, Path], tmp_path: Path) -> None:
    _, sam = tiny_weights
    seg = GdinoSamSegmenter(GdinoSamConfig(str(sam), str(sam)))
    with pytest.raises(BackendError, match="GroundingDINO") as err:
        seg.warm_up()  # the SAM folder lacks a tokenizer: caught before loading
    assert "tokenizer.json or vocab.txt" in str(err.value)


# ----------------------------------------------------------------------------- instance choice


def square(y0: int, x0: int, size: int = 10) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[y0:y0 + size, x0:x0 + size] = True
    return m


def injected(masks: list[np.ndarray], scores: list[float]) -> GdinoSamSegmenter:
    """A segmenter whose detector and SAM answer ``masks`` with ``scores`` (the boxes are
    the masks' bounding boxes); no model is loaded. ``calls`` records what it was asked."""
    seg = GdinoSamSegmenter(GdinoSamConfig("/nonexistent/gdino", "/nonexistent/sam"))
    boxes = [[np.nonzero(m)[1].min(), np.nonzero(m)[0].min(), np.nonzero(m)[1].max() + 1,
              np.nonzero(m)[0].max() + 1] if m.any() else [0, 0, 1, 1] for m in masks]
    calls: list[object] = []

    def detect(image: object, prompt: str) -> Detections:
        calls.append(prompt)
        return Detections(np.array(boxes, np.float32).reshape(-1, 4), np.array(scores),
                          tuple("red mug" for _ in scores))

    def masks_for(image: object, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calls.append(b.shape)
        return np.array(masks, bool).reshape(-1, H, W), np.full(len(masks), 0.9, np.float32)

    seg.detect = detect  # type: ignore[method-assign]
    seg.masks_for = masks_for  # type: ignore[method-assign]
    seg.calls = calls  # type: ignore[attr-defined]
    return seg


def test_the_first_mask_by_score_that_contains_the_point_wins() -> None:
    # mark 2 is at (u, v) = (60, 40): inside masks 1 and 2, not the best-scoring mask 0
    masks = [square(5, 5), square(35, 55), square(30, 50, 20)]
    seg = injected(masks, [0.9, 0.5, 0.7])
    mask = seg.segment(observation(), decision(2), MARKS)
    assert np.array_equal(mask.mask, masks[2]) and mask.score == pytest.approx(0.7)
    assert mask.mark_id == 2 and seg.last is not None and seg.last.choice is not None
    assert seg.last.choice.rule == "contains" and seg.last.choice.index == 2
    assert seg.calls == ["red mug.", (3, 4)]  # type: ignore[attr-defined]


def test_the_point_is_column_row_not_row_column() -> None:
    point = [Mark(3, (20.0, 40.0))]  # column 20, row 40
    right, swapped = square(35, 15), square(15, 35)  # holds (row 40, col 20) / (row 20, col 40)
    mask = injected([swapped, right], [0.9, 0.3]).segment(observation(), decision(3), point)
    assert np.array_equal(mask.mask, right)


def test_no_mask_contains_the_point_so_the_nearest_wins() -> None:
    far, near = square(0, 0), square(40, 66, 5)  # near: columns 66..70, 6 px right of u = 60
    seg = injected([far, near], [0.95, 0.3])
    mask = seg.segment(observation(), decision(2), MARKS)
    assert np.array_equal(mask.mask, near) and mask.score == pytest.approx(0.3)
    assert seg.last is not None and seg.last.choice is not None
    assert seg.last.choice.rule == "nearest"
    assert seg.last.choice.distance_px == pytest.approx(6.0)
    assert "nearest" in seg.last_reason


def test_an_id_that_is_not_a_drawn_mark_takes_the_best_score() -> None:
    masks = [square(35, 55), square(5, 5), square(20, 20)]
    for mark_id in (7, None):
        seg = injected(masks, [0.4, 0.8, 0.6])
        mask = seg.segment(observation(), decision(mark_id), MARKS)
        assert np.array_equal(mask.mask, masks[1]) and mask.score == pytest.approx(0.8)
        assert mask.mark_id == mark_id
        assert seg.last is not None and seg.last.choice is not None
        assert seg.last.choice.rule == "best_score"
        assert ("not among the drawn marks" if mark_id else "no mark id") in seg.last_reason


def test_no_box_gives_an_empty_mask_with_a_reason_and_sam_is_not_called() -> None:
    seg = injected([], [])
    mask = seg.segment(observation(), decision(2), MARKS)
    assert mask.mask.shape == (H, W) and not mask.mask.any()
    assert mask.score == 0.0 and mask.mark_id == 2
    assert "no box" in seg.last_reason and "'red mug.'" in seg.last_reason
    assert seg.calls == ["red mug."]  # type: ignore[attr-defined]
    assert seg.last_boxes.shape == (0, 4)


def test_only_empty_masks_give_an_empty_mask() -> None:
    seg = injected([np.zeros((H, W), bool)] * 2, [0.9, 0.8])
    mask = seg.segment(observation(), decision(2), MARKS)
    assert not mask.mask.any() and mask.score == 0.0
    assert "empty" in seg.last_reason


def test_empty_masks_never_win_and_ties_keep_the_more_confident() -> None:
    empty = np.zeros((H, W), bool)
    masks = np.array([empty, square(0, 0), square(0, 0)])
    choice = choose_instance(masks, np.array([0.99, 0.5, 0.6]), None)
    assert choice.index == 2 and choice.rule == "best_score"
    choice = choose_instance(masks, np.array([0.99, 0.6, 0.5]), (50.0, 50.0))
    assert choice.index == 1 and choice.rule == "nearest"


def test_no_class_name_uses_the_marks_label_else_explains() -> None:
    seg = injected([square(35, 55)], [0.5])
    seg.segment(observation(), decision(2, class_name=" "), MARKS)
    assert seg.calls[0] == "mug."  # type: ignore[attr-defined]
    seg = injected([square(35, 55)], [0.5])
    mask = seg.segment(observation(), decision(2, class_name=""), [Mark(2, (60.0, 40.0))])
    assert mask.score == 0.0 and "class" in seg.last_reason
    assert seg.calls == []  # type: ignore[attr-defined]


def test_text_prompt_is_lower_case_and_ends_with_one_period() -> None:
    assert text_prompt("Red  Mug") == "red mug."
    assert text_prompt("red mug.") == "red mug."
    assert text_prompt("  ") == ""


# ----------------------------------------------------------------------------- errors


def test_a_missing_folder_names_the_path_and_how_to_get_the_weights(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-gdino"
    seg = GdinoSamSegmenter(GdinoSamConfig(str(missing), str(tmp_path / "no-sam")))
    with pytest.raises(BackendError) as err:
        seg.warm_up()
    text = str(err.value)
    assert str(missing) in text and "does not exist" in text
    assert "huggingface-cli download IDEA-Research/grounding-dino-tiny" in text
    assert "facebook/sam-vit-base" in text
    problems = seg.problems()
    assert len(problems) == 2 and str(missing) in problems[0]


def test_a_folder_without_the_files_says_which(tmp_path: Path) -> None:
    (tmp_path / "config.json").write_text("{}")
    seg = GdinoSamSegmenter(GdinoSamConfig(str(tmp_path), str(tmp_path)))
    problems = seg.problems()
    assert "model.safetensors" in problems[0] and "preprocessor_config.json" in problems[0]
    assert str(tmp_path) in problems[0]
    with pytest.raises(BackendError, match="lacks"):
        seg.warm_up()


def test_a_model_id_that_is_not_cached_is_refused_without_network() -> None:
    seg = GdinoSamSegmenter(GdinoSamConfig("nobody-here/not-a-detector", "nobody-here/no-sam"))
    problems = seg.problems()
    assert len(problems) == 2 and "not in the local Hugging Face cache" in problems[0]
    with pytest.raises(BackendError, match="huggingface-cli download"):
        seg.warm_up()


def test_a_missing_transformers_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    monkeypatch.setitem(sys.modules, "transformers", None)  # import fails
    seg = GdinoSamSegmenter(GdinoSamConfig("/x/gdino", "/x/sam"))
    with pytest.raises(BackendError, match=r"pip install 'freegrasp\[models\]'"):
        seg.warm_up()
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "transformers" else real(name, *a))
    assert "pip install 'freegrasp[models]'" in seg.problems()[0]


def test_an_unknown_option_lists_the_valid_ones() -> None:
    with pytest.raises(BackendError) as err:
        GdinoSamSegmenter.from_options(detector="/x", box_treshold=0.3)
    text = str(err.value)
    assert "'box_treshold'" in text and "box_threshold" in text and "text_threshold" in text


def test_no_float16_on_the_cpu_but_bfloat16_is_fine() -> None:
    with pytest.raises(BackendError, match="float16 needs a GPU"):
        GdinoSamSegmenter.from_options(dtype="float16")
    with pytest.raises(BackendError, match="float16 needs a GPU"):
        GdinoSamConfig(dtype="float16", device="cpu")
    assert GdinoSamConfig(dtype="bfloat16").dtype == "bfloat16"
    assert GdinoSamConfig(dtype="float16", device="cuda").dtype == "float16"
    with pytest.raises(BackendError, match="one of"):
        GdinoSamConfig(dtype="float64")  # type: ignore[arg-type]


def test_thresholds_must_lie_in_zero_one() -> None:
    with pytest.raises(BackendError, match=r"box_threshold must be in \[0, 1\]"):
        GdinoSamConfig(box_threshold=1.5)
    assert GdinoSamConfig(text_threshold="0.3").text_threshold == 0.3  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- registry


def test_the_registry_builds_it_and_reports_bad_options_as_its_backend_error() -> None:
    from pipeline import backends

    assert "gdino-sam" in backends.REGISTRY["segmenter"]
    assert backends.BackendError is BackendError  # re-exported from pipeline.backend_errors
    seg = backends.make("segmenter", "gdino-sam", detector="/x/gdino", sam="/x/sam")
    assert isinstance(seg, GdinoSamSegmenter) and not seg.loaded
    with pytest.raises(backends.BackendError, match="valid: detector"):
        backends.make("segmenter", "gdino-sam", nonsense=1)
