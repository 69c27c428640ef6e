"""The static evaluation on the published FreeGraspData layout (a parquet of RGB
photographs plus ``npz_file/`` masks, no depth, no camera, no truth), made here from one
scene of the small build: Molmo (``molmo-api``) and GPT (``openai``) answer from a real
local HTTP server speaking the OpenAI protocol, GroundingDINO + SAM (``gdino-sam``) from
its two seams, and the rows are judged against ``npz_file/``. Backends that need depth are
refused before any row runs."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from fake_openai_server import FakeOpenAIServer, Recorded, Reply, chat_reply

from pipeline.backends import BackendChoice
from pipeline.evaluation import evaluate_static
from pipeline.segment.gdino_sam import Detections, GdinoSamSegmenter
from scenes.errors import DatasetError
from scenes.freegraspdata import FreeGraspDataset, read_parquet, write_parquet

KEY = "sk-test-published-0123456789abcdef"


@pytest.fixture(scope="module")
def published(small_dataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One scene's rows and masks, without scenes/: the published layout."""
    data, _ = small_dataset
    rows = read_parquet(data / "freegraspdata.parquet")
    scene = rows[0].scene_id
    root = tmp_path_factory.mktemp("published")
    (root / "npz_file").mkdir()
    shutil.copy(data / "npz_file" / f"{scene}.npz", root / "npz_file" / f"{scene}.npz")
    write_parquet(root / "freegraspdata.parquet", [r for r in rows if r.scene_id == scene])
    return root


def interior_points(instances: np.ndarray) -> dict[int, tuple[int, int]]:
    """Per instance the pixel deepest inside its mask (u, v)."""
    out = {}
    for i in sorted(set(np.unique(instances).tolist()) - {0}):
        dist = cv2.distanceTransform((instances == i).astype(np.uint8), cv2.DIST_L2, 3)
        v, u = np.unravel_index(int(np.argmax(dist)), dist.shape)
        out[i] = (int(u), int(v))
    return out


def test_published_rows_run_with_the_rgb_only_backends(published: Path, tmp_path: Path,
                                                       monkeypatch) -> None:
    ds = FreeGraspDataset(published)
    instances = ds.masks(ds[0].scene_id).instances
    H, W = instances.shape
    points = interior_points(instances)
    mark_of = {inst: k + 1 for k, inst in enumerate(points)}  # marks in Molmo's order
    first_pick = {r.annotation: r.first_pick_instances[0] for r in ds}
    target = {r.annotation: r.target_instance for r in ds}

    def answer(req: Recorded) -> Reply:
        if req.body["model"] == "fake-molmo":
            coords = " ".join(f"{k + 1} {u * 1000 / W:.0f} {v * 1000 / H:.0f}"
                              for k, (u, v) in enumerate(points.values()))
            return chat_reply(f'<points coords="1 {coords}" alt="object">object</points>')
        text = " ".join(req.texts())
        instruction = next(a for a in first_pick if a in text)
        mark, goal = mark_of[first_pick[instruction]], mark_of[target[instruction]]
        return chat_reply(json.dumps({"status": "ok", "mark_id": mark, "class_name": "object",
                                      "is_target": mark == goal, "target_id": goal,
                                      "rationale": f"mark {mark} is free"}))

    def detect(self, image, prompt):  # one box per call, the seam GroundingDINO fills
        return Detections(np.array([[0, 0, W, H]], np.float32), np.array([0.9], np.float32))

    def masks_for(self, image, boxes):  # SAM's seam: the true mask under the decided mark
        mark = int(re.search(r"mark (\d+)", self._mark_note).group(1))
        inst = next(i for i, m in mark_of.items() if m == mark)
        return (instances == inst)[None], np.array([0.95], np.float32)

    real_segment = GdinoSamSegmenter.segment

    def segment(self, obs, decision, marks):
        self._mark_note = f"mark {decision.mark_id}"
        return real_segment(self, obs, decision, marks)

    monkeypatch.setattr(GdinoSamSegmenter, "detect", detect)
    monkeypatch.setattr(GdinoSamSegmenter, "masks_for", masks_for)
    monkeypatch.setattr(GdinoSamSegmenter, "segment", segment)
    with FakeOpenAIServer(responder=answer) as server:
        common = {"base_url": server.base_url, "api_key": KEY, "max_retries": 0,
                  "timeout_s": 5.0}
        choice = BackendChoice("molmo-api", "openai", "gdino-sam", recognizer="none", options={
            "localizer": {**common, "model": "fake-molmo"},
            "reasoner": {**common, "model": "fake-gpt"}})
        r = evaluate_static(published, tmp_path / "run", choice)
        images = [req for req in server.requests if req.body["model"] == "fake-molmo"]
    assert len(r.rows) == len(ds) and len(images) == 1  # one photograph, localized once
    assert r.localization == {"AP": 1.0, "AR": 1.0, "F1": 1.0}
    assert all(x.rsr and x.ssr and x.grounded for x in r.rows), \
        [(x.rsr, x.ssr, x.grounded) for x in r.rows]


def test_backends_that_need_depth_are_refused_before_any_row(published: Path,
                                                             tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match=r"no scenes/ folder.*--localizer oracle needs depth "
                       r"or simulator truth \(use molmo or molmo-api\).*--reasoner geometric"):
        evaluate_static(published, tmp_path / "x", BackendChoice())
    assert not (tmp_path / "x").exists()
