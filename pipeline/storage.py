"""Episode records on disk: ``episode.json`` plus per-step images beside it.

Layout of an episode folder::

    episode.json             the EpisodeRecord; masks replaced by their file names
    step{k}_rgb.png          what the camera saw
    step{k}_marked.png       the marked image the reasoner saw
    step{k}_mask.png         the chosen object's mask (white on black)

Every file is written atomically; ``episode.json`` is rewritten after each step, so a
crash loses nothing already shown.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipeline.records import EpisodeRecord, StepRecord, to_jsonable
from pipeline.step import Proposal
from scenes.errors import DatasetError
from scenes.metagraspnet import atomic_write_bytes, atomic_write_json, decode_png, encode_png


def _step_json(rec: StepRecord, mask_file: str | None) -> dict[str, Any]:
    d = to_jsonable(rec)
    d["mask"] = None if rec.mask is None else {"file": mask_file, "mark_id": rec.mask.mark_id,
                                               "score": rec.mask.score, "area": rec.mask.area}
    return d


class EpisodeWriter:
    """Writes an episode step by step into ``folder``."""

    def __init__(self, folder: Path, meta: dict[str, Any] | None = None):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.meta = meta or {}
        self.steps: list[dict[str, Any]] = []

    def write_step(self, rec: StepRecord, proposal: Proposal) -> None:
        k = rec.index
        atomic_write_bytes(self.folder / f"step{k}_rgb.png", encode_png(proposal.obs.rgb))
        atomic_write_bytes(self.folder / f"step{k}_marked.png", encode_png(proposal.marked))
        mask_file = None
        if rec.mask is not None:
            mask_file = f"step{k}_mask.png"
            ok, buf = cv2.imencode(".png", rec.mask.mask.astype(np.uint8) * 255)
            assert ok
            atomic_write_bytes(self.folder / mask_file, buf.tobytes())
        self.steps.append(_step_json(rec, mask_file))
        self._flush(None)

    def finish(self, episode: EpisodeRecord) -> Path:
        d = to_jsonable(episode)
        d["steps"] = self.steps
        return self._flush(d)

    def _flush(self, episode: dict[str, Any] | None) -> Path:
        doc = episode or {"steps": self.steps, "finished": False}
        doc["meta"] = self.meta
        path = self.folder / "episode.json"
        atomic_write_json(path, doc)
        return path


def read_episode(folder: Path) -> dict[str, Any]:
    """``episode.json`` with each step's images and mask loaded (arrays under ``"rgb"``,
    ``"marked"``, ``"mask_array"``)."""
    folder = Path(folder)
    path = folder / "episode.json"
    if not path.exists():
        raise DatasetError(f"{path}: file is missing")
    try:
        doc = json.loads(path.read_text())
    except ValueError as err:
        raise DatasetError(f"{path}: not valid JSON ({err})") from err
    for s in doc.get("steps", []):
        k = s["index"]
        for key in ("rgb", "marked"):
            f = folder / f"step{k}_{key}.png"
            s[key] = decode_png(f.read_bytes(), str(f)) if f.exists() else None
        m = s.get("mask")
        if m and m.get("file"):
            s["mask_array"] = cv2.imread(str(folder / m["file"]), cv2.IMREAD_GRAYSCALE) > 0
    return doc
