"""The CPCF tracker (Fu et al., IROS 2020) and its SRDCF-style baseline."""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import fft as sfft

from .color_names import CN_TABLE_ENV, FETCH_COMMAND, auto_cn_table, check_cn_table, load_cn_table
from .errors import AssetWarning
from .confidence import ramp
from .features import FeatureExtractor, FeatureLayout
from .frames import FrameGuard, box_around, first_frame, working_image
from .params import CPCFParams
from .peak import (centred_response, psrm, round_half_away, shifted_response, signed_frequencies,
                   subcell_peak)
from .result import TrackResult
from .samples import WindowedSampler, region_by_pixels
from .scale import ScaleFilter
from .solver import PaperSolver, ReferenceSolver, box_window, make_setup
from .windows import gaussian_label

_CN_MISSING_WARNED = False


def _warn_cn_missing(reason: str) -> None:
    """One warning per process, one line: the run goes on without Color Names."""
    global _CN_MISSING_WARNED
    if not _CN_MISSING_WARNED:
        warnings.warn(f"Color Names table {reason}; CPCF runs on gray + fHOG, which loses the target far more "
                      f"often. Fetch the table with: {FETCH_COMMAND} (or set {CN_TABLE_ENV} to a CNnorm .npy)",
                      AssetWarning, stacklevel=4)
        _CN_MISSING_WARNED = True


def resolve_cn_table(cn_table) -> np.ndarray | None:
    """Turn the ``cn_table`` argument into an array, or None when unavailable.

    ``"auto"`` takes ``$UAVTRACK_CN_TABLE`` or the user cache, else downloads
    and verifies the table into the cache; when that fails it warns once (one
    line) and CPCF runs on gray + fHOG. A path must hold a valid table; None
    disables CN.
    """
    if cn_table is None:
        return None
    if isinstance(cn_table, np.ndarray):
        return check_cn_table(cn_table, "passed as an array")
    if isinstance(cn_table, str) and cn_table == "auto":
        table, reason = auto_cn_table()
        if table is None:
            _warn_cn_missing(reason)
        return table
    return load_cn_table(cn_table)


