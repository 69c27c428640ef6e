"""Grouped bar charts and histograms as PNG bytes, drawn with OpenCV (the project's image
library; no plotting package is a dependency). Values are rates in [0, 1] unless a
``y_max`` is given."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127))
"""RGB colours of the series, in order."""

Series = tuple[str, Sequence[float | None]]


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.45,
          colour: tuple[int, int, int] = (30, 30, 30), thickness: int = 1) -> None:
    import cv2

    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour[::-1], thickness,
                cv2.LINE_AA)


def _text_width(text: str, scale: float = 0.45) -> int:
    import cv2

    return int(cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0])


def bar_chart_png(title: str, groups: Sequence[str], series: Sequence[Series],
                  y_label: str = "rate", y_max: float = 1.0, group_px: int = 150,
                  height: int = 420) -> bytes:
    """A grouped bar chart: one group per entry of ``groups`` (label on the x axis, "\\n"
    splits it into lines), one bar per series (name, one value per group; None: no bar),
    a legend, y grid lines at tenths of ``y_max`` and each bar's value on top."""
    import cv2

    if not groups or not series:
        raise ValueError("a bar chart needs at least one group and one series")
    for name, values in series:
        if len(values) != len(groups):
            raise ValueError(f"series {name!r} has {len(values)} values for {len(groups)} groups")
    left, right, top, bottom = 60, 20, 40, 70
    legend_h = 18 * len(series) + 10
    W = left + right + group_px * len(groups)
    H = height + legend_h
    img = np.full((H, W, 3), 255, np.uint8)
    plot_h = height - top - bottom
    y0 = top + plot_h

    def y_of(v: float) -> int:
        return int(round(y0 - plot_h * min(max(v / y_max, 0.0), 1.0)))

    for k in range(11):
        y = y_of(y_max * k / 10)
        cv2.line(img, (left, y), (W - right, y), (225, 225, 225), 1)
        if k % 2 == 0:
            label = f"{y_max * k / 10:.2g}"
            _text(img, label, (left - 8 - _text_width(label, 0.4), y + 4), 0.4)
    cv2.line(img, (left, top), (left, y0), (60, 60, 60), 1)
    cv2.line(img, (left, y0), (W - right, y0), (60, 60, 60), 1)
    _text(img, title, (left, 24), 0.55, thickness=1)
    _text(img, y_label, (6, top - 10), 0.4)
    n = len(series)
    bar = max(4, int((group_px - 24) / n))
    for g, group in enumerate(groups):
        gx = left + g * group_px + (group_px - bar * n) // 2
        for s, (_, values) in enumerate(series):
            v = values[g]
            if v is None or not np.isfinite(v):
                continue
            x = gx + s * bar
            colour = PALETTE[s % len(PALETTE)][::-1]
            cv2.rectangle(img, (x, y_of(float(v))), (x + bar - 2, y0), colour, -1)
            if bar >= 18:
                label = f"{v:.2f}"
                _text(img, label, (x + (bar - 2 - _text_width(label, 0.32)) // 2,
                                   y_of(float(v)) - 4), 0.32)
        for line_no, part in enumerate(group.split("\n")):
            cx = left + g * group_px + group_px // 2
            _text(img, part, (cx - _text_width(part, 0.42) // 2, y0 + 18 + 16 * line_no), 0.42)
    for s, (name, _) in enumerate(series):
        y = height + 12 + 18 * s
        cv2.rectangle(img, (left, y - 10), (left + 14, y + 2), PALETTE[s % len(PALETTE)][::-1], -1)
        _text(img, name, (left + 22, y + 1), 0.42)
    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("OpenCV could not encode the chart as PNG")
    return png.tobytes()


def histogram_png(title: str, values: Sequence[float], bins: int = 10,
                  lo: float = 0.0, hi: float = 1.0, x_label: str = "") -> bytes:
    """A histogram of ``values`` over [lo, hi] in ``bins`` equal bins (counts on y)."""
    counts, edges = np.histogram(np.clip(np.asarray(values, float), lo, hi), bins=bins,
                                 range=(lo, hi))
    groups = [f"{edges[k]:.1f}" for k in range(bins)]
    top = max(1, int(counts.max()) if len(counts) else 1)
    return bar_chart_png(title, groups, [(x_label or "count", counts.astype(float).tolist())],
                         y_label="count", y_max=float(top), group_px=56, height=320)
