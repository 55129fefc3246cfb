"""What a tracker is to this project: the :class:`Tracker` protocol.

Any object with these two methods can fly in the closed loop, run in the
offline benchmark and in every sweep worker; no base class to inherit, no
registration beyond naming it (see :mod:`tracker.specs`).

Conventions
-----------
- **Frames** are ``uint8`` arrays of shape ``(H, W, 3)`` in BGR channel order
  (as OpenCV reads them). The loop always hands colour frames; the offline
  benchmark hands what the dataset holds, which for UAV123 is colour too.
  A tracker may keep a reference to a frame only until its method returns:
  the loop reuses the buffer.
- **Boxes** are ``(x, y, w, h)`` in pixels, **1-based** as in UAV123's
  annotations: the top-left pixel of the image is at ``(1, 1)``. A tracker
  that works 0-based (OpenCV) subtracts 1 on the way in and adds 1 on the
  way out. The box returned must be 4 floats; NaN means "no box".
- **Results** are :class:`tracker.result.TrackResult`; only ``box`` and
  ``score`` matter to the loop (``response``, ``scale`` and the CPCF extras
  are optional and default to "none").

Optional members
----------------
The loop reads these when present and uses the stated default otherwise:

``name: str``
    Shown in progress bars and logs (default: the spec it was built from).
``deterministic: bool``
    Whether the same frames give bit-identical results (default True).
    ``uavtrack check-tracker`` holds the tracker to it.
``features: list[str]``
    Feature names recorded in ``summary.json`` (default ``[]``).
``diagnostics: bool``
    Set to True when a log wants extra outputs (CPCF's consistency map).
``confidence(score: float) -> float``
    The tracker's own score mapped onto the flight stack's confidence in
    [0, 1] (0: no evidence of the target, 1: sure). Without it, the score
    itself is taken as the confidence, clipped to [0, 1], and NaN is 0. A
    tracker whose score is not on that scale (a PSRM, an NCC in [-1, 1])
    should define it, or the loss check cannot use its score.

The ground truth never reaches a tracker built from a spec: the loop's oracle
is a separate, internal path (:mod:`sim.loop.oracle`).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .result import TrackResult

REQUIRED_METHODS = ("initialize", "update")


@runtime_checkable
class Tracker(Protocol):
    """A single-object visual tracker.

    See the module docstring for the frame and box conventions and the
    optional members (``name``, ``deterministic``, ``features``,
    ``diagnostics``, ``confidence``).
    """

    def initialize(self, frame: np.ndarray, box: tuple[float, float, float, float]) -> TrackResult:
        """Start tracking the target in ``box`` on ``frame``.

        Parameters
        ----------
        frame : ndarray, (H, W, 3) uint8, BGR
        box : tuple of 4 float
            (x, y, w, h) of the target, 1-based px.

        Returns
        -------
        TrackResult
            Usually ``box`` itself, with a NaN score.
        """
        ...

    def update(self, frame: np.ndarray) -> TrackResult:
        """Locate the target on the next frame.

        Parameters
        ----------
        frame : ndarray, (H, W, 3) uint8, BGR, the same shape as the first frame

        Returns
        -------
        TrackResult
            ``box`` (x, y, w, h), 1-based px (NaN: no box), and ``score``
            (the tracker's own scale; see ``confidence``).
        """
        ...


def missing_methods(obj) -> list[str]:
    """Names of the :class:`Tracker` methods that ``obj`` lacks or has as non-callables."""
    return [m for m in REQUIRED_METHODS if not callable(getattr(obj, m, None))]
