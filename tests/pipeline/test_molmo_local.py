"""The ``molmo`` localizer: Molmo2 in this process, without torchvision.

- The torch-only image processor against transformers' own torchvision one: pixel values
  bit for bit (SHA-256), pooling indices and grids, on stored reference outputs
  (``tests/data/molmo2_image_reference.json``, made by ``make_molmo2_reference.py`` in a
  venv where torchvision works), for the tiny test size and for the released defaults on
  a 640 x 480 image.
- A tiny Molmo2 (random config, byte-level BPE tokenizer trained here with the image
  tokens), taught in a few dozen steps to answer one pointing answer, saved like a hub
  checkpoint and loaded through the localizer's own loading code: its answer becomes
  marks at the pixels it names, the call is recorded (tokens, latency) and replays
  without the model.
- Errors: a missing folder, float16 on the CPU, an unknown option, a folder that is not a
  checkpoint; ``freegrasp doctor``'s line. No network: nothing downloads.
"""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # before huggingface_hub reads it

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.backend_errors import BackendError
from pipeline.backends import make
from pipeline.localize.molmo_local import MolmoLocalConfig, MolmoLocalizer
from pipeline.stages import Localizer
from pipeline.vlm.replay import CALLS_FILE, attach_call_store
from scenes.camera import Camera, Intrinsics
from scenes.views import Observation

DATA = Path(__file__).resolve().parents[1] / "data"
sys.path.insert(0, str(DATA))
from make_molmo2_reference import reference_image  # noqa: E402

W, H = 160, 120
PROMPT = "Point out all objects in the red bin."
ANSWER = ('<points coords="1 1 250 500 2 750 250" alt="mug">mug</points>')
"""Molmo2's format: image 1, point 1 at (0.25, 0.50), point 2 at (0.75, 0.25) of the image."""
SPECIAL = ["<|endoftext|>", "<|image|>", "<|video|>", "<im_patch>", "<im_col>", "<im_start>",
           "<low_res_im_start>", "<frame_start>", "<im_end>", "<frame_end>", "<im_low>"]
TEMPLATE = ("{% for m in messages %}User: {% for c in m['content'] %}{% if c['type'] == 'image' %}"
            "<|image|>{% else %}{{ c['text'] }}{% endif %}{% endfor %}{% endfor %}"
            "{% if add_generation_prompt %} Assistant:{% endif %}")


def observation() -> Observation:
    rgb = reference_image(7, H, W)
    cam = Camera.looking_down(Intrinsics(W, H, 120.0, 120.0, W / 2, H / 2), np.zeros(3), 0.5)
    return Observation(rgb, np.full((H, W), 0.5, np.float32), cam)


# ----------------------------------------------------------------------------- the processor


@pytest.mark.parametrize("case", json.loads(
    (DATA / "molmo2_image_reference.json").read_text())["cases"],
    ids=lambda c: f"{c['height']}x{c['width']}-{'small' if c['kwargs'] else 'default'}")
def test_torch_image_processor_matches_transformers_torchvision_processor(case: dict) -> None:
    from PIL import Image

    from pipeline.localize.molmo2_processor import image_processor_class

    processor = image_processor_class()(**case["kwargs"])
    image = Image.fromarray(reference_image(case["seed"], case["height"], case["width"]))
    # the reference was made with torch on 2 threads: on 1, torch's uint8 resize rounds
    # 7-16 pixels of each case one level differently, which the digest below would catch
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        out = processor(images=[image], return_tensors="pt")
    finally:
        torch.set_num_threads(threads)
    pixels = out["pixel_values"].float().contiguous().numpy()
    assert list(pixels.shape) == case["pixel_values_shape"]
    np.testing.assert_array_equal(pixels.reshape(-1)[:64], np.float32(case["pixel_values_head"]))
    assert hashlib.sha256(pixels.tobytes()).hexdigest() == case["pixel_values_sha256"]
    assert out["image_token_pooling"].tolist() == case["image_token_pooling"]
    assert out["image_grids"].tolist() == case["image_grids"]
    assert out["image_num_crops"].tolist() == case["image_num_crops"]


