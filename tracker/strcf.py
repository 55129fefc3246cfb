"""STRCF: spatial-temporal regularised correlation filters (Li et al., CVPR 2018), hand-crafted features.

SRDCF's spatial regulariser on a single sample, plus the temporal term
mu ||f - f_{t-1}||^2, which replaces SRDCF's multi-sample model (there is no
model blending: each frame trains on its own sample). ADMM solves it with
:class:`tracker.solver.PaperSolver` (no consistency term, the temporal term
on); the scale comes from the translation filter's 5-scale search.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .cpcf import resolve_cn_table
from .features import FeatureLayout
from .params import refuse_invalid
from .samples import SearchRegion, region_by_pixels
from .scale_search import ScaleSearchTracker, scale_search_checks
from .solver import SolverSetup, box_window, make_setup


@dataclass(frozen=True, kw_only=True)
class STRCFParams:
    """STRCF (hand-crafted) parameters; every default is the authors' released value."""

    search_area_scale: float = 5.0  # square sample side = this * sqrt(w*h) of the target, px
    min_image_sample_size: float = 150.0**2  # lower bound on the sample area, px^2 (base scale)
    max_image_sample_size: float = 200.0**2  # upper bound on the sample area, px^2 (base scale)
    cell_size: int = 4  # feature cell side, px
    use_gray: bool = True  # 1 channel: luminance/255 - 0.5
    use_fhog: bool = True  # 31 channels: Felzenszwalb HOG
    use_color_names: bool = True  # 10 channels: CNnorm lookup (dropped on gray frames)
    output_sigma_factor: float = 1.0 / 16.0  # label sigma = this * sqrt(cells(w) * cells(h)), cells
    reg_window_max: float = 1e5  # spatial regulariser w outside the target box, unitless
    reg_window_min: float = 1e-3  # spatial regulariser w on the target box, unitless
    temporal_weight: float = 15.0  # mu of mu/2 ||f - f_{t-1}||^2, unitless
    admm_iterations: int = 2  # ADMM iterations per frame
    penalty_init: float = 1.0  # initial ADMM penalty gamma
    penalty_scale_step: float = 10.0  # penalty growth per iteration (beta)
    penalty_max: float = 0.1  # penalty cap gamma_max (below the start, as released: iteration 2 runs at 0.1)
    newton_iterations: int = 5  # Newton steps of each scale's sub-cell peak
    number_of_scales: int = 5  # scales searched by the translation filter
    scale_step: float = 1.01  # ratio between neighbouring scales
    # what the score means to the flight stack (tracker.confidence): not part of STRCF
    psr_main_lobe_rate: float = 0.225  # PSR main-lobe side as a fraction of sqrt(map cells)
    confidence_psr_floor: float = 4.0  # PSR at confidence 0 (no evidence of the target), PSR units
    confidence_psr_full: float = 12.0  # PSR at confidence 1, PSR units

    def __post_init__(self) -> None:
        refuse_invalid("STRCFParams", {
            "search_area_scale": self.search_area_scale > 0,
            "min_image_sample_size": 0 < self.min_image_sample_size <= self.max_image_sample_size,
            "cell_size": self.cell_size >= 1,
            "features": self.use_gray or self.use_fhog or self.use_color_names,
            "temporal_weight": self.temporal_weight >= 0,
            "admm_iterations": self.admm_iterations >= 1,
            "penalty_init/scale_step/max": self.penalty_init > 0 and self.penalty_scale_step > 0 and self.penalty_max > 0,
            **scale_search_checks(self),
        })

    def with_(self, **changes) -> "STRCFParams":
        """Return a copy with ``changes`` applied (validated)."""
        return replace(self, **changes)


class STRCFTracker(ScaleSearchTracker):
    """Spatial-temporal regularised correlation filter on gray + fHOG + Color Names.

    Parameters
    ----------
    params : STRCFParams, optional
    cn_table : ndarray, path, "auto" or None
        Color Names table (see :func:`tracker.cpcf.resolve_cn_table`).
    name : str, optional
        Registry name, reported in results (default "strcf").
    """

    params_class = STRCFParams
    default_name = "strcf"

    def __init__(self, params: STRCFParams | None = None, cn_table="auto", name: str | None = None) -> None:
        super().__init__(params, name=name)
        p = self.params
        self._cn_table = resolve_cn_table(cn_table) if p.use_color_names else None
        self.features = FeatureLayout(gray=p.use_gray, fhog=p.use_fhog,
                                      color_names=self._cn_table is not None).names

    def _region(self, target_hw: np.ndarray) -> SearchRegion:
        p = self.params
        return region_by_pixels(target_hw, p.search_area_scale, p.min_image_sample_size, p.max_image_sample_size,
                                p.cell_size)

    def _layout(self, color: bool) -> tuple[FeatureLayout, np.ndarray | None]:
        p = self.params
        use_cn = p.use_color_names and color and self._cn_table is not None
        return FeatureLayout(gray=p.use_gray, fhog=p.use_fhog, color_names=use_cn), self._cn_table if use_cn else None

    def _setup(self, region: SearchRegion, label: np.ndarray) -> SolverSetup:
        p = self.params
        reg = box_window(region.cells, region.box_cells, p.reg_window_min, p.reg_window_max)
        return make_setup(label, reg, 0.0, p.penalty_init, p.penalty_scale_step, p.penalty_max, p.admm_iterations,
                          temporal=p.temporal_weight)

    def _model(self, model_xf, sample_xf):
        return sample_xf  # no blending: the temporal term carries the past

    def _previous(self):
        return self._filter
