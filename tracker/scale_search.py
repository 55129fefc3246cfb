"""Scale search with the translation filter, and the tracking loop of the filters that use it (BACF, STRCF).

Instead of a separate scale filter (DSST, as CPCF has), BACF and STRCF run
their translation filter on a few rescaled samples and keep the scale whose
sub-cell peak is highest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from .features import FeatureExtractor, FeatureLayout
from .frames import box_around
from .peak import round_half_away, signed_frequencies, subcell_peak_scored
from .peers import PSRPeer
from .result import TrackResult
from .samples import SearchRegion, WindowedSampler
from .scale import scale_factor_bounds
from .solver import PaperSolver, SolverSetup
from .windows import gaussian_label


@dataclass(frozen=True)
class ScaleDetection:
    """The best peak over the searched scales.

    Attributes
    ----------
    shift_px : ndarray, shape (2,), float64
        Target displacement (rows, columns) from the sample centre, image px.
    scale : float
        The new scale factor, clamped to the admissible range.
    response : ndarray, shape (n, n), float64
        Unshifted response of the chosen scale (zero displacement at (0, 0)).
    """

    shift_px: np.ndarray
    scale: float
    response: np.ndarray


class ScaleSearch:
    """Detection over ``n_scales`` samples, ``step`` apart.

    Parameters
    ----------
    sampler : WindowedSampler
    n_scales : int
        Scales searched, centred on the current one.
    step : float
        Ratio between neighbouring scales.
    frame_hw : (int, int)
        Frame size, px.
    region : SearchRegion
    newton_iterations : int
        Newton steps of each scale's sub-cell peak.
    """

    def __init__(self, sampler: WindowedSampler, *, n_scales: int, step: float, frame_hw, region: SearchRegion,
                 newton_iterations: int) -> None:
        exps = np.arange(n_scales) - (n_scales - 1) // 2  # -floor((S-1)/2) .. ceil((S-1)/2)
        self.factors = step ** exps.astype(np.float64)
        self.min_factor, self.max_factor = scale_factor_bounds(step, region.sample_side, frame_hw, region.base_hw)
        self._sampler = sampler
        self._cell = region.cell
        self._freqs = signed_frequencies(region.cells)
        self._iterations = newton_iterations
        n = region.cells
        self._spectra = np.empty((n_scales, sampler.features.shape[0], n, n // 2 + 1), np.complex64)

    def detect(self, filter_f: np.ndarray, image: np.ndarray, sample_pos, scale: float) -> ScaleDetection:
        """Locate the target around ``sample_pos`` with the filter ``filter_f`` (D, n, n//2+1)."""
        side = self._sampler.sample_side
        for s, factor in enumerate(self.factors):
            self._spectra[s] = self._sampler.spectrum(image, sample_pos, int(round_half_away(side * scale * factor)))
        scores = np.einsum("dhw,sdhw->shw", np.conj(filter_f), self._spectra)
        responses = sfft.irfft2(scores, s=self._sampler.shape, workers=1).astype(np.float64)
        best, best_value, best_shift = 0, -math.inf, (0.0, 0.0)
        for s in range(self.factors.size):
            dy, dx, value = subcell_peak_scored(responses[s], self._freqs, self._freqs, self._iterations)
            if value > best_value:  # the first of equal peaks, as MATLAB's max
                best, best_value, best_shift = s, value, (dy, dx)
        factor = float(self.factors[best])
        shift = np.array(best_shift) * (self._cell * scale * factor)
        new_scale = min(max(scale * factor, self.min_factor), self.max_factor)
        return ScaleDetection(shift_px=shift, scale=float(new_scale), response=responses[best])


def scale_search_checks(p) -> dict[str, bool]:
    """The validity checks of the parameters every :class:`ScaleSearchTracker` reads (for ``refuse_invalid``)."""
    return {
        "newton_iterations": p.newton_iterations >= 0,
        "number_of_scales": p.number_of_scales >= 1,
        "scale_step": p.scale_step > 1,
        "confidence_psr_floor/full": 0 <= p.confidence_psr_floor < p.confidence_psr_full,
    }


class ScaleSearchTracker(PSRPeer):
    """The loop BACF and STRCF share: scale search, then one ADMM solve of :class:`PaperSolver` per frame.

    Subclasses give the search region, the features, the solver set-up, how
    the model takes a new sample and what the temporal term pulls toward.
    Their params need ``output_sigma_factor``, ``number_of_scales``,
    ``scale_step``, ``newton_iterations``, ``psr_main_lobe_rate`` and
    ``confidence_psr_floor``/``_full``.

    The score is the response's peak-to-sidelobe ratio (PSR, of the chosen
    scale); :meth:`confidence` ramps it onto [0, 1].
    """

    # hooks ------------------------------------------------------------------
    def _region(self, target_hw: np.ndarray) -> SearchRegion:
        raise NotImplementedError

    def _layout(self, color: bool) -> tuple[FeatureLayout, np.ndarray | None]:
        """The features on this sequence and the Color Names table they need (or None)."""
        raise NotImplementedError

    def _setup(self, region: SearchRegion, label: np.ndarray) -> SolverSetup:
        raise NotImplementedError

    def _model(self, model_xf: np.ndarray | None, sample_xf: np.ndarray) -> np.ndarray:
        """The appearance model the filter is trained on, given this frame's sample spectrum."""
        raise NotImplementedError

    def _translation(self, shift_px: np.ndarray) -> np.ndarray:
        """The displacement applied to the sample position, px."""
        return shift_px

    def _previous(self) -> np.ndarray | None:
        """The filter the temporal term pulls toward (None: no temporal term)."""
        return None

    # the protocol ---------------------------------------------------------------
    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        """Start tracking ``box`` (x, y, w, h, 1-based) in ``frame`` (uint8 BGR or gray)."""
        p = self.params
        image, target_hw = self._start(frame, box)
        region = self._region(target_hw)
        self.region = region
        self.scale = self._scale0 = region.scale
        layout, table = self._layout(self._is_color)
        self.features = layout.names
        self._sampler = WindowedSampler(FeatureExtractor(layout, table, region.cell), region.sample_side,
                                        self._is_color)
        label = gaussian_label((region.cells, region.cells), region.label_sigma * p.output_sigma_factor)
        self._solver = PaperSolver(self._setup(region, label), layout.channels)
        self._search = ScaleSearch(self._sampler, n_scales=p.number_of_scales, step=p.scale_step,
                                   frame_hw=image.shape[:2], region=region, newton_iterations=p.newton_iterations)
        self._model_xf = None
        self._filter = None
        self._train(image)
        return TrackResult(box=self._box(), score=float("nan"), scale=1.0)

    def update(self, frame: np.ndarray) -> TrackResult:
        """Track one frame: the new box, the PSR and the chosen scale's response.

        A colour frame is read in place (not copied): it must not change until
        this call returns.
        """
        image = self._next(frame)
        sample_pos = np.array([round_half_away(v) for v in self.pos])
        found = self._search.detect(self._filter, image, sample_pos, self.scale)
        self.pos = sample_pos + self._translation(found.shift_px)
        self.scale = found.scale
        centred = np.fft.fftshift(found.response)
        score = self._psr(centred)
        self._train(image)
        return TrackResult(box=self._box(), score=float(score), response=centred.astype(np.float32),
                           scale=float(self.scale / self._scale0))

    # helpers --------------------------------------------------------------------
    def _train(self, image: np.ndarray) -> None:
        sample_pos = np.array([round_half_away(v) for v in self.pos])
        size = int(round_half_away(self.region.sample_side * self.scale))
        self._model_xf = self._model(self._model_xf, self._sampler.spectrum(image, sample_pos, size))
        self._filter = self._solver.solve(self._model_xf, None, 0.0, previous=self._previous())

    def _box(self) -> tuple[float, float, float, float]:
        return box_around(self.pos, self.region.base_hw * self.scale)
