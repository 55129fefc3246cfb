"""What the built-in correlation-filter peers (kcf, fdsst, staple, bacf, strcf) share.

Their params, name and frame guard, the first frame's checks and working
image (:func:`tracker.frames.first_frame`, as CPCF's), and the score: the
response's peak-to-sidelobe ratio, ramped onto the flight stack's confidence.
"""

from __future__ import annotations

import numpy as np

from .confidence import ramp
from .frames import FrameGuard, first_frame, working_image
from .peak import psrm


class PSRPeer:
    """Base of the peers: holds ``params`` and ``name``, guards frames, scores and rates a response by its PSR.

    A subclass sets ``params_class`` (a frozen dataclass with
    ``psr_main_lobe_rate``, ``confidence_psr_floor`` and
    ``confidence_psr_full``), ``default_name`` and ``feature_names``.

    Parameters
    ----------
    params : the subclass's ``params_class``, optional
        Defaults to ``params_class()``.
    cn_table : ignored
        Only STRCF reads Color Names (accepted so that every peer is built alike).
    name : str, optional
        Registry name, reported in results (default ``default_name``).
    """

    confidence_is_evidence = True  # a sharp single peak is evidence of the target
    deterministic = True
    params_class: type
    default_name: str
    feature_names: tuple[str, ...] = ()

    def __init__(self, params=None, cn_table=None, name: str | None = None) -> None:
        self.params = self.params_class() if params is None else params
        self.name = self.default_name if name is None else name
        self.features: list[str] = list(self.feature_names)
        self.diagnostics = False  # nothing extra to log
        self._guard = FrameGuard()

    def _start(self, frame: np.ndarray, box) -> tuple[np.ndarray, np.ndarray]:
        """Check the first frame and box; set ``pos`` (box centre, row/col) and ``_is_color``.

        Returns
        -------
        image : ndarray, shape (H, W, C), uint8
            The frame's :func:`tracker.frames.working_image`.
        target_hw : ndarray, shape (2,), float64
            The box (height, width), px.
        """
        image, self._is_color, self.pos, target_hw = first_frame(self._guard, frame, box)
        return image, target_hw

    def _next(self, frame: np.ndarray) -> np.ndarray:
        """A later frame, checked against the first, as its working image (colour frames are not copied)."""
        return working_image(self._guard.check(frame), self._is_color)

    def confidence(self, score: float) -> float:
        """The PSR ``score`` on the 0-1 scale: linear from ``confidence_psr_floor`` to ``confidence_psr_full``."""
        return ramp(score, self.params.confidence_psr_floor, self.params.confidence_psr_full)

    def _psr(self, response: np.ndarray) -> float:
        """Peak-to-sidelobe ratio of a centred response map (NaN when it is flat)."""
        return float(psrm(response, self.params.psr_main_lobe_rate, 0.0))
