"""KCF: the kernelized correlation filter (Henriques et al., TPAMI 2015), with HOG and a Gaussian kernel.

Kernel ridge regression over all cyclic shifts of one fHOG sample, solved in
the Fourier domain: alpha^ = y^ / (k^xx + lambda). One fixed-size window, no
scale estimation, the integer-cell peak of the response, as the authors' code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import fft as sfft

from .fhog import FHOG_CHANNELS, fhog_channels_first
from .frames import box_around
from .patches import extract_patch
from .params import refuse_invalid
from .peak import first_argmax_colmajor
from .peers import PSRPeer
from .result import TrackResult
from .windows import gaussian_label, hann_2d


@dataclass(frozen=True, kw_only=True)
class KCFParams:
    """KCF parameters; every default is the paper's (HOG column of its Table 2)."""

    padding: float = 1.5  # window side = (1 + this) * target side, per axis
    lam: float = 1e-4  # ridge regression regulariser lambda, unitless
    kernel_sigma: float = 0.5  # Gaussian kernel bandwidth sigma, on features normalised by their count
    output_sigma_factor: float = 0.1  # label sigma = this * sqrt(w*h) / cell_size, cells
    interp_factor: float = 0.02  # model update rate per frame, unitless
    cell_size: int = 4  # fHOG cell side, px
    resize_diagonal: float = 100.0  # a target with sqrt(w*h) >= this is tracked at half resolution, px
    # the flight stack's reading of the score (tracker.confidence); not part of the paper's tracker
    psr_main_lobe_rate: float = 0.225  # PSR main-lobe side as a fraction of sqrt(map cells)
    confidence_psr_floor: float = 8.0  # PSR at confidence 0 (UAV123 medians: target absent 6.3, lost 10.9), PSR units
    confidence_psr_full: float = 24.0  # PSR at confidence 1 (the first quartile on target), PSR units

    def __post_init__(self) -> None:
        checks = {"padding": self.padding >= 0, "lam": self.lam > 0, "kernel_sigma": self.kernel_sigma > 0,
                  "output_sigma_factor": self.output_sigma_factor > 0, "interp_factor": 0 < self.interp_factor <= 1,
                  "cell_size": self.cell_size >= 1, "resize_diagonal": self.resize_diagonal > 0,
                  "confidence_psr_floor/full": self.confidence_psr_floor < self.confidence_psr_full}
        refuse_invalid("KCFParams", checks)


def gaussian_correlation(xf: np.ndarray, x_energy: float, zf: np.ndarray, z_energy: float, sigma: float,
                         shape_hw: tuple[int, int]) -> np.ndarray:
    """Spectrum of the Gaussian kernel between ``z`` and every cyclic shift of ``x``.

    Parameters
    ----------
    xf, zf : ndarray, complex, shape (C, H, W // 2 + 1)
        ``rfft2`` of the two feature blocks.
    x_energy, z_energy : float
        sum(x ** 2) and sum(z ** 2) over every channel and cell.
    sigma : float
        Kernel bandwidth; distances are divided by the feature count C*H*W.
    shape_hw : (int, int)
        Spatial shape (H, W).

    Returns
    -------
    ndarray, complex128, shape (H, W // 2 + 1)
        rfft2 of k(d) = exp(-max(0, |z|^2 + |x|^2 - 2 (z * x)(d)) / (sigma^2 C H W)).
    """
    cross = sfft.irfft2(np.einsum("chw,chw->hw", zf, np.conj(xf)), s=shape_hw, workers=1)
    count = xf.shape[0] * shape_hw[0] * shape_hw[1]
    dist = np.maximum(x_energy + z_energy - 2.0 * cross, 0.0) / count
    return sfft.rfft2(np.exp(-dist / sigma**2), workers=1)


