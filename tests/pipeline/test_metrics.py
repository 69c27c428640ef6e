"""Metrics on hand-computed examples."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.metrics import (
    EpisodeResult,
    episode_summary,
    iou,
    localization_score,
    localization_summary,
    mean_pairwise,
    reasoning_success,
    rouge_l,
    segmentation_success,
)


def _instances() -> np.ndarray:
    m = np.zeros((10, 10), np.int32)
    m[0:4, 0:4] = 1  # 16 px
    m[5:10, 5:10] = 2  # 25 px
    return m


def test_rsr_and_ssr() -> None:
    inst = _instances()
    assert reasoning_success(2, [2, 3]) and not reasoning_success(1, [2, 3])
    assert not reasoning_success(None, [1])
    mask = inst == 2
    mask[5, 5] = False  # IoU 24/25
    assert segmentation_success(mask, inst, [2])
    half = np.zeros_like(mask)
    half[5:10, 5:7] = True  # 10 px of 25: IoU 0.4
    assert iou(half, inst == 2) == pytest.approx(0.4)
    assert not segmentation_success(half, inst, [2])
    half[5:10, 7] = True  # 15 of 25: IoU 0.6
    assert segmentation_success(half, inst, [2]) and not segmentation_success(half, inst, [1])


def test_localization_by_hand() -> None:
    inst = _instances()
    # two points on object 1 (one duplicate), one on background, none on object 2
    s = localization_score([(1, 1), (2, 2), (8, 1)], inst)
    assert (s.true_positives, s.points, s.instances) == (1, 3, 2)
    assert s.precision == pytest.approx(1 / 3) and s.recall == pytest.approx(0.5)
    s2 = localization_score([(6, 6), (1, 1)], inst)
    assert s2.precision == 1.0 and s2.recall == 1.0
    summ = localization_summary([s, s2])
    ap, ar = (1 / 3 + 1) / 2, (0.5 + 1) / 2
    assert summ["AP"] == pytest.approx(ap) and summ["AR"] == pytest.approx(ar)
    assert summ["F1"] == pytest.approx(2 * ap * ar / (ap + ar))


def test_episode_metrics_by_hand() -> None:
    rs = [EpisodeResult(True, 2, 2), EpisodeResult(True, 4, 2), EpisodeResult(False, 3, 1),
          EpisodeResult(True, 1, 1)]
    s = episode_summary(rs)
    assert s["SR"] == pytest.approx(0.75)
    assert s["PE"] == pytest.approx((1 + 0.5 + 1) / 3)
    assert s["SPL"] == pytest.approx((1 + 0.5 + 0 + 1) / 4)
    assert episode_summary([])["N"] == 0
    # one pick where the true graph said two (the obstacle came off with the target): 1, not 2
    assert episode_summary([EpisodeResult(True, 1, 2)])["PE"] == 1.0
    # PE is a mean over successes: undefined (None, printed "-"), not 0, without one
    assert episode_summary([EpisodeResult(False, 3, 1)]) == {"SR": 0.0, "PE": None,
                                                             "SPL": 0.0, "N": 1}


def test_rouge_l_by_hand() -> None:
    # LCS("the red toy car", "the toy car at the bottom") = "the toy car" = 3
    p, r = 3 / 6, 3 / 4
    assert rouge_l("the red toy car", "the toy car at the bottom") == pytest.approx(2 * p * r / (p + r))
    assert rouge_l("banana", "banana") == 1.0 and rouge_l("", "x") == 0.0
    assert mean_pairwise(["a b", "a b", "c"]) == pytest.approx((1 + 0 + 0) / 3)


def test_a_mark_s_pixel_is_rounded_and_clipped_to_the_image() -> None:
    from pipeline.records import Mark

    shape = (480, 640, 3)
    assert Mark(1, (10.4, 20.6)).pixel(shape) == (21, 10)  # (row, column)
    assert Mark(2, (639.7, -3.0)).pixel(shape) == (0, 639)
    assert Mark(3, (-0.4, 999.0)).pixel(shape[:2]) == (479, 0)
    img = np.arange(480 * 640).reshape(480, 640)
    for u, v in [(0.0, 0.0), (123.5, 77.5), (700.0, 500.0)]:
        uc, vc = int(np.clip(round(u), 0, 639)), int(np.clip(round(v), 0, 479))
        assert img[Mark(4, (u, v)).pixel(img.shape)] == img[vc, uc]
