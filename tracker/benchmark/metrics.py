"""OTB one-pass evaluation over (N, 4) box arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PRECISION_THRESHOLD_PX = 20.0
SUCCESS_THRESHOLDS = np.linspace(0.0, 1.0, 21)
PRECISION_THRESHOLDS = np.arange(0, 51, dtype=np.float64)


def valid_frames(gt: np.ndarray) -> np.ndarray:
    """Mask of frames with a usable ground truth (finite, positive size), shape (N,)."""
    return valid_boxes(gt)


def valid_boxes(boxes: np.ndarray) -> np.ndarray:
    """Mask of boxes that are 4 finite numbers with a positive width and height, shape (N,).

    Any other box (NaN for "no box", w <= 0 or h <= 0, an infinite value)
    is a failed frame in every metric: IoU 0, centre error infinite.
    """
    with np.errstate(invalid="ignore"):
        return np.all(np.isfinite(boxes), axis=1) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)


def center_errors(boxes: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Centre distance in px, shape (N,); inf where either box is not valid (:func:`valid_boxes`).

    Centres are x + (w-1)/2, y + (h-1)/2, as the OTB toolkit computes them.
    A degenerate box (w <= 0 or h <= 0) has no centre: it would otherwise
    earn precision with a box of no area.
    """
    with np.errstate(invalid="ignore"):
        cb = boxes[:, :2] + (boxes[:, 2:] - 1) / 2
        cg = gt[:, :2] + (gt[:, 2:] - 1) / 2
        err = np.hypot(cb[:, 0] - cg[:, 0], cb[:, 1] - cg[:, 1])
    return np.where(np.isfinite(err) & valid_boxes(boxes) & valid_boxes(gt), err, np.inf)


def overlaps(boxes: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Intersection over union of matching rows, shape (N,).

    Parameters
    ----------
    boxes, gt : ndarray, shape (N, 4)
        x, y, w, h per row, px, both in the same pixel convention (the IoU
        does not depend on which: 1-based or 0-based, continuous or not).

    Returns
    -------
    ndarray, shape (N,)
        The IoU, 0 to 1 (within rounding); 0 (never -0) where either box is
        not valid (:func:`valid_boxes`: not finite, or of no or negative size).
    """
    # a box with an infinite side makes inf - inf below: its IoU is 0, without a warning
    with np.errstate(invalid="ignore", divide="ignore"):
        x1 = np.maximum(boxes[:, 0], gt[:, 0])
        y1 = np.maximum(boxes[:, 1], gt[:, 1])
        x2 = np.minimum(boxes[:, 0] + boxes[:, 2], gt[:, 0] + gt[:, 2])
        y2 = np.minimum(boxes[:, 1] + boxes[:, 3], gt[:, 1] + gt[:, 3])
        inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
        union = boxes[:, 2] * boxes[:, 3] + gt[:, 2] * gt[:, 3] - inter
        iou = inter / union
    # a negative union (negative sizes) has no intersection: 0, not the -0 of 0 / union
    return np.where(np.isfinite(iou) & (union > 0) & valid_boxes(boxes) & valid_boxes(gt), iou, 0.0)


@dataclass(frozen=True)
class SequenceScore:
    """OTB scores of one tracker on one sequence.

    Attributes
    ----------
    precision : float
        Fraction of evaluated frames with centre error <= 20 px.
    auc : float
        Mean over 21 IoU thresholds 0..1 of the fraction of frames above it.
    precision_curve : ndarray, shape (51,)
        Precision at 0..50 px.
    success_curve : ndarray, shape (21,)
        Success rate at each IoU threshold.
    frames : int
        Evaluated frames (those with a valid ground truth).
    mean_center_error : float
        Mean centre error in px over evaluated frames.
    """

    precision: float
    auc: float
    precision_curve: np.ndarray
    success_curve: np.ndarray
    frames: int
    mean_center_error: float


def score_sequence(boxes: np.ndarray, gt: np.ndarray) -> SequenceScore:
    """Score tracker boxes against the ground truth; the first frame counts.

    Parameters
    ----------
    boxes, gt : ndarray, shape (N, 4)
        x, y, w, h per frame.
    """
    boxes = np.asarray(boxes, np.float64)
    gt = np.asarray(gt, np.float64)
    if boxes.shape != gt.shape or boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(f"boxes {boxes.shape} and ground truth {gt.shape} must both be (N, 4)")
    keep = valid_frames(gt)
    err = center_errors(boxes[keep], gt[keep])
    iou = overlaps(boxes[keep], gt[keep])
    n = int(keep.sum())
    if n == 0:
        nan = float("nan")
        return SequenceScore(nan, nan, np.full(PRECISION_THRESHOLDS.size, np.nan),
                             np.full(SUCCESS_THRESHOLDS.size, np.nan), 0, nan)
    prec_curve = (err[None, :] <= PRECISION_THRESHOLDS[:, None]).mean(axis=1)
    succ_curve = (iou[None, :] > SUCCESS_THRESHOLDS[:, None]).mean(axis=1)
    return SequenceScore(
        precision=float((err <= PRECISION_THRESHOLD_PX).mean()),
        auc=float(succ_curve.mean()),
        precision_curve=prec_curve,
        success_curve=succ_curve,
        frames=n,
        mean_center_error=float(np.mean(err[np.isfinite(err)])) if np.isfinite(err).any() else float("inf"),
    )
