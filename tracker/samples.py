"""The square search region around the target and its cosine-windowed feature spectra."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from .features import FeatureExtractor
from .patches import extract_patch
from .peak import round_half_away
from .windows import hann_2d


@dataclass(frozen=True)
class SearchRegion:
    """Where the filter looks, fixed at initialisation.

    Attributes
    ----------
    scale : float
        Initial scale factor: image px per sample px.
    base_hw : ndarray, shape (2,), float64
        Target (height, width) at scale factor 1, px.
    sample_side : int
        Side of the square sample at scale factor 1, px (a multiple of ``cell``).
    cell : int
        Feature cell side, px.
    """

    scale: float
    base_hw: np.ndarray
    sample_side: int
    cell: int

    @property
    def cells(self) -> int:
        """Filter side in cells."""
        return self.sample_side // self.cell

    @property
    def box_cells(self) -> np.ndarray:
        """Target (rows, columns) in whole cells at scale 1, int."""
        return np.floor(self.base_hw / self.cell).astype(int)

    @property
    def label_sigma(self) -> float:
        """sqrt(cells(h) * cells(w)): the Gaussian label's sigma per unit output sigma factor, cells."""
        return math.sqrt(math.floor(self.base_hw[1] / self.cell) * math.floor(self.base_hw[0] / self.cell))


def square_side(base_hw, search_area_scale: float, cell: int) -> int:
    """Side of the square sample of area ``search_area_scale**2 * h * w``, rounded to whole cells (at least 2), px."""
    side = math.sqrt(float(np.prod(np.asarray(base_hw) * search_area_scale)))
    return int(max(round_half_away(side / cell), 2) * cell)


def region_by_pixels(target_hw, search_area_scale: float, min_area: float, max_area: float,
                     cell: int) -> SearchRegion:
    """The SRDCF family's rule (CPCF, STRCF): the sample's area is held within [min_area, max_area] px^2.

    Parameters
    ----------
    target_hw : (float, float)
        Initial target size, px.
    search_area_scale : float
        Sample side over sqrt(h * w).
    min_area, max_area : float
        Bounds of the sample area at scale 1, px^2.
    cell : int
        Feature cell side, px.
    """
    target_hw = np.asarray(target_hw, np.float64)
    search_area = float(np.prod(target_hw * search_area_scale))
    if search_area > max_area:
        scale = math.sqrt(search_area / max_area)
    elif search_area < min_area:
        scale = math.sqrt(search_area / min_area)
    else:
        scale = 1.0
    base_hw = target_hw / scale
    return SearchRegion(scale=scale, base_hw=base_hw, sample_side=square_side(base_hw, search_area_scale, cell),
                        cell=cell)


class WindowedSampler:
    """Square patches of the frame as cosine-windowed feature spectra.

    Parameters
    ----------
    extractor : FeatureExtractor
    sample_side : int
        The patch is resized to this side before feature extraction, px.
    bgr : bool
        Frames are BGR colour images.
    """

    def __init__(self, extractor: FeatureExtractor, sample_side: int, bgr: bool) -> None:
        self._extractor = extractor
        self.sample_side = sample_side
        self.features = extractor.allocate(sample_side)  # (D, n, n) float32, overwritten per sample
        self.window = hann_2d(self.features.shape[1:], zero_ends=True)
        self._bgr = bgr

    @property
    def shape(self) -> tuple[int, int]:
        """Feature map (rows, columns) in cells."""
        return self.features.shape[1:]

    def spectrum(self, image: np.ndarray, pos_yx, size_px: int) -> np.ndarray:
        """rfft2 of the windowed features of the ``size_px`` square around ``pos_yx``.

        Parameters
        ----------
        image : ndarray, shape (H, W, C), uint8
        pos_yx : (float, float)
            1-based centre (floored by :func:`tracker.patches.extract_patch`).
        size_px : int
            Patch side in image px.

        Returns
        -------
        ndarray, shape (D, n, n//2 + 1), complex64
        """
        side = self.sample_side
        patch = extract_patch(image, pos_yx, (size_px, size_px), (side, side))
        self._extractor.compute(patch, self.features, bgr=self._bgr)
        self.features *= self.window
        return sfft.rfft2(self.features, workers=1)
