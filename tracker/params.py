"""Parameters of the CPCF family, with the authors' reference defaults."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from .errors import TrackerInputError


def refuse_invalid(owner: str, checks: dict[str, bool]) -> None:
    """Raise :class:`TrackerInputError` naming every field of ``owner`` whose check is False."""
    bad = [name for name, ok in checks.items() if not ok]
    if bad:
        raise TrackerInputError(f"{owner}: invalid value for {', '.join(bad)}")


@dataclass(frozen=True, kw_only=True)
class CPCFParams:
    """CPCF parameters; every default is the reference value.

    ``variant="reference"`` reproduces the authors' MATLAB code;
    ``variant="paper"`` solves the paper's objective as written.
    """

    variant: Literal["reference", "paper"] = "reference"  # solver formulation
    search_area_scale: float = 5.0  # square search side = this * sqrt(w*h) of the target, px
    min_image_sample_size: float = 150.0**2  # lower bound on the sample area, px^2 (base scale)
    max_image_sample_size: float = 200.0**2  # upper bound on the sample area, px^2 (base scale)
    cell_size: int = 4  # feature cell side, px
    use_gray: bool = True  # 1 channel: luminance/255 - 0.5
    use_fhog: bool = True  # 31 channels: Felzenszwalb HOG, 9 orientations, clip 0.2
    use_color_names: bool = True  # 10 channels: CNnorm lookup (dropped on gray frames)
    output_sigma_factor: float = 1.0 / 16.0  # label sigma = this * sqrt(cells(w) * cells(h)), cells
    reg_window_max: float = 1e5  # spatial regulariser outside the target box, unitless
    reg_window_min: float = 1e-3  # spatial regulariser on the target box, unitless
    gamma: float = 0.9  # weight of the consistency term, unitless (0 = SRDCF-style baseline)
    dynamic_label: bool = True  # scale the ideal consistency map by h_k from PSRM
    h_min: float = 0.6  # dynamic label factor at PSRM = 0
    h_max: float = 1.2  # dynamic label factor at PSRM = psrm_clamp
    psrm_clamp: float = 50.0  # PSRM is clamped to [0, this] before mapping to h_k (alpha)
    psrm_peak_weight: float = 100.0  # PSRM = PSR + this * R_max (beta)
    psrm_main_lobe_rate: float = 0.225  # main-lobe side as a fraction of sqrt(map cells)
    learning_rate: float = 0.042  # appearance model update rate (eta)
    admm_iterations: int = 2  # ADMM iterations per frame
    admm_mu_init: float = 1.0  # initial ADMM penalty
    admm_mu_scale: float = 10.0  # penalty growth per iteration
    admm_mu_max: float = 100.0  # penalty cap
    newton_iterations: int = 5  # Newton steps of the sub-cell peak search
    number_of_scales: int = 33  # DSST scale samples
    scale_step: float = 1.03  # ratio between neighbouring scales
    scale_sigma_factor: float = 0.5  # scale label sigma = this * sqrt(number_of_scales)
    scale_learning_rate: float = 0.025  # scale model update rate
    scale_model_max_area: float = 512.0  # scale sample area cap, px^2
    scale_lambda: float = 1e-4  # scale filter regulariser
    round_output_box: bool = True  # round the box half away from zero, as the reference does
    # what the PSRM means to the flight stack (tracker.confidence): not part of the reference tracker
    confidence_psrm_floor: float = 2.0  # PSRM at confidence 0 (no evidence of the target), PSRM units
    confidence_psrm_full: float = 10.0  # PSRM at confidence 1 (CPCF by day 8-25 on the car, at night 4-6), PSRM units

    def __post_init__(self) -> None:
        checks = {
            "variant": self.variant in ("reference", "paper"),
            "search_area_scale": self.search_area_scale > 0,
            "cell_size": self.cell_size >= 1,
            "min_image_sample_size": 0 < self.min_image_sample_size <= self.max_image_sample_size,
            "gamma": self.gamma >= 0,
            "learning_rate": 0 < self.learning_rate <= 1,
            "admm_iterations": self.admm_iterations >= 1,
            "newton_iterations": self.newton_iterations >= 0,
            "number_of_scales": self.number_of_scales >= 1,
            "scale_step": self.scale_step > 1,
            "psrm_clamp": self.psrm_clamp > 0,
            "features": self.use_gray or self.use_fhog or self.use_color_names,
            "confidence_psrm_floor/full": 0 <= self.confidence_psrm_floor < self.confidence_psrm_full,
        }
        refuse_invalid("CPCFParams", checks)

    def with_(self, **changes) -> "CPCFParams":
        """Return a copy with ``changes`` applied (validated)."""
        return replace(self, **changes)


def srdcf_params(base: CPCFParams | None = None) -> CPCFParams:
    """The SRDCF-style baseline: the same solver without the consistency term."""
    return (base or CPCFParams()).with_(gamma=0.0, dynamic_label=False)
