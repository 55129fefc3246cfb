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


def growing_target_sequence(n_frames=12, frame_hw=(240, 320), target_hw=(40, 32), centre_yx=(120.0, 160.0),
                            growth=0.15, seed=0):
    """Frames and 1-based boxes of a textured patch that grows by ``growth`` (a fraction) over the sequence.

    The target is one texture resized every frame (linear growth of its side), centred on ``centre_yx``.

    Returns
    -------
    frames : list of ndarray, (H, W, 3) uint8 BGR
    boxes : ndarray, shape (n_frames, 4)
    """
    rng = np.random.default_rng(seed)
    bg = textured_background(rng, frame_hw)
    big = textured_target(rng, (int(target_hw[0] * (1 + growth)) + 2, int(target_hw[1] * (1 + growth)) + 2))
    frames, boxes = [], []
    for k in range(n_frames):
        f = 1 + growth * k / max(n_frames - 1, 1)
        th, tw = int(round(target_hw[0] * f)), int(round(target_hw[1] * f))
        tgt = cv2.resize(big, (tw, th), interpolation=cv2.INTER_LINEAR)
        y0, x0 = int(round(centre_yx[0] - th / 2)), int(round(centre_yx[1] - tw / 2))
        img = bg.copy()
        img[y0:y0 + th, x0:x0 + tw] = tgt
        frames.append(img)
        boxes.append((x0 + 1.0, y0 + 1.0, float(tw), float(th)))
    return frames, np.asarray(boxes)


def shifted_pair(shift_yx=(3.0, -2.0), frame_hw=(240, 320), target_hw=(36, 30), top_left_yx=(100, 140), seed=0):
    """Two frames with the same textured target, the second moved by whole pixels ``shift_yx``.

    Returns
    -------
    frames : list of two ndarray, (H, W, 3) uint8 BGR
    boxes : ndarray, shape (2, 4)
        1-based x, y, w, h of the target on each frame.
    """
    rng = np.random.default_rng(seed)
    bg = textured_background(rng, frame_hw)
    tgt = textured_target(rng, target_hw)
    frames, boxes = [], []
    for dy, dx in ((0, 0), shift_yx):
        y0, x0 = int(top_left_yx[0] + dy), int(top_left_yx[1] + dx)
        img = bg.copy()
        img[y0:y0 + target_hw[0], x0:x0 + target_hw[1]] = tgt
        frames.append(img)
        boxes.append((x0 + 1.0, y0 + 1.0, float(target_hw[1]), float(target_hw[0])))
    return frames, np.asarray(boxes)


def run_sequence(tracker, frames, box) -> list:
    """``tracker``'s TrackResults over ``frames``, initialised on the first with ``box``."""
    return [tracker.initialize(frames[0], box)] + [tracker.update(f) for f in frames[1:]]
