"""Staple: translation and its two learners (scale and the shared promises: test_cf_peers.py)."""

import numpy as np
import pytest

from tracker.staple import StapleParams, StapleTracker

from .synthetic import centre_errors, moving_target_sequence, run_sequence


@pytest.mark.parametrize("merge_factor", [0.0, 1.0])
def test_each_learner_alone_finds_the_patch(merge_factor):
    # 0: the correlation filter alone; 1: the colour histograms alone (the target's colours are not the background's)
    frames, gt = moving_target_sequence(start_xy=(150.0, 90.0))
    results = run_sequence(StapleTracker(StapleParams(merge_factor=merge_factor)), frames, gt[0])
    assert centre_errors(np.array([r.box for r in results]), gt).max() < (1.5 if merge_factor == 0.0 else 4.0)


def test_first_frame_filter_minimises_its_objective():
    p = StapleParams()
    frames, gt = moving_target_sequence(n_frames=1)
    tracker = StapleTracker(p)
    tracker.initialize(frames[0], gt[0])
    patch = tracker._patch(frames[0], tracker._bg, tracker._norm_bg)
    xf = tracker._features_f(patch).astype(np.complex128)
    label_f = np.conj(tracker._yf_conj)
    n = float(np.prod(tracker._cells))
    # response^ = sum_k conj(G_k) X_k with G = num / (den + lambda): ridge regression with lambda * N per frequency
    g = np.conj(tracker._num / (tracker._den + p.lam))

    def objective(filt):
        fit = np.sum(filt * xf, axis=0) - label_f
        return float(np.sum(np.abs(fit) ** 2) + p.lam * n * np.sum(np.abs(filt) ** 2))

    best = objective(g)
    rng = np.random.default_rng(2)
    for step in (1e-3, 1e-1):
        noise = rng.standard_normal(g.shape) + 1j * rng.standard_normal(g.shape)
        assert objective(g + step * np.abs(g).max() * noise) > best


def test_colour_model_scores_the_target_above_the_background():
    frames, gt = moving_target_sequence(n_frames=1)
    tracker = StapleTracker()
    tracker.initialize(frames[0], gt[0])
    fg, bg = tracker._fg_hist, tracker._bg_hist
    assert fg.sum() == pytest.approx(1.0) and bg.sum() == pytest.approx(1.0)
    score = tracker._histogram_response(frames[0])
    centre = (tracker._delta - 1) // 2
    assert np.unravel_index(np.argmax(score), score.shape) == pytest.approx((centre, centre), abs=2)
