"""The oracle tracker: the ground-truth box, as an upper bound that isolates control quality from tracking."""

from __future__ import annotations

import math

import numpy as np

from tracker.result import TrackResult

ORACLE_SCORE = 50.0  # found, on the found/lost scale of the OpenCV peers


class OracleTracker:
    """Returns the projected ground-truth box of the frame being tracked.

    The tracker seam (:mod:`sim.loop.tracker_process`) sets ``truth_box``
    with each frame it hands over, so the box always belongs to that frame:
    (4,) 1-based x, y, w, h px, NaN when the target does not project into the
    image.
    """

    name = "oracle"
    features = ["ground-truth"]
    deterministic = True
    confidence_is_evidence = True  # its found flag is the truth itself

    def __init__(self) -> None:
        self.truth_box: np.ndarray | None = None

    @staticmethod
    def confidence(score: float) -> float:
        """1 while the target projects into the image (score :data:`ORACLE_SCORE`), 0 otherwise."""
        return 1.0 if score >= 0.5 * ORACLE_SCORE else 0.0

    def initialize(self, frame, box) -> TrackResult:
        return TrackResult(box=tuple(float(v) for v in box), score=ORACLE_SCORE)

    def update(self, frame) -> TrackResult:
        box = self.truth_box
        if box is None or not np.all(np.isfinite(box)):
            return TrackResult(box=(math.nan,) * 4, score=0.0)
        return TrackResult(box=tuple(float(v) for v in box), score=ORACLE_SCORE)
