"""DSST-style one-dimensional scale filter over fHOG samples."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import fft as sfft

from .fhog import FHOG_CHANNELS, fhog_batch
from .patches import crop_resize_batch

# Scale samples need at least one 2x2 block of fHOG cells to have a norm.
_MIN_MODEL_CELLS = 2


class ScaleFilter:
    """33-scale correlation filter that estimates the target's scale change.

    Parameters
    ----------
    init_target_hw : (float, float)
        Initial target size in pixels.
    base_target_hw : (float, float)
        Target size at scale factor 1, in pixels.
    sample_side : int
        Translation sample side at scale 1, in pixels.
    frame_hw : (int, int)
        Frame size in pixels.
    n_scales, step, sigma_factor, learning_rate, model_max_area, lam, cell
        See :class:`tracker.params.CPCFParams`.
    bgr : bool
        Frames are BGR colour images (fHOG then breaks channel ties as for RGB).
    """

    def __init__(self, init_target_hw, base_target_hw, sample_side, frame_hw, *, n_scales: int,
                 step: float, sigma_factor: float, learning_rate: float, model_max_area: float,
                 lam: float, cell: int, bgr: bool = False) -> None:
        centre = math.ceil(n_scales / 2)
        exps = centre - np.arange(1, n_scales + 1)
        self.factors = step ** exps.astype(np.float64)
        sigma = math.sqrt(n_scales) * sigma_factor
        label = np.exp(-0.5 * (np.arange(1, n_scales + 1) - centre) ** 2 / sigma**2)
        self._label_f = np.fft.fft(label)
        self._window = np.hanning(n_scales).astype(np.float32)
        area = float(init_target_hw[0] * init_target_hw[1])
        factor = min(1.0, math.sqrt(model_max_area / area))
        min_px = _MIN_MODEL_CELLS * cell
        self.model_hw = (max(int(math.floor(init_target_hw[0] * factor)), min_px),
                         max(int(math.floor(init_target_hw[1] * factor)), min_px))
        self.base_hw = np.asarray(base_target_hw, np.float64)
        self.min_factor = step ** math.ceil(math.log(5.0 / sample_side) / math.log(step))
        ratio = min(frame_hw[0] / self.base_hw[0], frame_hw[1] / self.base_hw[1])
        self.max_factor = step ** math.floor(math.log(ratio) / math.log(step))
        self._lr = learning_rate
        self._lam = lam
        self._cell = cell
        self._bgr = bgr
        mh, mw = self.model_hw
        self._patches: np.ndarray | None = None
        self._hog = np.empty((n_scales, FHOG_CHANNELS, mh // cell, mw // cell), np.float32)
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
        n = self.factors.size
        if self._patches is None or self._patches.shape[-1] != image.shape[2]:
            self._patches = np.empty((n,) + self.model_hw + (image.shape[2],), np.uint8)
        # The same products as base_hw * (scale * factor) one scale at a time.
        sizes = np.floor(self.base_hw[None, :] * (scale * self.factors)[:, None]).astype(np.int64)
        crop_resize_batch(image, pos_yx, sizes, self._patches)
        fhog_batch(self._patches, self._cell, self._hog, self._bgr)
        np.multiply(self._hog.reshape(n, -1), self._window[:, None], out=self._xs)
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
        if not np.all(np.isfinite(resp)) or resp.max() - resp.min() <= 1e-12 * max(abs(resp.max()), 1e-30):
            new = scale  # a flat response carries no scale information
        else:
            new = scale * self.factors[int(np.argmax(resp))]
        return float(min(max(new, self.min_factor), self.max_factor))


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
