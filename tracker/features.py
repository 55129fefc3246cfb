"""CPCF's feature block: gray, fHOG and Color Names, all at cell size 4.

Channel order is gray (1), fHOG (31), CN (10). On gray frames CN is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .fhog import FHOG_CHANNELS, _fhog_into

# MATLAB rgb2gray weights, as the reference uses them.
_GRAY_R, _GRAY_G, _GRAY_B = 0.298936021293775, 0.587043074451121, 0.114020904255103
_CN_CHANNELS = 10
# DSST's feature (Staple's too): gray, then fHOG's 27 orientation channels; the 4 texture channels
# that follow them in a gray + fHOG block are left out.
DSST_CHANNELS = 1 + 27


@njit(cache=True)
def _gray_cells_into(patch, cell, bgr, out):
    """Mean of (luminance/255 - 0.5) per cell; patch (H, W, C) uint8 RGB (BGR if ``bgr``) or C=1."""
    hb = patch.shape[0] // cell
    wb = patch.shape[1] // cell
    color = patch.shape[2] == 3
    r_ch = 2 if bgr else 0
    b_ch = 0 if bgr else 2
    inv = 1.0 / (cell * cell * 255.0)
    for cy in range(hb):
        for cx in range(wb):
            acc = 0.0
            for y in range(cy * cell, cy * cell + cell):
                for x in range(cx * cell, cx * cell + cell):
                    if color:
                        acc += (_GRAY_R * patch[y, x, r_ch] + _GRAY_G * patch[y, x, 1]
                                + _GRAY_B * patch[y, x, b_ch])
                    else:
                        acc += patch[y, x, 0]
            out[cy, cx] = acc * inv - 0.5


@njit(cache=True)
def _cn_cells_into(patch, table, cell, bgr, out):
    """Mean CNnorm vector per cell; patch (H, W, 3) uint8 RGB (BGR if ``bgr``), out (10, hb, wb).

    ``table`` is float64 (the float32 table widened, which is exact) so the
    per-pixel sums need no conversion.
    """
    hb = patch.shape[0] // cell
    wb = patch.shape[1] // cell
    r_ch = 2 if bgr else 0
    b_ch = 0 if bgr else 2
    acc = np.zeros(_CN_CHANNELS, np.float64)
    inv = 1.0 / (cell * cell)
    for cy in range(hb):
        for cx in range(wb):
            acc[:] = 0.0
            for y in range(cy * cell, cy * cell + cell):
                for x in range(cx * cell, cx * cell + cell):
                    idx = (patch[y, x, r_ch] // 8) + 32 * (patch[y, x, 1] // 8) + 1024 * (patch[y, x, b_ch] // 8)
                    for k in range(_CN_CHANNELS):
                        acc[k] += table[idx, k]
            for k in range(_CN_CHANNELS):
                out[k, cy, cx] = acc[k] * inv


@njit(cache=True)
def _features_into(patch, table, cell, use_gray, use_fhog, use_cn, bgr, out):
    c = 0
    if use_gray:
        _gray_cells_into(patch, cell, bgr, out[0])
        c = 1
    if use_fhog:
        _fhog_into(patch, cell, out[c:c + FHOG_CHANNELS], bgr)
        c += FHOG_CHANNELS
    if use_cn:
        _cn_cells_into(patch, table, cell, bgr, out[c:])


@dataclass(frozen=True)
class FeatureLayout:
    """Which feature groups are on, and how many channels they give."""

    gray: bool
    fhog: bool
    color_names: bool

    @property
    def channels(self) -> int:
        return int(self.gray) + FHOG_CHANNELS * int(self.fhog) + 10 * int(self.color_names)

    @property
    def names(self) -> list[str]:
        return [n for n, on in (("gray", self.gray), ("fhog", self.fhog), ("cn", self.color_names)) if on]


class FeatureExtractor:
    """Computes the feature block of square patches into a preallocated buffer.

    Parameters
    ----------
    layout : FeatureLayout
    cn_table : ndarray, shape (32768, 10), float32, or None
        Required when ``layout.color_names`` is on.
    cell : int
        Cell side in pixels.
    """

    def __init__(self, layout: FeatureLayout, cn_table: np.ndarray | None, cell: int) -> None:
        if layout.color_names and cn_table is None:
            raise ValueError("Color Names features need a table")
        self.layout = layout
        self.cell = cell
        # float64 holds every float32 exactly: the sums see the table's values, without conversions
        self._table = (np.asarray(cn_table, np.float64) if cn_table is not None
                       else np.zeros((1, _CN_CHANNELS), np.float64))

    def allocate(self, side_px: int) -> np.ndarray:
        """Buffer for one ``side_px``-square patch: shape (D, side/cell, side/cell), float32."""
        return self.allocate_hw((side_px, side_px))

    def allocate_hw(self, patch_hw: tuple[int, int]) -> np.ndarray:
        """Buffer for one (h, w) px patch: shape (D, h/cell, w/cell), float32."""
        return np.empty((self.layout.channels, patch_hw[0] // self.cell, patch_hw[1] // self.cell), np.float32)

    def compute(self, patch: np.ndarray, out: np.ndarray, bgr: bool = False) -> np.ndarray:
        """Fill ``out`` with the features of ``patch``.

        Parameters
        ----------
        patch : ndarray, shape (h, w, 3) RGB or (h, w, 1), uint8
        out : ndarray, shape (D, h/cell, w/cell), float32
        bgr : bool
            ``patch`` is BGR (as OpenCV reads frames): the result equals that
            of its RGB version.
        """
        lay = self.layout
        n_h, n_w = patch.shape[0] // self.cell, patch.shape[1] // self.cell
        if out.shape != (lay.channels, n_h, n_w) or out.dtype != np.float32 or patch.dtype != np.uint8:
            # the kernel does not check bounds: a wrong buffer would corrupt memory
            raise ValueError(f"feature buffer of shape {out.shape} ({out.dtype}) does not fit a {patch.shape} "
                             f"{patch.dtype} patch: expected ({lay.channels}, {n_h}, {n_w}) float32 for uint8")
        _features_into(patch, self._table, self.cell, lay.gray, lay.fhog, lay.color_names, bgr, out)
        return out


def dsst_extractor(cell: int) -> FeatureExtractor:
    """Gray + fHOG extractor whose first :data:`DSST_CHANNELS` channels are DSST's feature."""
    return FeatureExtractor(FeatureLayout(gray=True, fhog=True, color_names=False), None, cell)
