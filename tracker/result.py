"""The value every tracker returns per frame."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .errors import MalformedResult


@dataclass(frozen=True, kw_only=True)
class TrackResult:
    """One frame's tracking output.

    Attributes
    ----------
    box : tuple of float
        (x, y, w, h) in pixels, in the same convention as the init box
        (1-based for UAV123 data).
    score : float
        The tracker's own confidence, NaN on a first frame: the unclamped
        PSRM for CPCF/SRDCF (on target typically 13-35 on UAV123@10fps);
        NanoTrack's raw tracking score in [0, 1] (about 0.99 on target);
        50 (CPCF's PSRM clamp) or 0 for OpenCV trackers that only report
        found / lost (csrt_opencv, kcf_opencv); for the built-in MIL, the
        appearance similarity of its box in [0, 1] when found, else 0
        (:mod:`tracker.appearance`); the PSR of the response for kcf, fdsst,
        staple, bacf and strcf. Callers map these scales onto one.
    response : ndarray, shape (Hc, Wc), float32, or None
        Detection response at feature resolution, fftshifted so that zero
        displacement is at the centre. None on the first frame and for
        trackers without one.
    shifted_response : ndarray, shape (Hc, Wc), float32, or None
        CPCF's shifted map M (R_k[Δτ]) used by the consistency term.
    consistency_map : ndarray, shape (Hc, Wc), float32, or None
        CPCF's consistency map C_k = R'_k (new filter on the model) correlated
        with M, fftshifted; only when the tracker's ``diagnostics`` is on.
    h_k : float or None
        CPCF's dynamic label factor used for this frame's training.
    scale : float
        Current scale factor relative to the initial box (1.0 if unknown).
    confidence : float
        ``score`` on the flight stack's 0-1 scale, as
        :func:`tracker.confidence.confidence_of` gives it. The loop's tracker
        seam fills it in where the tracker lives; a tracker need not set it
        (NaN until then, and whatever a tracker puts here is replaced).
    """

    box: tuple[float, float, float, float]
    score: float = float("nan")
    response: np.ndarray | None = None
    shifted_response: np.ndarray | None = None
    consistency_map: np.ndarray | None = None
    h_k: float | None = None
    scale: float = 1.0
    confidence: float = float("nan")


def _describe(value) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text[:60]}{'...' if len(text) > 60 else ''}"


def checked_result(result, method: str) -> TrackResult:
    """``result`` as returned by a tracker's ``method``, refused unless it is a usable :class:`TrackResult`.

    A usable result is a ``TrackResult`` whose ``box`` is 4 numbers (NaN for
    "no box"; a degenerate or infinite box is accepted here and scored as a
    failed frame) and whose ``score`` is a number. The box comes back as a
    tuple of Python floats and the score as a float.

    Raises
    ------
    MalformedResult
        One line naming the method and what it returned.
    """
    if not isinstance(result, TrackResult):
        raise MalformedResult(f"{method} returned {_describe(result)}, not a TrackResult")
    box, score = result.box, result.score
    if isinstance(box, (str, bytes)) or isinstance(score, (str, bytes)):
        what = box if isinstance(box, (str, bytes)) else score
        raise MalformedResult(f"{method} returned a TrackResult holding the string {what!r:.40}, not numbers")
    try:
        floats = tuple(float(v) for v in np.asarray(box, dtype=float).reshape(-1))
        value = float(score)
    except (TypeError, ValueError):
        raise MalformedResult(f"{method} returned a TrackResult with box {_describe(box)} and score "
                              f"{_describe(score)}: not 4 numbers and a number") from None
    if len(floats) != 4:
        raise MalformedResult(f"{method} returned a box of {len(floats)} numbers, not 4 (x, y, w, h)")
    if floats == box and type(box) is tuple and all(type(v) is float for v in box) and type(score) is float:
        return result
    return dataclasses.replace(result, box=floats, score=value)


def box_is_valid(box) -> bool:
    """Whether ``box`` (x, y, w, h) is 4 finite numbers with a positive width and height (a frame scored as found)."""
    x, y, w, h = (float(v) for v in box)
    return all(math.isfinite(v) for v in (x, y, w, h)) and w > 0 and h > 0
