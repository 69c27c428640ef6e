"""Numbered marks on the image: what the reasoning VLM and the operator see.

Style after the released code: a bold yellow number on a half-transparent black box, here
with a small dot at the mark's point. Font size scales with image height, so numbers are
legible at 640x480 and 1280x720. Placement is greedy, marks in order: each box starts
centred on its point and moves, if it would cover another mark's point or an earlier
box, to the nearby offset (8 directions, growing radius) that covers the least of them;
a displaced box gets a leader line to its point.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.records import Mark

YELLOW = (255, 230, 0)  # RGB
FONT = cv2.FONT_HERSHEY_DUPLEX


@dataclass(frozen=True)
class LabelBox:
    """Where a mark's number is drawn: box (x0, y0, x1, y1) [px], text origin."""

    mark_id: int
    box: tuple[int, int, int, int]
    origin: tuple[int, int]
    displaced: bool


def font_scale(height: int) -> float:
    return 0.6 * height / 480.0


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> int:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return max(w, 0) * max(h, 0)


def _covers(box: tuple[int, int, int, int], p: tuple[float, float], pad: int) -> bool:
    return box[0] - pad <= p[0] <= box[2] + pad and box[1] - pad <= p[1] <= box[3] + pad


def place_labels(marks: Sequence[Mark], width: int, height: int) -> list[LabelBox]:
    """Label boxes for ``marks`` in an image of ``width`` x ``height`` [px]."""
    fs = font_scale(height)
    thick = max(1, round(2 * fs))
    pad = max(2, round(3 * fs))
    placed: list[LabelBox] = []
    points = [m.uv for m in marks]
    for i, m in enumerate(marks):
        (tw, th), base = cv2.getTextSize(str(m.id), FONT, fs, thick)
        bw, bh = tw + 2 * pad, th + base + 2 * pad
        best = None
        for radius in (0, 1.0, 1.6, 2.4):
            for ang in (range(0, 360, 45) if radius else [0]):
                dx = radius * bw * np.cos(np.radians(ang))
                dy = radius * bh * np.sin(np.radians(ang))
                cx, cy = m.uv[0] + dx, m.uv[1] + dy
                x0 = int(np.clip(cx - bw / 2, 0, width - bw))
                y0 = int(np.clip(cy - bh / 2, 0, height - bh))
                box = (x0, y0, x0 + bw, y0 + bh)
                cost = sum(_overlap(box, p.box) for p in placed)
                cost += sum(bw * bh for j, q in enumerate(points) if j != i and _covers(box, q, 2))
                cost = cost * 10 + radius  # prefer staying close when equally clear
                if best is None or cost < best[0]:
                    best = (cost, box, radius > 0)
            if best is not None and best[0] < 1.0 * 10:
                break
        assert best is not None
        _, box, moved = best
        placed.append(LabelBox(m.id, box, (box[0] + pad, box[3] - pad - base), moved))
    return placed


def draw_marks(rgb: np.ndarray, marks: Sequence[Mark], highlight: int | None = None) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3) with the numbered marks drawn; ``highlight`` draws that
    mark's box in green."""
    out = np.ascontiguousarray(rgb).copy()
    H, W = out.shape[:2]
    fs = font_scale(H)
    thick = max(1, round(2 * fs))
    boxes = place_labels(marks, W, H)
    overlay = out.copy()
    for lb in boxes:
        x0, y0, x1, y1 = lb.box
        cv2.rectangle(overlay, (x0, y0), (x1, y1), (0, 0, 0), -1)
    out = cv2.addWeighted(overlay, 0.6, out, 0.4, 0)
    r = max(2, round(3 * fs))
    for m, lb in zip(marks, boxes):
        p = (round(m.uv[0]), round(m.uv[1]))
        if lb.displaced:
            c = ((lb.box[0] + lb.box[2]) // 2, (lb.box[1] + lb.box[3]) // 2)
            cv2.line(out, p, c, YELLOW, 1, cv2.LINE_AA)
        cv2.circle(out, p, r, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(out, p, max(1, r - 1), YELLOW, -1, cv2.LINE_AA)
        colour = (60, 220, 60) if m.id == highlight else YELLOW
        if m.id == highlight:
            cv2.rectangle(out, lb.box[:2], lb.box[2:], colour, max(1, thick - 1))
        cv2.putText(out, str(m.id), lb.origin, FONT, fs, colour, thick, cv2.LINE_AA)
    return out