def test_processor_refuses_a_non_square_crop() -> None:
    from PIL import Image

    from pipeline.localize.molmo2_processor import image_processor_class

    processor = image_processor_class()(size={"height": 56, "width": 42})
    with pytest.raises(ValueError, match="square"):
        processor(images=[Image.fromarray(reference_image(0, 40, 40))])


# ----------------------------------------------------------------------------- a tiny Molmo2


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny Molmo2 taught to give :data:`ANSWER` to :data:`PROMPT`, saved as a hub
    checkpoint (config, safetensors, tokenizer, preprocessor and processor configs, chat
    template)."""
    import torch
    from PIL import Image
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast
    from transformers.models.molmo2.configuration_molmo2 import Molmo2Config
    from transformers.models.molmo2.modeling_molmo2 import Molmo2ForConditionalGeneration

    from pipeline.localize.molmo2_processor import image_processor_class, processor_class

    bpe = Tokenizer(models.BPE())
    bpe.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    bpe.decoder = decoders.ByteLevel()
    bpe.train_from_iterator([ANSWER, PROMPT, "User: Assistant:"] * 10, trainers.BpeTrainer(
        vocab_size=400, special_tokens=SPECIAL,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet()))
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=bpe, bos_token="<|endoftext|>",
                                        eos_token="<|endoftext|>", pad_token="<|endoftext|>")
    ids = {s: tokenizer.convert_tokens_to_ids(s) for s in SPECIAL}
    config = Molmo2Config(
        vision_config=dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                           num_attention_heads=2, num_key_value_heads=2, head_dim=16,
                           image_size=[56, 56], patch_size=14),
        adapter_config=dict(vision_feature_layer=[-1], hidden_size=32, num_attention_heads=2,
                            num_key_value_heads=2, head_dim=16, intermediate_size=64,
                            text_hidden_size=32),
        text_config=dict(hidden_size=32, num_attention_heads=2, num_key_value_heads=1,
                         head_dim=16, vocab_size=len(tokenizer), additional_vocab_size=0,
                         num_hidden_layers=2, intermediate_size=64,
                         max_position_embeddings=2048),
        image_start_token_id=ids["<im_start>"],
        low_res_image_start_token_id=ids["<low_res_im_start>"],
        image_end_token_id=ids["<im_end>"], image_patch_id=ids["<im_patch>"],
        frame_start_token_id=ids["<frame_start>"], frame_end_token_id=ids["<frame_end>"])
    torch.manual_seed(0)
    model = Molmo2ForConditionalGeneration(config)
    images = image_processor_class()(size={"height": 56, "width": 56}, overlap_margins=[1, 1],
                                     max_crops=4)
    processor = processor_class()(image_processor=images, video_processor=None,
                                  tokenizer=tokenizer, chat_template=TEMPLATE)
    prompt = processor.apply_chat_template(
        [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": PROMPT}]}],
        add_generation_prompt=True, tokenize=False)
    inputs = processor(images=[Image.fromarray(observation().rgb)], text=prompt,
                       return_tensors="pt")
    answer = tokenizer(ANSWER + "<|endoftext|>", add_special_tokens=False,
                       return_tensors="pt")["input_ids"]
    n = inputs["input_ids"].shape[1]
    batch = dict(inputs)
    batch["input_ids"] = torch.cat([inputs["input_ids"], answer], 1)
    batch["attention_mask"] = torch.ones_like(batch["input_ids"])
    batch["mm_token_type_ids"] = torch.cat(
        [inputs["mm_token_type_ids"], torch.zeros_like(answer)], 1)
    labels = batch["input_ids"].clone()
    labels[:, :n] = -100
    optim = torch.optim.AdamW(model.parameters(), lr=1e-2)
    model.train()
    for _ in range(150):
        loss = model(**batch, labels=labels).loss
        optim.zero_grad()
        loss.backward()
        optim.step()
        if loss.item() < 0.01:
            break
    assert loss.item() < 0.05, f"the tiny model did not learn its answer (loss {loss.item()})"
    folder = tmp_path_factory.mktemp("molmo2-tiny")
    model.eval().save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    images.save_pretrained(folder)
    (folder / "chat_template.jinja").write_text(TEMPLATE)
    (folder / "processor_config.json").write_text(json.dumps(
        {"processor_class": "Molmo2Processor", "image_use_col_tokens": True,
         "use_single_crop_start_token": True}))
    return folder


def test_loads_a_checkpoint_folder_and_answers_with_marks(checkpoint: Path) -> None:
    loc = make("localizer", "molmo", model=str(checkpoint), temperature=0.0, max_new_tokens=64)
    assert isinstance(loc, Localizer) and loc.name == "molmo" and loc.problems() == []
    marks = loc.locate(observation())
    assert [(m.id, m.label) for m in marks] == [(1, "mug"), (2, "mug")]
    np.testing.assert_allclose([m.uv for m in marks], [(0.25 * W, 0.5 * H), (0.75 * W, 0.25 * H)])
    call = loc.last_call
    assert call is not None and call.ok and call.answer.strip() == ANSWER
    assert call.finish_reason == "stop" and call.prompt_tokens > 0
    assert 0 < call.completion_tokens < 64 and call.latency_s > 0
    assert call.request.base_url == "transformers:cpu" and call.request.user == PROMPT
    assert call.request.image_size == (W, H) and call.request.temperature == 0.0


def test_recorded_calls_replay_without_the_model(checkpoint: Path, tmp_path: Path) -> None:
    recorded = MolmoLocalizer(MolmoLocalConfig(model=str(checkpoint), temperature=0.0))
    assert attach_call_store([recorded], tmp_path, replay=False) == 1
    first = recorded.locate(observation())
    assert (tmp_path / CALLS_FILE).exists()
    replayed = MolmoLocalizer(MolmoLocalConfig(model=str(checkpoint), temperature=0.0))
    attach_call_store([replayed], tmp_path, replay=True)
    assert replayed.locate(observation()) == first
    assert not replayed.local.loaded  # answered from the file, the model never loaded


def test_sampling_is_repeatable_from_the_seed(checkpoint: Path) -> None:
    a = MolmoLocalizer(MolmoLocalConfig(model=str(checkpoint), temperature=1.5, seed=3,
                                        max_new_tokens=24))
    b = MolmoLocalizer(MolmoLocalConfig(model=str(checkpoint), temperature=1.5, seed=3,
                                        max_new_tokens=24))
    a.locate(observation())
    b.locate(observation())
    assert a.last_call.answer == b.last_call.answer  # type: ignore[union-attr]


# ----------------------------------------------------------------------------- bad input


def test_a_missing_folder_says_where_and_how_to_download(tmp_path: Path) -> None:
    loc = MolmoLocalizer(MolmoLocalConfig(model=str(tmp_path / "Molmo2-4B")))
    (problem,) = loc.problems()
    assert str(tmp_path / "Molmo2-4B") in problem and "huggingface-cli download" in problem
    with pytest.raises(BackendError, match="does not exist"):
        loc.locate(observation())


def test_a_folder_that_is_not_a_checkpoint(tmp_path: Path) -> None:
    (tmp_path / "config.json").write_text("{}")
    (tmp_path / "model.safetensors").write_bytes(b"")
    loc = MolmoLocalizer(MolmoLocalConfig(model=str(tmp_path)))
    assert any("lacks" in p and "preprocessor_config.json" in p for p in loc.problems())


def test_a_hub_id_not_in_the_cache_is_not_downloaded(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path))
    (problem,) = MolmoLocalizer().problems()
    assert "allenai/Molmo2-4B" in problem and "not in the local Hugging Face cache" in problem


def test_float16_on_the_cpu_and_unknown_options_are_refused() -> None:
    with pytest.raises(BackendError, match="float16 needs a GPU"):
        MolmoLocalConfig(dtype="float16")
    with pytest.raises(BackendError, match="valid: model, device, dtype"):
        make("localizer", "molmo", modle="x")
    assert MolmoLocalConfig().torch_dtype == "float32"
    assert MolmoLocalConfig(device="cuda").torch_dtype == "bfloat16"


def test_doctor_lists_molmo_with_what_it_needs(monkeypatch, tmp_path: Path) -> None:
    from pipeline.tools.doctor import diagnose

    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path))
    (status,) = [s for s in diagnose() if (s.stage, s.name) == ("localizer", "molmo")]
    assert not status.usable and "huggingface-cli download allenai/Molmo2-4B" in status.problems[0]
    assert "no torchvision needed" in status.note
