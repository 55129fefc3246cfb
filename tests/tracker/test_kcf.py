"""KCF: translation and its kernel ridge regression (shared promises: test_cf_peers.py)."""

import numpy as np
import pytest
from scipy import fft as sfft

from tracker.kcf import KCFParams, KCFTracker, gaussian_correlation
from tracker.windows import gaussian_label

from .synthetic import centre_errors, moving_target_sequence, run_sequence


@pytest.mark.parametrize("velocity", [(4.0, 0.0), (0.0, 4.0), (-4.0, 4.0)])
def test_translation_by_whole_cells_is_found_exactly(velocity):
    frames, gt = moving_target_sequence(n_frames=20, start_xy=(140.0, 90.0), velocity_xy=velocity)
    results = run_sequence(KCFTracker(), frames, gt[0])
    assert centre_errors(np.array([r.box for r in results]), gt).max() < 1.0


def test_any_translation_is_found_to_half_a_cell():
    # the paper's integer-cell peak: the error stays within half a cell (2 px) plus rounding
    frames, gt = moving_target_sequence(velocity_xy=(2.0, 1.0))
    results = run_sequence(KCFTracker(), frames, gt[0])
    boxes = np.array([r.box for r in results])
    assert centre_errors(boxes, gt).max() <= 3.0
    assert np.all(boxes[:, 2:] == gt[0, 2:])  # no scale estimation: the box keeps its size


def test_large_target_is_tracked_at_half_resolution():
    frames, gt = moving_target_sequence(n_frames=15, frame_hw=(480, 640), target_hw=(120, 100),
                                        start_xy=(200.0, 150.0), velocity_xy=(8.0, 8.0))
    tracker = KCFTracker()
    results = run_sequence(tracker, frames, gt[0])
    assert tracker._half
    assert centre_errors(np.array([r.box for r in results]), gt).max() < 1.0


def _ridge_objective(alpha, kernel, label, lam):
    """||K a - y||^2 + lam a^T K a with K the circulant matrix of the kernel over all cyclic shifts."""
    h, w = kernel.shape
    r = np.arange(h * w)
    d1, d2 = np.divmod(r, w)
    big_k = kernel[(d1[:, None] - d1[None, :]) % h, (d2[:, None] - d2[None, :]) % w]
    a = alpha.ravel()
    fit = big_k @ a - label.ravel()
    return float(fit @ fit + lam * a @ big_k @ a)


def test_ridge_regression_solution_minimises_its_objective():
    p = KCFParams()
    frames, gt = moving_target_sequence(n_frames=1)
    tracker = KCFTracker(p)
    tracker.initialize(frames[0], gt[0])
    x = tracker._model_x.astype(np.float64)
    shape = x.shape[1:]
    xf = sfft.rfft2(x)
    energy = float(np.sum(x**2))
    kernel = sfft.irfft2(gaussian_correlation(xf, energy, xf, energy, p.kernel_sigma, shape), s=shape)
    sigma = np.sqrt(np.prod(gt[0, 2:])) * p.output_sigma_factor / p.cell_size
    label = gaussian_label(shape, sigma)
    alpha = sfft.irfft2(tracker._model_alphaf, s=shape)
    best = _ridge_objective(alpha, kernel, label, p.lam)
    rng = np.random.default_rng(3)
    for step in (1e-3, 1e-2, 1e-1):
        perturbed = alpha + step * np.abs(alpha).max() * rng.standard_normal(alpha.shape)
        assert _ridge_objective(perturbed, kernel, label, p.lam) > best
    # the kernel matrix of a sample with itself is 1 on its diagonal (zero distance)
    assert kernel[0, 0] == pytest.approx(1.0)
