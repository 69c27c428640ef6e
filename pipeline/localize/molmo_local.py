"""``molmo`` localizer: Molmo2 run in this process with transformers
(``Molmo2ForConditionalGeneration``, native in transformers 5, no remote code), from a
local folder or a model id already in the Hugging Face cache. Nothing downloads unless
``allow_download``.

It is :class:`~pipeline.localize.molmo_api.MolmoApiLocalizer` with the HTTP client
replaced by :class:`LocalMolmoChat`, which answers the same ``chat(prompt, image)`` call
by generating with the model: the same pointing prompt, the same point parser, the same
marks (``alt`` texts kept as hypotheses), and the same :class:`~pipeline.vlm.ModelCall`
records, so ``--record-calls`` / ``--replay`` work as for a server.

Molmo2's image processor and its processor's video half need torchvision, which cannot be
installed beside the CPU torch here; :mod:`pipeline.localize.molmo2_processor` gives both
back in plain torch. The paper's Molmo-7B-D-0924 (v1) needs the hub's remote code: serve it
with vLLM and use ``molmo-api``.

Dtypes: ``auto`` is float32 on the CPU and bfloat16 on a GPU; float16 is refused on the
CPU (half-precision matmuls there are slow or missing). ``obs.truth`` is never read.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from pipeline.backend_errors import BackendError
from pipeline.localize.molmo_api import MOLMO_TEMPERATURE, MolmoApiConfig, MolmoApiLocalizer
from pipeline.segment.hf_weights import MODEL_NEEDS, WeightsSpec, is_folder_source, source_problems
from pipeline.vlm import ModelCall, ModelCallError, VlmSettings
from pipeline.vlm.client import ResponseSchema, make_request
from pipeline.vlm.record import Turn
from pipeline.vlm.settings import NO_KEY
from scenes.files import read_json_object

MOLMO2_MODEL = "allenai/Molmo2-4B"
"""The default checkpoint (``allenai/Molmo2-8B`` is the larger one)."""
MODELS_EXTRA = "pip install 'freegrasp[models]'"
MOLMO2_WEIGHTS = WeightsSpec("Molmo2", MOLMO2_MODEL, MODEL_NEEDS + (("tokenizer.json",),))
LOCAL_URL = "http://localhost/transformers"
"""What the records of local calls give as the server (calls never leave the process)."""
PROCESSOR_OPTIONS = ("image_use_col_tokens", "use_single_crop_col_tokens",
                     "use_single_crop_start_token", "video_use_col_tokens",
                     "use_frame_special_tokens")
"""``Molmo2Processor`` settings read from a checkpoint's ``processor_config.json``."""
FALLBACK_TEMPLATE = ("{% for m in messages %}{% if m['role'] == 'system' %}{{ m['content'] }} "
                     "{% else %}{{ m['role'] | capitalize }}: {% for c in m['content'] %}"
                     "{% if c['type'] == 'image' %}<|image|>{% else %}{{ c['text'] }}"
                     "{% endif %}{% endfor %} {% endif %}{% endfor %}"
                     "{% if add_generation_prompt %}Assistant:{% endif %}")
"""Used only when a checkpoint ships no chat template: Molmo's ``User: ... Assistant:``."""

Dtype = Literal["auto", "float32", "bfloat16", "float16"]


