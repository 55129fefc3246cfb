"""DSST-style one-dimensional scale filter over fHOG samples."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import fft as sfft

from .fhog import FHOG_CHANNELS, fhog_batch
from .patches import crop_resize_batch
from .windows import matlab_hann, resize_dft

# Scale samples need at least one 2x2 block of fHOG cells to have a norm.
_MIN_MODEL_CELLS = 2


def scale_factor_bounds(step: float, sample_side: float, frame_hw, base_hw) -> tuple[float, float]:
    """The admissible scale factors, as powers of ``step``.

    Parameters
    ----------
    step : float
        Ratio between neighbouring scales (> 1).
    sample_side : float
        Translation sample side at scale 1, px: the sample may shrink to 5 px.
    frame_hw : (int, int)
        Frame size, px.
    base_hw : (float, float)
        Target size at scale 1, px: it may grow to the frame's smaller ratio.

    Returns
    -------
    (min_factor, max_factor) : float
    """
    min_factor = step ** math.ceil(math.log(5.0 / sample_side) / math.log(step))
    ratio = min(frame_hw[0] / base_hw[0], frame_hw[1] / base_hw[1])
    return min_factor, step ** math.floor(math.log(ratio) / math.log(step))


def _is_flat(resp: np.ndarray) -> bool:
    """Whether a scale response (S,) is non-finite or flat to rounding: it then says nothing about scale."""
    return not np.all(np.isfinite(resp)) or resp.max() - resp.min() <= 1e-12 * max(abs(resp.max()), 1e-30)


class ScaleSampler:
    """fHOG samples of the target at a set of scale factors, and the admissible factor range.

    Parameters
    ----------
    factors : ndarray, shape (S,)
        Scale factors sampled around the current scale, in sample order.
    init_target_hw : (float, float)
        Initial target size in pixels (sets the sample size with ``model_max_area``).
    base_target_hw : (float, float)
        Target size at scale factor 1, in pixels.
    sample_side : float
        Translation sample side at scale 1, in pixels: the factor may not
        shrink it below 5 px.
    frame_hw : (int, int)
        Frame size in pixels: the factor may not grow the target past it.
    step : float
        Scale step; the admissible range is a power of it at each end.
    model_max_area : float
        Cap on the sample area, px^2.
    cell : int
        fHOG cell side, px.
    bgr : bool
        Frames are BGR colour images (fHOG then breaks channel ties as for RGB).
    """

    def __init__(self, factors: np.ndarray, init_target_hw, base_target_hw, sample_side, frame_hw, *,
                 step: float, model_max_area: float, cell: int, bgr: bool = False) -> None:
        self.factors = factors
        n_scales = factors.size
        area = float(init_target_hw[0] * init_target_hw[1])
        factor = min(1.0, math.sqrt(model_max_area / area))
        min_px = _MIN_MODEL_CELLS * cell
        self.model_hw = (max(int(math.floor(init_target_hw[0] * factor)), min_px),
                         max(int(math.floor(init_target_hw[1] * factor)), min_px))
        self.base_hw = np.asarray(base_target_hw, np.float64)
        self.min_factor, self.max_factor = scale_factor_bounds(step, sample_side, frame_hw, self.base_hw)
        self._cell = cell
        self._bgr = bgr
        mh, mw = self.model_hw
        self._patches: np.ndarray | None = None
        self._hog = np.empty((n_scales, FHOG_CHANNELS, mh // cell, mw // cell), np.float32)

    def clamp(self, factor: float) -> float:
        """``factor`` limited to the admissible range."""
        return float(min(max(factor, self.min_factor), self.max_factor))

    def features(self, image: np.ndarray, pos_yx, scale: float) -> np.ndarray:
        """fHOG of the target at ``scale`` times each factor, shape (S, F), float32 (a view of a reused buffer)."""
        n = self.factors.size
        if self._patches is None or self._patches.shape[-1] != image.shape[2]:
            self._patches = np.empty((n,) + self.model_hw + (image.shape[2],), np.uint8)
        # The same products as base_hw * (scale * factor) one scale at a time.
        sizes = np.floor(self.base_hw[None, :] * (scale * self.factors)[:, None]).astype(np.int64)
        crop_resize_batch(image, pos_yx, sizes, self._patches)
        fhog_batch(self._patches, self._cell, self._hog, self._bgr)
        return self._hog.reshape(n, -1)


class ScaleFilter(ScaleSampler):
    """DSST's 33-scale correlation filter that estimates the target's scale change.

    Parameters
    ----------
    init_target_hw, base_target_hw, sample_side, frame_hw, model_max_area, cell, bgr
        See :class:`ScaleSampler`.
    n_scales, step, sigma_factor, learning_rate, lam
        See :class:`tracker.params.CPCFParams`.
    zero_end_window : bool
        Window the scales with ``np.hanning`` (zero end points, as CPCF's
        reference) or, if False, with MATLAB's ``hann`` (as Staple's).
    """

    def __init__(self, init_target_hw, base_target_hw, sample_side, frame_hw, *, n_scales: int,
                 step: float, sigma_factor: float, learning_rate: float, model_max_area: float,
                 lam: float, cell: int, bgr: bool = False, zero_end_window: bool = True) -> None:
        centre = math.ceil(n_scales / 2)
        exps = centre - np.arange(1, n_scales + 1)
        super().__init__(step ** exps.astype(np.float64), init_target_hw, base_target_hw, sample_side, frame_hw,
                         step=step, model_max_area=model_max_area, cell=cell, bgr=bgr)
        sigma = math.sqrt(n_scales) * sigma_factor
        label = np.exp(-0.5 * (np.arange(1, n_scales + 1) - centre) ** 2 / sigma**2)
        self._label_f = np.fft.fft(label)
        self._window = (np.hanning(n_scales) if zero_end_window else matlab_hann(n_scales)).astype(np.float32)
        self._lr = learning_rate
        self._lam = lam
        self._xs = np.empty((n_scales, self._hog[0].size), np.float32)
        self._num: np.ndarray | None = None  # (n_scales, F) complex128
        self._den: np.ndarray | None = None  # (n_scales,) float64
        self._scores = np.empty(n_scales, np.complex128)
        self._last_key: tuple | None = None
        self._last_xsf: np.ndarray | None = None

    def _sample(self, image: np.ndarray, pos_yx, scale: float) -> np.ndarray:
        """Windowed scale sample spectrum, shape (n_scales, F), complex.

        Detection and the model update of one frame often sample the same
        floored position at an unchanged scale; the second call then reuses
        the first one's result.
        """
        key = (id(image), math.floor(pos_yx[0]), math.floor(pos_yx[1]), scale)
        if key == self._last_key:
            return self._last_xsf
        np.multiply(self.features(image, pos_yx, scale), self._window[:, None], out=self._xs)
        self._last_key, self._last_xsf = key, sfft.fft(self._xs, axis=0, workers=1)
        return self._last_xsf

    def update_model(self, image: np.ndarray, pos_yx, scale: float) -> None:
        """Blend a new sample at ``pos``/``scale`` into the filter (replace on first call).

        This is a frame's last use of ``image``, so the sample cache is
        dropped here: a later frame's array may reuse the same ``id``.
        """
        xsf = self._sample(image, pos_yx, scale)
        self._last_key = self._last_xsf = None
        first = self._num is None
        if first:
            self._num = np.empty(xsf.shape, np.complex128)
            self._den = np.empty(xsf.shape[0], np.float64)
        _blend_model(self._num, self._den, self._label_f, xsf, self._lr, first)

    def detect(self, image: np.ndarray, pos_yx, scale: float) -> float:
        """Return the new scale factor, clamped to the admissible range."""
        xsf = self._sample(image, pos_yx, scale)
        _filter_scores(self._num, xsf, self._den, self._lam, self._scores)
        resp = np.real(np.fft.ifft(self._scores))
        if _is_flat(resp):
            new = scale  # a flat response carries no scale information
        else:
            new = scale * self.factors[int(np.argmax(resp))]
        return self.clamp(new)


class FastScaleFilter(ScaleSampler):
    """fDSST's scale filter: few scales, compressed by QR, the response interpolated to more scales.

    ``n_scales`` samples spaced ``step ** (n_interp / n_scales)`` apart are
    projected onto an orthonormal basis of the scale template (QR, at most
    ``n_scales`` dimensions); the response is interpolated (zero-padded DFT)
    onto ``n_interp`` scales spaced ``step`` apart (Danelljan et al., TPAMI 2017).

    Parameters
    ----------
    init_target_hw, base_target_hw, sample_side, frame_hw, step, model_max_area, cell, bgr
        See :class:`ScaleSampler`.
    n_scales : int
        Scales sampled per frame.
    n_interp : int
        Scales the response is interpolated to.
    sigma_factor : float
        Label sigma = this * n_interp, in interpolated scale steps.
    learning_rate : float
        Template and denominator update rate.
    lam : float
        Regulariser.
    """

    def __init__(self, init_target_hw, base_target_hw, sample_side, frame_hw, *, n_scales: int, n_interp: int,
                 step: float, sigma_factor: float, learning_rate: float, model_max_area: float, lam: float,
                 cell: int, bgr: bool = False) -> None:
        below = (n_scales - 1) // 2
        exps = np.arange(-below, n_scales - below, dtype=np.float64) * n_interp / n_scales
        super().__init__(step ** exps, init_target_hw, base_target_hw, sample_side, frame_hw,
                         step=step, model_max_area=model_max_area, cell=cell, bgr=bgr)
        # Labels and interpolated factors are indexed by shift: index 0 is no scale change.
        shifted = np.roll(exps, -below)
        label = np.exp(-0.5 * shifted**2 / (n_interp * sigma_factor) ** 2)
        self._label_f = np.fft.fft(label)
        below_i = (n_interp - 1) // 2
        self.interp_factors = step ** np.roll(np.arange(-below_i, n_interp - below_i, dtype=np.float64), -below_i)
        self._n_interp = n_interp
        self._window = matlab_hann(n_scales)[:, None]
        self._lr = learning_rate
        self._lam = lam
        self._template: np.ndarray | None = None  # (S, F) float64, the blended samples
        self._basis: np.ndarray | None = None  # (F, k) float64, orthonormal
        self._num: np.ndarray | None = None  # (S, k) complex128
        self._den: np.ndarray | None = None  # (S,) float64

    def update_model(self, image: np.ndarray, pos_yx, scale: float) -> None:
        """Blend a new sample into the template, recompute the basis and the filter (replace on first call)."""
        xs = self.features(image, pos_yx, scale).astype(np.float64)
        first = self._template is None
        self._template = xs.copy() if first else (1 - self._lr) * self._template + self._lr * xs
        self._basis = np.linalg.qr(self._template.T, mode="reduced")[0]
        num_f = np.fft.fft(self._window * (self._template @ self._basis), axis=0)
        self._num = self._label_f[:, None] * np.conj(num_f)
        # Projecting the sample onto its own QR basis keeps all of its energy: |F(w x)|^2 summed over features.
        den = np.sum(np.abs(np.fft.fft(self._window * xs, axis=0)) ** 2, axis=1)
        self._den = den if first else (1 - self._lr) * self._den + self._lr * den

    def detect(self, image: np.ndarray, pos_yx, scale: float) -> float:
        """Return the new scale factor, clamped to the admissible range."""
        xsf = np.fft.fft(self._window * (self.features(image, pos_yx, scale).astype(np.float64) @ self._basis), axis=0)
        resp_f = np.sum(self._num * xsf, axis=1) / (self._den + self._lam)
        resp = np.real(np.fft.ifft(resize_dft(resp_f, (self._n_interp,))))
        if _is_flat(resp):
            return self.clamp(scale)  # a flat response carries no scale information
        return self.clamp(scale * self.interp_factors[int(np.argmax(resp))])


# The filter's arithmetic per scale in one pass each (the scale filter acts only through the argmax
# of its response, so float64 sums in a fixed order serve as well as numpy's).

@njit(cache=True)
def _blend_model(num, den, label_f, xsf, lr, first):
    """num = label_f conj(x), den = sum |x|^2 per scale; blended with rate lr unless ``first``.

    num : (S, F) complex128, den : (S,) float64, label_f : (S,) complex128, xsf : (S, F) complex64.
    """
    n_s, n_f = xsf.shape
    for s in range(n_s):
        label = label_f[s]
        energy = 0.0
        for f in range(n_f):
            x = xsf[s, f]
            value = label * np.complex128(x).conjugate()
            num[s, f] = value if first else (1.0 - lr) * num[s, f] + lr * value
            energy += np.float64(x.real) * x.real + np.float64(x.imag) * x.imag
        den[s] = energy if first else (1.0 - lr) * den[s] + lr * energy


@njit(cache=True)
def _filter_scores(num, xsf, den, lam, out):
    """out[s] = sum_f num[s, f] x[s, f] / (den[s] + lam): the scale response's spectrum."""
    n_s, n_f = xsf.shape
    for s in range(n_s):
        acc = 0j
        for f in range(n_f):
            acc += num[s, f] * np.complex128(xsf[s, f])
        out[s] = acc / (den[s] + lam)
