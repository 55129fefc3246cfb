"""STRCF: its ADMM against the paper's objective, the temporal term, and no model blending."""

import numpy as np
import pytest

from tracker.errors import TrackerInputError
from tracker.peak import round_half_away
from tracker.solver import PaperSolver, box_window, make_setup
from tracker.strcf import STRCFParams, STRCFTracker

from .filter_objective import dense_minimum, energy, problem
from .synthetic import moving_target_sequence

P = STRCFParams()


def _setup(y, box=(4, 3), temporal=P.temporal_weight, iterations=P.admm_iterations, penalty_max=P.penalty_max):
    reg = box_window(y.shape[0], box, P.reg_window_min, P.reg_window_max)
    return make_setup(y, reg, 0.0, P.penalty_init, P.penalty_scale_step, penalty_max, iterations, temporal=temporal), reg


def _previous(xf, mask, seed=1):
    rng = np.random.default_rng(seed)
    return np.fft.rfft2(rng.standard_normal(xf.shape[:1] + mask.shape) * 0.01 * mask).astype(np.complex64)


def test_admm_steps_decrease_the_paper_objective():
    """E(f) = 1/2 ||sum_d x_d * f_d - y||^2 + 1/2 sum_d ||w . f_d||^2 + mu/2 ||f - f_prev||^2 (scaled as documented)."""
    _, xf, y, mask = problem()
    prev = _previous(xf, mask)
    (s1, reg), (s2, _) = _setup(y, iterations=1), _setup(y, iterations=2)
    e_prev = energy(prev, xf, y, reg**2, mask, P.temporal_weight, prev)
    e1 = energy(PaperSolver(s1, 3).solve(xf, None, 0.0, previous=prev), xf, y, reg**2, mask, P.temporal_weight, prev)
    e2 = energy(PaperSolver(s2, 3).solve(xf, None, 0.0, previous=prev), xf, y, reg**2, mask, P.temporal_weight, prev)
    assert e2 < e1 < e_prev


def test_admm_converges_to_the_minimum_of_that_objective():
    """With a fixed penalty the same iteration reaches the dense minimiser, temporal term included."""
    _, xf, y, mask = problem()
    prev = _previous(xf, mask)
    reg = box_window(y.shape[0], (4, 3), P.reg_window_min, P.reg_window_max)
    setup = make_setup(y, reg, 0.0, 1.0, 1.0, 1.0, 100, temporal=P.temporal_weight)
    f = PaperSolver(setup, 3).solve(xf, None, 0.0, previous=prev)
    assert energy(f, xf, y, reg**2, mask, P.temporal_weight, prev) == pytest.approx(
        dense_minimum(xf, y, reg**2, mask, P.temporal_weight, prev), rel=1e-5)


def test_penalty_schedule_as_released():
    s, _ = _setup(np.ones((8, 8)), iterations=3)
    assert s.mus == (1.0, 0.1, 0.1) and s.temporal == 15.0


def test_temporal_term_pulls_toward_the_previous_filter():
    _, xf, y, mask = problem()
    prev = _previous(xf, mask)
    distances = []
    for mu in (0.0, 15.0, 150.0):
        setup, _ = _setup(y, temporal=mu)
        f = PaperSolver(setup, 3).solve(xf, None, 0.0, previous=prev)
        distances.append(np.linalg.norm(np.fft.irfft2(f - prev, s=y.shape)))
    assert distances[0] > distances[1] > distances[2]


def test_no_previous_filter_means_no_temporal_term():
    _, xf, y, _ = problem()
    with_mu, _ = _setup(y)
    without, _ = _setup(y, temporal=0.0)
    np.testing.assert_array_equal(PaperSolver(with_mu, 3).solve(xf, None, 0.0),
                                  PaperSolver(without, 3).solve(xf, None, 0.0))


def test_model_is_the_current_sample_and_previous_is_the_last_filter():
    frames, gt = moving_target_sequence(n_frames=3)
    tracker = STRCFTracker(cn_table=None)
    tracker.initialize(frames[0], gt[0])
    first = tracker._filter
    tracker.update(frames[1])
    sample_pos = np.array([round_half_away(v) for v in tracker.pos])
    size = int(round_half_away(tracker.region.sample_side * tracker.scale))
    np.testing.assert_array_equal(tracker._model_xf, tracker._sampler.spectrum(frames[1], sample_pos, size))
    assert tracker._previous() is tracker._filter and tracker._filter is not first


def test_params_validated():
    with pytest.raises(TrackerInputError, match="temporal_weight"):
        STRCFParams(temporal_weight=-1.0)
