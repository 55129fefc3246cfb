"""Response maps: sub-cell peak search, the shifted map M and the PSRM."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def signed_frequencies(n: int) -> np.ndarray:
    """Grid [0 .. ceil((n-1)/2), -floor((n-1)/2) .. -1], shape (n,), float64."""
    up = int(math.ceil((n - 1) / 2))
    return np.concatenate([np.arange(0, up + 1), np.arange(-((n - 1) // 2), 0)]).astype(np.float64)


def first_argmax_colmajor(a: np.ndarray) -> tuple[int, int]:
    """0-based (row, col) of the first maximum in column-major order, as MATLAB finds it."""
    flat = int(np.argmax(a.T))
    return flat % a.shape[0], flat // a.shape[0]


def round_half_away(x: float) -> float:
    """MATLAB's round: halves go away from zero."""
    return math.copysign(math.floor(abs(x) + 0.5), x)


@njit(cache=True)
def _newton_peak(spectrum, ky, kx, row0, col0, iterations):
    """Newton ascent on the trigonometric interpolant of a response.

    spectrum : (H, W) complex128, full DFT of the response
    Returns (dy, dx, refined_score, initial_score) in cells, unnormalised.
    """
    h, w = spectrum.shape
    ty = ((row0 + (h - 1) // 2) % h) - (h - 1) // 2
    tx = ((col0 + (w - 1) // 2) % w) - (w - 1) // 2
    init_y = 2.0 * math.pi * ty / h
    init_x = 2.0 * math.pi * tx / w
    py = init_y
    px = init_x
    ey = np.empty(h, np.complex128)
    ex = np.empty(w, np.complex128)
    resp_x = np.empty(h, np.complex128)
    resp_kx = np.empty(h, np.complex128)
    y_resp = np.empty(w, np.complex128)

    for _ in range(iterations + 1):
        for i in range(h):
            ey[i] = complex(math.cos(ky[i] * py), math.sin(ky[i] * py))
        for j in range(w):
            ex[j] = complex(math.cos(kx[j] * px), math.sin(kx[j] * px))
        if _ == iterations:
            break
        for i in range(h):
            a = 0j
            b = 0j
            for j in range(w):
                a += spectrum[i, j] * ex[j]
                b += spectrum[i, j] * (kx[j] * ex[j])
            resp_x[i] = a
            resp_kx[i] = b
        for j in range(w):
            a = 0j
            for i in range(h):
                a += ey[i] * spectrum[i, j]
            y_resp[j] = a
        g_y = 0j
        h_yy = 0j
        h_xy = 0j
        val = 0j
        for i in range(h):
            g_y += ky[i] * ey[i] * resp_x[i]
            h_yy += ky[i] * ky[i] * ey[i] * resp_x[i]
            h_xy += ky[i] * ey[i] * resp_kx[i]
            val += ey[i] * resp_x[i]
        g_x = 0j
        h_xx = 0j
        for j in range(w):
            g_x += y_resp[j] * kx[j] * ex[j]
            h_xx += y_resp[j] * kx[j] * kx[j] * ex[j]
        grad_y = -g_y.imag
        grad_x = -g_x.imag
        ival = 1j * val
        hyy = (-h_yy + ival).real
        hxx = (-h_xx + ival).real
        hxy = (-h_xy).real
        det = hyy * hxx - hxy * hxy
        if det == 0.0:
            break  # a flat response (a blank frame): no curvature to step on; ex, ey still match (py, px)
        py = py - (hxx * grad_y - hxy * grad_x) / det
        px = px - (hyy * grad_x - hxy * grad_y) / det

    score = 0j
    for i in range(h):
        a = 0j
        for j in range(w):
            a += spectrum[i, j] * ex[j]
        score += ey[i] * a
    init_score = 0j
    for i in range(h):
        a = 0j
        for j in range(w):
            a += spectrum[i, j] * complex(math.cos(kx[j] * init_x), math.sin(kx[j] * init_x))
        init_score += complex(math.cos(ky[i] * init_y), math.sin(ky[i] * init_y)) * a
    refined = score.real
    initial = init_score.real
    if refined < initial or not (math.isfinite(py) and math.isfinite(px)):
        py = init_y
        px = init_x
        refined = initial
    dy = ((py + math.pi) % (2.0 * math.pi) - math.pi) / (2.0 * math.pi) * h
    dx = ((px + math.pi) % (2.0 * math.pi) - math.pi) / (2.0 * math.pi) * w
    return dy, dx, refined, initial


def subcell_peak(response: np.ndarray, ky: np.ndarray, kx: np.ndarray, iterations: int) -> tuple[float, float]:
    """Displacement of the response peak in cells, refined by Newton steps.

    Parameters
    ----------
    response : ndarray, shape (H, W), float
        Unshifted response (zero displacement at index (0, 0)).
    ky, kx : ndarray, shapes (H,), (W,)
        :func:`signed_frequencies` of H and W.
    iterations : int
        Newton steps; the integer peak is kept if refinement lowers the score.

    Returns
    -------
    (dy, dx) : float
        Signed displacement in cells.
    """
    dy, dx, _ = subcell_peak_scored(response, ky, kx, iterations)
    return dy, dx


def subcell_peak_scored(response: np.ndarray, ky: np.ndarray, kx: np.ndarray,
                        iterations: int) -> tuple[float, float, float]:
    """:func:`subcell_peak` and the interpolated response at the refined peak.

    Returns
    -------
    (dy, dx, score) : float
        Displacement in cells and the peak value of the response's
        trigonometric interpolant there (response units times H*W), which
        ranks the peaks of responses of one shape (the scale search).
    """
    row, col = first_argmax_colmajor(response)
    spectrum = np.fft.fft2(response.astype(np.float64, copy=False))
    dy, dx, score, _ = _newton_peak(spectrum, ky, kx, row, col, iterations)
    return dy, dx, score


def shifted_response(response: np.ndarray) -> np.ndarray:
    """The reference's R_k[Δτ]: fftshift, then circshift by (peak + 1 - round(N/2)).

    Parameters
    ----------
    response : ndarray, shape (H, W)
        Unshifted response.

    Returns
    -------
    ndarray, shape (H, W)
        N is the row count for both axes, as in the reference; this moves the
        peak to 2*peak - centre rather than to the centre.
    """
    m = np.fft.fftshift(response)
    r, c = first_argmax_colmajor(m)
    centre = int(round_half_away(m.shape[0] / 2))
    return np.roll(m, (r + 1 - centre, c + 1 - centre), axis=(0, 1))


def centred_response(response: np.ndarray) -> np.ndarray:
    """Response rolled so that its peak sits at index (0, 0), shape (H, W)."""
    r, c = first_argmax_colmajor(response)
    return np.roll(response, (-r, -c), axis=(0, 1))


def psrm(m: np.ndarray, main_lobe_rate: float = 0.225, peak_weight: float = 100.0) -> float:
    """Peak-to-sidelobe ratio plus ``peak_weight`` times the peak, unclamped.

    Parameters
    ----------
    m : ndarray, shape (H, W)
        Response map (the shifted map M in CPCF).
    main_lobe_rate : float
        Main-lobe half-width is ceil(sqrt(H*W) * rate / 2) cells.
    peak_weight : float
        Weight of the raw peak value.

    Returns
    -------
    float
        NaN if the side lobe is flat or empty.
    """
    r, c = first_argmax_colmajor(m)
    peak = float(m[r, c])
    half = int(math.ceil(math.sqrt(m.size) * main_lobe_rate / 2))
    r0, r1 = max(r - half, 0), min(r + half, m.shape[0] - 1) + 1
    c0, c1 = max(c - half, 0), min(c + half, m.shape[1] - 1) + 1
    side = m.astype(np.float64, copy=True)
    side[r0:r1, c0:c1] = 0.0
    count = np.count_nonzero(side)
    if count == 0:
        return float("nan")
    mean = side.sum() / count
    dev = side - mean
    dev[r0:r1, c0:c1] = 0.0
    std = math.sqrt(float(np.sum(dev * dev)) / count)
    if std <= 1e-12 * (abs(peak) + abs(mean)):
        return float("nan")
    return (peak - mean) / std + peak_weight * peak
