"""An appearance check for trackers that only say found or lost: does the box still hold what was initialised?

OpenCV's MIL reports found on every frame, on the car or on a wall, and its
box can slide off the target while moving as the target could
(:mod:`tracker.confidence`). :class:`AppearanceConfidence` wraps such a
tracker and leaves its boxes alone; it only replaces the score with a
measure of how much the box's content looks like the target did at
initialisation, so the flight stack's confidence (``confidence(score)``)
carries evidence the inner tracker does not have.

Two cues, combined linearly (:class:`AppearanceParams`):

colour
    A hue-saturation histogram of the box (pixels too grey or too dark for a
    hue go to a few brightness bins; "dark" and those bins are relative to
    the scene's brightness at initialisation, so a night scene keeps its
    hues), weighted towards the box centre, and
    one of the ring around it. Each bin's *target likelihood* is
    ``p_box / (p_box + p_ring)``; a box's colour score is the weighted mean
    likelihood of its pixels, placed between the ring's (0) and the initial
    box's (1). A box slid onto the background scores like the ring: about 0.
    Hue and saturation do not change when the light gets brighter or darker.
template
    The box's grey content at a fixed size against a template of it, by
    normalised cross-correlation (the best over a few pixels of shift, as
    the inner box need not sit where the template was cut). It is
    invariant to brightness and contrast, not to the target turning in the
    image, which is why it has the smaller weight; when the target's colours
    do not stand out from its ring (contrast below ``min_contrast``) it is
    the only cue.

The model adapts slowly, only on confident frames, and is anchored to the
initial appearance (half of it is always the first frame's), so a box that
drifts off the target slowly does not teach the model the background.

The wrapper's ``score`` is the combined similarity in [0, 1] on frames the
inner tracker calls found, and 0 when it calls lost;
:meth:`AppearanceConfidence.confidence` ramps it onto the flight stack's
scale. ``confidence_is_evidence`` stays False: a colour and a template
match are evidence against a box on the background, but a patch of the
background with the target's colours (another car of the same paint) can
still pass them, so the flight stack keeps the stricter recovery rules of
found/lost trackers on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .confidence import confidence_of, ramp
from .errors import TrackerInputError
from .frames import FrameGuard, check_box
from .result import TrackResult


@dataclass(frozen=True, kw_only=True)
class AppearanceParams:
    """The appearance model and how its similarity becomes a confidence."""

    grid: int = 32  # side of the nearest-pixel sample grid over the box (and over the ring), samples; range [8, 256]
    hue_bins: int = 12  # hue bins of the colour histogram (30 deg each: a car's paint falls in one or two)
    sat_bins: int = 3  # saturation bins above min_saturation
    grey_bins: int = 4  # brightness bins for pixels without a reliable hue (grey, white, black, shadow)
    min_saturation: float = 0.25  # below this saturation (0-1) a pixel's hue is noise: it goes to a brightness bin
    # ... and so do pixels darker than this fraction of the reference brightness: a dark pixel's hue is noise
    min_value: float = 0.15  # range [0, 1)
    # the reference brightness: this percentile of HSV V over the box and its ring at initialisation (night: ~35,
    # day: ~200 of 255); the grey bins split [0, reference] evenly, brighter pixels join the top one
    value_percentile: float = 95.0  # range (0, 100]
    ring_scale: float = 2.0  # the background ring is this times the box's sides, minus the box; > 1
    likelihood_eps: float = 0.002  # added to p_box + p_ring: a bin seen once in the box is not sure target evidence
    min_contrast: float = 0.1  # the colour cue counts only if the box's mean likelihood beats the ring's by this
    template_side: int = 24  # the grey template's side, px (a car's outline and windows survive at 24 px)
    template_shift: int = 2  # the template is matched over +-this many template pixels of shift
    colour_weight: float = 0.6  # weight of the colour cue in the similarity; the template cue gets the rest
    learning_rate: float = 0.02  # weight of each confident frame in the adapted model (half-life ~35 frames)
    anchor: float = 0.5  # share of the initial model that never fades: slow drift cannot teach the background
    update_min: float = 0.6  # the model learns only from frames whose similarity is at least this, 0-1
    # similarity -> confidence: with mil's boxes on orbit_viewpoint 0.76-0.93 on the car (5th-95th pct), at most
    # 0.29 off it; on night_low_light 0.71 and up on the car (5th pct)
    confidence_floor: float = 0.25  # similarity mapped to confidence 0
    confidence_full: float = 0.6  # similarity mapped to confidence 1

    def __post_init__(self) -> None:
        checks = {
            "grid": 8 <= self.grid <= 256, "hue_bins": self.hue_bins >= 1, "sat_bins": self.sat_bins >= 1,
            "grey_bins": self.grey_bins >= 1, "min_saturation": 0.0 <= self.min_saturation < 1.0,
            "min_value": 0.0 <= self.min_value < 1.0, "value_percentile": 0.0 < self.value_percentile <= 100.0,
            "ring_scale": self.ring_scale > 1.0,
            "likelihood_eps": self.likelihood_eps > 0.0, "min_contrast": 0.0 <= self.min_contrast < 1.0,
            "template_side": 4 <= self.template_side <= 128, "template_shift": 0 <= self.template_shift,
            "colour_weight": 0.0 <= self.colour_weight <= 1.0, "learning_rate": 0.0 <= self.learning_rate <= 1.0,
            "anchor": 0.0 <= self.anchor <= 1.0, "update_min": 0.0 <= self.update_min <= 1.0,
            "confidence_floor": self.confidence_floor < self.confidence_full,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise TrackerInputError(f"AppearanceParams: out of range: {', '.join(bad)}")

    @property
    def bins(self) -> int:
        """Number of colour histogram bins."""
        return self.hue_bins * self.sat_bins + self.grey_bins


def _kernel(n: int) -> np.ndarray:
    """(n, n) Epanechnikov weights over a box's sample grid: the centre counts most, the corners nothing."""
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    r2 = c[:, None] ** 2 + c[None, :] ** 2
    return np.maximum(1.0 - r2 / 2.0, 0.0)


