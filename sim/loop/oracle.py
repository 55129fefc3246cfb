"""The oracle: the ground-truth box, as an upper bound that isolates control quality from tracking.

The oracle is the loop's own, internal path to the truth. It is not a
tracker object and cannot be built from a spec: the runner builds it when
asked for ``"oracle"`` and hands it the truth box of each frame with that
frame. Trackers built from specs sit behind
:class:`sim.loop.seam.InlineTracker` (built-ins only) or
:class:`~sim.loop.tracker_process.TrackerProcess`, whose ``submit`` takes no
truth at all. A user's tracker (an entry point or a module spec) always runs
in a ``TrackerProcess``, a process of its own that gets only frames and the
first box, so it cannot read the truth from this process's memory either;
that process keeps its user's rights (files on disk such as the annotations,
``/proc``), as ``docs/notes/plugins.md`` sets out.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from tracker.result import TrackResult

ORACLE_SCORE = 50.0  # found, on the found/lost scale of the OpenCV peers


class Oracle:
    """The tracker seam of the ground truth: ``submit`` frames with their truth, ``collect`` the truth back.

    Same contract as the tracker seams (results in submission order, one
    ``collect`` per ``submit``), so the loop runs one code path after submit.
    """

    name = "oracle"
    features = ["ground-truth"]
    deterministic = True
    diagnostics = False
    confidence_is_evidence = True  # its found flag is the truth itself

    def __init__(self) -> None:
        self._done: deque[TrackResult] = deque()
        self._closed = False

    @property
    def pending(self) -> int:
        """Frames submitted and not yet collected."""
        return len(self._done)

    @staticmethod
    def confidence(score: float) -> float:
        """1 while the target projects into the image (score :data:`ORACLE_SCORE`), 0 otherwise."""
        return 1.0 if score >= 0.5 * ORACLE_SCORE else 0.0

    def submit(self, k: int, frame: np.ndarray, init_box=None, *, truth_box) -> None:
        """Take frame ``k``'s truth as its result.

        Parameters
        ----------
        k : int
            Frame index, for messages.
        frame : ndarray
            The frame (unused: the oracle does not look).
        init_box : sequence of 4 float, optional
            (x, y, w, h), 1-based px, on a (re)initialising frame: returned as is.
        truth_box : sequence of 4 float
            (x, y, w, h), 1-based px, of the projected target on this frame;
            NaN when it does not project into the image.
        """
        if self._closed:
            raise RuntimeError("the oracle is closed")
        if init_box is not None:
            self._done.append(TrackResult(box=tuple(float(v) for v in init_box), score=ORACLE_SCORE, confidence=1.0))
            return
        box = np.asarray(truth_box, float) if truth_box is not None else np.full(4, math.nan)
        if not np.all(np.isfinite(box)):
            self._done.append(TrackResult(box=(math.nan,) * 4, score=0.0, confidence=0.0))
        else:
            self._done.append(TrackResult(box=tuple(float(v) for v in box), score=ORACLE_SCORE, confidence=1.0))

    def collect(self, timeout_s: float | None = None) -> tuple[TrackResult, float]:
        """The oldest submitted frame's result and its compute time (0 s)."""
        if not self._done:
            raise RuntimeError("collect() on the oracle with no frame submitted")
        return self._done.popleft(), 0.0

    def close(self) -> None:
        self._done.clear()
        self._closed = True

    def __enter__(self) -> "Oracle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
