"""Where a transformers model's weights come from: a local folder (``save_pretrained`` /
``huggingface-cli download --local-dir``) or a hub model id already in the local Hugging
Face cache. Nothing here imports torch or transformers, loads a model or touches the
network, so ``freegrasp doctor`` can ask it.

A source that names an existing folder, or that does not look like ``owner/name``, is a
folder; anything else is a model id.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin",
                "pytorch_model.bin.index.json")
PROCESSOR_FILES = ("preprocessor_config.json", "processor_config.json")
TOKENIZER_FILES = ("tokenizer.json", "vocab.txt")
MODEL_NEEDS: tuple[tuple[str, ...], ...] = (("config.json",), WEIGHT_FILES, PROCESSOR_FILES)
"""What every model folder holds: its config, one weights file, a processor config."""

_MODEL_ID = re.compile(r"^[A-Za-z0-9][\w.\-]*/[\w.\-]+$")


@dataclass(frozen=True)
class WeightsSpec:
    """What one model needs: ``what`` it is (for messages), ``model_id`` its usual hub id
    (for the download hint), ``needs``: groups of file names of which a folder must hold
    at least one each (e.g. the config, one weights file, a processor config)."""

    what: str
    model_id: str
    needs: tuple[tuple[str, ...], ...] = MODEL_NEEDS

    def download_hint(self, folder: str | Path | None = None) -> str:
        target = folder if folder is not None else f"weights/{self.model_id.split('/')[-1]}"
        return (f"get the weights with `huggingface-cli download {self.model_id} --local-dir "
                f"{target}` (or `hf download ...`) on a machine with network, then point the "
                f"option at that folder")


def is_folder_source(source: str) -> bool:
    """Whether ``source`` names a folder (existing, or not shaped like ``owner/name``)."""
    return Path(source).expanduser().is_dir() or not _MODEL_ID.match(source)


def source_problems(source: str, spec: WeightsSpec, allow_download: bool = False) -> list[str]:
    """What keeps ``source`` from loading, each with what to do; [] when it can be tried.
    A folder must exist and hold ``spec.needs``; a model id must be in the local cache
    (``config.json`` found by ``huggingface_hub``) unless ``allow_download``."""
    if not source:
        return [f"no {spec.what} weights given: {spec.download_hint()}"]
    if is_folder_source(source):
        folder = Path(source).expanduser()
        if not folder.is_dir():
            return [f"the {spec.what} weights folder {folder} does not exist: "
                    f"{spec.download_hint(folder)}"]
        names = {p.name for p in folder.iterdir()}
        missing = [" or ".join(group) for group in spec.needs if not names & set(group)]
        if missing:
            return [f"the {spec.what} weights folder {folder} lacks {'; '.join(missing)}: "
                    f"{spec.download_hint(folder)}"]
        return []
    if allow_download:
        return []
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return [f"the {spec.what} model id {source!r} needs huggingface_hub (comes with "
                f"transformers): pip install 'freegrasp[models]'"]
    if not isinstance(try_to_load_from_cache(source, "config.json"), str):
        return [f"the {spec.what} model {source!r} is not in the local Hugging Face cache and "
                f"downloads are off (allow_download): {spec.download_hint()}"]
    return []
