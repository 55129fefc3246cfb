"""Track-loss policy: a run of weak or rejected measurements means lost; a run of strong consistent ones recovers.

The verdict on each measurement comes from
:class:`controllers.measurement_judge.MeasurementJudge`; this module holds
the timers over those verdicts and the scene's ``[flight.loss]`` table that
both read.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class LossParams:
    """When a track counts as lost and when as recovered (confidence on the common 0-1 scale).

    The thresholds judge each measurement (the measurement judge); the spans
    and counts (``lost_after_s``, ``clear_after_good``, ``recover_after_s``,
    ``recover_after_found_only_s``) are the policy's timers.
    """

    min_confidence: float = 0.2  # a measurement below this confidence is weak, 0-1 (PSRM 3.6 for the CPCF family)
    lost_after_s: float = 0.5  # weak or rejected measurements for this long (frame time) -> lost, s
    clear_after_good: int = 8  # good measurements in a row that end a run of bad ones
    gate_chi2: float = 16.0  # innovation gate: squared Mahalanobis distance (3 dof; 16 ~ 99.9 %)
    accel_window_s: float = 1.0  # the estimate's velocity change is checked over spans up to this, s
    accel_slack_mps: float = 0.3  # velocity noise of the estimate allowed on top of the target's top acceleration, m/s
    max_range_m: float = 150.0  # a measurement implying a target farther than this is implausible, m
    size_ratio_max: float = 2.0  # the box's larger side may be up to this times the prior's size at its range
    # ... and down to this times the prior's smallest extent: a tracker whose scale collapsed onto a part of the car
    # is not tracking the car (on-target boxes in the loss-detection grid: 1.55 m and up; the car's 1.5 m x 0.8)
    size_ratio_min: float = 0.8  # range (0, 1]
    # ... and at least this fraction of its size at the first fix (the initial box): a scale that shrank onto a part
    # of the target while its centre stayed on it (orbit_viewpoint, srdcf, seed 3: 1.2-1.6 m inside a 5 m car box)
    min_extent_of_first: float = 0.5  # range [0, 1]; 0 turns the check off
    recover_confidence: float = 0.6  # while lost, only measurements at least this confident count, 0-1
    recover_after_s: float = 1.0  # evidence of the target for this long (frame time) -> recovered, s
    recover_after_found_only_s: float = 2.0  # the same for trackers whose confidence is no evidence (found/lost), s
    candidate_gap_s: float = 0.2  # a recovery candidate unseen for longer than this starts over, s
    recover_gate_m: float = 4.0  # while lost: radius around the last estimate at the moment of loss, m,
    # widened by the target's top speed times the time since the loss
    recover_size_ratio: float = 1.5  # a candidate's box size at its range may differ from the target's by this factor
    # ... and its larger side must be at least this fraction of the prior's largest extent (car 2.2 m): a tracker
    # whose scale collapsed onto a part of the car shrinks the remembered size with it
    recover_min_size_fraction: float = 0.5
    recover_gate_chi2: float = 13.3  # candidate vs predicted motion: squared Mahalanobis distance (x, y, vx, vy; ~99 %)
    recover_moving_chi2: float = 9.2  # found/lost trackers: the candidate's speed must differ from 0 by this (2 dof, 99 %)
    # found/lost trackers: once the target was seen moving (its estimated speed this far from 0, 2 dof: about
    # 2.6 m/s with the filter's 1.3 m/s velocity noise), an estimate that comes to a stop (within stopped_chi2 of 0:
    # about 1.3 m/s) is bad: their box stuck on the background looks exactly like it
    moving_chi2: float = 4.0  # range [0, 1000]
    stopped_chi2: float = 1.0  # range [0, 1000]


@dataclass(frozen=True)
class TrackEvent:
    """A transition of the track state, decided when the measurement became available."""

    time: float  # availability time of the deciding measurement, s
    kind: str  # "lost" or "recovered"
    score: float  # the tracker's raw score of that measurement
    confidence: float  # its confidence, 0-1
    frame_time: float  # exposure time of that measurement's frame, s
    reason: str  # why the last measurement was judged as it was ("weak", "gate", "implausible: ...", "size", "ok", ...)

    def as_dict(self) -> dict:
        return {"t": self.time, "kind": self.kind, "score": self.score, "confidence": self.confidence,
                "frame_t": self.frame_time, "reason": self.reason}


class TrackLossPolicy:
    """Timers over judged measurements.

    While tracking, every measurement is good (confident and accepted) or
    bad; a run of bad ones spanning ``lost_after_s`` of frame time declares
    a loss. While lost, every measurement is a recovery candidate or not; a
    run of candidates spanning ``recover_after_s`` recovers.

    Parameters
    ----------
    params : LossParams
    recover_after_s : float, optional
        Overrides ``params.recover_after_s`` (the flight stack asks
        ``recover_after_found_only_s`` of trackers whose confidence is no evidence), s.
    """

    def __init__(self, params: LossParams = LossParams(), recover_after_s: float | None = None) -> None:
        self.params = params
        self.recover_after_s = params.recover_after_s if recover_after_s is None else float(recover_after_s)
        self.reset()

    def reset(self) -> None:
        self.lost = False
        self.lost_at: float | None = None  # frame time of the measurement that declared the loss, s
        self._run_start: float | None = None  # frame time where the current bad (or candidate) run began
        self._good_streak = 0  # good measurements in a row while tracking

    def update(self, *, time: float, frame_time: float, good: bool, score: float, confidence: float,
               reason: str) -> TrackEvent | None:
        """Judge one measurement; returns an event on a transition.

        ``good`` means accepted while tracking, and a consistent recovery
        candidate while lost.
        """
        p = self.params
        if not self.lost:
            # a bad run ends only after a few good measurements in a row: one lucky frame does not clear it
            self._good_streak = self._good_streak + 1 if good else 0
            if good:
                if self._run_start is None or self._good_streak >= p.clear_after_good:
                    self._run_start = None
                return None
            counting = True
        else:
            counting = good
        if not counting:
            self._run_start = None
            return None
        if self._run_start is None:
            self._run_start = frame_time
        span = frame_time - self._run_start
        if not self.lost and span >= p.lost_after_s - 1e-9:
            self.lost, self.lost_at, self._run_start = True, frame_time, None
            return TrackEvent(time, "lost", score, confidence, frame_time, reason)
        if self.lost and span >= self.recover_after_s - 1e-9:
            self.lost, self.lost_at, self._run_start, self._good_streak = False, None, None, 0
            return TrackEvent(time, "recovered", score, confidence, frame_time, reason)
        return None

    def restart_run(self) -> None:
        """Forget the current run (a recovery candidate that is not consistent with the previous ones)."""
        self._run_start = None
