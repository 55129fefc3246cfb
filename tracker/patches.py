"""Border-replicated patch extraction and the reference's resize rule."""

from __future__ import annotations

import math

import cv2
import numpy as np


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
