"""Every tracker's own score mapped onto one confidence scale, 0 (no evidence of the target) to 1 (sure).

The flight stack never reads a tracker's raw score: it reads this confidence,
so one loss threshold serves every tracker.

- CPCF family (``cpcf``, ``cpcf_reference``, ``cpcf_paper``, ``srdcf``): the
  PSRM (peak-to-sidelobe ratio of the response map) mapped linearly from
  ``psrm_floor`` (0) to ``psrm_full`` (1) and clipped.
- OpenCV peers (``csrt``, ``kcf``, ``mil``): they only say found (score 50, the
  PSRM clamp, see ``tracker.opencv_peers.FOUND_SCORE``) or lost (0); found maps
  to 1 and lost to 0. MIL always says found, so for MIL the innovation gate and
  the plausibility checks carry the whole loss decision.
- ``nanotrack``: its raw Siamese classification score in [0, 1], mapped
  linearly from ``siamese_floor`` to ``siamese_full``.
- ``oracle``: 1 while the target projects into the image, 0 otherwise.
- ``score``: any other tracker (a plugin): its score is the confidence,
  clipped to [0, 1].

A NaN score (no result) is confidence 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CPCF_FAMILY = ("cpcf", "cpcf_reference", "cpcf_paper", "srdcf")
FOUND_FLAG = ("csrt", "kcf", "mil")
SIAMESE = ("nanotrack",)
ORACLE = ("oracle",)
SCORE = ("score",)  # trackers outside this table: the score itself is the confidence
FOUND_SCORE = 50.0  # what a found/lost tracker reports when found (tracker.opencv_peers.FOUND_SCORE)


@dataclass(frozen=True, kw_only=True)
class ConfidenceParams:
    """How raw tracker scores map onto the common 0-1 confidence."""

    psrm_floor: float = 2.0  # PSRM at confidence 0 (CPCF family), PSRM units; range [0, 100], below psrm_full
    psrm_full: float = 10.0  # PSRM at confidence 1, PSRM units; range (0, 100]
    # Siamese score at confidence 0 (nanotrack: 0.89 median with the target absent), 0-1; [0, 1], below siamese_full
    siamese_floor: float = 0.90
    siamese_full: float = 0.99  # Siamese score at confidence 1 (0.993 median on target), 0-1; range (0, 1]


def tracker_family(name: str) -> str:
    """"psrm", "found_flag", "siamese" or "oracle" for a tracker registry name; "score" for "score".

    Raises
    ------
    ValueError
        For a tracker whose score has no known mapping.
    """
    if name in CPCF_FAMILY:
        return "psrm"
    if name in FOUND_FLAG:
        return "found_flag"
    if name in SIAMESE:
        return "siamese"
    if name in ORACLE:
        return "oracle"
    if name in SCORE:
        return "score"
    raise ValueError(f"no confidence mapping for tracker {name!r}; known: "
                     f"{', '.join(CPCF_FAMILY + FOUND_FLAG + SIAMESE + ORACLE)}")


def _ramp(x: float, lo: float, hi: float) -> float:
    return min(max((x - lo) / (hi - lo), 0.0), 1.0)


def normalised_confidence(family: str, score: float, params: ConfidenceParams) -> float:
    """Confidence in [0, 1] of a raw ``score`` from a tracker of ``family``."""
    if not math.isfinite(score):
        return 0.0
    if family == "psrm":
        return _ramp(score, params.psrm_floor, params.psrm_full)
    if family == "siamese":
        return _ramp(score, params.siamese_floor, params.siamese_full)
    if family == "score":
        return min(max(score, 0.0), 1.0)
    if family in ("found_flag", "oracle"):
        return 1.0 if score >= 0.5 * FOUND_SCORE else 0.0
    raise ValueError(f"unknown tracker family {family!r}")
