"""Trackers as a user's package would define them, named by ``tests.tracker.plugin_trackers:<attr>`` specs in tests."""

from __future__ import annotations

import os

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


class Jittery(Follower):
    """Claims to be deterministic (by default) but adds fresh OS randomness to its box."""

    def update(self, frame):
        dx = int.from_bytes(os.urandom(1), "little") / 255.0
        return TrackResult(box=(self.box[0] + dx,) + self.box[1:], score=1.0)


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
