"""Normalised cross-correlation template matching with a search window and a scale step.

The target's appearance is a grey template cut from the first box, slowly
blended with later confident matches. Each frame the template is matched
(OpenCV ``TM_CCOEFF_NORMED``) inside a window around the last box at three
sizes (1/step, 1, step) and the best peak wins; below ``hold_below`` the box
stays where it was. The score is the raw peak in [-1, 1]: near 1 on an
unchanged target, much lower on background. ``confidence`` maps it onto the
flight stack's [0, 1].

Limits, honestly: no motion model, no re-detection outside the window, and
blending lets the template drift onto the background over long occlusions.
It shows the plugin interface; it is not a competitive tracker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from tracker.errors import TrackerInputError
from tracker.result import TrackResult


@dataclass(frozen=True, kw_only=True)
class NCCParams:
    """NCC tracker settings."""

    search_scale: float = 2.5  # search window side / target side
    scale_step: float = 1.05  # relative size change tried each frame (1/step, 1, step)
    scale_penalty: float = 0.98  # a resized match's peak is multiplied by this, so the size changes only on evidence
    learning_rate: float = 0.05  # template blend weight of a confident match
    update_above: float = 0.6  # NCC peak needed to blend the match into the template
    hold_below: float = 0.3  # below this NCC peak the box stays where it was
    confidence_floor: float = 0.3  # NCC peak at confidence 0
    confidence_full: float = 0.8  # NCC peak at confidence 1
    min_side_px: int = 4  # smallest template side, px


class NCCTracker:
    """Template matching tracker (see the module docstring); a :class:`tracker.Tracker`."""

    name = "ncc"
    deterministic = True
    features = ["gray", "ncc"]

    def __init__(self, params: NCCParams | None = None) -> None:
        self.params = params or NCCParams()
        p = self.params
        self._scales = (1.0, 1.0 / p.scale_step, p.scale_step)  # 1.0 first: ties keep the size

    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        """Cut the template from ``box`` (x, y, w, h, 1-based px) on a (H, W, 3) BGR or (H, W) frame."""
        x, y, w, h = (float(v) for v in box)
        if not all(math.isfinite(v) for v in (x, y, w, h)) or w <= 0 or h <= 0:
            raise TrackerInputError(f"init box must be 4 finite numbers with positive w, h; got {box!r}")
        self._gray = np.empty(frame.shape[:2], np.float32)  # reused every frame
        gray = self._to_gray(frame)
        self._size = np.array([w, h])
        self._center = np.array([x - 1.0 + (w - 1.0) / 2.0, y - 1.0 + (h - 1.0) / 2.0])  # 0-based pixel centres
        side = self.params.min_side_px
        self._base = (max(int(round(w)), side), max(int(round(h)), side))  # template (width, height), px
        self._template = self._patch(gray, self._center, self._size, self._base)
        return TrackResult(box=(x, y, w, h))

    def update(self, frame: np.ndarray) -> TrackResult:
        """Match the template around the last box; returns the new box and the NCC peak as the score."""
        p = self.params
        gray = self._to_gray(frame)
        best_peak, best_rank, best_center, best_size = -math.inf, -math.inf, self._center, self._size
        for s in self._scales:
            size = self._size * s
            tw, th = (max(int(round(v)), p.min_side_px) for v in size)
            template = cv2.resize(self._template, (tw, th), interpolation=cv2.INTER_AREA)
            win = (max(int(round(size[0] * p.search_scale)), tw + 2), max(int(round(size[1] * p.search_scale)), th + 2))
            origin = np.round(self._center - (np.array(win) - 1.0) / 2.0)  # whole pixels: no resampling blur
            middle = origin + (np.array(win) - 1.0) / 2.0
            window = cv2.getRectSubPix(gray, win, (float(middle[0]), float(middle[1])))
            response = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
            np.nan_to_num(response, copy=False, nan=-1.0, posinf=-1.0, neginf=-1.0)  # flat patches
            _, peak, _, (px, py) = cv2.minMaxLoc(response)
            rank = peak if s == 1.0 else peak * p.scale_penalty
            if rank > best_rank:
                best_peak, best_rank, best_size = peak, rank, size
                best_center = origin + np.array([px, py]) + (np.array([tw, th]) - 1.0) / 2.0
        if best_peak >= p.hold_below:
            self._center, self._size = best_center, best_size
            if best_peak >= p.update_above:
                match = self._patch(gray, self._center, self._size, self._base)
                cv2.addWeighted(self._template, 1.0 - p.learning_rate, match, p.learning_rate, 0.0, dst=self._template)
        return TrackResult(box=self._box(), score=float(best_peak), scale=float(self._size[0] / self._base[0]))

    def confidence(self, score: float) -> float:
        """The NCC peak mapped linearly from ``confidence_floor`` (0) to ``confidence_full`` (1); NaN is 0."""
        if not math.isfinite(score):
            return 0.0
        p = self.params
        return min(max((score - p.confidence_floor) / (p.confidence_full - p.confidence_floor), 0.0), 1.0)

    # ------------------------------------------------------------------ helpers
    def _to_gray(self, frame: np.ndarray) -> np.ndarray:
        if frame.ndim == 3 and frame.shape[2] == 3:
            gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        else:
            gray = frame.reshape(frame.shape[:2])
        np.copyto(self._gray, gray, casting="unsafe")
        return self._gray

    @staticmethod
    def _patch(gray: np.ndarray, center: np.ndarray, size: np.ndarray, out_wh: tuple[int, int]) -> np.ndarray:
        """The (size) patch around ``center`` (borders replicated), resampled to ``out_wh``; float32."""
        wh = (max(int(round(size[0])), 1), max(int(round(size[1])), 1))
        patch = cv2.getRectSubPix(gray, wh, (float(center[0]), float(center[1])))
        return cv2.resize(patch, out_wh, interpolation=cv2.INTER_AREA)

    def _box(self) -> tuple[float, float, float, float]:
        w, h = float(self._size[0]), float(self._size[1])
        return (float(self._center[0]) - (w - 1.0) / 2.0 + 1.0, float(self._center[1]) - (h - 1.0) / 2.0 + 1.0, w, h)
