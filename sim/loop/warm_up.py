"""The JIT warm-up: a throwaway tracker run on a synthetic sequence, so compilation happens before frame 0."""

from __future__ import annotations

import time

import numpy as np


def warm_up_frames(frame_shape: tuple[int, ...], n_frames: int = 3):
    """A short synthetic sequence: a textured square moving 2 px per frame over a checkerboard.

    Returns
    -------
    frames : list of ndarray, ``frame_shape`` uint8, read-only
    box : tuple of float
        (x, y, w, h) of the square in the first frame, 1-based px.
    """
    h, w = frame_shape[:2]
    yy, xx = np.indices((h, w))
    background = (((yy // 8 + xx // 8) % 2) * 120 + 40).astype(np.uint8)
    side = max(min(h, w) // 6, 8)
    target = ((np.add.outer(np.arange(side), np.arange(side)) * 7) % 200 + 30).astype(np.uint8)
    frames = []
    for k in range(n_frames):
        img = background.copy()
        y0, x0 = h // 2 - side // 2 + k, w // 2 - side // 2 + 2 * k
        img[y0:y0 + side, x0:x0 + side] = target
        if len(frame_shape) == 3:
            channels = np.stack([img, np.roll(img, 3, axis=1), 255 - img], axis=-1)  # colour, so CN runs too
            img = np.ascontiguousarray(channels[..., :frame_shape[2]])
        img.flags.writeable = False  # as both seams hand frames over: numba compiles for read-only arrays apart
        frames.append(img)
    x0, y0 = w // 2 - side // 2, h // 2 - side // 2
    return frames, (x0 + 1.0, y0 + 1.0, float(side), float(side))


def warm_up_tracker(spec: str, frame_shape: tuple[int, ...], announce=None, **tracker_kwargs) -> float:
    """Run a throwaway tracker ``spec`` on :func:`warm_up_frames` so that JIT compilation happens now.

    The tracker that then tracks the real frames is a different instance, so
    its results do not depend on whether this ran.

    Parameters
    ----------
    announce : callable(str), optional
        Told what comes next ("warm-up build", "warm-up initialize", "warm-up
        update"), so a parent can time each call.

    Returns
    -------
    float
        Seconds it took.
    """
    from tracker.specs import build as build_tracker

    say = announce or (lambda doing: None)
    t0 = time.perf_counter()
    say("warm-up build")
    tracker = build_tracker(spec, **tracker_kwargs)
    if hasattr(tracker, "diagnostics"):
        tracker.diagnostics = True  # compile the consistency-map path too
    frames, box = warm_up_frames(frame_shape)
    say("warm-up initialize")
    tracker.initialize(frames[0], box)
    for frame in frames[1:]:
        say("warm-up update")
        tracker.update(frame)
    return time.perf_counter() - t0
