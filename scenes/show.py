"""``freegrasp scenes show``: a scene's image with instance outlines and ids, and its
occlusion graph drawn beside it (edge fractions, target and first picks highlighted).

Drawn with OpenCV. Graph layout: one row per occlusion layer (free objects on top, an
object one row below its deepest occluder), nodes in a row ordered by image x.
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from scenes.ground_truth import OcclusionGraph

TARGET_BGR = (0, 215, 255)      # gold
FIRST_PICK_BGR = (60, 200, 60)  # green
NODE_BGR = (200, 200, 200)
EDGE_BGR = (150, 150, 150)


def instance_colour(i: int) -> tuple[int, int, int]:
    h = (i * 0.618034) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.75, 1.0)
    return int(b * 255), int(g * 255), int(r * 255)


def draw_instances(rgb: np.ndarray, instances: np.ndarray, target: int | None = None,
                   first_picks: tuple[int, ...] = ()) -> np.ndarray:
    """BGR image with each instance outlined in its colour and labelled by id."""
    img = np.ascontiguousarray(rgb[..., ::-1]).copy()
    scale = max(img.shape[0] / 480.0, 1.0)
    for i in sorted(set(np.unique(instances).tolist()) - {0}):
        m = (instances == i).astype(np.uint8)
        col = TARGET_BGR if i == target else FIRST_PICK_BGR if i in first_picks else instance_colour(i)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, col, max(1, int(2 * scale)))
        dist = cv2.distanceTransform(m, cv2.DIST_L2, 3)
        v, u = np.unravel_index(int(np.argmax(dist)), dist.shape)
        label = str(i)
        fs = 0.5 * scale
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, fs, 2)
        cv2.rectangle(img, (u - tw // 2 - 3, v - th // 2 - 4), (u + tw // 2 + 3, v + th // 2 + 4), (0, 0, 0), -1)
        cv2.putText(img, label, (u - tw // 2, v + th // 2), cv2.FONT_HERSHEY_SIMPLEX, fs, col, 2, cv2.LINE_AA)
    return img


def layout(graph: OcclusionGraph, x_of: dict[int, float], width: int, height: int) -> dict[int, tuple[int, int]]:
    """Node positions [px]: rows by occlusion layer, columns by image x."""
    rows: dict[int, list[int]] = {}
    for n in graph.ids:
        rows.setdefault(graph.depth(n), []).append(n)
    n_rows = max(rows, default=0) + 1
    pos = {}
    for r, nodes in rows.items():
        nodes.sort(key=lambda n: x_of.get(n, 0.0))
        for k, n in enumerate(nodes):
            pos[n] = (int((k + 1) * width / (len(nodes) + 1)), int((r + 0.5) * (height - 60) / n_rows) + 40)
    return pos


def draw_graph(graph: OcclusionGraph, x_of: dict[int, float], names: dict[int, str], width: int,
               height: int, target: int | None = None, first_picks: tuple[int, ...] = (),
               title: str = "occlusion graph: A -> B = A hides fraction of B",
               fractions: bool = True, legend: str | None = None) -> np.ndarray:
    """BGR panel of the occlusion graph: arrows occluder -> occluded, labelled with F
    (``fractions``); ``legend`` replaces the target line at the bottom."""
    img = np.full((height, width, 3), 30, np.uint8)
    pos = layout(graph, x_of, width, height)
    r = 16
    for a, b, f in graph.edges():
        pa, pb = np.array(pos[a], float), np.array(pos[b], float)
        d = pb - pa
        n = np.linalg.norm(d) or 1.0
        s, e = pa + d / n * r, pb - d / n * r
        cv2.arrowedLine(img, tuple(s.astype(int)), tuple(e.astype(int)), EDGE_BGR, 1, cv2.LINE_AA,
                        tipLength=min(0.3, 10 / n))
        if fractions:
            mid = ((s + e) / 2).astype(int)
            cv2.putText(img, f"{f:.2f}", (int(mid[0]) + 3, int(mid[1]) - 3),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.35, (220, 220, 120), 1, cv2.LINE_AA)
    for n, (x, y) in pos.items():
        col = TARGET_BGR if n == target else FIRST_PICK_BGR if n in first_picks else NODE_BGR
        cv2.circle(img, (x, y), r, col, -1, cv2.LINE_AA)
        if n == target:
            cv2.circle(img, (x, y), r + 4, TARGET_BGR, 2, cv2.LINE_AA)
        label = str(n)
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
        cv2.putText(img, label, (x - tw // 2, y + th // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        name = names.get(n, "")[:14]
        cv2.putText(img, name, (x - 30, y + r + 13), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (230, 230, 230), 1, cv2.LINE_AA)
    cv2.putText(img, title, (10, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    if legend is not None:
        cv2.putText(img, legend, (10, height - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 1, cv2.LINE_AA)
    elif target is not None:
        cv2.putText(img, f"target {target} (gold), first picks {list(first_picks)} (green)",
                    (10, height - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def compose(rgb: np.ndarray, instances: np.ndarray, graph: OcclusionGraph, names: dict[int, str],
            target: int | None = None, first_picks: tuple[int, ...] = ()) -> np.ndarray:
    """Side-by-side BGR figure: annotated image | occlusion graph."""
    left = draw_instances(rgb, instances, target, first_picks)
    x_of = {}
    for i in graph.ids:
        xs = np.nonzero(instances == i)[1]
        x_of[i] = float(xs.mean()) if len(xs) else 0.0
    right = draw_graph(graph, x_of, names, max(480, left.shape[1]), left.shape[0], target, first_picks)
    return np.hstack([left, right])
