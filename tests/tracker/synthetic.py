"""Synthetic sequences with a known target path, for tracker tests."""

from __future__ import annotations

import cv2
import numpy as np


def textured_background(rng: np.random.Generator, hw=(240, 320)) -> np.ndarray:
    noise = rng.integers(0, 256, (hw[0] // 8, hw[1] // 8, 3), dtype=np.uint8)
    bg = cv2.resize(noise, (hw[1], hw[0]), interpolation=cv2.INTER_CUBIC)
    return cv2.GaussianBlur(bg, (0, 0), 3)


def textured_target(rng: np.random.Generator, hw) -> np.ndarray:
    cells = rng.integers(0, 256, (max(hw[0] // 3, 2), max(hw[1] // 3, 2), 3), dtype=np.uint8)
    return cv2.resize(cells, (hw[1], hw[0]), interpolation=cv2.INTER_NEAREST)


def moving_target_sequence(n_frames=30, frame_hw=(240, 320), target_hw=(30, 24), start_xy=(100.0, 90.0),
                           velocity_xy=(2.0, 1.0), seed=0, gray=False):
    """Frames and 1-based ground-truth boxes of a textured patch moving at constant velocity.

    Returns
    -------
    frames : list of ndarray, (H, W, 3) uint8 BGR, or (H, W) when gray
    boxes : ndarray, shape (n_frames, 4)
        x, y, w, h (1-based) of the full target, possibly extending past the border.
    """
    rng = np.random.default_rng(seed)
    bg = textured_background(rng, frame_hw)
    tgt = textured_target(rng, target_hw)
    th, tw = target_hw
    frames, boxes = [], []
    for k in range(n_frames):
        x0 = int(round(start_xy[0] + velocity_xy[0] * k))
        y0 = int(round(start_xy[1] + velocity_xy[1] * k))
        img = bg.copy()
        ys, xs = max(y0, 0), max(x0, 0)
        ye, xe = min(y0 + th, frame_hw[0]), min(x0 + tw, frame_hw[1])
        if ye > ys and xe > xs:
            img[ys:ye, xs:xe] = tgt[ys - y0:ye - y0, xs - x0:xe - x0]
        frames.append(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if gray else img)
        boxes.append((x0 + 1.0, y0 + 1.0, float(tw), float(th)))
    return frames, np.asarray(boxes)


def centre_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    cp = pred[:, :2] + (pred[:, 2:] - 1) / 2
    cg = gt[:, :2] + (gt[:, 2:] - 1) / 2
    return np.hypot(*(cp - cg).T)


def growing_target_sequence(n_frames=25, frame_hw=(240, 320), target_hw=(40, 32), growth=0.2, seed=0):
    """Frames and 1-based boxes of a textured patch that stays centred and grows linearly by ``growth``.

    Returns
    -------
    frames : list of ndarray, (H, W, 3) uint8 BGR
    boxes : ndarray, shape (n_frames, 4)
        x, y, w, h (1-based); the last box is (1 + growth) times the first, to the pixel.
    """
    rng = np.random.default_rng(seed)
    bg = textured_background(rng, frame_hw)
    tgt = textured_target(rng, target_hw)
    cy, cx = frame_hw[0] // 2, frame_hw[1] // 2
    frames, boxes = [], []
    for k in range(n_frames):
        s = 1.0 + growth * k / max(n_frames - 1, 1)
        th, tw = int(round(target_hw[0] * s)), int(round(target_hw[1] * s))
        img = bg.copy()
        y0, x0 = cy - th // 2, cx - tw // 2
        img[y0:y0 + th, x0:x0 + tw] = cv2.resize(tgt, (tw, th), interpolation=cv2.INTER_LINEAR)
        frames.append(img)
        boxes.append((x0 + 1.0, y0 + 1.0, float(tw), float(th)))
    return frames, np.asarray(boxes)


def run_sequence(tracker, frames, box) -> list:
    """``tracker``'s TrackResults over ``frames``, initialised on the first with ``box``."""
    return [tracker.initialize(frames[0], box)] + [tracker.update(f) for f in frames[1:]]
