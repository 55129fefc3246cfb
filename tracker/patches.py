"""Border-replicated patch extraction and the reference's resize rule."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit

# OpenCV takes its integer-ratio area path when both ratios lie this close to an integer.
_DBL_EPSILON = 2.220446049250313e-16


def extract_patch(image: np.ndarray, pos_yx: tuple[float, float], size_hw: tuple[int, int],
                  out_hw: tuple[int, int]) -> np.ndarray:
    """Cut a patch around ``pos`` with replicated borders and resize it.

    Parameters
    ----------
    image : ndarray, shape (H, W, C), uint8
    pos_yx : (float, float)
        1-based centre (row, column); it is floored, never clamped.
    size_hw : (int, int)
        Patch size in source pixels (at least 1 each).
    out_hw : (int, int)
        Output size in pixels.

    Returns
    -------
    ndarray, shape (out_h, out_w, C), uint8
        The 1-based rows are floor(pos_y) - floor(h/2) + (1..h), likewise the
        columns; out-of-image indices take the border value.
    """
    h, w = max(int(size_hw[0]), 1), max(int(size_hw[1]), 1)
    img_h, img_w = image.shape[:2]
    r0 = math.floor(pos_yx[0]) - h // 2
    c0 = math.floor(pos_yx[1]) - w // 2
    if image.ndim == 3 and area_kernel_applies((h, w), out_hw):
        # Area averaging straight from the frame, with clamped indices: no bordered copy.
        out = np.empty((int(out_hw[0]), int(out_hw[1]), image.shape[2]), np.uint8)
        _area_resize_into(image, r0, c0, h, w, out)
        return out
    r1, c1 = r0 + h, c0 + w
    top, left = max(0, -r0), max(0, -c0)
    bottom, right = max(0, r1 - img_h), max(0, c1 - img_w)
    if r0 >= img_h or r1 <= 0 or c0 >= img_w or c1 <= 0:
        # Entirely off the image: every index clamps onto an edge pixel.
        rows = np.clip(np.arange(r0, r1), 0, img_h - 1)
        cols = np.clip(np.arange(c0, c1), 0, img_w - 1)
        patch = image[rows][:, cols]
    elif top or left or bottom or right:
        core = image[max(r0, 0):min(r1, img_h), max(c0, 0):min(c1, img_w)]
        patch = cv2.copyMakeBorder(core, top, bottom, left, right, cv2.BORDER_REPLICATE)
    else:
        patch = image[r0:r1, c0:c1]
    if patch.ndim == 2:
        patch = patch[:, :, None]
    return resize_auto(patch, out_hw)


def resize_auto(patch: np.ndarray, out_hw: tuple[int, int]) -> np.ndarray:
    """Resize with the reference's literal "auto" rule.

    Linear interpolation when the target width exceeds the source height,
    area averaging otherwise. The rule compares width with height on purpose:
    it is what the reference does, and its boxes depend on it.

    Parameters
    ----------
    patch : ndarray, shape (h, w, C), uint8
    out_hw : (int, int)

    Returns
    -------
    ndarray, shape (out_h, out_w, C), uint8
    """
    oh, ow = int(out_hw[0]), int(out_hw[1])
    if patch.shape[0] == oh and patch.shape[1] == ow:
        return np.ascontiguousarray(patch)
    interp = cv2.INTER_LINEAR if ow > patch.shape[0] else cv2.INTER_AREA
    out = cv2.resize(patch, (ow, oh), interpolation=interp)
    if out.ndim == 2:
        out = out[:, :, None]
    return out


def area_kernel_applies(size_hw: tuple[int, int], out_hw: tuple[int, int]) -> bool:
    """Whether :func:`resize_auto` of an ``size_hw`` patch to ``out_hw`` is OpenCV's general area path.

    That is: the rule picks area averaging, neither axis grows, and the ratios
    are not both integers (OpenCV has a separate path for those). On this path
    :func:`_area_resize_into` gives OpenCV's bytes.
    """
    h, w = int(size_hw[0]), int(size_hw[1])
    oh, ow = int(out_hw[0]), int(out_hw[1])
    if ow > h or oh > h or ow > w or (oh == h and ow == w):
        return False
    scale_y, scale_x = 1.0 / (oh / h), 1.0 / (ow / w)
    return not (abs(scale_x - round(scale_x)) < _DBL_EPSILON and abs(scale_y - round(scale_y)) < _DBL_EPSILON)


def _area_kernel_mask(sizes: np.ndarray, out_hw) -> np.ndarray:
    """:func:`area_kernel_applies` for each row of ``sizes`` (N, 2), as one boolean array (same arithmetic)."""
    h, w = sizes[:, 0], sizes[:, 1]
    oh, ow = int(out_hw[0]), int(out_hw[1])
    scale_y, scale_x = 1.0 / (oh / h), 1.0 / (ow / w)
    integer = (np.abs(scale_x - np.round(scale_x)) < _DBL_EPSILON) & (np.abs(scale_y - np.round(scale_y)) < _DBL_EPSILON)
    return (ow <= h) & (oh <= h) & (ow <= w) & ~((oh == h) & (ow == w)) & ~integer


def _linear_kernel_mask(sizes: np.ndarray, out_hw) -> np.ndarray:
    """Where :func:`resize_auto` picks linear interpolation and :func:`_linear_resize_into` gives OpenCV's bytes.

    Left out: equal sizes (a copy) and halving both axes exactly (OpenCV then averages areas instead).
    """
    h, w = sizes[:, 0], sizes[:, 1]
    oh, ow = int(out_hw[0]), int(out_hw[1])
    halving = (h == 2 * oh) & (w == 2 * ow)
    return (ow > h) & ~((oh == h) & (ow == w)) & ~halving


# OpenCV's general INTER_AREA resize, reproduced operation for operation in float32 (its bytes,
# tested), reading the frame through clamped indices so that no bordered copy is made. Each
# destination pixel is a weighted sum of the source pixels its footprint covers: along a row first
# (per source row, over the columns in order), then down the column over the source rows in order.

@njit(cache=True)
def _area_table(src_len, dst_len, origin, last):
    """Footprints along one axis: per destination index, its source indices and weights.

    Returns ``starts`` (dst_len + 1,): entries ``starts[d]:starts[d + 1]`` belong to destination ``d``;
    ``index`` (clamped to 0..last after adding ``origin``) and ``weight`` (float32) per entry.
    """
    scale = 1.0 / (dst_len / src_len)
    starts = np.zeros(dst_len + 1, np.int64)
    index = np.empty(2 * src_len + 2, np.int64)
    weight = np.empty(2 * src_len + 2, np.float32)
    k = 0
    for d in range(dst_len):
        f1 = d * scale
        f2 = f1 + scale
        cell = min(scale, src_len - f1)
        s1 = math.ceil(f1)
        s2 = min(math.floor(f2), src_len - 1)
        s1 = min(s1, s2)
        if s1 - f1 > 1e-3:
            index[k] = min(max(origin + s1 - 1, 0), last)
            weight[k] = np.float32((s1 - f1) / cell)
            k += 1
        for s in range(s1, s2):
            index[k] = min(max(origin + s, 0), last)
            weight[k] = np.float32(1.0 / cell)
            k += 1
        if f2 - s2 > 1e-3:
            index[k] = min(max(origin + s2, 0), last)
            weight[k] = np.float32(min(min(f2 - s2, 1.0), cell) / cell)
            k += 1
        starts[d + 1] = k
    return starts, index[:k], weight[:k]


@njit(cache=True)
def _store_rounded(acc, out_row):
    """uint8 of float32 sums, rounding half to even as OpenCV's saturate_cast does."""
    for d in range(acc.shape[0]):
        for c in range(acc.shape[1]):
            out_row[d, c] = np.uint8(min(max(np.rint(acc[d, c]), 0.0), 255.0))