class CPCFTracker:
    """Consistency-pursued correlation filter tracker.

    Parameters
    ----------
    params : CPCFParams
        Reference defaults unless changed.
    cn_table : ndarray, path, "auto" or None
        Color Names table (see :func:`resolve_cn_table`).
    name : str
        Registry name, reported in results.

    Its score is the PSRM; :meth:`confidence` maps it onto the flight stack's
    0-1 scale (:mod:`tracker.confidence`).
    """

    confidence_is_evidence = True  # a high PSRM is a sharp, single peak: evidence of the target

    def __init__(self, params: CPCFParams = CPCFParams(), cn_table="auto", name: str = "cpcf") -> None:
        self.params = params
        self.name = name
        self._cn_table = resolve_cn_table(cn_table) if params.use_color_names else None
        self._guard = FrameGuard()
        # The feature groups this tracker runs on; CN drops out on gray frames (final after initialize).
        self.features: list[str] = FeatureLayout(gray=params.use_gray, fhog=params.use_fhog,
                                                 color_names=self._cn_table is not None).names
        self.diagnostics = False  # also compute the consistency map (for logging; costs ~0.3 ms)
        self.deterministic = True

    def confidence(self, score: float) -> float:
        """The PSRM ``score`` on the 0-1 scale: linear from ``confidence_psrm_floor`` to ``confidence_psrm_full``."""
        p = self.params
        return ramp(score, p.confidence_psrm_floor, p.confidence_psrm_full)

    # ------------------------------------------------------------------ set-up
    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        """Start tracking ``box`` (x, y, w, h, 1-based) in ``frame`` (uint8 BGR or gray)."""
        p = self.params
        image, self._is_color, self.pos, target_hw = first_frame(self._guard, frame, box)
        cell = p.cell_size
        region = region_by_pixels(target_hw, p.search_area_scale, p.min_image_sample_size,
                                  p.max_image_sample_size, cell)
        self.scale = self._scale0 = region.scale
        self.base_hw = region.base_hw
        self.sample_side = region.sample_side
        n = region.cells

        use_cn = p.use_color_names and self._is_color and self._cn_table is not None
        self.layout = FeatureLayout(gray=p.use_gray, fhog=p.use_fhog, color_names=use_cn)
        self.features = self.layout.names
        self._extractor = FeatureExtractor(self.layout, self._cn_table if use_cn else None, cell)
        self._sampler = WindowedSampler(self._extractor, self.sample_side, self._is_color)

        freqs = signed_frequencies(n)
        self._ky = freqs
        self._kx = freqs
        label = gaussian_label((n, n), region.label_sigma * p.output_sigma_factor)
        reg = box_window(n, region.box_cells, p.reg_window_min, p.reg_window_max)
        setup = make_setup(label, reg, p.gamma, p.admm_mu_init, p.admm_mu_scale, p.admm_mu_max, p.admm_iterations)
        solver_cls = ReferenceSolver if p.variant == "reference" else PaperSolver
        self._solver = solver_cls(setup, self.layout.channels)

        self._scale_filter = ScaleFilter(
            target_hw, self.base_hw, self.sample_side, image.shape[:2], n_scales=p.number_of_scales,
            step=p.scale_step, sigma_factor=p.scale_sigma_factor, learning_rate=p.scale_learning_rate,
            model_max_area=p.scale_model_max_area, lam=p.scale_lambda, cell=cell, bgr=self._is_color)

        self._model_xf = None
        self._train(image, None, 0.0)
        self._scale_filter.update_model(image, self.pos, self.scale)
        return TrackResult(box=self._box(), score=float("nan"), scale=1.0)

    # --------------------------------------------------------------- per frame
    def update(self, frame: np.ndarray) -> TrackResult:
        """Track one frame; returns the new box, PSRM, response maps and h_k.

        A colour frame is read in place (not copied): it must not change until
        this call returns.
        """
        p = self.params
        image = self._to_working(self._guard.check(frame))

        sample_pos = np.array([round_half_away(v) for v in self.pos])
        response = self._detect_response(self._sample_spectrum(image, sample_pos))
        dy, dx = subcell_peak(response, self._ky, self._kx, p.newton_iterations)
        self.pos = sample_pos + np.array([dy, dx]) * p.cell_size * self.scale

        if p.variant == "reference":
            consistency_map = shifted_response(response)
            solver_input = consistency_map
        else:
            centred = centred_response(response)
            consistency_map = np.fft.fftshift(centred)
            solver_input = sfft.rfft2(centred, workers=1)
        score = psrm(consistency_map, p.psrm_main_lobe_rate, p.psrm_peak_weight)
        h_k = self._dynamic_factor(score)

        self.scale = self._scale_filter.detect(image, self.pos, self.scale)
        self._train(image, solver_input, h_k)
        self._scale_filter.update_model(image, self.pos, self.scale)
        consistency = self._consistency(consistency_map) if self.diagnostics else None
        return TrackResult(box=self._box(), score=float(score), response=np.fft.fftshift(response).astype(np.float32),
                           shifted_response=consistency_map.astype(np.float32), consistency_map=consistency, h_k=h_k,
                           scale=float(self.scale / self._scale0))

    # ----------------------------------------------------------------- helpers
    def _detect_response(self, xtf: np.ndarray) -> np.ndarray:
        """Unshifted detection response of a sample spectrum, shape (H, W), float64."""
        scores = np.einsum("dhw,dhw->hw", np.conj(self._filter), xtf)
        return sfft.irfft2(scores, s=self._sampler.shape, workers=1).astype(np.float64)

    def _consistency(self, shifted_map: np.ndarray) -> np.ndarray:
        """C = R' (new filter on the model) correlated with M, fftshifted, float32."""
        shape = self._sampler.shape
        r_new = np.einsum("dhw,dhw->hw", np.conj(self._filter), self._model_xf)
        c = sfft.irfft2(np.conj(r_new) * sfft.rfft2(np.fft.ifftshift(shifted_map)), s=shape)
        return np.fft.fftshift(c).astype(np.float32)

    def _to_working(self, frame: np.ndarray) -> np.ndarray:
        """The frame as (H, W, C) uint8: colour frames stay BGR (the features read them as RGB)."""
        return working_image(frame, self._is_color)

    def _sample_spectrum(self, image: np.ndarray, pos_yx) -> np.ndarray:
        return self._sampler.spectrum(image, pos_yx, int(round_half_away(self.sample_side * self.scale)))

    def _dynamic_factor(self, score: float) -> float:
        p = self.params
        if not p.dynamic_label:
            return 1.0
        clamped = min(max(score, 0.0), p.psrm_clamp) if math.isfinite(score) else 0.0
        return p.h_min + clamped / p.psrm_clamp * (p.h_max - p.h_min)

    def _train(self, image: np.ndarray, solver_input, h_k: float) -> None:
        sample_pos = np.array([round_half_away(v) for v in self.pos])
        xlf = self._sample_spectrum(image, sample_pos)
        if self._model_xf is None:
            self._model_xf = xlf
        else:
            lr = np.float32(self.params.learning_rate)
            self._model_xf = (1 - lr) * self._model_xf + lr * xlf
        self._filter = self._solver.solve(self._model_xf, solver_input, h_k)

    def _box(self) -> tuple[float, float, float, float]:
        box = box_around(self.pos, self.base_hw * self.scale)
        if self.params.round_output_box:
            box = tuple(round_half_away(v) for v in box)
        return tuple(float(v) for v in box)
