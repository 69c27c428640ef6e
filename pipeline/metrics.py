"""The paper's metrics.

- RSR: the predicted object is one of the acceptable first picks.
- SSR: the predicted mask has IoU >= 0.5 with the mask of one of them.
- Localization: a point counts for the instance whose (visible) mask contains it; the
  first point on an instance is a true positive, further points on it and points on no
  instance are false positives. Precision and recall per image, averaged over images
  (AP, AR); F1 from AP and AR.
- Episodes: SR = N_success / N; PE = mean over successes of l_i / max(p_i, l_i) (oracle
  minimum picks over picks taken); SPL = (1 / N) sum_i S_i l_i / max(p_i, l_i). The max
  (as in SPL's definition for navigation) keeps an episode that needed fewer picks than
  the true graph's minimum (an obstacle lifted with the target, or pushed off it) at 1
  instead of above it.
- Instruction similarity: Rouge-L F-measure, mean over pairs.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np

SSR_IOU = 0.5


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = int((a | b).sum())
    return float((a & b).sum()) / union if union else 0.0


def reasoning_success(predicted: int | None, first_picks: Iterable[int]) -> bool:
    """RSR for one row: ``predicted`` instance among the acceptable first picks."""
    return predicted is not None and predicted in set(first_picks)


def segmentation_success(mask: np.ndarray | None, instances: np.ndarray,
                         first_picks: Iterable[int], threshold: float = SSR_IOU) -> bool:
    """SSR for one row: IoU of ``mask`` with some first pick's visible mask >= threshold."""
    if mask is None or not mask.any():
        return False
    return any(iou(mask, instances == i) >= threshold for i in first_picks)


def best_instance(mask: np.ndarray, instances: np.ndarray) -> tuple[int, float]:
    """The instance whose visible mask overlaps ``mask`` best, and that IoU (0 if none)."""
    ids, counts = np.unique(instances[mask], return_counts=True)
    best, best_iou = 0, 0.0
    for i, _ in sorted(zip(ids.tolist(), counts.tolist()), key=lambda t: -t[1])[:5]:
        if i == 0:
            continue
        v = iou(mask, instances == i)
        if v > best_iou:
            best, best_iou = i, v
    return best, best_iou


@dataclass(frozen=True)
class LocalizationScore:
    precision: float
    recall: float
    true_positives: int
    points: int
    instances: int


def localization_score(points_uv: Sequence[tuple[float, float]], instances: np.ndarray,
                       targets: Iterable[int] | None = None) -> LocalizationScore:
    """Precision/recall of points against the instances of one image. ``targets``: the
    instances that should be found (default: every instance in the map)."""
    want = set(np.unique(instances).tolist()) - {0} if targets is None else set(targets)
    H, W = instances.shape
    claimed: set[int] = set()
    tp = 0
    for u, v in points_uv:
        ui, vi = int(round(u)), int(round(v))
        if not (0 <= ui < W and 0 <= vi < H):
            continue
        inst = int(instances[vi, ui])
        if inst in want and inst not in claimed:
            claimed.add(inst)
            tp += 1
    n = len(points_uv)
    return LocalizationScore(tp / n if n else 0.0, tp / len(want) if want else 1.0, tp, n, len(want))


def localization_summary(scores: Sequence[LocalizationScore]) -> dict[str, float]:
    """AP, AR (means over images) and F1 = 2 AP AR / (AP + AR)."""
    ap = float(np.mean([s.precision for s in scores])) if scores else 0.0
    ar = float(np.mean([s.recall for s in scores])) if scores else 0.0
    return {"AP": ap, "AR": ar, "F1": 2 * ap * ar / (ap + ar) if ap + ar else 0.0}


@dataclass(frozen=True)
class EpisodeResult:
    """``success`` (target placed), ``picks`` taken (p_i), ``oracle_picks`` (l_i)."""

    success: bool
    picks: int
    oracle_picks: int


def episode_summary(results: Sequence[EpisodeResult]) -> dict[str, float | None]:
    """SR, PE and SPL over episodes (the paper's definitions). PE is a mean over successes,
    so it is ``None`` (undefined, not 0) where no episode succeeded."""
    n = len(results)
    if n == 0:
        return {"SR": 0.0, "PE": None, "SPL": 0.0, "N": 0}
    eff = [r.oracle_picks / max(r.picks, r.oracle_picks) if r.success and r.picks else 0.0
           for r in results]
    succ = [e for r, e in zip(results, eff) if r.success]
    return {"SR": sum(r.success for r in results) / n,
            "PE": float(np.mean(succ)) if succ else None,
            "SPL": float(np.sum(eff)) / n, "N": n}


def rouge_l(a: str, b: str) -> float:
    """Rouge-L F-measure (beta = 1) of two texts over lower-cased word tokens."""
    x, y = a.lower().split(), b.lower().split()
    if not x or not y:
        return 0.0
    # longest common subsequence, O(len x * len y)
    prev = [0] * (len(y) + 1)
    for xi in x:
        cur = [0]
        for j, yj in enumerate(y):
            cur.append(prev[j] + 1 if xi == yj else max(prev[j + 1], cur[j]))
        prev = cur
    lcs = prev[-1]
    if lcs == 0:
        return 0.0
    p, r = lcs / len(y), lcs / len(x)
    return 2 * p * r / (p + r)


def mean_pairwise(texts: Sequence[str], score=rouge_l) -> float:
    pairs = list(combinations(texts, 2))
    return float(np.mean([score(a, b) for a, b in pairs])) if pairs else 0.0
