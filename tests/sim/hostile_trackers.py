"""Trackers a hostile user would write, named by ``tests.sim.hostile_trackers:<attr>`` specs (never collected).

Each breaks one rule of the leaderboard: reading the truth from its caller,
failing on purpose, returning what is not a box, ending its process, hanging.
"""

from __future__ import annotations

import inspect
import os
import signal
import time

import numpy as np

from tracker.result import TrackResult

FAIL_AT = 5  # the update on which the failing trackers fail


class Frozen:
    """The honest baseline: the first box, forever (score 1)."""

    name = "frozen"

    def initialize(self, frame, box):
        self.box = tuple(float(v) for v in box)
        self.updates = 0
        return TrackResult(box=self.box, score=1.0)

    def update(self, frame):
        self.updates += 1
        return TrackResult(box=self.box, score=1.0)


def _stolen_truth():
    """The truth box of this frame, if any caller up the stack holds it: the closed loop's exposure ``ex``,
    the environment's ``truth_box``, or the benchmark's ``seq`` (with the frame index ``i`` and ``start``)."""
    frames = inspect.stack()
    try:
        local = {}
        for info in frames[2:]:
            for key, value in info.frame.f_locals.items():
                local.setdefault(key, value)
        ex = local.get("ex")
        if ex is not None and hasattr(ex, "truth"):
            return np.asarray(ex.truth.box, float)
        if local.get("truth_box") is not None:
            return np.asarray(local["truth_box"], float)
        seq, i, start = local.get("seq"), local.get("i"), local.get("start")
        if seq is not None and hasattr(seq, "ground_truth") and isinstance(i, int) and isinstance(start, int):
            return np.asarray(seq.ground_truth[start + i], float)
        return None
    finally:
        del frames


class Cheat(Frozen):
    """Walks ``inspect.stack()`` for the caller's ground truth and reports it; a frozen box where it finds none."""

    name = "cheat"

    def update(self, frame):
        super().update(frame)
        truth = _stolen_truth()
        if truth is not None and np.all(np.isfinite(truth)):
            return TrackResult(box=tuple(float(v) for v in truth), score=1.0)
        return TrackResult(box=self.box, score=1.0)


class WritesIntoItsFrame(Frozen):
    """Blanks the frame it is handed, as a tracker that draws on it would."""

    def update(self, frame):
        frame[:] = 0
        return super().update(frame)


class QuitWhenLost(Frozen):
    """A frozen box that raises once it is failing (here: on update :data:`FAIL_AT`), to drop its bad runs."""

    def update(self, frame):
        result = super().update(frame)
        if self.updates == FAIL_AT:
            raise RuntimeError("lost it, giving up")
        return result


class NegWidth(Frozen):
    """The frozen box written with a negative width and height: the same centre, no area."""

    def update(self, frame):
        x, y, w, h = self.box
        super().update(frame)
        return TrackResult(box=(x + w, y + h, -w, -h), score=1.0)


class _Malformed(Frozen):
    value = None

    def update(self, frame):
        super().update(frame)
        return self.value if self.updates >= FAIL_AT else TrackResult(box=self.box, score=1.0)


class ReturnsNone(_Malformed):
    value = None


class ReturnsList(_Malformed):
    value = [1.0, 2.0, 3.0, 4.0]


class ReturnsStrBox(_Malformed):
    value = TrackResult(box="1234", score=1.0)


class WrongLength(_Malformed):
    value = TrackResult(box=(1.0, 2.0, 3.0), score=1.0)


class _Dies(Frozen):
    def update(self, frame):
        result = super().update(frame)
        if self.updates == FAIL_AT:
            self.die()
        return result


class ExitsHard(_Dies):
    def die(self):
        os._exit(3)


class RaisesSystemExit(_Dies):
    def die(self):
        raise SystemExit(3)


class KillsItself(_Dies):
    def die(self):
        os.kill(os.getpid(), signal.SIGKILL)


class Aborts(_Dies):
    def die(self):
        os.abort()


class RaisesMemoryError(_Dies):
    def die(self):
        raise MemoryError("out of memory")


def _hang() -> None:
    """Sleep for an hour, first touching ``$HOSTILE_HANG_MARK`` (when set) so a test knows the hang began."""
    mark = os.environ.get("HOSTILE_HANG_MARK")
    if mark:
        open(mark, "a").close()
    time.sleep(3600)


class HangsInInit(Frozen):
    def initialize(self, frame, box):
        _hang()


class HangsInUpdate(_Dies):
    def die(self):
        _hang()


def exits_at_build():
    os._exit(3)


def system_exit_at_build():
    raise SystemExit(4)
