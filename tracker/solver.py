"""CPCF's filter solvers, in the half (rfft2) spectrum; STRCF and BACF use the paper solver too.

Every spectrum here has shape (..., H, W//2 + 1): features are real, so
their spectra are Hermitian, and the detection response only depends on the
Hermitian part of the filter. Both solvers therefore carry Hermitian parts
only, which is exact for everything the tracker reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import fft as sfft


@dataclass(frozen=True)
class SolverSetup:
    """Frame-independent solver inputs, built once at initialisation.

    Attributes
    ----------
    label_f : ndarray, shape (H, W), float64
        DFT of the Gaussian label (real: the label is symmetric).
    reg_sq : ndarray, shape (H, W), float64
        Squared spatial regularisation window s**2.
    mus : tuple of float
        ADMM penalty per iteration.
    gamma : float
        Consistency weight.
    temporal : float
        STRCF's weight mu of ||f - f_prev||^2 (0: no temporal term).
    """

    label_f: np.ndarray
    reg_sq: np.ndarray
    mus: tuple[float, ...]
    gamma: float
    temporal: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.label_f.shape

    @property
    def half_width(self) -> int:
        return self.label_f.shape[1] // 2 + 1


def negated_index(a: np.ndarray) -> np.ndarray:
    """a[(-i) mod H, (-j) mod W] over the last two axes."""
    return np.roll(a[..., ::-1, ::-1], 1, axis=(-2, -1))


def full_from_half_symmetric(half: np.ndarray, width: int) -> np.ndarray:
    """Expand a real, k -> -k symmetric map from its rfft half, shape (H, W)."""
    full = np.empty(half.shape[:-1] + (width,), dtype=half.dtype)
    wr = half.shape[-1]
    full[..., :wr] = half
    if width > wr:
        mirrored = negated_index(np.concatenate([half, np.zeros(half.shape[:-1] + (width - wr,), half.dtype)], axis=-1))
        full[..., wr:] = mirrored[..., wr:]
    return full


# Element-wise kernels of the reference solver on complex64 spectra viewed as interleaved float32
# (re, im) pairs. Each does in one pass what numpy does in several temporaries, with the same
# float32 operations in the same order (a real scalar times a complex number scales both parts).

@njit(cache=True)
def _power_sum_into(xf, out):
    """out[h, j] = sum_d re^2 + sum_d im^2, each summed over d in order, as einsum does.

    xf : (D, H, 2 * Wr) float32 view of a complex64 spectrum; out : (H, Wr) float32.
    """
    d_n, h_n, w2 = xf.shape
    wr = w2 // 2
    re = np.zeros((h_n, wr), np.float32)
    out[:, :] = 0.0
    for d in range(d_n):
        for h in range(h_n):
            for j in range(wr):
                a = xf[d, h, 2 * j]
                b = xf[d, h, 2 * j + 1]
                re[h, j] += a * a
                out[h, j] += b * b
    for h in range(h_n):
        for j in range(wr):
            out[h, j] = re[h, j] + out[h, j]


@njit(cache=True)
def _scale_by_real_into(xf, q, out):
    """out = xf * q per channel; xf, out : (D, H, 2 * Wr) float32 views, q : (H, Wr) float32."""
    d_n, h_n, w2 = xf.shape
    for d in range(d_n):
        for h in range(h_n):
            for j in range(w2 // 2):
                out[d, h, 2 * j] = xf[d, h, 2 * j] * q[h, j]
                out[d, h, 2 * j + 1] = xf[d, h, 2 * j + 1] * q[h, j]


@njit(cache=True)
def _scaled_into(x, a, out):
    """out = a * x on flat float32 arrays."""
    for i in range(x.size):
        out[i] = a * x[i]


@njit(cache=True)
def _scaled_plus_into(x, a, y, out):
    """out = a * x + y on flat float32 arrays."""
    for i in range(x.size):
        out[i] = a * x[i] + y[i]


@njit(cache=True)
def _dual_step_into(u, g, f, mu, out):
    """out = u + mu * (g - f), the ADMM multiplier update, on flat float32 arrays."""
    for i in range(g.size):
        out[i] = u[i] + mu * (g[i] - f[i])


@njit(cache=True)
def _first_dual_into(g, f, mu, out):
    """out = mu * (g - f): the multiplier update from u = 0."""
    for i in range(g.size):
        out[i] = mu * (g[i] - f[i])


@njit(cache=True)
def _filter_step_into(p, f, u, inv_mu, out):
    """out = p * inv_mu + f - u * inv_mu, the reference's frozen g-step, on flat float32 arrays."""
    for i in range(p.size):
        out[i] = p[i] * inv_mu + f[i] - u[i] * inv_mu


