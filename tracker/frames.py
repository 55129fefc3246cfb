"""Validation of frames and boxes handed to trackers."""

from __future__ import annotations

import math

import numpy as np

from .errors import TrackerInputError


def check_box(box, frame_hw: tuple[int, int]) -> tuple[float, float, float, float]:
    """Validate an (x, y, w, h) box in 1-based pixels against a frame.

    Raises
    ------
    TrackerInputError
        If the box is not four finite numbers, has a non-positive side, or
        lies entirely outside the frame.
    """
    try:
        x, y, w, h = (float(v) for v in box)
    except (TypeError, ValueError):
        raise TrackerInputError(f"init box must be 4 numbers (x, y, w, h), got {box!r}") from None
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        raise TrackerInputError(f"init box has a non-finite value: {(x, y, w, h)}")
    if w <= 0 or h <= 0:
        raise TrackerInputError(f"init box must have positive width and height, got w={w:g}, h={h:g}")
    img_h, img_w = frame_hw
    if x + w <= 1 or y + h <= 1 or x > img_w or y > img_h:
        raise TrackerInputError(f"init box {(x, y, w, h)} lies entirely outside the {img_w}x{img_h} frame")
    return x, y, w, h


def box_centre(x: float, y: float, w: float, h: float) -> np.ndarray:
    """Centre (row, col) of an (x, y, w, h) box, in the box's pixel convention, shape (2,), float64."""
    return np.array([y + (h - 1) / 2.0, x + (w - 1) / 2.0])


def centred_box(pos_yx, size_hw) -> tuple[float, float, float, float]:
    """The (x, y, w, h) box of size ``size_hw`` centred on ``pos_yx``, the inverse of :func:`box_centre`."""
    h, w = (float(v) for v in size_hw)
    return (float(pos_yx[1]) - (w - 1) / 2.0, float(pos_yx[0]) - (h - 1) / 2.0, w, h)


class FrameGuard:
    """Checks every frame of a sequence against the first one.

    Frames must be non-empty uint8 arrays of shape (H, W) or (H, W, C) with
    C in {1, 3}, and keep the first frame's shape.
    """

    def __init__(self) -> None:
        self.shape: tuple[int, ...] | None = None

    @staticmethod
    def check_one(frame) -> np.ndarray:
        if not isinstance(frame, np.ndarray):
            raise TrackerInputError(f"frame must be a numpy array, got {type(frame).__name__}")
        if frame.size == 0:
            raise TrackerInputError(f"frame is empty (shape {frame.shape})")
        if frame.dtype != np.uint8:
            kind = "float" if np.issubdtype(frame.dtype, np.floating) else str(frame.dtype)
            raise TrackerInputError(f"frame dtype is {frame.dtype} ({kind}); trackers take uint8 images with values 0-255")
        if frame.ndim not in (2, 3) or (frame.ndim == 3 and frame.shape[2] not in (1, 3)):
            raise TrackerInputError(f"frame shape {frame.shape} is not (H, W) or (H, W, 3)")
        return frame

    def start(self, frame) -> np.ndarray:
        frame = self.check_one(frame)
        self.shape = frame.shape
        return frame

    def check(self, frame) -> np.ndarray:
        if self.shape is None:
            raise TrackerInputError("update() called before initialize()")
        frame = self.check_one(frame)
        if frame.shape != self.shape:
            raise TrackerInputError(f"frame shape changed mid-sequence: {frame.shape}, first frame was {self.shape}")
        return frame
