"""Episode records on disk: ``episode.json`` plus per-step images beside it.

Layout of an episode folder::

    episode.json             the EpisodeRecord; masks replaced by their file names; per
                             step its ``files`` and ``camera`` (intrinsics, T_world_cam)
    step{k}_rgb.png          what the camera saw
    step{k}_depth.png        its depth, 16-bit in units of DEPTH_UNIT (0.1 mm), 0 = none
    step{k}_marked.png       the marked image the reasoner saw
    step{k}_mask.png         the chosen object's mask (white on black)

The images of a step (:func:`write_step_files`) and its JSON (:func:`step_json`) are the
same for a console session (``console.session``); a step's RGB-D and camera are enough to
show its point cloud, marks and grasps again (``console.recording``).

Every file is written atomically; ``episode.json`` is rewritten after each step, so a
crash loses nothing already shown.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipeline.records import EpisodeRecord, StepRecord, to_jsonable
from pipeline.step import Proposal
from scenes.errors import DatasetError
from scenes.metagraspnet import atomic_write_bytes, atomic_write_json, decode_png, encode_png
from scenes.untrusted_files import member

DEPTH_UNIT = 1e-4
"""[m] per count of a step's 16-bit depth PNG (0.1 mm; up to 6.55 m)."""


def step_json(rec: StepRecord, mask_file: str | None) -> dict[str, Any]:
    """A StepRecord as JSON, the (H, W) mask replaced by its file name and area."""
    d = to_jsonable(replace(rec, mask=None))
    d["mask"] = None if rec.mask is None else {"file": mask_file, "mark_id": rec.mask.mark_id,
                                               "score": rec.mask.score, "area": rec.mask.area}
    return d


def encode_depth_png(depth: np.ndarray) -> bytes:
    """(H, W) depth [m], NaN = none, as a 16-bit PNG in units of :data:`DEPTH_UNIT`."""
    d = np.where(np.isfinite(depth) & (depth > 0), depth / DEPTH_UNIT, 0.0)
    return encode_gray_png(np.clip(np.round(d), 0, 65535).astype(np.uint16))


def decode_depth_png(data: bytes, source: str) -> np.ndarray:
    """The (H, W) float32 depth [m] (NaN = none) of :func:`encode_depth_png`'s PNG."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2 or img.dtype != np.uint16:
        raise DatasetError(f"{source}: not a 16-bit depth PNG")
    return np.where(img > 0, img.astype(np.float32) * np.float32(DEPTH_UNIT), np.nan)


def encode_gray_png(img: np.ndarray) -> bytes:
    """A one-channel image (bool masks as white on black; uint8 or uint16 as they are)."""
    a = img.astype(np.uint8) * 255 if img.dtype == bool else img
    ok, buf = cv2.imencode(".png", a)
    if not ok:
        raise DatasetError("PNG encoding failed")
    return buf.tobytes()


def write_step_files(folder: Path, stem: str, proposal: Proposal,
                     rec: StepRecord) -> dict[str, str]:
    """A step's images in ``folder`` as ``{stem}_rgb.png``, ``_depth.png``, ``_marked.png``
    and (with a mask) ``_mask.png``; returns role -> file name."""
    files = {"rgb": f"{stem}_rgb.png", "depth": f"{stem}_depth.png",
             "marked": f"{stem}_marked.png"}
    atomic_write_bytes(folder / files["rgb"], encode_png(proposal.obs.rgb))
    atomic_write_bytes(folder / files["depth"], encode_depth_png(proposal.obs.depth))
    atomic_write_bytes(folder / files["marked"], encode_png(proposal.marked))
    if rec.mask is not None:
        files["mask"] = f"{stem}_mask.png"
        atomic_write_bytes(folder / files["mask"], encode_gray_png(rec.mask.mask))
    return files


class EpisodeWriter:
    """Writes an episode step by step into ``folder``."""

    def __init__(self, folder: Path, meta: dict[str, Any] | None = None):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.meta = meta or {}
        self.steps: list[dict[str, Any]] = []

    def write_step(self, rec: StepRecord, proposal: Proposal) -> None:
        files = write_step_files(self.folder, f"step{rec.index}", proposal, rec)
        self.steps.append({**step_json(rec, files.get("mask")), "files": files,
                           "camera": proposal.obs.camera.to_json()})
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
    ``"marked"``, ``"mask_array"``); a file it names outside ``folder`` is an
    :class:`~scenes.untrusted_files.UnsafeFile`."""
    folder = Path(folder)
    path = folder / "episode.json"
    if not path.exists():
        raise DatasetError(f"{path}: file is missing")
    try:
        doc = json.loads(path.read_text())
    except ValueError as err:
        raise DatasetError(f"{path}: not valid JSON ({err})") from err
    for s in doc.get("steps", []):
        k = int(s["index"])
        for key in ("rgb", "marked"):
            name = f"step{k}_{key}.png"
            f = member(folder, name, f"{path} step {k}'s {key}") if (folder / name).exists() else None
            s[key] = decode_png(f.read_bytes(), str(f)) if f is not None else None
        m = s.get("mask")
        if m and m.get("file"):
            f = member(folder, m["file"], f"{path} step {k}'s mask")
            s["mask_array"] = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) > 0
    return doc