class KCFTracker(PSRPeer):
    """Kernelized correlation filter on gray fHOG (31 channels).

    Parameters
    ----------
    params : KCFParams
    name : str
        Registry name, reported in results.

    Its score is the PSR of the response; :meth:`confidence` ramps it onto
    the flight stack's 0-1 scale.
    """

    params_class = KCFParams
    default_name = "kcf"
    feature_names = ("fhog",)

    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        """Start tracking ``box`` (x, y, w, h, 1-based) in ``frame`` (uint8 BGR or gray)."""
        p = self.params
        image, self._target_hw = self._start(frame, box)
        # Large targets are tracked on the frame at half size, as the authors' code does (speed).
        self._half = math.sqrt(float(np.prod(self._target_hw))) >= p.resize_diagonal
        self.pos = self._to_working_pos(self.pos)
        target = self._target_hw / 2.0 if self._half else self._target_hw
        cell = p.cell_size
        self._window_hw = tuple(max(int(math.floor(v * (1.0 + p.padding))), 2 * cell) for v in target)
        self._cells = (self._window_hw[0] // cell, self._window_hw[1] // cell)
        sigma = math.sqrt(float(np.prod(target))) * p.output_sigma_factor / cell
        self._yf = sfft.rfft2(gaussian_label(self._cells, sigma), workers=1)
        self._cos = hann_2d(self._cells)
        self._feat = np.empty((FHOG_CHANNELS,) + self._cells, np.float32)
        x_sample = self._sample(self._gray(image))
        self._model_x = x_sample
        self._model_xf = sfft.rfft2(x_sample, workers=1)
        self._model_alphaf = self._solve(self._model_xf, float(np.sum(x_sample.astype(np.float64) ** 2)))
        return TrackResult(box=self._box(), score=float("nan"))

    def update(self, frame: np.ndarray) -> TrackResult:
        """Track one frame: detect at the last position, then train at the new one."""
        p = self.params
        image = self._gray(self._next(frame))
        z = self._sample(image)
        zf = sfft.rfft2(z, workers=1)
        kzf = gaussian_correlation(self._model_xf, float(np.sum(self._model_x.astype(np.float64) ** 2)), zf,
                                   float(np.sum(z.astype(np.float64) ** 2)), p.kernel_sigma, self._cells)
        response = sfft.irfft2(self._model_alphaf * kzf, s=self._cells, workers=1)
        row, col = first_argmax_colmajor(response)
        n_r, n_c = self._cells
        # displacements past half the window wrap around to negative ones
        dy = row - n_r if row + 1 > n_r / 2 else row
        dx = col - n_c if col + 1 > n_c / 2 else col
        self.pos = self.pos + p.cell_size * np.array([dy, dx], np.float64)
        shifted = np.fft.fftshift(response)
        score = self._psr(shifted)

        x_sample = self._sample(image)
        xf = sfft.rfft2(x_sample, workers=1)
        alphaf = self._solve(xf, float(np.sum(x_sample.astype(np.float64) ** 2)))
        r = p.interp_factor
        self._model_alphaf = (1 - r) * self._model_alphaf + r * alphaf
        self._model_xf = (1 - r) * self._model_xf + r * xf
        self._model_x = (1 - r) * self._model_x + r * x_sample
        return TrackResult(box=self._box(), score=float(score), response=shifted.astype(np.float32))

    # ----------------------------------------------------------------- helpers
    def _solve(self, xf: np.ndarray, energy: float) -> np.ndarray:
        """Kernel ridge regression in the Fourier domain: alpha^ = y^ / (k^xx + lambda)."""
        p = self.params
        kf = gaussian_correlation(xf, energy, xf, energy, p.kernel_sigma, self._cells)
        return self._yf / (kf + p.lam)

    def _gray(self, image: np.ndarray) -> np.ndarray:
        """A working image (H, W, C) as gray (H, W, 1) uint8, halved for large targets."""
        gray = image[:, :, 0] if image.shape[2] == 1 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if self._half:
            gray = cv2.resize(gray, ((gray.shape[1] + 1) // 2, (gray.shape[0] + 1) // 2),
                              interpolation=cv2.INTER_AREA)
        return gray[:, :, None]

    def _to_working_pos(self, pos: np.ndarray) -> np.ndarray:
        """1-based pixel centre on the frame -> on the working image (pixel areas halve)."""
        return pos / 2.0 + 0.25 if self._half else pos

    def _sample(self, image: np.ndarray) -> np.ndarray:
        """Windowed fHOG of the window around ``pos``, shape (31, H, W), float32."""
        patch = extract_patch(image, self.pos, self._window_hw, self._window_hw)
        fhog_channels_first(patch, self.params.cell_size, self._feat)
        return self._feat * self._cos

    def _box(self) -> tuple[float, float, float, float]:
        pos = 2.0 * self.pos - 0.5 if self._half else self.pos
        return box_around(pos, self._target_hw)
