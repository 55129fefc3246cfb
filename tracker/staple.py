"""Staple: a correlation filter and a colour-histogram model, merged (Bertinetto et al., CVPR 2016).

The template score is a DSST-like correlation filter on gray + HOG over a
fixed-area normalised window; the histogram score is the mean foreground
probability of the colour model (per-pixel fg / (fg + bg) from two 32^3
histograms) over a target-sized box. The two are merged linearly; scale
comes from DSST's 33-scale filter (:class:`tracker.scale.ScaleFilter`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import fft as sfft

from .features import DSST_CHANNELS, dsst_extractor
from .frames import box_around
from .patches import extract_patch
from .params import refuse_invalid
from .peak import first_argmax_colmajor, round_half_away
from .peers import PSRPeer
from .result import TrackResult
from .scale import ScaleFilter
from .windows import gaussian_label, hann_2d


@dataclass(frozen=True, kw_only=True)
class StapleParams:
    """Staple parameters; every default is the paper's (its reference code's)."""

    cell_size: int = 4  # HOG cell side of the translation and scale filters, px
    fixed_area: float = 150.0**2  # the background area is resized to this area, px^2
    n_bins: int = 32  # colour histogram bins per channel
    learning_rate_pwp: float = 0.04  # colour model update rate, unitless
    inner_padding: float = 0.2  # foreground = target shrunk by this * mean side, per axis
    output_sigma_factor: float = 1.0 / 16.0  # label sigma = this * sqrt(normalised target area) / cell, cells
    lam: float = 1e-3  # regulariser of both filters, unitless
    learning_rate_cf: float = 0.01  # correlation filter update rate, unitless
    merge_factor: float = 0.3  # weight of the colour score in the merged response, unitless
    num_scales: int = 33  # DSST scale samples
    scale_step: float = 1.02  # ratio between neighbouring scales
    scale_sigma_factor: float = 1.0 / 4.0  # scale label sigma = this * sqrt(num_scales), scale steps
    learning_rate_scale: float = 0.025  # scale filter update rate, unitless
    scale_model_max_area: float = 32.0 * 16.0  # scale sample area cap, px^2
    # the flight stack's reading of the score (tracker.confidence); not part of the paper's tracker
    psr_main_lobe_rate: float = 0.225  # PSR main-lobe side as a fraction of sqrt(map size)
    confidence_psr_floor: float = 7.0  # PSR at confidence 0 (UAV123 medians: target absent 6.6), PSR units
    confidence_psr_full: float = 20.0  # PSR at confidence 1 (about the median on target, 21), PSR units

    def __post_init__(self) -> None:
        checks = {"cell_size": self.cell_size >= 1, "fixed_area": self.fixed_area > 0,
                  "n_bins": 1 <= self.n_bins <= 256 and 256 % self.n_bins == 0,
                  "learning_rate_pwp": 0 < self.learning_rate_pwp <= 1, "inner_padding": 0 <= self.inner_padding < 1,
                  "output_sigma_factor": self.output_sigma_factor > 0, "lam": self.lam > 0,
                  "learning_rate_cf": 0 < self.learning_rate_cf <= 1, "merge_factor": 0 <= self.merge_factor <= 1,
                  "num_scales": self.num_scales >= 1, "scale_step": self.scale_step > 1,
                  "learning_rate_scale": 0 < self.learning_rate_scale <= 1,
                  "confidence_psr_floor/full": self.confidence_psr_floor < self.confidence_psr_full}
        refuse_invalid("StapleParams", checks)


def _round(v) -> np.ndarray:
    """MATLAB's round, element-wise, as int64."""
    return np.array([round_half_away(float(x)) for x in np.ravel(v)], np.int64)