class _Sampler:
    """Colour bin indices and grey patches of boxes on one frame (1-based boxes, nearest / area sampling)."""

    def __init__(self, p: AppearanceParams, frame: np.ndarray) -> None:
        self.p = p
        self.frame = frame if frame.ndim == 3 and frame.shape[2] == 3 else cv2.cvtColor(
            frame.reshape(frame.shape[:2]), cv2.COLOR_GRAY2BGR)
        self.h, self.w = self.frame.shape[:2]

    def hsv(self, box, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """HSV (G, G, 3) int (H 0-179, S and V 0-255) and in-image mask (G, G) of the grid over ``box`` scaled."""
        x, y, w, h = box
        n = self.p.grid
        w2, h2 = w * scale, h * scale
        x0, y0 = x - 1 + (w - w2) / 2, y - 1 + (h - h2) / 2  # 0-based continuous corner
        cols = np.floor(x0 + (np.arange(n) + 0.5) * w2 / n).astype(np.int64)
        rows = np.floor(y0 + (np.arange(n) + 0.5) * h2 / n).astype(np.int64)
        valid = ((rows >= 0) & (rows < self.h))[:, None] & ((cols >= 0) & (cols < self.w))[None, :]
        patch = self.frame[np.ix_(np.clip(rows, 0, self.h - 1), np.clip(cols, 0, self.w - 1))]
        return cv2.cvtColor(np.ascontiguousarray(patch), cv2.COLOR_BGR2HSV).astype(np.int64), valid

    def bins(self, box, v_ref: float, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Bin index (G, G) int and in-image mask (G, G) bool of the grid over ``box`` scaled about its centre.

        ``v_ref`` is the scene's reference brightness (HSV V, 0-255): the dark
        threshold and the grey bins are fractions of it, so a night scene
        (V 10-40 on the car) keeps its hues.
        """
        hsv, valid = self.hsv(box, scale)
        p = self.p
        hue, sat, val = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        s_min = p.min_saturation * 255.0
        chroma = (sat >= s_min) & (val >= p.min_value * v_ref)
        hue_bin = np.minimum(hue * p.hue_bins // 180, p.hue_bins - 1)
        sat_bin = np.minimum(((sat - s_min) * p.sat_bins / (256.0 - s_min)).astype(np.int64), p.sat_bins - 1)
        grey_bin = p.hue_bins * p.sat_bins + np.minimum((val * p.grey_bins / v_ref).astype(np.int64), p.grey_bins - 1)
        return np.where(chroma, hue_bin * p.sat_bins + np.maximum(sat_bin, 0), grey_bin), valid

    def grey(self, box, side: int) -> np.ndarray:
        """(side, side) float32 grey content of ``box`` (area-averaged; outside the image is 0)."""
        x, y, w, h = box
        x0, y0 = int(math.floor(x - 1)), int(math.floor(y - 1))
        x1, y1 = max(int(math.ceil(x - 1 + w)), x0 + 1), max(int(math.ceil(y - 1 + h)), y0 + 1)
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, self.w), min(y1, self.h)
        if cx1 <= cx0 or cy1 <= cy0:
            return np.zeros((side, side), np.float32)
        crop = cv2.cvtColor(np.ascontiguousarray(self.frame[cy0:cy1, cx0:cx1]), cv2.COLOR_BGR2GRAY)  # the crop only
        crop = cv2.copyMakeBorder(crop, cy0 - y0, y1 - cy1, cx0 - x0, x1 - cx1, cv2.BORDER_CONSTANT, value=0)
        return cv2.resize(crop, (side, side), interpolation=cv2.INTER_AREA).astype(np.float32)


class AppearanceModel:
    """The target's colour and template model, and the similarity of a box to it.

    Parameters
    ----------
    params : AppearanceParams
    """

    def __init__(self, params: AppearanceParams = AppearanceParams()) -> None:
        self.p = params
        self._kernel = _kernel(params.grid)
        self._kernel_sum = float(self._kernel.sum())
        g = params.grid
        inner = np.abs((np.arange(g) + 0.5) / g * 2.0 - 1.0) < 1.0 / params.ring_scale
        self._ring = ~(inner[:, None] & inner[None, :])  # ring samples of the grid over the scaled box
        self.parts = (math.nan, math.nan)  # the latest (colour, template) cues, for logs and tests

    def _hist(self, idx: np.ndarray, weights: np.ndarray) -> np.ndarray:
        h = np.bincount(idx.ravel(), weights=weights.ravel(), minlength=self.p.bins)
        total = h.sum()
        return h / total if total > 0 else h

    def _box_hist(self, s: _Sampler, box) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx, valid = s.bins(box, self._v_ref)
        weights = self._kernel * valid
        return self._hist(idx, weights), idx, weights

    def _ring_hist(self, s: _Sampler, box) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx, valid = s.bins(box, self._v_ref, self.p.ring_scale)
        weights = (self._ring & valid).astype(np.float64)
        return self._hist(idx, weights), idx, weights

    def _template_patch(self, s: _Sampler, box) -> np.ndarray:
        """Grey content of ``box`` widened by the search shift on each side: (side + 2 shift) squared."""
        p = self.p
        x, y, w, h = box
        grow = 1.0 + 2.0 * p.template_shift / p.template_side
        wide = (x - (grow - 1) * w / 2, y - (grow - 1) * h / 2, w * grow, h * grow)
        return s.grey(wide, p.template_side + 2 * p.template_shift)

    def _cut(self, patch: np.ndarray) -> np.ndarray:
        k = self.p.template_shift
        return patch[k:patch.shape[0] - k, k:patch.shape[1] - k].copy()

    def _likelihood(self) -> np.ndarray:
        a = self.p.anchor
        fg = a * self._fg0 + (1 - a) * self._fg
        bg = a * self._bg0 + (1 - a) * self._bg
        return fg / (fg + bg + self.p.likelihood_eps)

    def initialize(self, frame: np.ndarray, box) -> None:
        """Learn the target's appearance in ``box`` (1-based x, y, w, h) on ``frame`` (H, W, 3) uint8 BGR."""
        s = _Sampler(self.p, frame)
        hsv, valid = s.hsv(box, self.p.ring_scale)
        v = hsv[..., 2][valid]
        # the brightness of the target and its surroundings; at least 8 (of 255) so that a black frame has bins
        self._v_ref = max(float(np.percentile(v, self.p.value_percentile)) if v.size else 0.0, 8.0)
        self._fg0, fg_idx, fg_w = self._box_hist(s, box)
        self._bg0, bg_idx, bg_w = self._ring_hist(s, box)
        self._fg, self._bg = self._fg0.copy(), self._bg0.copy()
        lik = self._likelihood()
        self._m_fg = float((lik[fg_idx] * fg_w).sum() / self._kernel_sum)
        self._m_bg = float((lik[bg_idx] * bg_w).sum() / max(bg_w.sum(), 1e-12))
        self._template0 = self._cut(self._template_patch(s, box))
        self._template = self._template0.copy()
        self.parts = (1.0, 1.0)

    def _colour(self, lik: np.ndarray, idx: np.ndarray, weights: np.ndarray) -> float:
        m = float((lik[idx] * weights).sum() / self._kernel_sum)  # outside the image counts as not the target
        return min(max((m - self._m_bg) / (self._m_fg - self._m_bg), 0.0), 1.0)

    def _ncc(self, patch: np.ndarray) -> float:
        best = -1.0
        for template in (self._template0, self._template):
            r = cv2.matchTemplate(patch, template, cv2.TM_CCOEFF_NORMED)
            r = np.nan_to_num(r, nan=0.0, posinf=0.0, neginf=0.0)  # a flat patch has no correlation
            best = max(best, float(r.max()))
        return min(max(best, 0.0), 1.0)

    def similarity(self, frame: np.ndarray, box) -> float:
        """How much ``box`` on ``frame`` looks like the target, 0-1; learns from it when it is similar enough.

        Parameters
        ----------
        frame : ndarray, (H, W, 3) uint8, BGR
        box : tuple of 4 float
            (x, y, w, h), 1-based px; a non-finite or empty box is 0.
        """
        if not all(math.isfinite(float(v)) for v in box) or box[2] <= 0 or box[3] <= 0:
            self.parts = (0.0, 0.0)
            return 0.0
        p = self.p
        s = _Sampler(p, frame)
        h_box, fg_idx, fg_w = self._box_hist(s, box)
        lik = self._likelihood()
        contrast = self._m_fg - self._m_bg
        colour = self._colour(lik, fg_idx, fg_w) if contrast >= p.min_contrast else math.nan
        patch = self._template_patch(s, box)
        ncc = self._ncc(patch)
        self.parts = (colour, ncc)
        # a target whose colours the background shares has only its template to go by
        sim = ncc if math.isnan(colour) else p.colour_weight * colour + (1 - p.colour_weight) * ncc
        if sim >= p.update_min and p.learning_rate > 0:
            self._learn(s, box, h_box, fg_idx, fg_w, patch)
        return sim

    def _learn(self, s: _Sampler, box, h_box, fg_idx, fg_w, patch) -> None:
        eta = self.p.learning_rate
        h_ring, bg_idx, bg_w = self._ring_hist(s, box)
        self._fg += eta * (h_box - self._fg)
        self._bg += eta * (h_ring - self._bg)
        lik = self._likelihood()
        m_fg = float((lik[fg_idx] * fg_w).sum() / self._kernel_sum)
        m_bg = float((lik[bg_idx] * bg_w).sum() / max(bg_w.sum(), 1e-12))
        self._m_fg += eta * (m_fg - self._m_fg)
        self._m_bg += eta * (m_bg - self._m_bg)
        self._template += eta * (self._cut(patch) - self._template)


class AppearanceConfidence:
    """A tracker whose confidence is its inner tracker's found flag AND an appearance check of its box.

    The boxes are the inner tracker's, unchanged. The score is the box's
    similarity to the target's appearance at initialisation
    (:class:`AppearanceModel`, 0-1) when the inner tracker's own confidence
    says found (>= 0.5), else 0; :meth:`confidence` ramps it from
    ``params.confidence_floor`` to ``confidence_full``.

    Parameters
    ----------
    inner : Tracker
        The tracker that draws the boxes (``initialize``, ``update``; its
        ``name``, ``deterministic`` and ``features`` pass through).
    params : AppearanceParams, optional
    """

    # the appearance check is evidence against a box on the background, not proof of the target (module docstring)
    confidence_is_evidence = False

    def __init__(self, inner, params: AppearanceParams = AppearanceParams()) -> None:
        self.inner = inner
        self.params = params
        self.model = AppearanceModel(params)
        self._guard = FrameGuard()

    @property
    def name(self) -> str:
        return getattr(self.inner, "name", type(self.inner).__name__)

    @property
    def deterministic(self) -> bool:
        return bool(getattr(self.inner, "deterministic", True))

    @property
    def features(self) -> list[str]:
        return list(getattr(self.inner, "features", [])) + ["appearance-confidence"]

    def confidence(self, score: float) -> float:
        """The appearance similarity ``score`` ramped from ``confidence_floor`` (0) to ``confidence_full`` (1)."""
        return ramp(score, self.params.confidence_floor, self.params.confidence_full)

    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        result = self.inner.initialize(frame, box)
        frame = self._guard.start(frame)
        self.model.initialize(frame, check_box(box, frame.shape[:2]))
        return result

    def update(self, frame: np.ndarray) -> TrackResult:
        result = self.inner.update(frame)
        frame = self._guard.check(frame)
        found = confidence_of(self.inner, result.score) >= 0.5
        # the model sees every found box (it learns only from similar ones); a lost one scores 0
        score = self.model.similarity(frame, result.box) if found else 0.0
        return TrackResult(box=result.box, score=score, response=result.response,
                           shifted_response=result.shifted_response, consistency_map=result.consistency_map,
                           h_k=result.h_k, scale=result.scale)
