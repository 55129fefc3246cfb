"""The value every tracker returns per frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