@njit(cache=True)
def _closed_form_weight(sxx, label_f, label_sq, m, mu0, gamma, gamma_area, h_k, area, out):
    """The reference's per-frequency weight q, Hermitian part, on the half spectrum, in one pass.

    With A = mu0 / (1 + gamma M^2) (A = mu0 where ``m`` is empty, M = 0) and the numerator
    label_f + gamma T (h_k label_f^2) M (label_f without M), q = numer A / (S_xx + T A); out[i, j] is
    float32(0.5 (q[i, j] + q[-i, -j])) for j < W//2 + 1. S_xx at a frequency past the half is that of
    its negative, as :func:`full_from_half_symmetric` builds it; the float64 operations are numpy's,
    in its order.

    sxx : (H, Wr) float32; label_f, label_sq, m : (H, W) float64 (m may be (0, 0)); out : (H, Wr) float32.
    """
    h_n, wr = sxx.shape
    w_n = label_f.shape[1]
    with_m = m.shape[0] > 0
    for i in range(h_n):
        ni = (h_n - i) % h_n
        for j in range(wr):
            nj = (w_n - j) % w_n
            total = 0.0
            for side in range(2):
                r = i if side == 0 else ni
                c = j if side == 0 else nj
                s = np.float64(sxx[r, c]) if c < wr else np.float64(sxx[(h_n - r) % h_n, (w_n - c) % w_n])
                if with_m:
                    mv = m[r, c]
                    a = mu0 / (1.0 + gamma * mv * mv)
                    numer = label_f[r, c] + gamma_area * (h_k * label_sq[r, c]) * mv
                else:
                    a = mu0
                    numer = label_f[r, c]
                q = numer * a / (s + area * a)
                total = q if side == 0 else total + q
            out[i, j] = np.float32(0.5 * total)


@njit(cache=True)
def _dual_and_filter_into(p, f, mu, inv_mu, out):
    """The first multiplier u = mu (p - f) and the next filter p inv_mu + f - u inv_mu, in one pass."""
    for i in range(p.size):
        u = mu * (p[i] - f[i])
        out[i] = p[i] * inv_mu + f[i] - u * inv_mu


def _flat(a: np.ndarray) -> np.ndarray:
    """A contiguous complex64 array as flat interleaved float32 (a view)."""
    return a.view(np.float32).reshape(-1)


class _Projection:
    """The w-step: spectrum -> real filter / (s^2 + mu) -> spectrum, per channel."""

    def __init__(self, setup: SolverSetup, channels: int) -> None:
        self.shape = setup.shape
        self.inv_reg = {mu: (1.0 / (setup.reg_sq + mu)).astype(np.float32) for mu in set(setup.mus)}
        self._spatial = np.empty((channels,) + self.shape, np.float32)

    def __call__(self, spectrum: np.ndarray, mu: float) -> np.ndarray:
        spatial = sfft.irfft2(spectrum, s=self.shape, workers=1, overwrite_x=False)
        np.multiply(spatial, self.inv_reg[mu], out=self._spatial)
        return sfft.rfft2(self._spatial, workers=1)


