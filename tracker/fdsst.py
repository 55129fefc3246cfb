"""fDSST: the fast Discriminative Scale Space Tracker (Danelljan et al., TPAMI 2017).

A multi-channel correlation filter on gray + HOG for translation and a
separate one-dimensional filter for scale (:class:`tracker.scale.FastScaleFilter`).
The fast variant compresses the translation features (fHOG and gray, 32
channels) by PCA of the learnt template to 18, samples 17 scales and interpolates the
response onto 33, and interpolates the translation response from cells to
pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from .features import dsst_extractor
from .frames import box_around
from .patches import extract_patch
from .params import refuse_invalid
from .peak import first_argmax_colmajor, round_half_away
from .peers import PSRPeer
from .result import TrackResult
from .scale import FastScaleFilter
from .windows import gaussian_label, hann_2d, upsample_real


@dataclass(frozen=True, kw_only=True)
class FDSSTParams:
    """fDSST parameters; every default is the paper's (its reference code's)."""

    padding: float = 2.0  # translation window = (1 + this) * target size, per axis
    output_sigma_factor: float = 1.0 / 16.0  # label sigma = this * sqrt(cells(w) * cells(h)), cells
    lam: float = 1e-2  # regulariser of both filters, unitless
    learning_rate: float = 0.025  # template and denominator update rate of both filters, unitless
    num_compressed_dim: int = 18  # translation channels kept by the PCA (of 32: fHOG's 31 and gray)
    cell_size: int = 4  # feature cell side, px
    interpolate_response: bool = True  # upsample the translation response to pixels (else whole cells)
    translation_model_max_area: float = math.inf  # cap on the target area the filter is learnt at, px^2
    number_of_scales: int = 17  # scales sampled per frame
    number_of_interp_scales: int = 33  # scales the scale response is interpolated to
    scale_step: float = 1.02  # ratio between neighbouring interpolated scales
    scale_sigma_factor: float = 1.0 / 16.0  # scale label sigma = this * number_of_interp_scales, scale steps
    scale_model_max_area: float = 32.0 * 16.0  # scale sample area cap, px^2
    # the flight stack's reading of the score (tracker.confidence); not part of the paper's tracker
    psr_main_lobe_rate: float = 0.225  # PSR main-lobe side as a fraction of sqrt(map size)
    confidence_psr_floor: float = 10.0  # PSR at confidence 0 (UAV123 medians: target absent 7.1, lost 14.5), PSR units
    confidence_psr_full: float = 30.0  # PSR at confidence 1 (on target: first quartile 18, median 68), PSR units

    def __post_init__(self) -> None:
        checks = {"padding": self.padding >= 0, "lam": self.lam > 0, "learning_rate": 0 < self.learning_rate <= 1,
                  "output_sigma_factor": self.output_sigma_factor > 0,
                  "num_compressed_dim": 1 <= self.num_compressed_dim <= 32,
                  "cell_size": self.cell_size >= 1, "translation_model_max_area": self.translation_model_max_area > 0,
                  "number_of_scales": 1 <= self.number_of_scales <= self.number_of_interp_scales,
                  "scale_step": self.scale_step > 1, "scale_sigma_factor": self.scale_sigma_factor > 0,
                  "confidence_psr_floor/full": self.confidence_psr_floor < self.confidence_psr_full}
        refuse_invalid("FDSSTParams", checks)


class FDSSTTracker(PSRPeer):
    """Fast DSST: PCA-compressed translation filter and an interpolated 17/33-scale filter.

    Parameters
    ----------
    params : FDSSTParams
    name : str
        Registry name, reported in results.

    Its score is the PSR of the translation response; :meth:`confidence`
    ramps it onto the flight stack's 0-1 scale.
    """

    params_class = FDSSTParams
    default_name = "fdsst"
    feature_names = ("gray", "fhog")

    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        """Start tracking ``box`` (x, y, w, h, 1-based) in ``frame`` (uint8 BGR or gray)."""
        p = self.params
        image, target_hw = self._start(frame, box)
        self.scale = max(1.0, math.sqrt(float(np.prod(target_hw)) / p.translation_model_max_area))
        self._scale0 = self.scale
        self.base_hw = target_hw / self.scale
        cell = p.cell_size
        self._sample_hw = tuple(max(int(math.floor(v * (1.0 + p.padding))), 2 * cell) for v in self.base_hw)
        cells = (self._sample_hw[0] // cell, self._sample_hw[1] // cell)
        self._cells = cells
        self._interp_hw = (cells[0] * cell, cells[1] * cell) if p.interpolate_response else cells
        target_cells = np.floor(self.base_hw / cell)
        sigma = max(math.sqrt(float(np.prod(target_cells))), 1.0) * p.output_sigma_factor
        self._yf = sfft.rfft2(gaussian_label(cells, sigma), workers=1)
        self._cos = hann_2d(cells)
        self._extractor = dsst_extractor(cell)
        self._buf = self._extractor.allocate_hw(self._sample_hw)
        self._scale_filter = FastScaleFilter(
            target_hw, self.base_hw, min(self._sample_hw), image.shape[:2], n_scales=p.number_of_scales,
            n_interp=p.number_of_interp_scales, step=p.scale_step, sigma_factor=p.scale_sigma_factor,
            learning_rate=p.learning_rate, model_max_area=p.scale_model_max_area, lam=p.lam, cell=cell,
            bgr=self._is_color)
        self._template: np.ndarray | None = None
        self._train(image)
        self._scale_filter.update_model(image, self.pos, self.scale)
        return TrackResult(box=self._box(), score=float("nan"), scale=1.0)

    def update(self, frame: np.ndarray) -> TrackResult:
        """Track one frame: translation, then scale at the new position, then both models."""
        p = self.params
        image = self._next(frame)
        xtf = sfft.rfft2(self._project(self._sample(image)), workers=1)
        response = self._response(xtf)
        row, col = first_argmax_colmajor(response)
        disp = np.array([_signed_index(row, response.shape[0]), _signed_index(col, response.shape[1])], np.float64)
        if not p.interpolate_response:
            disp *= p.cell_size
        self.pos = self.pos + np.array([round_half_away(v) for v in disp * self.scale])
        shifted = np.fft.fftshift(response)
        score = self._psr(shifted)
        self.scale = self._scale_filter.detect(image, self.pos, self.scale)
        self._train(image)
        self._scale_filter.update_model(image, self.pos, self.scale)
        return TrackResult(box=self._box(), score=float(score), response=shifted.astype(np.float32),
                           scale=float(self.scale / self._scale0))

    # ----------------------------------------------------------------- helpers
    def _sample(self, image: np.ndarray) -> np.ndarray:
        """Gray + 31 fHOG channels of the window at ``pos`` and ``scale``, shape (32, h, w), float32 (reused)."""
        size = tuple(int(math.floor(v * self.scale)) for v in self._sample_hw)
        patch = extract_patch(image, self.pos, size, self._sample_hw)
        return self._extractor.compute(patch, self._buf, bgr=self._is_color)

    def _project(self, features: np.ndarray) -> np.ndarray:
        """PCA-compressed, cosine-windowed features, shape (k, h, w), float32 (as the paper's code)."""
        flat = features.reshape(features.shape[0], -1)
        return (self._projection.T @ flat).reshape((-1,) + features.shape[1:]) * self._cos

    def _response(self, xtf: np.ndarray) -> np.ndarray:
        """Unshifted translation response, upsampled to pixels when ``interpolate_response``, float64."""
        resp_f = np.einsum("khw,khw->hw", self._num, xtf) / (self._den + self.params.lam)
        cells = sfft.irfft2(resp_f, s=self._cells, workers=1)
        return cells if self._interp_hw == self._cells else upsample_real(cells, self._interp_hw)

    def _train(self, image: np.ndarray) -> None:
        """Blend the sample into the template, recompute the PCA basis, the numerator and the denominator."""
        p = self.params
        xl = self._sample(image)
        first = self._template is None
        lr = np.float32(p.learning_rate)
        self._template = xl.copy() if first else (1 - lr) * self._template + lr * xl
        data = self._template.reshape(xl.shape[0], -1).astype(np.float64)
        basis = np.linalg.svd(data @ data.T)[0]
        self._projection = np.ascontiguousarray(basis[:, :p.num_compressed_dim], np.float32)  # (32, k)
        self._num = self._yf * np.conj(sfft.rfft2(self._project(self._template), workers=1))
        xlf = sfft.rfft2(self._project(xl), workers=1)
        den = np.sum(xlf.real**2 + xlf.imag**2, axis=0)
        self._den = den if first else (1 - lr) * self._den + lr * den

    def _box(self) -> tuple[float, float, float, float]:
        return box_around(self.pos, self.base_hw * self.scale)


def _signed_index(i: int, n: int) -> int:
    """0-based index on a cyclic axis of ``n`` -> displacement in [-floor((n-1)/2), ceil((n-1)/2)]."""
    half = (n - 1) // 2
    return (i + half) % n - half