@njit(cache=True)
def _area_resize_into(image, r0, c0, h, w, out):
    """Area-resize rows r0..r0+h-1, columns c0..c0+w-1 of ``image`` (indices clamped) into ``out``.

    image : (H, W, C) uint8; out : (oh, ow, C) uint8 with 1 <= oh <= h, 1 <= ow <= w.
    """
    oh, ow, cn = out.shape
    xs, xi, xw = _area_table(w, ow, c0, image.shape[1] - 1)
    ys, yi, yw = _area_table(h, oh, r0, image.shape[0] - 1)
    row = np.empty((ow, cn), np.float32)  # one source row summed over each destination's columns
    acc = np.zeros((ow, cn), np.float32)
    last_src = -1
    for dy in range(oh):
        for j in range(ys[dy], ys[dy + 1]):
            sy = yi[j]
            if sy != last_src:  # replicated border rows repeat the same sums
                if cn == 3:
                    for dx in range(ow):
                        t0 = np.float32(0.0)
                        t1 = np.float32(0.0)
                        t2 = np.float32(0.0)
                        for k in range(xs[dx], xs[dx + 1]):
                            a = xw[k]
                            x = xi[k]
                            t0 = t0 + np.float32(image[sy, x, 0]) * a
                            t1 = t1 + np.float32(image[sy, x, 1]) * a
                            t2 = t2 + np.float32(image[sy, x, 2]) * a
                        row[dx, 0] = t0
                        row[dx, 1] = t1
                        row[dx, 2] = t2
                else:
                    for dx in range(ow):
                        for c in range(cn):
                            t = np.float32(0.0)
                            for k in range(xs[dx], xs[dx + 1]):
                                t = t + np.float32(image[sy, xi[k], c]) * xw[k]
                            row[dx, c] = t
                last_src = sy
            beta = yw[j]
            if j == ys[dy]:
                for dx in range(ow):
                    for c in range(cn):
                        acc[dx, c] = beta * row[dx, c]
            else:
                for dx in range(ow):
                    for c in range(cn):
                        acc[dx, c] = acc[dx, c] + beta * row[dx, c]
        _store_rounded(acc, out[dy])


