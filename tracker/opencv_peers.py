"""OpenCV's trackers behind the common interface."""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from .errors import TrackerInputError, TrackerUnavailableError
from .frames import FrameGuard, check_box
from .result import TrackResult

# OpenCV trackers only say found / not found; on CPCF's PSRM scale that is its clamp (50) or 0, so one
# track-loss threshold serves every tracker.
FOUND_SCORE = 50.0

CONTRIB_PACKAGE = "opencv-contrib-python-headless"

# name -> (factory attribute names tried in order, package that provides it)
OPENCV_TRACKERS = {
    "csrt_opencv": (("TrackerCSRT_create", "legacy.TrackerCSRT_create"), CONTRIB_PACKAGE),
    "kcf_opencv": (("TrackerKCF_create", "legacy.TrackerKCF_create"), CONTRIB_PACKAGE),
    "mil": (("TrackerMIL_create",), "opencv-python-headless"),
}


def _lookup(attrs) -> Callable | None:
    for attr in attrs:
        obj = cv2
        for part in attr.split("."):
            obj = getattr(obj, part, None)
            if obj is None:
                break
        if obj is not None:
            return obj
    return None


def opencv_available(name: str) -> bool:
    """Whether the installed cv2 provides tracker ``name``."""
    return name in OPENCV_TRACKERS and _lookup(OPENCV_TRACKERS[name][0]) is not None


def _refusal(name: str) -> TrackerUnavailableError:
    pkg = OPENCV_TRACKERS[name][1]
    return TrackerUnavailableError(
        f"tracker {name!r} needs OpenCV's contrib modules: pip install {pkg} (in place of "
        f"opencv-python-headless); the installed cv2 {cv2.__version__} does not provide it")


def as_bgr(frame: np.ndarray) -> np.ndarray:
    """A uint8 (H, W), (H, W, 1) or (H, W, 3) frame as (H, W, 3) BGR."""
    if frame.ndim == 2 or frame.shape[2] == 1:
        return cv2.cvtColor(frame.reshape(frame.shape[:2]), cv2.COLOR_GRAY2BGR)
    return frame


class OpenCVTracker:
    """Adapter for ``cv2.Tracker*``: 1-based boxes in, 1-based boxes out.

    OpenCV works on 0-based integer rectangles: the init box is shifted by -1
    and rounded, the boxes it reports are shifted by +1.

    Parameters
    ----------
    name : {"csrt_opencv", "kcf_opencv", "mil"} or another registry name
    factory : callable() -> cv2 tracker, optional
        Builds the OpenCV tracker object (``init(image, rect)``,
        ``update(image) -> (ok, rect)``); defaults to the cv2 factory of
        ``name``. Injected by tests and by adapters with parameters.

    The score is only OpenCV's found flag (:data:`FOUND_SCORE` or 0), so
    :meth:`confidence` is 1 or 0 and ``confidence_is_evidence`` is False: MIL
    says found on every frame, on the target or not (:mod:`tracker.confidence`).
    """

    confidence_is_evidence = False

    def __init__(self, name: str, factory: Callable | None = None) -> None:
        if factory is None:
            if name not in OPENCV_TRACKERS:
                raise TrackerUnavailableError(f"unknown OpenCV tracker {name!r}")
            factory = _lookup(OPENCV_TRACKERS[name][0])
            if factory is None:
                raise _refusal(name)
        self.name = name
        # OpenCV's MIL draws its samples from an RNG it does not let us seed: runs with it are not repeatable
        self.deterministic = name != "mil"
        self._factory = factory
        self._guard = FrameGuard()
        self.features: list[str] = [f"opencv-{cv2.__version__}"]
        self._last_box: tuple[float, float, float, float] | None = None

    def _score(self, found: bool) -> float:
        """Confidence of an update: :data:`FOUND_SCORE` or 0 (OpenCV reports no score)."""
        return FOUND_SCORE if found else 0.0

    def confidence(self, score: float) -> float:
        """Found (1) or lost (0): the score is :data:`FOUND_SCORE` or 0."""
        return 1.0 if score >= 0.5 * FOUND_SCORE else 0.0

    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        frame = self._guard.start(frame)
        x, y, w, h = check_box(box, frame.shape[:2])
        self._tracker = self._factory()
        rect = (int(round(x - 1)), int(round(y - 1)), max(int(round(w)), 1), max(int(round(h)), 1))
        try:
            self._tracker.init(as_bgr(frame), rect)
        except cv2.error as exc:
            raise TrackerInputError(f"OpenCV {self.name} refused the init box {rect}: {exc.msg}") from None
        self._last_box = (x, y, w, h)
        return TrackResult(box=self._last_box)

    def update(self, frame: np.ndarray) -> TrackResult:
        frame = self._guard.check(frame)
        ok, rect = self._tracker.update(as_bgr(frame))
        if ok:
            x, y, w, h = (float(v) for v in rect)
            self._last_box = (x + 1.0, y + 1.0, w, h)
            return TrackResult(box=self._last_box, score=self._score(True))
        # OpenCV reports a loss; keep the last box so that metrics count a miss honestly.
        return TrackResult(box=self._last_box, score=self._score(False))
