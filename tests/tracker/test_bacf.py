"""BACF: its ADMM against the paper's objective, the cropping matrix and the small-target cell rule."""

import math

import numpy as np
import pytest

from tracker.bacf import BACFParams, BACFTracker, bacf_region
from tracker.errors import TrackerInputError
from tracker.samples import SearchRegion
from tracker.solver import PaperSolver, box_window

from .filter_objective import dense_minimum, energy, problem

LAMBDA = BACFParams().admm_lambda


def _bacf_solve(xf, y, box=(4, 3), **changes):
    n = y.shape[0]
    tracker = BACFTracker(BACFParams(**changes))
    region = SearchRegion(scale=1.0, base_hw=np.array(box, np.float64) * 4, sample_side=4 * n, cell=4)
    setup = tracker._setup(region, y)
    return PaperSolver(setup, xf.shape[0]).solve(xf, None, 0.0), setup


def test_admm_steps_decrease_the_paper_objective():
    """E(h) = 1/2 ||y - sum_k h_k * P x_k||^2 + lambda/2 ||h||^2, h on the target box: each iteration lowers it."""
    _, xf, y, mask = problem()
    reg_sq = np.full(y.shape, LAMBDA / y.size)
    e0 = energy(np.zeros_like(xf), xf, y, reg_sq, mask)
    energies = [energy(_bacf_solve(xf, y, admm_iterations=k)[0], xf, y, reg_sq, mask) for k in (1, 2, 3)]
    assert energies[2] < energies[1] < energies[0] < e0


def test_admm_converges_to_the_minimum_of_that_objective():
    """With a fixed penalty the same iteration reaches the dense minimiser (the paper's growing mu stops short)."""
    _, xf, y, mask = problem()
    reg_sq = np.full(y.shape, LAMBDA / y.size)
    g, _ = _bacf_solve(xf, y, admm_iterations=100, admm_beta=1.0)
    assert energy(g, xf, y, reg_sq, mask) == pytest.approx(dense_minimum(xf, y, reg_sq, mask), rel=1e-6)


def test_penalty_schedule_and_crop():
    _, xf, y, _ = problem()
    _, setup = _bacf_solve(xf, y, admm_iterations=3)
    assert setup.mus == (1.0, 10.0, 100.0)  # mu, beta * mu, capped at mu_max = 1e4
    inside = box_window(y.shape[0], (4, 3), 1.0, 0.0) > 0
    n = y.shape[0]
    assert np.allclose(setup.reg_sq[inside], LAMBDA / (n * n)) and np.all(np.isinf(setup.reg_sq[~inside]))


@pytest.mark.parametrize("target_hw,cell", [((15.0, 15.0), 2), ((6.0, 6.0), 1), ((40.0, 30.0), 4)])
def test_small_targets_get_smaller_cells(target_hw, cell):
    region = bacf_region(np.array(target_hw), BACFParams())
    assert region.cell == cell
    assert region.sample_side % cell == 0
    assert region.sample_side == pytest.approx(5 * math.sqrt(target_hw[0] * target_hw[1]), abs=cell)


def test_large_targets_are_downscaled_to_the_filter_area():
    region = bacf_region(np.array([200.0, 160.0]), BACFParams())
    assert region.cell == 4 and region.scale > 1
    assert region.cells**2 == pytest.approx(50**2, rel=0.05)


def test_params_validated():
    with pytest.raises(TrackerInputError, match="learning_rate"):
        BACFParams(learning_rate=0.0)
    assert BACFParams().with_(scale_step=1.02).scale_step == 1.02
