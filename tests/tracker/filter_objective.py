"""The filters' objectives written out in the spatial domain, and their dense minimisers, for solver tests.

Every objective here is the one the solvers' per-frequency steps minimise:
E(f) = 1/2 ||sum_d x_d * f_d - y||^2 + T/2 sum_d ||w . f_d||^2 + T mu/2 ||f - f_prev||^2,
with * circular correlation and T = H*W (the data term is summed over the
unnormalised DFT, so the spatial terms carry T). BACF's is the case
w^2 = lambda/T on the target box, f = 0 off it; STRCF's has w = 1e5 off the
box, which holds f to 0 there as tightly.
"""

import numpy as np

from tracker.windows import gaussian_label
from tracker.solver import box_window


def problem(seed=0, d=3, n=12, box=(4, 3)):
    """Random features (D, n, n) float32, their rfft2 (complex64), the label (n, n) and the 0/1 box mask."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((d, n, n)).astype(np.float32)
    return x, np.fft.rfft2(x).astype(np.complex64), gaussian_label((n, n), 1.0), \
        box_window(n, box, 1.0, 0.0)


def energy(filter_f, xf, y, reg_sq, mask, temporal=0.0, previous=None):
    """E of the filter spectrum ``filter_f`` (D, n, n//2+1), restricted to ``mask`` (where w is finite)."""
    n = y.shape[0]
    t = n * n
    f = np.fft.irfft2(filter_f, s=(n, n)) * mask
    response = np.fft.irfft2(np.einsum("dhw,dhw->hw", np.conj(np.fft.rfft2(f)), xf), s=(n, n))
    e = 0.5 * np.sum((response - y) ** 2) + 0.5 * t * np.sum(reg_sq * mask * f**2)
    if previous is not None:
        e += 0.5 * t * temporal * np.sum((f - np.fft.irfft2(previous, s=(n, n)) * mask) ** 2)
    return float(e)


def dense_minimum(xf, y, reg_sq, mask, temporal=0.0, previous=None):
    """min E over filters supported on ``mask``, by the normal equations of the explicit linear map."""
    d = xf.shape[0]
    n = y.shape[0]
    t = n * n
    cells = np.argwhere(mask > 0)
    columns = []
    for c in range(d):
        for i, j in cells:
            f = np.zeros((d, n, n))
            f[c, i, j] = 1.0
            columns.append(np.fft.irfft2(np.einsum("dhw,dhw->hw", np.conj(np.fft.rfft2(f)), xf), s=(n, n)).ravel())
    a = np.stack(columns, axis=1)
    w2 = np.tile(reg_sq[mask > 0], d)
    lhs = a.T @ a + t * np.diag(w2 + temporal)
    rhs = a.T @ y.ravel()
    if previous is not None:
        prev = np.fft.irfft2(previous, s=(n, n))
        rhs = rhs + t * temporal * np.concatenate([prev[c][mask > 0] for c in range(d)])
    sol = np.linalg.solve(lhs, rhs)
    f = np.zeros((d, n, n))
    k = 0
    for c in range(d):
        for i, j in cells:
            f[c, i, j] = sol[k]
            k += 1
    return energy(np.fft.rfft2(f), xf, y, reg_sq, mask, temporal, previous)
