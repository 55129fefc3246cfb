"""Felzenszwalb 31-channel HOG, as computed by Dollár's toolbox (``fhog``).

The kernels follow the toolbox step by step (gradient, 18-bin hard orientation
voting with bilinear spatial interpolation, 2x2 block normalisation, clipping
and the 4 texture channels) so that CPCF sees the features its authors used.
The toolbox's approximate square roots and acos table are replaced by exact
ones, which moves values by about 1e-4 and flips rare bin-edge pixels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FHOG_CHANNELS = 31
_N_ORIENT = 9
_CLIP = 0.2
_TEXTURE_WEIGHT = 0.2357


# tan of the bin edges 10, 30, 50 and 70 degrees inside the first quadrant.
_TAN_EDGES = (math.tan(math.radians(10.0)), math.tan(math.radians(30.0)),
              math.tan(math.radians(50.0)), math.tan(math.radians(70.0)))


def _gx_zero_bin(gy: float) -> int:
    """Orientation bin of a gradient with gx = 0, exactly as atan2 rounds it."""
    n_bins = 2 * _N_ORIENT
    theta = math.atan2(gy, 0.0)
    if theta < 0.0:
        theta += 2.0 * math.pi
    b = int(theta * (n_bins / (2.0 * math.pi)) + 0.5)
    return 0 if b >= n_bins else b


def _orientation_table() -> np.ndarray:
    """Bin lookup, shape (7, 5): row = sign case, column = first-quadrant bin 0-4.

    Rows 0-3 are gx > 0 / < 0 times gy >= 0 / < 0 (the quadrant fold of the
    toolbox's atan2 bins); rows 4-6 are gx = 0 with gy > 0, < 0 and = 0.
    A table instead of branches: gradient signs are unpredictable.
    """
    n_bins = 2 * _N_ORIENT
    lut = np.empty((7, 5), np.int64)
    for b in range(5):
        lut[0, b] = b
        lut[1, b] = n_bins - b if b > 0 else 0
        lut[2, b] = _N_ORIENT - b
        lut[3, b] = _N_ORIENT + b
        lut[4, b] = _gx_zero_bin(1.0)
        lut[5, b] = _gx_zero_bin(-1.0)
        lut[6, b] = _gx_zero_bin(0.0)
    return lut


_ORIENT_LUT = _orientation_table()
_T0, _T1, _T2, _T3 = _TAN_EDGES


@njit(cache=True)
def _fhog_into(image, cell, out, reverse_channels):
    """Write the fHOG of ``image`` into ``out``.

    Parameters
    ----------
    image : ndarray, shape (H, W, C), uint8
        Pixel values 0-255; with C > 1 the channel of largest gradient wins,
        the first one (in channel order) on ties.
    cell : int
        Cell side in pixels.
    out : ndarray, shape (31, H // cell, W // cell), float32
        Destination, channels first.
    reverse_channels : bool
        Visit channels last to first, so that a BGR image ties like its RGB
        version.
    """
    h, w, n_ch = image.shape
    hb = h // cell
    wb = w // cell
    n_bins = 2 * _N_ORIENT
    lut = _ORIENT_LUT
    area = cell * cell

    # Histograms (hb, 18, wb): a vote touches nearby memory, and the block normalisation runs along rows.
    hist = np.zeros((hb, n_bins, wb), np.float32)
    inv_cell = 1.0 / cell
    x_lo = np.empty(wb * cell, np.int64)
    x_w = np.empty(wb * cell, np.float32)
    x_w1 = np.empty(wb * cell, np.float64)  # 1 - x_w, as float64 like the expression it replaces
    for x in range(wb * cell):
        xb = (x + 0.5) * inv_cell - 0.5
        x_lo[x] = int(math.floor(xb)) if xb >= 0.0 else -1
        x_w[x] = xb - x_lo[x]
        x_w1[x] = 1.0 - x_w[x]
    # Dividing by a power of two is multiplying by its exact inverse (cell 4: area 16).
    area_pow2 = (area & (area - 1)) == 0
    inv_area = 1.0 / area
    mag = np.empty(w, np.float32)
    ori = np.empty(w, np.int64)
    # Row by row: the strongest channel's gradient of each pixel, then its orientation and bilinear
    # vote, in raster order (the order fixes the float32 sums). Gradients of uint8 values are exact
    # in float64, so only the magnitude's square root rounds.
    best = np.empty(w, np.float64)
    best_gx = np.empty(w, np.float64)
    best_gy = np.empty(w, np.float64)
    gx = np.empty(w, np.float64)
    gy = np.empty(w, np.float64)
    for y in range(hb * cell):
        y_lo = y - 1 if y > 0 else 0
        y_hi = y + 1 if y < h - 1 else h - 1
        ry = 0.5 if (y > 0 and y < h - 1) else 1.0
        for k in range(n_ch):
            c = n_ch - 1 - k if reverse_channels else k
            for x in range(1, w - 1):  # interior columns: central difference, branch-free
                gx[x] = (np.float64(image[y, x + 1, c]) - np.float64(image[y, x - 1, c])) * 0.5
            gx[0] = np.float64(image[y, min(1, w - 1), c]) - np.float64(image[y, 0, c])
            gx[w - 1] = np.float64(image[y, w - 1, c]) - np.float64(image[y, max(w - 2, 0), c])
            for x in range(w):
                gy[x] = (np.float64(image[y_hi, x, c]) - np.float64(image[y_lo, x, c])) * ry
            if k == 0:
                for x in range(w):
                    best[x] = gx[x] * gx[x] + gy[x] * gy[x]
                    best_gx[x] = gx[x]
                    best_gy[x] = gy[x]
            else:  # a later channel wins only with a strictly larger gradient
                for x in range(w):
                    m2 = gx[x] * gx[x] + gy[x] * gy[x]
                    take = m2 > best[x]
                    best[x] = m2 if take else best[x]
                    best_gx[x] = gx[x] if take else best_gx[x]
                    best_gy[x] = gy[x] if take else best_gy[x]

        # Magnitude and orientation bin of the row (branch-free, so it vectorises).
        for x in range(wb * cell):
            mag[x] = np.float32(math.sqrt(best[x]) * inv_area) if area_pow2 else np.float32(math.sqrt(best[x]) / area)
            bx = best_gx[x]
            by = best_gy[x]
            ax = abs(bx)
            ay = abs(by)
            q = int(ay >= ax * _T0) + int(ay >= ax * _T1) + int(ay >= ax * _T2) + int(ay >= ax * _T3)
            neg_y = int(by < 0.0)
            gx_zero = int(bx == 0.0)
            row = gx_zero * (4 + neg_y + 2 * int(by == 0.0)) + (1 - gx_zero) * (2 * int(bx < 0.0) + neg_y)
            ori[x] = lut[row, q]

        yb = (y + 0.5) * inv_cell - 0.5
        yb0 = int(math.floor(yb)) if yb >= 0.0 else -1
        yd = np.float32(yb - yb0)
        w_top = 1.0 - yd
        has_top = yb0 >= 0
        has_bottom = yb0 < hb - 1
        for x in range(wb * cell):
            m = mag[x]
            o = ori[x]
            xb0 = x_lo[x]
            xd = x_w[x]
            xd1 = x_w1[x]
            m_top = w_top * m
            m_bot = yd * m
            if xb0 >= 0:
                if has_top:
                    hist[yb0, o, xb0] += xd1 * m_top
                if has_bottom:
                    hist[yb0 + 1, o, xb0] += xd1 * m_bot
            if xb0 < wb - 1:
                if has_top:
                    hist[yb0, o, xb0 + 1] += xd * m_top
                if has_bottom:
                    hist[yb0 + 1, o, xb0 + 1] += xd * m_bot

    # Border cells collect 7/8 of an interior cell's weight.
    edge = np.float32(8.0 / 7.0)
    for y in range(hb):
        for o in range(n_bins):
            hist[y, o, 0] *= edge
            hist[y, o, wb - 1] *= edge
    for x in range(wb):
        for o in range(n_bins):
            hist[0, o, x] *= edge
            hist[hb - 1, o, x] *= edge

    energy = np.zeros((hb, wb), np.float64)
    for o in range(_N_ORIENT):
        for y in range(hb):
            for x in range(wb):
                v = hist[y, o, x] + hist[y, o + _N_ORIENT, x]
                energy[y, x] += v * v

    # norm[i + 1, j + 1] belongs to the 2x2 block whose top-left cell is (i, j).
    eps = 1e-4 / 4.0 / cell ** 4
    norm = np.zeros((hb + 1, wb + 1), np.float64)
    for i in range(hb - 1):
        for j in range(wb - 1):
            s = energy[i, j] + energy[i + 1, j] + energy[i, j + 1] + energy[i + 1, j + 1]
            norm[i + 1, j + 1] = 1.0 / math.sqrt(s + eps)
    for i in range(1, hb):
        norm[i, 0] = norm[i, 1]
        norm[i, wb] = norm[i, wb - 1]
    for j in range(wb + 1):
        norm[0, j] = norm[1, j]
        norm[hb, j] = norm[hb - 1, j]

    # Row by row, each channel along x (contiguous); per cell the sums run over the bins in order.
    tex = np.empty((4, wb), np.float64)
    for y in range(hb):
        for x in range(wb):
            tex[0, x] = 0.0
            tex[1, x] = 0.0
            tex[2, x] = 0.0
            tex[3, x] = 0.0
        for o in range(n_bins):
            for x in range(wb):
                r = hist[y, o, x]
                a0 = min(r * norm[y + 1, x + 1], _CLIP)
                a1 = min(r * norm[y, x + 1], _CLIP)
                a2 = min(r * norm[y + 1, x], _CLIP)
                a3 = min(r * norm[y, x], _CLIP)
                out[o, y, x] = 0.5 * (a0 + a1 + a2 + a3)
                tex[0, x] += a0
                tex[1, x] += a1
                tex[2, x] += a2
                tex[3, x] += a3
        for o in range(_N_ORIENT):
            for x in range(wb):
                r = hist[y, o, x] + hist[y, o + _N_ORIENT, x]
                out[n_bins + o, y, x] = 0.5 * (min(r * norm[y + 1, x + 1], _CLIP) + min(r * norm[y, x + 1], _CLIP)
                                               + min(r * norm[y + 1, x], _CLIP) + min(r * norm[y, x], _CLIP))
        base = n_bins + _N_ORIENT
        for x in range(wb):
            out[base, y, x] = _TEXTURE_WEIGHT * tex[0, x]
            out[base + 1, y, x] = _TEXTURE_WEIGHT * tex[1, x]
            out[base + 2, y, x] = _TEXTURE_WEIGHT * tex[2, x]
            out[base + 3, y, x] = _TEXTURE_WEIGHT * tex[3, x]


@njit(cache=True)
def _fhog_batch_into(images, cell, out, reverse_channels):
    for i in range(images.shape[0]):
        _fhog_into(images[i], cell, out[i], reverse_channels)


def _as_hwc(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        return image[:, :, None]
    return image


def fhog_channels_first(image: np.ndarray, cell: int = 4, out: np.ndarray | None = None,
                        bgr: bool = False) -> np.ndarray:
    """fHOG of one patch, channels first.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), uint8
        Patch with values 0-255. Colour order only matters for gradient ties.
    cell : int
        Cell side in pixels (CPCF uses 4).
    out : ndarray, shape (31, H // cell, W // cell), float32, optional
        Preallocated destination.
    bgr : bool
        The image is BGR: ties between channels are broken as for its RGB
        version, so the result equals ``fhog_channels_first(image[..., ::-1])``.

    Returns
    -------
    ndarray, shape (31, H // cell, W // cell), float32
    """
    img = np.ascontiguousarray(_as_hwc(image), dtype=np.uint8)
    shape = (FHOG_CHANNELS, img.shape[0] // cell, img.shape[1] // cell)
    if out is None:
        out = np.empty(shape, np.float32)
    elif out.shape != shape or out.dtype != np.float32:
        raise ValueError(f"fHOG buffer of shape {out.shape} ({out.dtype}) does not fit: expected {shape} float32")
    _fhog_into(img, cell, out, bgr)
    return out


def fhog(image: np.ndarray, cell: int = 4) -> np.ndarray:
    """fHOG of one patch in the toolbox's layout.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), uint8
    cell : int
        Cell side in pixels.

    Returns
    -------
    ndarray, shape (H // cell, W // cell, 31), float32
        Channels 0-17 contrast-sensitive, 18-26 insensitive, 27-30 texture.
    """
    return np.ascontiguousarray(fhog_channels_first(image, cell).transpose(1, 2, 0))


def fhog_batch(images: np.ndarray, cell: int, out: np.ndarray, bgr: bool = False) -> np.ndarray:
    """fHOG of N equally sized patches in one call.

    Parameters
    ----------
    images : ndarray, shape (N, H, W, C), uint8
    cell : int
    out : ndarray, shape (N, 31, H // cell, W // cell), float32
        Preallocated destination, returned.
    bgr : bool
        The patches are BGR (see :func:`fhog_channels_first`).
    """
    shape = (images.shape[0], FHOG_CHANNELS, images.shape[1] // cell, images.shape[2] // cell)
    if images.ndim != 4 or images.dtype != np.uint8 or out.shape != shape or out.dtype != np.float32:
        raise ValueError(f"fHOG batch: images {images.shape} {images.dtype} and buffer {out.shape} {out.dtype} "
                         f"do not fit: expected uint8 (N, H, W, C) and {shape} float32")
    _fhog_batch_into(images, cell, out, bgr)
    return out