class StapleTracker(PSRPeer):
    """Sum of template and pixel-wise learners.

    Parameters
    ----------
    params : StapleParams
    name : str
        Registry name, reported in results.

    Its score is the PSR of the correlation filter's (template) response,
    over the whole window; :meth:`confidence` ramps it onto the flight
    stack's 0-1 scale. The result's ``response`` is the merged map.
    """

    params_class = StapleParams
    default_name = "staple"
    feature_names = ("gray", "fhog", "colour-histogram")

    # ------------------------------------------------------------------ set-up
    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        """Start tracking ``box`` (x, y, w, h, 1-based) in ``frame`` (uint8 BGR or gray)."""
        p = self.params
        image, self.base_hw = self._start(frame, box)
        self._frame_hw = np.array(image.shape[:2], np.int64)
        self.scale = 1.0
        self._set_areas()
        # The normalised window and the score maps keep their first-frame sizes.
        self._norm_bg = _round(self._bg * self._resize)
        cell = p.cell_size
        self._cells = tuple(int(v) for v in self._norm_bg // cell)
        nb = self._norm_bg.astype(np.float64)
        self._norm_target = np.maximum(_round(0.75 * nb - 0.25 * nb[::-1]), 1)
        radius = int(np.min(np.floor((self._norm_bg - self._norm_target) / 2)))
        self._delta = 2 * max(radius, 0) + 1  # side of the square of displacements scored, normalised px
        self._norm_pwp = self._norm_target + self._delta - 1
        sigma = math.sqrt(float(np.prod(self._norm_target))) * p.output_sigma_factor / cell
        self._yf_conj = np.conj(sfft.rfft2(gaussian_label(self._cells, sigma), workers=1))
        self._hann = hann_2d(self._cells)
        self._extractor = dsst_extractor(cell)
        self._buf = self._extractor.allocate_hw(tuple(int(v) for v in self._norm_bg))
        self._scale_filter = ScaleFilter(
            self._norm_target, self.base_hw, float(np.min(self._bg)), image.shape[:2], n_scales=p.num_scales,
            step=p.scale_step, sigma_factor=p.scale_sigma_factor, learning_rate=p.learning_rate_scale,
            model_max_area=p.scale_model_max_area, lam=p.lam, cell=cell, bgr=self._is_color, zero_end_window=False)
        self._num = self._den = self._fg_hist = self._bg_hist = None
        self._mask_key: tuple | None = None
        self._train(image)
        return TrackResult(box=self._box(), score=float("nan"), scale=1.0)

    # --------------------------------------------------------------- per frame
    def update(self, frame: np.ndarray) -> TrackResult:
        """Track one frame: merged translation response, then scale, then all three models."""
        p = self.params
        image = self._next(frame)
        response = (1.0 - p.merge_factor) * self._template_response(image) \
            + p.merge_factor * self._histogram_response(image)
        row, col = first_argmax_colmajor(response)
        centre = (self._delta - 1) / 2.0
        self.pos = self.pos + (np.array([row, col], np.float64) - centre) / self._resize
        score = self._template_psr
        self.scale = self._scale_filter.detect(image, self.pos, self.scale)
        self._set_areas()
        self._train(image)
        return TrackResult(box=self._box(), score=float(score), response=response.astype(np.float32),
                           scale=float(self.scale))

    # ----------------------------------------------------------------- helpers
    def _set_areas(self) -> None:
        """Background and foreground areas (px, even margins) around the current target, and the resize factor."""
        p = self.params
        target = np.maximum(_round(self.base_hw * self.scale), 1)
        avg = float(target.sum()) / 2.0
        bg = np.minimum(_round(target + avg), self._frame_hw - 1)
        bg = bg - (bg - target) % 2
        fg = _round(target - avg * p.inner_padding)
        self._target, self._bg, self._fg = target, bg, fg + (bg - fg) % 2
        self._resize = math.sqrt(p.fixed_area / float(np.prod(self._bg)))

    def _patch(self, image: np.ndarray, size_hw, out_hw) -> np.ndarray:
        return extract_patch(image, self.pos, tuple(int(v) for v in size_hw), tuple(int(v) for v in out_hw))

    def _features_f(self, patch: np.ndarray) -> np.ndarray:
        """Spectrum of the windowed gray + 27 HOG channels, shape (28, Hc, Wc // 2 + 1), complex64."""
        feat = self._extractor.compute(patch, self._buf, bgr=self._is_color)[:DSST_CHANNELS]
        return sfft.rfft2(feat * self._hann, workers=1)

    def _template_response(self, image: np.ndarray) -> np.ndarray:
        """Correlation filter score per displacement, centred, upsampled to normalised px: (delta, delta)."""
        xtf = self._features_f(self._patch(image, self._bg, self._norm_bg))
        resp_f = np.einsum("chw,chw->hw", np.conj(self._num), xtf) / (self._den + self.params.lam)
        resp = sfft.irfft2(resp_f, s=self._cells, workers=1)
        # the score: the merged map is smoothed by the histogram term, its PSR tells a lost target less well
        self._template_psr = self._psr(np.fft.fftshift(resp))
        # The odd-sized square of whole-cell displacements that fits the scored area, centred on zero ...
        side = max(2 * ((self._delta // self.params.cell_size - 1) // 2) + 1, 1)
        half = side // 2
        rows = np.arange(-half, half + 1) % self._cells[0]
        cols = np.arange(-half, half + 1) % self._cells[1]
        crop = resp[np.ix_(rows, cols)].astype(np.float32)
        # ... resized onto the normalised pixel grid of the histogram score.
        return cv2.resize(crop, (self._delta, self._delta), interpolation=cv2.INTER_LINEAR).astype(np.float64)

    def _bins(self, patch: np.ndarray) -> np.ndarray:
        """Joint colour bin of each pixel, shape (h, w), int64."""
        p = self.params
        width = 256 // p.n_bins
        q = (patch // width).astype(np.int64)
        idx = q[..., 0]
        for c in range(1, patch.shape[2]):
            idx = idx + q[..., c] * p.n_bins**c
        return idx

    def _histogram_response(self, image: np.ndarray) -> np.ndarray:
        """Mean foreground probability over a target-sized box per displacement, (delta, delta)."""
        search = _round(self._norm_pwp / self._resize)
        patch = self._patch(image, search, self._norm_pwp)
        total = self._fg_hist + self._bg_hist
        ratio = np.divide(self._fg_hist, total, out=np.zeros_like(total), where=total > 0)
        likelihood = ratio[self._bins(patch)]
        sat = cv2.integral(likelihood)
        mh, mw = (int(v) for v in self._norm_target)
        n = self._delta
        box_sum = sat[mh:mh + n, mw:mw + n] - sat[:n, mw:mw + n] - sat[mh:mh + n, :n] + sat[:n, :n]
        return box_sum / (mh * mw)

    def _masks(self) -> tuple[np.ndarray, np.ndarray]:
        """Background (outside the target) and foreground (inner part) masks on the normalised window.

        They change only when the scale moves the areas: the last pair is reused.
        """
        key = (tuple(self._bg), tuple(self._fg), tuple(self._target))
        if key == self._mask_key:
            return self._mask_pair
        bg_h, bg_w = (int(v) for v in self._bg)
        out = (int(self._norm_bg[1]), int(self._norm_bg[0]))
        masks = []
        for inner, inside in ((self._target, False), (self._fg, True)):
            pad = np.maximum((self._bg - inner) // 2, 1)
            mask = np.full((bg_h, bg_w), 0 if inside else 1, np.uint8)
            mask[pad[0]:bg_h - pad[0], pad[1]:bg_w - pad[1]] = 1 if inside else 0
            masks.append(cv2.resize(mask, out, interpolation=cv2.INTER_NEAREST).astype(bool))
        self._mask_key, self._mask_pair = key, (masks[0], masks[1])
        return self._mask_pair

    def _train(self, image: np.ndarray) -> None:
        """Update the filter, the colour histograms and the scale filter at ``pos`` (replace on the first call)."""
        p = self.params
        patch = self._patch(image, self._bg, self._norm_bg)
        xtf = self._features_f(patch)
        n_cells = float(np.prod(self._cells))
        num = self._yf_conj * xtf / n_cells
        den = np.sum(xtf.real**2 + xtf.imag**2, axis=0) / n_cells
        bins = self._bins(patch)
        n_hist = p.n_bins ** patch.shape[2]
        bg_mask, fg_mask = self._masks()
        hists = [np.bincount(bins[m], minlength=n_hist) / max(int(m.sum()), 1) for m in (bg_mask, fg_mask)]
        if self._num is None:
            self._num, self._den = num, den
            self._bg_hist, self._fg_hist = hists
        else:
            r, c = p.learning_rate_cf, p.learning_rate_pwp
            self._num = (1 - r) * self._num + r * num
            self._den = (1 - r) * self._den + r * den
            self._bg_hist = (1 - c) * self._bg_hist + c * hists[0]
            self._fg_hist = (1 - c) * self._fg_hist + c * hists[1]
        self._scale_filter.update_model(image, self.pos, self.scale)

    def _box(self) -> tuple[float, float, float, float]:
        return box_around(self.pos, self.base_hw * self.scale)
