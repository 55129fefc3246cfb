"""A tracker's score on the flight stack's one confidence scale: 0 (no evidence of the target) to 1 (sure).

The flight stack never reads a tracker's name or raw score. The loop's tracker
seam (:mod:`sim.loop.tracker_process`, where the tracker object lives) turns
each result's ``score`` into a confidence with :func:`confidence_of` and
hands it to the flight stack with the box. Two optional parts of the tracker
interface decide it:

``confidence(score: float) -> float``
    The tracker's own mapping of its ``TrackResult.score`` onto [0, 1]. The
    result is clipped to [0, 1] and NaN becomes 0, so a mapping need not guard
    its ends. Without the method the score itself is the confidence (clipped,
    NaN is 0): a tracker whose score already lives in [0, 1] needs nothing.

``confidence_is_evidence: bool`` (default True)
    Whether a high confidence is evidence that the box is on the target.
    Trackers that only report found or lost set it to False: OpenCV's MIL says
    found on every frame, on the car or on a wall (the built-in ``mil`` is
    wrapped in an appearance check that gives its found flag a confidence,
    and keeps it False: :mod:`tracker.appearance`). The loss policy then asks
    more of such a tracker before it believes a recovery
    (``flight.loss.recover_after_found_only_s``, and the size and motion checks
    of :class:`controllers.flight_stack.FlightStack`).

The built-in mappings:

=====================================  ============================================  =====================
tracker                                confidence                                    evidence
=====================================  ============================================  =====================
CPCF family (cpcf*, srdcf)             PSRM, linear from ``CPCFParams.confidence_``  yes
                                       ``psrm_floor`` (2) to ``_full`` (10)
nanotrack                              Siamese score, linear from 0.90 to 0.99       yes
kcf, fdsst, staple, bacf, strcf       PSR, linear from the params' ``confidence_``  yes
                                       ``psr_floor`` to ``_full``
OpenCV peers (csrt_opencv,             found 1, lost 0                               no
kcf_opencv)
mil (OpenCV's, in                      found, and then the box's appearance (colour  no
``tracker.appearance``)                and template similarity to the first frame),
                                       linear from 0.25 to 0.6
oracle                                 1 while the target projects, else 0           yes (it is the truth)
=====================================  ============================================  =====================
"""

from __future__ import annotations

import math


def clip_confidence(value) -> float:
    """``value`` as a float in [0, 1]; NaN, None and anything not a number are 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return 0.0
    if math.isnan(v):
        return 0.0
    return min(max(v, 0.0), 1.0)


def confidence_of(tracker, score: float) -> float:
    """The confidence in [0, 1] of ``score``, one result of ``tracker``.

    Uses ``tracker.confidence(score)`` when the tracker defines it, else the
    score itself; either way clipped to [0, 1], with NaN as 0.
    """
    mapping = getattr(tracker, "confidence", None)
    if callable(mapping):
        return clip_confidence(mapping(score))
    return clip_confidence(score)


def confidence_is_evidence(tracker) -> bool:
    """Whether ``tracker``'s confidence says the box is on the target (False: it only says found or lost)."""
    return bool(getattr(tracker, "confidence_is_evidence", True))


def ramp(score: float, floor: float, full: float) -> float:
    """Linear map of ``score`` from ``floor`` (0) to ``full`` (1), clipped; NaN is 0.

    Raises
    ------
    ValueError
        If ``floor >= full`` (the ramp would be empty or inverted).
    """
    if not floor < full:
        raise ValueError(f"confidence ramp needs floor < full, got floor {floor!r}, full {full!r}")
    if not math.isfinite(score):
        return 0.0 if math.isnan(score) or score < 0 else 1.0
    return min(max((score - floor) / (full - floor), 0.0), 1.0)