class ReferenceSolver:
    """The authors' solver as coded, in closed form.

    The reference freezes A, B, C and the u/f sums before its ADMM loop, so
    iteration k's filter is g_k = P/mu_k + f_{k-1} - u_{k-1}/mu_k with one
    frozen P. With the default two iterations this is g = 1.1 * f_1.
    M enters as a spatial map used as a per-frequency weight (not a DFT).
    """

    def __init__(self, setup: SolverSetup, channels: int) -> None:
        self.setup = setup
        h, w = setup.shape
        self._area = float(h * w)
        self._project = _Projection(setup, channels)
        self._label_sq = setup.label_f**2
        self._p: np.ndarray | None = None  # preallocated spectra, shape (D, H, W//2+1), complex64

    def solve(self, model_xf: np.ndarray, shifted_map: np.ndarray | None, h_k: float) -> np.ndarray:
        """Train the filter.

        Parameters
        ----------
        model_xf : ndarray, shape (D, H, W//2+1), complex64
            Appearance model spectrum.
        shifted_map : ndarray, shape (H, W), or None
            The shifted response M; None on the first frame (M = 0).
        h_k : float
            Dynamic label factor (0 on the first frame).

        Returns
        -------
        ndarray, shape (D, H, W//2+1), complex64
            Hermitian part of the filter spectrum g used for detection.
        """
        st = self.setup
        h, w = st.shape
        wr = st.half_width
        model_xf = np.ascontiguousarray(model_xf, dtype=np.complex64)
        channels = model_xf.shape[0]
        if self._p is None or self._p.shape != model_xf.shape:
            self._p = np.empty_like(model_xf)
            self._u = np.empty_like(model_xf)
            self._tmp = np.empty_like(model_xf)
            self._sxx = np.empty((h, wr), np.float32)
            self._q = np.empty((h, wr), np.float32)
            self._no_map = np.empty((0, 0), np.float64)
        xf_view = model_xf.view(np.float32).reshape(channels, h, 2 * wr)
        _power_sum_into(xf_view, self._sxx)
        mu0 = st.mus[0]
        if shifted_map is None or st.gamma == 0.0:
            m = self._no_map
        else:
            m = np.ascontiguousarray(shifted_map, dtype=np.float64)
        _closed_form_weight(self._sxx, st.label_f, self._label_sq, m, float(mu0), float(st.gamma),
                            float(st.gamma * self._area), float(h_k), self._area, self._q)
        p = self._p
        _scale_by_real_into(xf_view, self._q, p.view(np.float32).reshape(channels, h, 2 * wr))
        # g_0 = P; then f_k = proj(mu g + u), u_k = u + mu (g - f), g_k = P/mu + f - u/mu, with u_0 = 0.
        g = p
        u = None
        last = len(st.mus) - 1
        for k, mu in enumerate(st.mus):
            if k > 0:
                g = np.empty_like(p)
                inv = np.float32(1.0 / mu)
                if u is None:  # u_1 = mu_0 (g_0 - f_1), fused with the filter step that reads it
                    _dual_and_filter_into(_flat(p), _flat(f), np.float32(st.mus[k - 1]), inv, _flat(g))
                else:
                    _filter_step_into(_flat(p), _flat(f), _flat(u), inv, _flat(g))
            if k == last:
                break
            mu32 = np.float32(mu)
            if u is None:
                _scaled_into(_flat(g), mu32, _flat(self._tmp))
            else:
                _scaled_plus_into(_flat(g), mu32, _flat(u), _flat(self._tmp))
            f = self._project(self._tmp, mu)
            if k + 1 == last and u is None:
                continue  # the fused step above computes u_1 on the fly
            if u is None:
                u = self._u
                _first_dual_into(_flat(g), _flat(f), mu32, _flat(u))
            else:
                _dual_step_into(_flat(u), _flat(g), _flat(f), mu32, _flat(u))
        return g if g is not p else p.copy()


