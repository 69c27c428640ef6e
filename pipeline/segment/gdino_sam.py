"""``gdino-sam`` segmenter: the paper's LangSAM (GroundingDINO boxes from the class name,
SAM masks from the boxes), composed from transformers directly.

One call (:meth:`GdinoSamSegmenter.segment`):

1. the decision's class name becomes GroundingDINO's prompt, lower case and ending with
   "." (``"Red Mug"`` -> ``"red mug."``; :func:`text_prompt`);
2. GroundingDINO finds boxes (xyxy [px] in the image) above the box threshold (0.25) with
   a phrase above the text threshold (0.2), as the released code calls LangSAM;
3. SAM turns every box into one mask (``multimask_output=False``) at the image's size;
4. the mark's point picks the instance (:func:`pipeline.segment.instance.choose_instance`:
   the first mask by score that contains it, else the nearest; the best-scoring mask when
   the decided id is not a drawn mark).

No box (or only empty masks) gives an empty :class:`~pipeline.records.Mask` with score 0
and the reason in :attr:`GdinoSamSegmenter.last_reason`, never an exception. The mask's
score is the detector's confidence in the chosen box. ``obs.truth`` is never read.

The models load on first use or in :meth:`~GdinoSamSegmenter.warm_up`, from a folder (with
``local_files_only``) or a model id already in the Hugging Face cache; nothing downloads
unless ``allow_download``. The GroundingDINO and SAM image processors run on PIL when
torchvision is absent (transformers falls back by itself; checked with transformers 5.27).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np

from pipeline.backend_errors import BackendError
from pipeline.records import Decision, Mark, Mask
from pipeline.segment.hf_weights import (
    MODEL_NEEDS,
    TOKENIZER_FILES,
    WeightsSpec,
    is_folder_source,
    source_problems,
)
from pipeline.segment.instance import InstanceChoice, choose_instance
from scenes.views import Observation

if TYPE_CHECKING:
    from PIL.Image import Image

DETECTOR_MODEL = "IDEA-Research/grounding-dino-tiny"
SAM_MODEL = "facebook/sam-vit-base"
PAPER_DETECTOR_MODEL = "IDEA-Research/grounding-dino-base"
"""Closest hub checkpoint to the released code's GroundingDINO (SwinB, ``groundingdino_swinb
_cogcoor``); with SAM ``facebook/sam-vit-huge`` (the code's ``vit_h``) it is the paper's setup."""
PAPER_SAM_MODEL = "facebook/sam-vit-huge"
BOX_THRESHOLD = 0.25
TEXT_THRESHOLD = 0.2
MODELS_EXTRA = "pip install 'freegrasp[models]'"

Dtype = Literal["float32", "bfloat16", "float16"]

DETECTOR_WEIGHTS = WeightsSpec(
    "GroundingDINO detector", DETECTOR_MODEL,
    MODEL_NEEDS + (TOKENIZER_FILES,))
SAM_WEIGHTS = WeightsSpec("SAM", SAM_MODEL)


def text_prompt(class_name: str) -> str:
    """GroundingDINO's caption for a class name: lower case, single spaces, ending with "."
    (as GroundingDINO's own preprocessing makes it); "" stays "" (nothing to ask for)."""
    words = " ".join(class_name.lower().split()).rstrip(" .")
    return f"{words}." if words else ""


@dataclass(frozen=True)
class GdinoSamConfig:
    """``detector`` / ``sam``: a folder holding the transformers weights and processor
    files, or a hub model id found in the local cache; ``device`` ("cpu", "cuda",
    "cuda:1", ...); ``dtype`` of the weights (float32 by default; bfloat16 works on CPU,
    float16 only on a GPU); ``box_threshold`` / ``text_threshold`` in [0, 1], GroundingDINO's
    box and phrase confidences (the released code's 0.25 and 0.2); ``allow_download`` lets
    a model id download when it is not cached (off: nothing touches the network)."""

    detector: str = DETECTOR_MODEL
    sam: str = SAM_MODEL
    device: str = "cpu"
    dtype: Dtype = "float32"
    box_threshold: float = BOX_THRESHOLD
    text_threshold: float = TEXT_THRESHOLD
    allow_download: bool = False

    def __post_init__(self) -> None:
        for name in ("detector", "sam", "device"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise BackendError(f"gdino-sam option {name} must be a non-empty string, got "
                                   f"{getattr(self, name)!r}")
        if self.dtype not in get_args(Dtype):
            raise BackendError(f"gdino-sam dtype {self.dtype!r} is not one of "
                               f"{', '.join(get_args(Dtype))}")
        if self.dtype == "float16" and not self.device.startswith("cuda"):
            raise BackendError(f"gdino-sam: float16 needs a GPU (device is {self.device!r}); "
                               "use dtype float32 or bfloat16 on the CPU")
        for name in ("box_threshold", "text_threshold"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise BackendError(f"gdino-sam {name} must be a number in [0, 1], got "
                                   f"{value!r}") from None
            if not 0.0 <= value <= 1.0:
                raise BackendError(f"gdino-sam {name} must be in [0, 1], got {value}")
            object.__setattr__(self, name, value)
        if not isinstance(self.allow_download, bool):
            raise BackendError(f"gdino-sam allow_download must be true or false, got "
                               f"{self.allow_download!r}")


@dataclass(frozen=True)
class Detections:
    """GroundingDINO's boxes for one prompt: ``boxes`` (N, 4) float32 xyxy [px] (column,
    row of the top-left and bottom-right corners, clipped to the image), ``scores`` (N,)
    in [0, 1], ``labels`` the phrase of each box."""

    boxes: np.ndarray
    scores: np.ndarray
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        boxes = np.asarray(self.boxes, dtype=np.float32).reshape(-1, 4)
        scores = np.asarray(self.scores, dtype=np.float32).reshape(-1)
        if boxes.shape[0] != scores.shape[0]:
            raise ValueError(f"{boxes.shape[0]} boxes but {scores.shape[0]} scores")
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "scores", scores)
        labels = tuple(self.labels) or ("",) * len(scores)
        object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    @classmethod
    def empty(cls) -> Detections:
        return cls(np.zeros((0, 4), np.float32), np.zeros(0, np.float32))


@dataclass(frozen=True)
class GdinoSamTrace:
    """What the latest call did, for the console and the step record: ``prompt`` sent,
    ``detections``, ``mask_scores`` SAM's predicted IoU per box (N,), ``mask_areas`` [px]
    per box, ``choice`` of instance (None when SAM did not run), ``reason`` one line,
    ``detect_s`` / ``sam_s`` [s] (the first call's ``detect_s`` includes loading the
    models: :attr:`GdinoSamSegmenter.load_s`)."""

    prompt: str
    detections: Detections
    mask_scores: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    mask_areas: tuple[int, ...] = ()
    choice: InstanceChoice | None = None
    reason: str = ""
    detect_s: float = 0.0
    sam_s: float = 0.0


@dataclass
class _Models:
    torch: Any
    detector: Any
    detector_processor: Any
    sam: Any
    sam_processor: Any


class GdinoSamSegmenter:
    """The paper's LangSAM on transformers (see the module docstring). ``last`` is the
    trace of the latest call; ``last_boxes``, ``last_scores``, ``last_reason`` read it;
    ``load_s`` [s] how long loading took (None until loaded)."""

    name = "gdino-sam"

    def __init__(self, config: GdinoSamConfig | None = None) -> None:
        self.config = config or GdinoSamConfig()
        self.last: GdinoSamTrace | None = None
        self.load_s: float | None = None
        self._models: _Models | None = None
        self._lock = threading.Lock()

    @classmethod
    def from_options(cls, **options: object) -> GdinoSamSegmenter:
        """The registry's factory: :class:`GdinoSamConfig` fields by keyword (``detector``,
        ``sam``, ``device``, ``dtype``, ``box_threshold``, ``text_threshold``,
        ``allow_download``); an unknown one lists the valid ones."""
        valid = [f.name for f in fields(GdinoSamConfig)]
        unknown = sorted(k for k in options if k not in valid)
        if unknown:
            raise BackendError(f"unknown option(s) {', '.join(map(repr, unknown))} for the "
                               f"gdino-sam segmenter; valid: {', '.join(valid)}")
        return cls(GdinoSamConfig(**options))  # type: ignore[arg-type]

    # ------------------------------------------------------------------ state, for the console

    @property
    def loaded(self) -> bool:
        return self._models is not None

    @property
    def last_boxes(self) -> np.ndarray:
        """(N, 4) xyxy [px] of the latest call's boxes, in the detector's order."""
        return self.last.detections.boxes if self.last else np.zeros((0, 4), np.float32)

    @property
    def last_scores(self) -> np.ndarray:
        """(N,) GroundingDINO's confidence in each of :attr:`last_boxes`."""
        return self.last.detections.scores if self.last else np.zeros(0, np.float32)

    @property
    def last_reason(self) -> str:
        return self.last.reason if self.last else ""

    # ------------------------------------------------------------------ diagnosis and loading

    def problems(self) -> list[str]:
        """What keeps this backend from loading, each with what to do ([] = usable), for
        ``freegrasp doctor``: the packages, the weights folders or cached ids, a GPU when
        one is asked for. Never loads a model."""
        import importlib.util

        missing = [m for m in ("torch", "transformers") if importlib.util.find_spec(m) is None]
        if missing:
            return [f"the {' and '.join(missing)} package(s) are missing: {MODELS_EXTRA}"]
        out = (source_problems(self.config.detector, DETECTOR_WEIGHTS, self.config.allow_download)
               + source_problems(self.config.sam, SAM_WEIGHTS, self.config.allow_download))
        if self.config.device.startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                out.append(f"device {self.config.device!r} asked for, but torch sees no CUDA "
                           "GPU: use device cpu")
        return out

    def warm_up(self) -> None:
        """Load both models now (else the first :meth:`segment` does)."""
        self._load()

    def _load(self) -> _Models:
        with self._lock:
            if self._models is None:
                t0 = time.perf_counter()
                self._models = self._load_models()
                self.load_s = time.perf_counter() - t0
            return self._models

    def _load_models(self) -> _Models:
        try:
            import torch
            import transformers
        except ImportError as err:
            raise BackendError(f"the gdino-sam segmenter needs torch and transformers "
                               f"({err}): {MODELS_EXTRA}") from err
        problems = self.problems()
        if problems:
            raise BackendError("gdino-sam cannot load: " + "; ".join(problems))
        dtype = getattr(torch, self.config.dtype)
        detector, detector_processor = _from_pretrained(
            self.config.detector, DETECTOR_WEIGHTS, self.config.allow_download,
            transformers.AutoModelForZeroShotObjectDetection, transformers.AutoProcessor, dtype)
        if not hasattr(detector_processor, "post_process_grounded_object_detection"):
            raise BackendError(f"{self.config.detector} is not a GroundingDINO model (its "
                               f"processor is {type(detector_processor).__name__}): "
                               f"{DETECTOR_WEIGHTS.download_hint()}")
        sam, sam_processor = _from_pretrained(
            self.config.sam, SAM_WEIGHTS, self.config.allow_download, transformers.SamModel,
            transformers.SamProcessor, dtype)
        return _Models(torch, detector.to(self.config.device).eval(), detector_processor,
                       sam.to(self.config.device).eval(), sam_processor)

    # ------------------------------------------------------------------ the two model calls

    def detect(self, image: Image, prompt: str) -> Detections:
        """GroundingDINO's boxes for ``prompt`` on ``image`` above the thresholds, in the
        detector's order (a seam: tests replace it to inject known boxes)."""
        m = self._load()
        torch = m.torch
        W, H = image.size
        inputs = m.detector_processor(images=image, text=prompt, return_tensors="pt")
        inputs = _to(inputs, self.config.device, m.detector.dtype, torch)
        with torch.inference_mode():
            outputs = m.detector(**inputs)
        result = m.detector_processor.post_process_grounded_object_detection(
            outputs, inputs["input_ids"], threshold=self.config.box_threshold,
            text_threshold=self.config.text_threshold, target_sizes=[(H, W)])[0]
        boxes = result["boxes"].float().cpu().numpy().reshape(-1, 4)
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, W)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0, H)
        labels = result["text_labels"] if "text_labels" in result else result.get("labels", ())
        return Detections(boxes, result["scores"].float().cpu().numpy(),
                          tuple(str(label) for label in labels))

    def masks_for(self, image: Image, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """SAM's mask for each box (N, 4) xyxy [px] on ``image``: masks (N, H, W) bool at the
        image's size and SAM's predicted IoU (N,) (a seam, like :meth:`detect`)."""
        m = self._load()
        torch = m.torch
        W, H = image.size
        if len(boxes) == 0:
            return np.zeros((0, H, W), bool), np.zeros(0, np.float32)
        inputs = m.sam_processor(images=image, input_boxes=[np.asarray(boxes).tolist()],
                                 return_tensors="pt")
        sizes = (inputs.pop("original_sizes"), inputs.pop("reshaped_input_sizes"))
        inputs = _to(inputs, self.config.device, m.sam.dtype, torch)
        with torch.inference_mode():
            outputs = m.sam(**inputs, multimask_output=False)
        masks = m.sam_processor.post_process_masks(outputs.pred_masks.float().cpu(), *sizes)[0]
        masks = masks.cpu().numpy().astype(bool).reshape(len(boxes), H, W)
        iou = outputs.iou_scores.float().cpu().numpy().reshape(len(boxes))
        return masks, iou

    # ------------------------------------------------------------------ the stage

    def segment(self, obs: Observation, decision: Decision, marks: Sequence[Mark]) -> Mask:
        H, W = obs.rgb.shape[:2]
        mark = next((m for m in marks if m.id == decision.mark_id), None)
        class_name = decision.class_name.strip() or (mark.label if mark else "")
        prompt = text_prompt(class_name)
        if not prompt:
            return self._empty(obs, decision, GdinoSamTrace(
                prompt, Detections.empty(), reason="the decision names no class (and its mark "
                "has no label): GroundingDINO needs a class name to look for"))
        from PIL import Image as PILImage

        image = PILImage.fromarray(np.ascontiguousarray(obs.rgb[..., :3], dtype=np.uint8))
        t0 = time.perf_counter()
        found = self.detect(image, prompt)
        detect_s = time.perf_counter() - t0
        if len(found) == 0:
            return self._empty(obs, decision, GdinoSamTrace(
                prompt, found, reason=f"GroundingDINO found no box for {prompt!r} above box "
                f"threshold {self.config.box_threshold} / text threshold "
                f"{self.config.text_threshold}", detect_s=detect_s))
        t0 = time.perf_counter()
        masks, iou = self.masks_for(image, found.boxes)
        sam_s = time.perf_counter() - t0
        if masks.shape != (len(found), H, W):
            raise BackendError(f"SAM gave masks of shape {masks.shape}, expected "
                               f"{(len(found), H, W)}")
        point = mark.uv if mark is not None else None
        choice = choose_instance(masks, found.scores, point)
        if mark is None:
            why = ("the decision has no mark id" if decision.mark_id is None else
                   f"mark {decision.mark_id} is not among the drawn marks")
            choice = InstanceChoice(choice.index, choice.rule, choice.distance_px,
                                    f"{why}; {choice.reason}")
        trace = GdinoSamTrace(prompt, found, np.asarray(iou, np.float32),
                              tuple(int(a) for a in masks.reshape(len(found), -1).sum(1)),
                              choice, f"{prompt!r}: {len(found)} box(es); {choice.reason}",
                              detect_s, sam_s)
        if choice.index is None:
            return self._empty(obs, decision, trace)
        self.last = trace
        return Mask(masks[choice.index].copy(), decision.mark_id,
                    float(found.scores[choice.index]))

    def _empty(self, obs: Observation, decision: Decision, trace: GdinoSamTrace) -> Mask:
        self.last = trace
        return Mask(np.zeros(obs.rgb.shape[:2], bool), decision.mark_id, 0.0)


def _to(inputs: Any, device: str, dtype: Any, torch: Any) -> dict[str, Any]:
    """The processor's tensors on ``device``; floating ones in the model's ``dtype``."""
    out = {}
    for k, v in dict(inputs).items():
        if isinstance(v, torch.Tensor):
            v = v.to(device, dtype=dtype) if v.is_floating_point() else v.to(device)
        out[k] = v
    return out


def _from_pretrained(source: str, spec: WeightsSpec, allow_download: bool, model_cls: Any,
                     processor_cls: Any, dtype: Any) -> tuple[Any, Any]:
    """A model and its processor from ``source`` (checked by :func:`source_problems`)."""
    from pathlib import Path

    where = str(Path(source).expanduser()) if is_folder_source(source) else source
    local = not allow_download or is_folder_source(source)
    try:
        model = model_cls.from_pretrained(where, local_files_only=local, dtype=dtype)
        processor = processor_cls.from_pretrained(where, local_files_only=local)
    except (OSError, ValueError, KeyError, TypeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise BackendError(f"cannot load the {spec.what} from {where}: {first}. Is it a "
                           f"{spec.what} ({spec.model_id}-like) checkpoint? "
                           f"{spec.download_hint(where if is_folder_source(source) else None)}"
                           ) from err
    return model, processor
