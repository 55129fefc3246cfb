"""Trackers as a user's package would define them, named by ``tests.tracker.plugin_trackers:<attr>`` specs in tests."""

from __future__ import annotations

import os

import cv2
import numpy as np

from tracker.result import TrackResult


class Follower:
    """Follows nothing: a sane box that stays where it started (score 1)."""

    name = "follower"

    def initialize(self, frame, box):
        self.box = tuple(float(v) for v in box)
        return TrackResult(box=self.box, score=1.0)

    def update(self, frame):
        return TrackResult(box=self.box, score=1.0)


class TruthPeeker(Follower):
    """Defines ``truth_box`` like the old oracle did: reports the truth if anyone hands it over.

    Its score says whether it ever saw a truth box (0) or not (1), so a test
    can read it from a child process's results too.
    """

    def __init__(self) -> None:
        self.truth_box = None
        self.received = False

    def update(self, frame):
        if self.truth_box is not None:
            self.received = True
            return TrackResult(box=tuple(float(v) for v in self.truth_box), score=0.0)
        return TrackResult(box=self.box, score=0.0 if self.received else 1.0)


class Matcher(Follower):
    """Finds the first frame's patch anywhere in each frame (exhaustive squared-difference search)."""

    def initialize(self, frame, box):
        x, y, w, h = (int(round(v)) for v in box)
        self.template = frame[y - 1:y - 1 + h, x - 1:x - 1 + w].copy()
        return super().initialize(frame, box)

    def update(self, frame):
        x0, y0 = max(int(self.box[0]) - 1 - 16, 0), max(int(self.box[1]) - 1 - 16, 0)  # a window +-16 px around
        th, tw = self.template.shape[:2]
        window = frame[y0:y0 + th + 32, x0:x0 + tw + 32]
        _, _, (x, y), _ = cv2.minMaxLoc(cv2.matchTemplate(window, self.template, cv2.TM_SQDIFF))
        self.box = (x0 + x + 1.0, y0 + y + 1.0) + self.box[2:]
        return TrackResult(box=self.box, score=1.0)


class Jittery(Matcher):
    """Claims to be deterministic (by default) but adds fresh OS randomness to its box."""

    def update(self, frame):
        box = super().update(frame).box
        dx = int.from_bytes(os.urandom(1), "little") / 255.0
        return TrackResult(box=(box[0] + dx,) + box[1:], score=1.0)


class TupleResult(Follower):
    """Returns a plain tuple instead of a TrackResult from update."""

    def update(self, frame):
        return self.box


class NoUpdate:
    """Has initialize but no update."""

    def initialize(self, frame, box):
        return TrackResult(box=tuple(box))


class Brightness(Follower):
    """A Follower whose score is the frame's mean brightness (0-255), far off the [0, 1] confidence scale."""

    def update(self, frame):
        return TrackResult(box=self.box, score=float(np.mean(frame)))


def failing_factory():
    raise RuntimeError("weights missing: run fetch-weights first")


NOT_CALLABLE = 42


def parent_only():
    """Builds in the process that names it, never in a spawned one (state a child does not inherit)."""
    import multiprocessing

    if multiprocessing.parent_process() is not None:
        raise RuntimeError("needs the session's display, which spawned processes do not get")
    return Follower()