class PaperSolver:
    """ADMM on the paper's objective with every term refreshed per iteration.

    Per frequency, with a = x_model(n) and c = 1 + gamma |r(n)|^2, the g-step
    solves (c a a^H + T nu I) g = a (y + gamma conj(r) l) - T zeta + T nu w by
    Sherman-Morrison; r is the DFT of the detection response with its peak
    moved to (0, 0), and l = h_k |y|^2 the dynamic label.

    The same iteration solves two peers (``gamma = 0``): STRCF, whose temporal
    term mu ||f - f_prev||^2 adds T mu to the diagonal and T mu f_prev to the
    right-hand side, and BACF, whose cropping matrix P is a regulariser of
    lambda / T on the target box and +inf (a hard zero) elsewhere.
    """

    def __init__(self, setup: SolverSetup, channels: int) -> None:
        self.setup = setup
        h, w = setup.shape
        self._area = float(h * w)
        self._project = _Projection(setup, channels)
        wr = setup.half_width
        self._label_half = setup.label_f[:, :wr].astype(np.float32)
        self._label_sq_half = (setup.label_f[:, :wr] ** 2).astype(np.float32)

    def solve(self, model_xf: np.ndarray, response_f: np.ndarray | None, h_k: float,
              previous: np.ndarray | None = None) -> np.ndarray:
        """Train the filter.

        Parameters
        ----------
        model_xf : ndarray, shape (D, H, W//2+1), complex64
        response_f : ndarray, shape (H, W//2+1), complex, or None
            rfft2 of the peak-centred detection response; None on frame 1.
        h_k : float
        previous : ndarray, shape (D, H, W//2+1), complex64, or None
            The previous frame's filter, pulled on by ``setup.temporal``
            (None on the first frame: no temporal term).

        Returns
        -------
        ndarray, shape (D, H, W//2+1), complex64
        """
        st = self.setup
        t = self._area
        a = model_xf
        sxx = (a.real * a.real + a.imag * a.imag).sum(axis=0)
        if response_f is None or st.gamma == 0.0:
            c = np.float32(1.0)
            target = self._label_half
        else:
            r = response_f.astype(np.complex64)
            c = 1.0 + st.gamma * (r.real * r.real + r.imag * r.imag)
            target = self._label_half + st.gamma * np.conj(r) * (h_k * self._label_sq_half)
        base = a * target
        temporal = st.temporal if previous is not None else 0.0
        if temporal:
            base = base + np.float32(t * temporal) * previous
        g = np.zeros_like(a)
        w_f = np.zeros_like(a)
        zeta = np.zeros_like(a)
        last = len(st.mus) - 1
        for k, nu in enumerate(st.mus):
            q = base if k == 0 else base - np.float32(t) * zeta + np.float32(t * nu) * w_f
            ahq = np.einsum("dhw,dhw->hw", np.conj(a), q)
            diag = nu + temporal  # exactly nu without the temporal term
            g = (q - a * (ahq / (sxx + t * diag / c))) * np.float32(1.0 / (t * diag))
            if k == last:
                break
            w_f = self._project(nu * g + zeta, nu)
            zeta = zeta + np.float32(nu) * (g - w_f)
        return g.astype(np.complex64, copy=False)


def make_setup(label: np.ndarray, reg_window: np.ndarray, gamma: float, mu_init: float,
               mu_scale: float, mu_max: float, iterations: int, temporal: float = 0.0) -> SolverSetup:
    """Build a :class:`SolverSetup`.

    Parameters
    ----------
    label : ndarray, shape (H, W)
        Gaussian label with its peak at (0, 0).
    reg_window : ndarray, shape (H, W)
        Spatial regularisation window s (+inf forces the filter to 0 there).
    temporal : float
        STRCF's temporal weight mu (0 for CPCF and BACF).
    """
    mus = []
    mu = mu_init
    for _ in range(iterations):
        mus.append(float(mu))
        mu = min(mu * mu_scale, mu_max)
    label_f = np.real(np.fft.fft2(label))
    return SolverSetup(label_f=label_f, reg_sq=reg_window.astype(np.float64) ** 2, mus=tuple(mus), gamma=float(gamma),
                       temporal=float(temporal))


def box_window(n: int, box_cells, inside: float, outside: float) -> np.ndarray:
    """An (n, n) map of ``outside`` with ``inside`` on the target box, centred as the filter is.

    Parameters
    ----------
    n : int
        Filter side in cells.
    box_cells : (int, int)
        Target box (rows, columns) in cells; rows n//2 - rows//2 onward (0-based), likewise columns.
    inside, outside : float
        Values on and off the box.

    Returns
    -------
    ndarray, shape (n, n), float64
    """
    reg = np.full((n, n), outside, np.float64)
    b0, b1 = int(box_cells[0]), int(box_cells[1])
    r0, c0 = n // 2 - b0 // 2, n // 2 - b1 // 2
    reg[max(r0, 0):max(r0 + b0, 0), max(c0, 0):max(c0 + b1, 0)] = inside
    return reg
