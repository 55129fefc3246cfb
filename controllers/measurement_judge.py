"""The judgement of each tracker measurement: what it implies, and whether it is the target.

:class:`MeasurementJudge` owns the target filter and, while the track is
lost, the recovery candidate's filter. While tracking, a measurement is
judged for physical plausibility (a box in the image, a point on the ground
within range and the world, a size the target can have), confidence, the
innovation gate against the target filter and the target's dynamics (a
velocity change it can make), and fused when it passes. While lost, it is
judged as evidence of the target (confidence, reach from the estimate at the
loss, size, the candidate's motion against the prediction). Each judgement
is a verdict: "ok", or the first reason it failed.

What the verdicts add up to belongs elsewhere: the timers that turn runs of
them into a loss or a recovery are :class:`~controllers.track_loss.TrackLossPolicy`,
and the modes they switch are :class:`~controllers.flight_stack.FlightStack`'s.
The thresholds are the scene's ``[flight.loss]`` table
(:class:`~controllers.track_loss.LossParams`) and the filters' noise its
``[flight.estimator]`` table (:class:`EstimatorParams`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .chase import ConstantVelocityKF, ground_intersection, range_from_size
from .gimbal import pixel_to_ray
from .safety import SafetyEnvelope
from .small_vectors import norm
from .target_prior import TargetClass
from .track_loss import LossParams

if TYPE_CHECKING:
    from .flight_stack import Platform

_HORIZONTAL = [0, 1, 3, 4]  # x, y, vx, vy in the filters' state
_EXTENT_BLEND = 0.1  # weight of each accepted measurement in the remembered target size


@dataclass(frozen=True, kw_only=True)
class EstimatorParams:
    """The target filter (constant velocity, white acceleration)."""

    accel_noise: float = 4.0  # acceleration process noise spectral density, (m/s^2)^2 s; range (0, 1000]
    meas_std_m: float = 0.4  # position measurement noise at zero range, m; range (0, 100]
    meas_std_per_m: float = 0.02  # growth of the measurement noise with range, m per m; range [0, 1]
    # while unseen the target is assumed to move steadily (besides the turns of the prior): recovery candidates
    # are filtered, and checked against the prediction since the loss, with this acceleration noise density
    steady_accel_noise: float = 0.5  # (m/s^2)^2 s (the candidate's velocity settles in about 1 s); range (0, 1000]


@dataclass(frozen=True)
class Measurement:
    """One tracker result as the stack receives it.

    Attributes
    ----------
    frame_time : float
        Exposure time of the frame, s.
    available_time : float
        When the result became usable (frame time + latency), s.
    box : ndarray, shape (4,)
        x, y, w, h, 1-based px; NaN when the tracker gave no box.
    score : float
        The tracker's raw score (NaN if none), kept for the record only.
    confidence : float
        The tracker's own confidence in the box, 0 (no evidence of the target)
        to 1 (sure); what the stack judges. Values outside [0, 1] are
        clipped and NaN is 0 (:func:`unit_confidence`).
    cam_pos : ndarray, shape (3,)
        Camera position at exposure, m (world).
    cam_rot : ndarray, shape (3, 3)
        Camera-to-world rotation at exposure (columns x right, y up, z backward).
    """

    frame_time: float
    available_time: float
    box: np.ndarray
    score: float
    confidence: float
    cam_pos: np.ndarray
    cam_rot: np.ndarray


@dataclass(frozen=True)
class Judgement:
    """How one measurement was judged.

    Attributes
    ----------
    verdict : str
        "ok", or the first reason it failed ("weak", "gate", "implausible: ...", "size", "motion", "static").
    new_candidate : bool
        While lost: the measurement started a new recovery candidate track
        (it did not fit the previous one), so the run of evidence starts over.
    """

    verdict: str
    new_candidate: bool = False


def _row_dots(a: np.ndarray, b: np.ndarray) -> list[float]:
    """Each row of ``a`` (n, 3) dotted with the same row of ``b``: ``a[i] @ b[i]``, bit for bit (numpy's dot)."""
    return np.matmul(a[:, None, :], b[:, :, None])[:, 0, 0].tolist()


def unit_confidence(value: float) -> float:
    """A confidence clipped to [0, 1], NaN as 0."""
    v = float(value)
    return 0.0 if math.isnan(v) else min(max(v, 0.0), 1.0)


class MeasurementJudge:
    """The target filter, the recovery candidate, and the verdict on each measurement.

    The caller (:class:`~controllers.flight_stack.FlightStack`) says which
    judgement applies: :meth:`first_fix` before the target filter starts,
    :meth:`tracked` while tracking, :meth:`while_lost` after
    :meth:`lost`, until :meth:`recovered`.

    Parameters
    ----------
    estimator : EstimatorParams
    loss : LossParams
        The thresholds (the timers in it are the policy's).
    platform : Platform
        The camera's intrinsics and image size.
    envelope : SafetyEnvelope
        Where the target can be (the town's ground).
    target : TargetClass
        The prior of the target's kind.
    confidence_is_evidence : bool
        False for trackers that only report found or lost: a candidate (and,
        once seen moving, the target) that cannot be told from the static
        background is no evidence.
    """

    def __init__(self, estimator: EstimatorParams, loss: LossParams, platform: Platform, envelope: SafetyEnvelope,
                 target: TargetClass, *, confidence_is_evidence: bool) -> None:
        self.estimator, self.loss = estimator, loss
        self.platform, self.envelope, self.target = platform, envelope, target
        self.confidence_is_evidence = bool(confidence_is_evidence)
        self.kf = ConstantVelocityKF(accel_noise=estimator.accel_noise, meas_noise_m=estimator.meas_std_m)
        self.candidate = ConstantVelocityKF(accel_noise=estimator.steady_accel_noise, meas_noise_m=estimator.meas_std_m,
                                            init_vel_std=target.max_speed_mps)
        self.reset()

    def reset(self) -> None:
        """Forget what the judge remembers besides its two filters."""
        self._kf_time: float | None = None  # frame time the target filter's state refers to, s
        self._cand_time: float | None = None
        self._anchor: tuple[float, np.ndarray] | None = None  # (frame time, estimate) at the loss
        self._extent_m = math.nan  # the target's apparent size (box extent at its range) while tracked, m
        self._first_extent_m = math.nan  # the same at the first fix, m
        self._seen_moving = False  # the target estimate has moved clearly (found/lost trackers' stop check)
        # (frame time, filter velocity, its standard deviation, its speed) at each accepted measurement
        self._vel_history: deque[tuple[float, np.ndarray, float, float]] = deque()
        self.nis = math.nan  # normalised innovation squared of the latest measurement (chi-square, 3 dof)

    @property
    def initialised(self) -> bool:
        """Whether the target filter has had its first fix."""
        return self.kf.initialised

    # ------------------------------------------------------------ plausibility
    def hypothesis(self, m: Measurement) -> tuple[np.ndarray | None, float, str]:
        """Target position (3,) that a measurement implies, its noise std (m), and "ok" or why it is implausible."""
        box = np.asarray(m.box, float)
        if not np.all(np.isfinite(box)) or box[2] <= 0 or box[3] <= 0:
            return None, math.nan, "implausible: no box"
        pf = self.platform
        u, v = box[0] - 1 + box[2] / 2, box[1] - 1 + box[3] / 2  # 1-based box -> continuous centre
        if not (0.0 <= u <= pf.width and 0.0 <= v <= pf.height):  # a tracker that lost the target keeps moving it
            return None, math.nan, "implausible: outside the image"
        ray = m.cam_rot @ pixel_to_ray(u, v, pf.fx, pf.fy, pf.cx, pf.cy)
        tc = self.target
        if tc.airborne:
            position = m.cam_pos + range_from_size(box[2], box[3], pf.fx, tc.size_m) * ray
        else:
            position = ground_intersection(m.cam_pos, ray, tc.centre_height_m)
            if position is None:
                return None, math.nan, "implausible: ray above the horizon"
        rng = norm(position - m.cam_pos)
        lp = self.loss
        if rng > lp.max_range_m:
            return None, math.nan, "implausible: too far"
        if not self.envelope.inside_world(position):
            return None, math.nan, "implausible: outside the world"
        if not tc.airborne:
            extent = max(box[2], box[3])
            lo, hi = pf.fx * tc.min_size_m / rng, pf.fx * tc.size_m / rng
            if not lo * lp.size_ratio_min <= extent <= hi * lp.size_ratio_max:
                return None, math.nan, "implausible: box size"
        est = self.estimator
        return position, est.meas_std_m + est.meas_std_per_m * rng, "ok"

    # ------------------------------------------------------------ while tracking
    def first_fix(self, m: Measurement, conf: float) -> Judgement:
        """Before the target filter starts: a plausible, confident measurement starts it ("ok")."""
        lp = self.loss
        position, std, reason = self.hypothesis(m)
        if position is not None and conf >= lp.min_confidence:
            self.kf.update(position, std)
            self._kf_time = m.frame_time
            self._remember_extent(self._extent_of(m, position))
            self._first_extent_m = self._extent_m
        return Judgement(reason if position is None else ("ok" if conf >= lp.min_confidence else "weak"))

    def tracked(self, m: Measurement, conf: float) -> Judgement:
        """While tracking: plausible, inside the gate, confident, not shrunk, physical (and, found/lost, not stopped).

        "Not shrunk": the box's larger side at its range is at least
        ``min_extent_of_first`` of the same at the first fix ("size").

        The target filter is predicted to the measurement's frame time; a
        measurement judged "ok" is fused into it.
        """
        lp = self.loss
        position, std, reason = self.hypothesis(m)
        self.kf.predict(m.frame_time - self._kf_time)
        self._kf_time = m.frame_time
        self.nis = self.kf.mahalanobis2(position, std) if position is not None else math.nan
        extent = math.nan
        if position is not None and self.nis > lp.gate_chi2:
            reason = "gate"
        elif position is not None and conf < lp.min_confidence:
            reason = "weak"
        elif position is not None:
            extent = self._extent_of(m, position)
            if extent < lp.min_extent_of_first * self._first_extent_m:
                reason = "size"  # NaN extents (airborne targets, no first fix size) compare False
        if reason == "ok":
            reason = self._fuse_if_physical(position, std, m.frame_time)
        if reason == "ok" and not self.confidence_is_evidence:
            reason = self._stopped_check()
        if reason == "ok":
            self._remember_extent(extent)
        return Judgement(reason)

    def _extent_of(self, m: Measurement, position: np.ndarray) -> float:
        """The box's largest side at the range of ``position``, m (NaN for airborne targets, ranged by size)."""
        if self.target.airborne:
            return math.nan
        return float(max(m.box[2], m.box[3]) * norm(position - m.cam_pos) / self.platform.fx)

    def _remember_extent(self, extent: float) -> None:
        """Blend an accepted measurement's extent (m, :meth:`_extent_of`; NaN is ignored) into the remembered one."""
        if math.isfinite(extent):
            old = self._extent_m
            self._extent_m = extent if not math.isfinite(old) else old + _EXTENT_BLEND * (extent - old)

    def _stopped_check(self) -> str:
        """For trackers whose confidence is no evidence: "static" once a target seen moving comes to a stop.

        Such a tracker's box stuck on the background, at the image centre
        while the gimbal aims at the estimate it makes, is indistinguishable
        from a target that braked to a halt (``occlusion`` with ``mil``: the
        estimate slowed from 5 m/s to rest over 1-3 s while the car drove
        on). So a stop counts as bad evidence; the loss follows after
        ``lost_after_s``, and a recovery needs the candidate to move again.
        """
        lp = self.loss
        v = self.kf.x[3:5]
        speed2 = float(v @ np.linalg.solve(self.kf.P[3:5, 3:5], v))
        if speed2 >= lp.moving_chi2:
            self._seen_moving = True
        elif self._seen_moving and speed2 <= lp.stopped_chi2:
            return "static"
        return "ok"

    def _fuse_if_physical(self, position: np.ndarray, std: float, frame_time: float) -> str:
        """Fuse into the target filter unless the result implies a velocity change the target cannot make.

        The velocity after the update is compared with the filter's velocity
        at each accepted measurement between a quarter of ``accel_window_s``
        and ``accel_window_s`` earlier. Split along and across that earlier
        velocity, the change may be at most what the prior allows over the
        span from the speed the filter had then
        (:meth:`TargetClass.velocity_change_limits`: braking or speeding up
        along, a turn within the prior's turn radius and sideways acceleration
        across; below its own noise the earlier velocity has no direction, and
        the whole change must stay within the along-path limit), and the speed
        may change by ``max_accel_mps2`` times the span at most (a turn does
        not stop a car), each plus the
        filter's velocity noise (``accel_slack_mps``) and the reference's
        velocity standard deviation (a filter still converging after
        acquisition is not an accelerating target). Beyond it, the update is
        undone and the measurement rejected.
        """
        lp = self.loss
        x, P = self.kf.x.copy(), self.kf.P.copy()
        self._fuse(self.kf, position, std)
        hist = self._vel_history
        while hist and frame_time - hist[0][0] > lp.accel_window_s:
            hist.popleft()
        v = self.kf.x[3:6]
        v_speed = norm(v)
        quarter = 0.25 * lp.accel_window_s
        spans = []  # every span from a quarter of the window up to the window (the history is in time order)
        for entry in hist:
            if frame_time - entry[0] < quarter:
                break
            spans.append(entry)
        if not spans:
            return self._remember_velocity(frame_time)
        # the vector work of all spans at once: the same elementwise operations as per span, and numpy's dot for
        # each row (a stacked 1x3 by 3x1 matmul is numpy's dot), so the same bits
        v_refs = np.array([entry[1] for entry in spans])  # (n, 3)
        dvs = v - v_refs
        dots = _row_dots(dvs, v_refs)
        # along = (dv . v_ref) / speed where the earlier velocity has a direction (speed > its sigma)
        divisors = [entry[3] if entry[3] > entry[2] else 1.0 for entry in spans]
        alongs = [d / s for d, s in zip(dots, divisors)]
        across = dvs - np.array(alongs)[:, None] * v_refs / np.array(divisors)[:, None]  # dv - along v_ref / speed
        across_sq = _row_dots(across, across)
        dv_sq = _row_dots(dvs, dvs)
        limits, max_accel = self.target.velocity_change_limits, self.target.max_accel_mps2
        for (t_ref, _, sigma_ref, speed), along, across2, dv2 in zip(spans, alongs, across_sq, dv_sq):
            age = frame_time - t_ref
            along_max, across_max = limits(speed, age)
            tol = lp.accel_slack_mps + sigma_ref
            # the speed itself changes by at most the along-path limit, whatever the turn
            physical = abs(v_speed - speed) <= max_accel * age + tol
            if physical and speed > sigma_ref:
                physical = abs(along) <= along_max + tol and math.sqrt(across2) <= across_max + tol
            elif physical:
                physical = math.sqrt(dv2) <= along_max + tol
            if not physical:
                self.kf.x, self.kf.P = x, P
                return "implausible: acceleration"
        return self._remember_velocity(frame_time)

    def _remember_velocity(self, frame_time: float) -> str:
        """Keep the target filter's velocity, its standard deviation and its speed at an accepted measurement."""
        v_now = self.kf.x[3:6].copy()
        sigma = math.sqrt(float(np.trace(self.kf.P[3:6, 3:6])) / 3)
        self._vel_history.append((frame_time, v_now, sigma, norm(v_now)))
        return "ok"

    def _fuse(self, kf: ConstantVelocityKF, position: np.ndarray, std: float) -> None:
        kf.update(position, std)
        # the estimate stays on the town's ground and within what the target can do
        kf.x[0:3] = self.envelope.clamp_target(kf.x[0:3])
        speed = norm(kf.x[3:6])
        if speed > self.target.max_speed_mps:
            kf.x[3:6] *= self.target.max_speed_mps / speed

    # ------------------------------------------------------------ while lost
    def lost(self, frame_time: float) -> None:
        """The track was declared lost at ``frame_time`` (s): recovery evidence is measured from the estimate then."""
        self._seen_moving = False
        self._anchor = (frame_time, self.kf.position)
        self.candidate.reset()

    def while_lost(self, m: Measurement, conf: float) -> Judgement:
        """Whether a measurement while lost is evidence of the target: "ok", or why not.

        In order: plausible (:meth:`hypothesis`); confident enough
        (``recover_confidence``); within reach of the estimate at the loss at
        the target's top speed ("gate"); a box whose size at its range agrees
        with the target's size while it was tracked and is at least
        ``recover_min_size_fraction`` of the prior's size and
        ``min_extent_of_first`` of the first fix's ("size"); then it
        joins the candidate track (a new one when it is not consistent with
        it: ``new_candidate``), and that track's position and velocity must
        agree with the target's motion predicted since the loss ("motion").
        For a tracker whose confidence is no evidence, the candidate must also
        be seen to move ("static": its box stuck on the background is the
        usual way such a tracker is wrong). The policy recovers after a run of
        "ok" lasting ``recover_after_s`` (``recover_after_found_only_s`` for
        such trackers).
        """
        position, std, reason = self.hypothesis(m)
        cand = self.candidate
        if position is None:
            cand.reset()
            return Judgement(reason)
        lp = self.loss
        anchor_t, anchor_pos = self._anchor
        if conf < lp.recover_confidence:
            cand.reset()
            return Judgement("weak")
        reach = lp.recover_gate_m + self.target.max_speed_mps * max(m.frame_time - anchor_t, 0.0)
        if norm((position - anchor_pos)[:2]) > reach:
            cand.reset()
            return Judgement("gate")
        extent = self._extent_of(m, position)
        if math.isfinite(extent):
            # the target's size: what it had while tracked, and most of the prior's (a scale that collapsed onto a
            # part of the target shrinks the remembered size with it)
            remembered = not math.isfinite(self._extent_m) or (
                1.0 / lp.recover_size_ratio <= extent / self._extent_m <= lp.recover_size_ratio)
            floor = max(lp.recover_min_size_fraction * self.target.size_m,  # NaN first fix: the prior's alone
                        lp.min_extent_of_first * self._first_extent_m if math.isfinite(self._first_extent_m) else 0.0)
            if not (remembered and extent >= floor):  # what tracking would refuse at once is no recovery
                cand.reset()
                return Judgement("size")
        consistent = False
        if cand.initialised and m.frame_time - self._cand_time <= lp.candidate_gap_s:
            cand.predict(m.frame_time - self._cand_time)
            consistent = cand.mahalanobis2(position, std) <= lp.gate_chi2
        if not consistent:  # a new candidate track starts here
            cand.reset()
        self._fuse(cand, position, std)
        self._cand_time = m.frame_time
        new = not consistent
        if self._prediction_distance2(m.frame_time) > lp.recover_gate_chi2:
            return Judgement("motion", new)
        if not self.confidence_is_evidence and self._candidate_speed2() < lp.recover_moving_chi2:
            return Judgement("static", new)
        return Judgement("ok", new)

    def _prediction_distance2(self, t: float) -> float:
        """Squared Mahalanobis distance of the candidate's horizontal position and velocity from the prediction.

        The prediction is the target filter run forward from its last fix to
        ``t`` (4 dof: x, y, vx, vy) with steady motion
        (``estimator.steady_accel_noise``). Its covariance also holds the turn
        the prior allows at the predicted speed over that time, as a 3-sigma
        bound on the velocity (and half of it times the time on the position):
        steady motion alone would refuse a car found again after a corner.
        """
        span = max(t - self._kf_time, 0.0)
        xp, Pp = self.kf.predicted(span, accel_noise=self.estimator.steady_accel_noise)
        cand = self.candidate
        idx = _HORIZONTAL
        y = (cand.x - xp)[idx]
        S = (cand.P + Pp)[np.ix_(idx, idx)]
        sigma_turn = self.target.turn_velocity_change(float(np.hypot(xp[3], xp[4])), span) / 3.0
        S[0:2, 0:2] += (sigma_turn * span / 2) ** 2 * np.eye(2)
        S[2:4, 2:4] += sigma_turn**2 * np.eye(2)
        return float(y @ np.linalg.solve(S, y))

    def _candidate_speed2(self) -> float:
        """Squared Mahalanobis distance of the candidate's horizontal velocity from standing still (2 dof)."""
        cand = self.candidate
        v = cand.x[3:5]
        return float(v @ np.linalg.solve(cand.P[3:5, 3:5], v))

    def recovered(self) -> None:
        """The track was recovered: the candidate track becomes the target estimate."""
        self.kf.x, self.kf.P = self.candidate.x.copy(), self.candidate.P.copy()
        self._kf_time = self._cand_time
        self._vel_history.clear()
        self.candidate.reset()

    # ------------------------------------------------------------ estimate
    def estimate_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Target position and velocity (3,) extrapolated to time ``t``, NaN before the first fix."""
        if not self.kf.initialised:
            return np.full(3, math.nan), np.full(3, math.nan)
        dt = t - self._kf_time
        pos = self.kf.x[0:3] + dt * self.kf.x[3:6]
        return self.envelope.clamp_target(pos), self.kf.x[3:6].copy()
