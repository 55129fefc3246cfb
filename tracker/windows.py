"""What the correlation filters build once per target: cosine windows, Gaussian labels, DFT resampling."""

from __future__ import annotations

import numpy as np
from scipy import fft as sfft

from .peak import signed_frequencies


def matlab_hann(n: int) -> np.ndarray:
    """MATLAB's ``hann(n)``: 0.5 (1 - cos(2 pi k / (n + 1))), k = 1..n, shape (n,), float64.

    Unlike ``np.hanning`` it has no zero end points: the outermost cells
    still count.
    """
    return np.hanning(n + 2)[1:-1]


def hann_2d(shape_hw: tuple[int, int], zero_ends: bool = False) -> np.ndarray:
    """The separable cosine window over an (H, W) feature map, float32.

    The outer product of two :func:`matlab_hann` windows, or with
    ``zero_ends`` of two ``np.hanning`` ones (the SRDCF family's: CPCF, BACF,
    STRCF).
    """
    hann = np.hanning if zero_ends else matlab_hann
    return (hann(int(shape_hw[0]))[:, None] * hann(int(shape_hw[1]))[None, :]).astype(np.float32)


def gaussian_label(shape_hw: tuple[int, int], sigma: float) -> np.ndarray:
    """Gaussian of ``sigma`` cells peaking at index (0, 0) with circular wrap, shape (H, W), float64.

    Index (i, j) stands for the displacement given by :func:`signed_frequencies`.
    """
    ky = signed_frequencies(int(shape_hw[0]))
    kx = signed_frequencies(int(shape_hw[1]))
    return np.exp(-0.5 * (ky[:, None] ** 2 + kx[None, :] ** 2) / sigma**2)


def resize_dft(spectrum: np.ndarray, size: tuple[int, ...]) -> np.ndarray:
    """Resample a signal by zero-padding (or cropping) its DFT over the last ``len(size)`` axes.

    The first ceil(m/2) and last floor((m-1)/2) coefficients (m the smaller
    of the two lengths) are kept and scaled by new/old length, as
    Danelljan's ``resizeDFT``/``resizeDFT2``: the inverse DFT is the band
    limited interpolation of the signal on ``size`` points (an even-length
    input loses its Nyquist term).

    Parameters
    ----------
    spectrum : ndarray, complex, shape (..., n_1, .., n_k)
    size : tuple of k int

    Returns
    -------
    ndarray, complex128, shape (..., size_1, .., size_k)
    """
    axes = range(spectrum.ndim - len(size), spectrum.ndim)
    out = spectrum.astype(np.complex128)
    for axis, new in zip(axes, size):
        old = out.shape[axis]
        m = min(old, new)
        head, tail = (m + 1) // 2, (m - 1) // 2
        shape = list(out.shape)
        shape[axis] = new
        resized = np.zeros(shape, np.complex128)
        src = np.moveaxis(out, axis, -1)
        dst = np.moveaxis(resized, axis, -1)
        dst[..., :head] = src[..., :head]
        if tail:
            dst[..., new - tail:] = src[..., old - tail:]
        out = resized * (new / old)
    return out


def upsample_real(image: np.ndarray, size_hw: tuple[int, int]) -> np.ndarray:
    """Band-limited interpolation of a real map onto ``size_hw`` points: ``real(ifft2(resize_dft(fft2(image))))``.

    Works on the half spectrum (``rfft2``/``irfft2``), which halves the cost.

    Parameters
    ----------
    image : ndarray, shape (H, W), float32 or float64
    size_hw : (int, int)
        Output shape, each at least the input's.

    Returns
    -------
    ndarray, shape size_hw, of the input's float precision
    """
    h, w = image.shape
    new_h, new_w = (int(v) for v in size_hw)
    rows = np.moveaxis(resize_dft(np.moveaxis(sfft.rfft2(image, workers=1), 0, -1), (new_h,)), -1, 0)
    half = np.zeros((new_h, new_w // 2 + 1), rows.dtype)
    # the non-negative frequencies of the columns; an even width's Nyquist term is dropped as resize_dft does
    keep = (min(w, new_w) + 1) // 2
    half[:, :keep] = rows[:, :keep] * (new_w / w)
    return sfft.irfft2(half.astype(np.result_type(image.dtype, np.complex64)), s=(new_h, new_w), workers=1)
