"""BACF: background-aware correlation filters (Kiani Galoogahi et al., ICCV 2017).

The filter is learned on the whole square search region (every shift of it
is a negative example: real background, not circular copies) but is
constrained by the cropping matrix P to the target's size. ADMM solves it:
its g-step is :class:`tracker.solver.PaperSolver`'s per-frequency
Sherman-Morrison step, and its h-step (h = (mu g + l) / (mu + lambda/T),
then cropped by P) is that solver's projection with a regulariser of
lambda / T on the target box and +inf off it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .features import FeatureLayout
from .params import refuse_invalid
from .peak import round_half_away
from .samples import SearchRegion, square_side
from .scale_search import ScaleSearchTracker, scale_search_checks
from .solver import SolverSetup, box_window, make_setup


@dataclass(frozen=True, kw_only=True)
class BACFParams:
    """BACF parameters; every default is the paper's (and the authors' code's) value."""

    cell_size: int = 4  # fHOG cell side, px (smaller for small targets: cell_selection_thresh)
    cell_selection_thresh: float = 0.75**2  # a search area under this fraction of filter_max_area cells shrinks the cell
    search_area_scale: float = 5.0  # square sample side = this * sqrt(w*h) of the target, px
    filter_max_area: float = 50.0**2  # cap on the sample's area, cells^2 (larger targets are downscaled)
    learning_rate: float = 0.013  # appearance model update rate (eta)
    output_sigma_factor: float = 1.0 / 16.0  # label sigma = this * sqrt(cells(w) * cells(h)), cells
    admm_lambda: float = 0.01  # filter regularisation lambda, unitless
    admm_iterations: int = 2  # ADMM iterations per frame
    admm_mu_init: float = 1.0  # initial ADMM penalty mu
    admm_beta: float = 10.0  # penalty growth per iteration (beta)
    admm_mu_max: float = 10000.0  # penalty cap
    newton_iterations: int = 50  # Newton steps of each scale's sub-cell peak
    number_of_scales: int = 5  # scales searched by the translation filter
    scale_step: float = 1.01  # ratio between neighbouring scales
    round_translation: bool = True  # move by whole pixels, as the authors' code does
    # what the score means to the flight stack (tracker.confidence): not part of BACF
    psr_main_lobe_rate: float = 0.225  # PSR main-lobe side as a fraction of sqrt(map cells)
    confidence_psr_floor: float = 4.0  # PSR at confidence 0 (no evidence of the target), PSR units
    confidence_psr_full: float = 12.0  # PSR at confidence 1, PSR units

    def __post_init__(self) -> None:
        refuse_invalid("BACFParams", {
            "cell_size": self.cell_size >= 1,
            "cell_selection_thresh": self.cell_selection_thresh >= 0,
            "search_area_scale": self.search_area_scale > 0,
            "filter_max_area": self.filter_max_area >= 4,
            "learning_rate": 0 < self.learning_rate <= 1,
            "admm_lambda": self.admm_lambda > 0,
            "admm_iterations": self.admm_iterations >= 1,
            "admm_mu_init/beta/max": 0 < self.admm_mu_init and self.admm_beta > 0 and self.admm_mu_max > 0,
            **scale_search_checks(self),
        })

    def with_(self, **changes) -> "BACFParams":
        """Return a copy with ``changes`` applied (validated)."""
        return replace(self, **changes)


def bacf_region(target_hw: np.ndarray, p: BACFParams) -> SearchRegion:
    """BACF's sample: at most ``filter_max_area`` cells, with a smaller cell where the target is small.

    Parameters
    ----------
    target_hw : ndarray, shape (2,)
        Initial target size, px.
    """
    cell = p.cell_size
    padded_px = float(np.prod(target_hw * p.search_area_scale))
    area_cells = padded_px / cell**2
    small = p.cell_selection_thresh * p.filter_max_area
    if area_cells < small:
        cell = min(cell, max(1, math.ceil(math.sqrt(padded_px / small))))
        area_cells = padded_px / cell**2
    scale = math.sqrt(area_cells / p.filter_max_area) if area_cells > p.filter_max_area else 1.0
    base_hw = target_hw / scale
    return SearchRegion(scale=scale, base_hw=base_hw, sample_side=square_side(base_hw, p.search_area_scale, cell),
                        cell=cell)


class BACFTracker(ScaleSearchTracker):
    """Background-aware correlation filter on fHOG, with the translation filter's 5-scale search.

    Built as every :class:`tracker.peers.PSRPeer` (``params``: :class:`BACFParams`;
    BACF uses no Color Names).
    """

    params_class = BACFParams
    default_name = "bacf"
    feature_names = ("fhog",)

    def _region(self, target_hw: np.ndarray) -> SearchRegion:
        return bacf_region(target_hw, self.params)

    def _layout(self, color: bool) -> tuple[FeatureLayout, None]:
        return FeatureLayout(gray=False, fhog=True, color_names=False), None

    def _setup(self, region: SearchRegion, label: np.ndarray) -> SolverSetup:
        p = self.params
        n = region.cells
        # P^T h: the filter lives on the target's box (lambda/T there, the h-step's shrinkage) and is 0 elsewhere.
        crop = box_window(n, np.maximum(region.box_cells, 1), math.sqrt(p.admm_lambda / (n * n)), math.inf)
        return make_setup(label, crop, 0.0, p.admm_mu_init, p.admm_beta, p.admm_mu_max, p.admm_iterations)

    def _model(self, model_xf, sample_xf):
        if model_xf is None:
            return sample_xf
        lr = np.float32(self.params.learning_rate)
        return (1 - lr) * model_xf + lr * sample_xf

    def _translation(self, shift_px):
        if not self.params.round_translation:
            return shift_px
        return np.array([round_half_away(v) for v in shift_px])