@dataclass(frozen=True)
class MolmoLocalConfig:
    """``model``: a folder with the checkpoint (``save_pretrained`` or ``huggingface-cli
    download --local-dir``), or a hub id in the local cache; ``device`` ("cpu", "cuda",
    "cuda:1"); ``dtype`` (``auto``: float32 on CPU, bfloat16 on GPU); sampling
    ``temperature`` (0: greedy; the paper samples Molmo at 0.2) with ``seed``;
    ``max_new_tokens`` of the answer; ``allow_download`` lets a hub id download."""

    model: str = MOLMO2_MODEL
    device: str = "cpu"
    dtype: Dtype = "auto"
    temperature: float = MOLMO_TEMPERATURE
    seed: int = 0
    max_new_tokens: int = 1024
    allow_download: bool = False

    def __post_init__(self) -> None:
        for name in ("model", "device"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise BackendError(f"molmo option {name} must be a non-empty string, got "
                                   f"{getattr(self, name)!r}")
        if self.dtype not in get_args(Dtype):
            raise BackendError(f"molmo dtype {self.dtype!r} is not one of "
                               f"{', '.join(get_args(Dtype))}")
        if self.dtype == "float16" and not self.device.startswith("cuda"):
            raise BackendError(f"molmo: float16 needs a GPU (device is {self.device!r}); use "
                               "dtype float32 or bfloat16 on the CPU")
        if not isinstance(self.temperature, (int, float)) or not 0 <= self.temperature <= 2:
            raise BackendError(f"molmo temperature must be in [0, 2], got {self.temperature!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise BackendError(f"molmo seed must be an integer >= 0, got {self.seed!r}")
        if not isinstance(self.max_new_tokens, int) or self.max_new_tokens < 1:
            raise BackendError(f"molmo max_new_tokens must be an integer >= 1, got "
                               f"{self.max_new_tokens!r}")
        if not isinstance(self.allow_download, bool):
            raise BackendError(f"molmo allow_download must be true or false, got "
                               f"{self.allow_download!r}")

    @property
    def torch_dtype(self) -> str:
        if self.dtype != "auto":
            return self.dtype
        return "bfloat16" if self.device.startswith("cuda") else "float32"


@dataclass
class _Loaded:
    torch: Any
    model: Any
    processor: Any


class LocalMolmoChat:
    """A :class:`~pipeline.vlm.ChatModel` answered by Molmo2 in this process: one user
    turn with one image, no system prompt unless given, no response schema."""

    def __init__(self, config: MolmoLocalConfig) -> None:
        self.config = config
        self.settings = VlmSettings(base_url=LOCAL_URL, model=config.model, api_key=NO_KEY,
                                    temperature=float(config.temperature), seed=config.seed,
                                    max_tokens=config.max_new_tokens)
        self.load_s: float | None = None
        self._loaded: _Loaded | None = None
        self._lock = threading.Lock()

    @property
    def loaded(self) -> bool:
        return self._loaded is not None

    def problems(self) -> list[str]:
        """What keeps the model from loading, each with what to do ([] = it can be tried);
        never loads it."""
        import importlib.util

        missing = [m for m in ("torch", "transformers") if importlib.util.find_spec(m) is None]
        if missing:
            return [f"the {' and '.join(missing)} package(s) are missing: {MODELS_EXTRA}"]
        if importlib.util.find_spec("transformers.models.molmo2") is None:
            return [f"this transformers has no Molmo2 (needs >= 5.27): {MODELS_EXTRA}"]
        out = source_problems(self.config.model, MOLMO2_WEIGHTS, self.config.allow_download)
        if self.config.device.startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                out.append(f"device {self.config.device!r} asked for, but torch sees no CUDA "
                           "GPU: use device cpu")
        return out

    def load(self) -> _Loaded:
        with self._lock:
            if self._loaded is None:
                t0 = time.perf_counter()
                self._loaded = self._load()
                self.load_s = time.perf_counter() - t0
            return self._loaded

    def _load(self) -> _Loaded:
        problems = self.problems()
        if problems:
            raise BackendError("molmo cannot load: " + "; ".join(problems))
        import torch
        from transformers import AutoTokenizer
        from transformers.models.molmo2.modeling_molmo2 import Molmo2ForConditionalGeneration

        from pipeline.localize.molmo2_processor import image_processor_class, processor_class

        folder = _checkpoint_folder(self.config.model, self.config.allow_download)
        try:
            tokenizer = AutoTokenizer.from_pretrained(folder, local_files_only=True)
            images = image_processor_class().from_pretrained(folder, local_files_only=True)
            settings = _processor_settings(folder)
            processor = processor_class()(
                image_processor=images, video_processor=None, tokenizer=tokenizer,
                chat_template=_chat_template(folder, tokenizer), **settings)
            model = Molmo2ForConditionalGeneration.from_pretrained(
                folder, local_files_only=True, dtype=getattr(torch, self.config.torch_dtype))
        except (OSError, ValueError, KeyError, TypeError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise BackendError(f"cannot load Molmo2 from {folder}: {first}. Is it a Molmo2 "
                               f"checkpoint? {MOLMO2_WEIGHTS.download_hint(folder)}") from err
        return _Loaded(torch, model.to(self.config.device).eval(), processor)

    def chat(self, user: str, image: np.ndarray | None = None, *, system: str | None = None,
             followups: Sequence[Turn] = (), schema: ResponseSchema | None = None) -> ModelCall:
        request, _ = make_request(self.settings, user, image, system=system,
                                  followups=followups, schema=schema)
        request = replace(request, base_url=f"transformers:{self.config.device}")
        if image is None or followups or schema is not None:
            raise ModelCallError("the local molmo model answers one user turn with one image "
                                 "and no response schema", "bad_input")
        m = self.load()
        torch = m.torch
        from PIL import Image

        content: list[dict[str, str]] = [{"type": "image"}, {"type": "text", "text": user}]
        messages: list[dict[str, Any]] = [{"role": "user", "content": content}]
        if system:
            messages.insert(0, {"role": "system", "content": system})
        t0 = time.perf_counter()
        try:
            text = m.processor.apply_chat_template(messages, add_generation_prompt=True,
                                                   tokenize=False)
            inputs = m.processor(images=[Image.fromarray(np.ascontiguousarray(image))],
                                 text=text, return_tensors="pt")
            inputs = {k: (v.to(self.config.device, dtype=m.model.dtype) if v.is_floating_point()
                          else v.to(self.config.device)) for k, v in inputs.items()}
            sample = self.config.temperature > 0
            # a checkpoint's generation_config names its end token; else the tokenizer's
            eos = m.model.generation_config.eos_token_id or m.processor.tokenizer.eos_token_id
            torch.manual_seed(self.config.seed)
            with torch.inference_mode():
                out = m.model.generate(
                    **inputs, max_new_tokens=self.config.max_new_tokens, do_sample=sample,
                    temperature=float(self.config.temperature) if sample else None,
                    top_p=None, top_k=None, eos_token_id=eos,
                    pad_token_id=m.processor.tokenizer.pad_token_id or eos)
        except (RuntimeError, ValueError, IndexError) as err:
            call = ModelCall(request, latency_s=time.perf_counter() - t0, error=str(err),
                             error_kind="other")
            raise ModelCallError(f"molmo generation failed: {err}", "other", call) from err
        n_in = int(inputs["input_ids"].shape[1])
        new = out[0, n_in:]
        answer = m.processor.tokenizer.decode(new, skip_special_tokens=True)
        return ModelCall(request, answer,
                         finish_reason="stop" if len(new) < self.config.max_new_tokens
                         else "length",
                         prompt_tokens=n_in, completion_tokens=int(len(new)),
                         latency_s=time.perf_counter() - t0,
                         served_model=str(Path(self.config.model).name))


class MolmoLocalizer(MolmoApiLocalizer):
    """Marks from Molmo2 in this process (see the module docstring)."""

    name = "molmo"

    def __init__(self, config: MolmoLocalConfig | None = None,
                 points: MolmoApiConfig | None = None) -> None:
        self.local = LocalMolmoChat(config or MolmoLocalConfig())
        super().__init__(config=points, client=self.local)

    @classmethod
    def from_options(cls, **options: object) -> MolmoLocalizer:
        """The registry's factory: :class:`MolmoLocalConfig` fields (``model``, ``device``,
        ``dtype``, ``temperature``, ``seed``, ``max_new_tokens``, ``allow_download``) and
        the pointing options (``prompt``, ``system``, ``merge_px``, ``max_marks``) by
        keyword; an unknown one lists the valid ones."""
        local = [f.name for f in fields(MolmoLocalConfig)]
        pointing = [f.name for f in fields(MolmoApiConfig) if f.name != "generic_labels"]
        unknown = sorted(k for k in options if k not in local and k not in pointing)
        if unknown:
            raise BackendError(f"unknown option(s) {', '.join(map(repr, unknown))} for the "
                               f"molmo localizer; valid: {', '.join(local + pointing)}")
        return cls(MolmoLocalConfig(**{k: v for k, v in options.items() if k in local}),
                   MolmoApiConfig(**{k: v for k, v in options.items() if k in pointing}))

    def problems(self) -> list[str]:
        return self.local.problems()

    def warm_up(self) -> None:
        """Load the model now (else the first :meth:`locate` does)."""
        self.local.load()


def _checkpoint_folder(source: str, allow_download: bool) -> str:
    """The folder of ``source``: itself, or the cached (or, with ``allow_download``,
    downloaded) snapshot of a hub id."""
    if is_folder_source(source):
        return str(Path(source).expanduser())
    from huggingface_hub import snapshot_download

    try:
        return snapshot_download(source, local_files_only=not allow_download)
    except Exception as err:  # huggingface_hub raises several unrelated types here
        raise BackendError(f"Molmo2 model {source!r} is not available here ({err}): "
                           f"{MOLMO2_WEIGHTS.download_hint()}") from err


def _read_json(path: Path) -> dict[str, Any]:
    return read_json_object(path, "download the checkpoint again", BackendError)


def _processor_settings(folder: str) -> dict[str, Any]:
    path = Path(folder) / "processor_config.json"
    data = _read_json(path) if path.exists() else {}
    return {k: data[k] for k in PROCESSOR_OPTIONS if k in data}


def _chat_template(folder: str, tokenizer: Any) -> str:
    """The checkpoint's chat template: ``chat_template.jinja``, ``chat_template.json``,
    ``processor_config.json``, the tokenizer's, else :data:`FALLBACK_TEMPLATE`."""
    root = Path(folder)
    if (root / "chat_template.jinja").exists():
        return (root / "chat_template.jinja").read_text(encoding="utf-8")
    for name in ("chat_template.json", "processor_config.json"):
        if (root / name).exists():
            template = _read_json(root / name).get("chat_template")
            if isinstance(template, str) and template:
                return template
    template = getattr(tokenizer, "chat_template", None)
    return template if isinstance(template, str) and template else FALLBACK_TEMPLATE
