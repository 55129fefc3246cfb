"""fDSST: translation and its closed-form filters (scale and the shared promises: test_cf_peers.py)."""

import numpy as np
from scipy import fft as sfft

from tracker.fdsst import FDSSTParams, FDSSTTracker

from .synthetic import moving_target_sequence


def _ridge(filter_f, samples_f, label_f, lam):
    """sum over frequencies of |sum_k G_k X_k - Y|^2 + lam sum_k |G_k|^2; samples on axis 0."""
    fit = np.sum(filter_f * samples_f, axis=0) - label_f
    return float(np.sum(np.abs(fit) ** 2) + lam * np.sum(np.abs(filter_f) ** 2))


def test_first_frame_filters_minimise_their_objectives():
    p = FDSSTParams()
    frames, gt = moving_target_sequence(n_frames=1)
    tracker = FDSSTTracker(p)
    tracker.initialize(frames[0], gt[0])
    rng = np.random.default_rng(5)
    # translation: one sample, so num / (den + lambda) is the exact ridge regression solution per frequency
    xf = sfft.rfft2(tracker._project(tracker._template))
    g = tracker._num / (tracker._den + p.lam)
    best = _ridge(g, xf, tracker._yf, p.lam)
    for step in (1e-3, 1e-1):
        noise = rng.standard_normal(g.shape) + 1j * rng.standard_normal(g.shape)
        assert _ridge(g + step * np.abs(g).max() * noise, xf, tracker._yf, p.lam) > best
    # the PCA basis is orthonormal and keeps num_compressed_dim of the 32 channels
    proj = tracker._projection.astype(np.float64)
    assert proj.shape == (32, p.num_compressed_dim)
    np.testing.assert_allclose(proj.T @ proj, np.eye(p.num_compressed_dim), atol=1e-5)
    # scale: the same closed form along the scale axis, in the QR-compressed space
    sf = tracker._scale_filter
    xs = sf._template
    xsf = np.fft.fft(sf._window * (xs @ sf._basis), axis=0).T  # (k, S)
    # the denominator, computed without the projection, is the projected sample's energy
    np.testing.assert_allclose(sf._den, np.sum(np.abs(xsf) ** 2, axis=0), rtol=1e-9)
    gs = (sf._num / (sf._den + p.lam)[:, None]).T
    best = _ridge(gs, xsf, sf._label_f, p.lam)
    noise = rng.standard_normal(gs.shape)
    assert _ridge(gs + 1e-2 * np.abs(gs).max() * noise, xsf, sf._label_f, p.lam) > best