# OpenCV's INTER_LINEAR for uint8, likewise reproduced (its bytes, tested): float32 source
# coordinates, 11-bit fixed-point weights, the horizontal pass in integers, then the vertical
# pass with its shifts and rounding.

@njit(cache=True)
def _lin_table(src_len, dst_len, clamp):
    """Per destination pixel: first source index and its two 11-bit weights.

    ``clamp``: columns, clamped into the source as OpenCV does (weight all on
    the edge pixel); rows are left unclamped (the vertical pass clamps them).
    """
    scale = 1.0 / (dst_len / src_len)
    idx = np.empty(dst_len, np.int64); w0 = np.empty(dst_len, np.int32); w1 = np.empty(dst_len, np.int32)
    for d in range(dst_len):
        f = np.float32((d + 0.5) * scale - 0.5)
        s = math.floor(f)
        f = np.float32(f - s)
        if clamp:
            if s < 0:
                f = np.float32(0.0); s = 0
            if s >= src_len - 1:
                f = np.float32(0.0); s = src_len - 1
        idx[d] = s
        w0[d] = np.int32(np.rint(np.float32((np.float32(1.0) - f) * np.float32(2048.0))))
        w1[d] = np.int32(np.rint(np.float32(f * np.float32(2048.0))))
    return idx, w0, w1

@njit(cache=True)
def _linear_resize_into(image, r0, c0, h, w, out):
    """Linear-resize rows r0..r0+h-1, columns c0..c0+w-1 of ``image`` (indices clamped) into ``out``."""
    oh, ow, cn = out.shape
    H, W = image.shape[0], image.shape[1]
    xi, a0, a1 = _lin_table(w, ow, True)
    yi, b0, b1 = _lin_table(h, oh, False)
    rows = np.empty((2, ow, cn), np.int32)
    for dy in range(oh):
        for k in range(2):
            sy = min(max(yi[dy] + k, 0), h - 1)
            iy = min(max(r0 + sy, 0), H - 1)
            for dx in range(ow):
                sx = xi[dx]
                x0 = min(max(c0 + sx, 0), W - 1)
                x1 = min(max(c0 + min(sx + 1, w - 1), 0), W - 1)
                for c in range(cn):
                    rows[k, dx, c] = np.int32(image[iy, x0, c]) * a0[dx] + np.int32(image[iy, x1, c]) * a1[dx]
        for dx in range(ow):
            for c in range(cn):
                v = (((b0[dy] * (rows[0, dx, c] >> 4)) >> 16) + ((b1[dy] * (rows[1, dx, c] >> 4)) >> 16) + 2) >> 2
                out[dy, dx, c] = np.uint8(v)


@njit(cache=True)
def _resize_batch(image, r0s, c0s, hs, ws, mode, out):
    """Per ``i``: :func:`_area_resize_into` where ``mode[i]`` is 1, :func:`_linear_resize_into` where 2."""
    for i in range(out.shape[0]):
        if mode[i] == 1:
            _area_resize_into(image, r0s[i], c0s[i], hs[i], ws[i], out[i])
        elif mode[i] == 2:
            _linear_resize_into(image, r0s[i], c0s[i], hs[i], ws[i], out[i])


def crop_resize_batch(image: np.ndarray, pos_yx: tuple[float, float], sizes_hw: np.ndarray,
                      out: np.ndarray) -> np.ndarray:
    """:func:`extract_patch` of one centre at several sizes, all to one output size, into ``out``.

    Parameters
    ----------
    image : ndarray, shape (H, W, C), uint8
    pos_yx : (float, float)
        1-based centre (row, column), floored.
    sizes_hw : ndarray, shape (N, 2), int
        Patch sizes in source pixels (values below 1 count as 1).
    out : ndarray, shape (N, out_h, out_w, C), uint8
        Destination, returned; each entry equals ``extract_patch(image, pos_yx, sizes_hw[i], (out_h, out_w))``.
    """
    sizes = np.maximum(np.asarray(sizes_hw, np.int64), 1)
    out_hw = out.shape[1:3]
    mode = np.where(_area_kernel_mask(sizes, out_hw), 1, np.where(_linear_kernel_mask(sizes, out_hw), 2, 0))
    r0s = math.floor(pos_yx[0]) - sizes[:, 0] // 2
    c0s = math.floor(pos_yx[1]) - sizes[:, 1] // 2
    if mode.any():
        _resize_batch(image, r0s, c0s, sizes[:, 0].copy(), sizes[:, 1].copy(), mode, out)
    todo = mode != 0
    img_h, img_w = image.shape[:2]
    for s in np.flatnonzero(~todo).tolist():
        h, w = int(sizes[s, 0]), int(sizes[s, 1])
        r0, c0 = int(r0s[s]), int(c0s[s])
        if r0 >= 0 and c0 >= 0 and r0 + h <= img_h and c0 + w <= img_w:
            out[s] = resize_auto(image[r0:r0 + h, c0:c0 + w], out_hw)  # inside: no border handling
        else:
            out[s] = extract_patch(image, pos_yx, (h, w), out_hw)
    return out
