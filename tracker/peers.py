"""What the built-in correlation-filter peers (kcf, fdsst, staple) share: checked params, a frame guard, the PSR."""

from __future__ import annotations

import numpy as np

from .confidence import ramp
from .errors import TrackerInputError
from .frames import FrameGuard, box_centre, check_box
from .peak import psrm


def require_valid(owner: str, checks: dict[str, bool]) -> None:
    """Raise TrackerInputError naming every field of ``owner`` whose check is False."""
    bad = [name for name, ok in checks.items() if not ok]
    if bad:
        raise TrackerInputError(f"{owner}: invalid value for {', '.join(bad)}")


class PSRPeer:
    """Base of the peers: holds ``params`` and ``name``, guards frames, scores and rates a response by its PSR.

    A subclass sets ``params_class`` (a frozen dataclass with
    ``psr_main_lobe_rate``, ``confidence_psr_floor`` and
    ``confidence_psr_full``), ``default_name`` and ``feature_names``.
    """

    confidence_is_evidence = True  # a sharp single peak is evidence of the target
    params_class: type
    default_name: str
    feature_names: tuple[str, ...] = ()

    def __init__(self, params=None, name: str | None = None) -> None:
        self.params = self.params_class() if params is None else params
        self.name = self.default_name if name is None else name
        self.features: list[str] = list(self.feature_names)
        self.deterministic = True
        self._guard = FrameGuard()

    def _start(self, frame: np.ndarray, box) -> tuple[np.ndarray, np.ndarray]:
        """Check the first frame and box; set ``pos`` (box centre, row/col) and ``_bgr``.

        Returns the checked frame and the target size (h, w) in px, float64.
        """
        frame = self._guard.start(frame)
        x, y, w, h = check_box(box, frame.shape[:2])
        self._bgr = frame.ndim == 3 and frame.shape[2] == 3
        self.pos = box_centre(x, y, w, h)
        return frame, np.array([h, w], np.float64)

    def _working(self, frame: np.ndarray) -> np.ndarray:
        """A checked frame as (H, W, C) uint8 (a gray (H, W) frame gets a channel axis)."""
        return frame[:, :, None] if frame.ndim == 2 else frame

    def confidence(self, score: float) -> float:
        """The PSR ``score`` on the 0-1 scale: linear from ``confidence_psr_floor`` to ``confidence_psr_full``."""
        return ramp(score, self.params.confidence_psr_floor, self.params.confidence_psr_full)

    def _psr(self, response: np.ndarray) -> float:
        """Peak-to-sidelobe ratio of a centred response map (NaN when it is flat)."""
        return float(psrm(response, self.params.psr_main_lobe_rate, 0.0))
