"""The onboard autonomy in one object: measurements in, motor and gimbal commands out.

``FlightStack.observe`` takes each tracker result when it becomes available
(frame time + latency): it judges it (confidence, innovation gate against the
target filter, physical plausibility), runs the track-loss policy, and fuses
the accepted ones. ``FlightStack.step`` runs every control step: it
extrapolates the target estimate to now, picks the behaviour (acquire, chase,
search), passes the set-point through the safety envelope, and runs the
position/attitude cascade, the mixer and the gimbal. Pure numpy: nothing here
knows about MuJoCo.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .chase import ChaseController, ChaseParams, ConstantVelocityKF, ground_intersection, range_from_size
from .gimbal import GimbalController, GimbalGains, pixel_to_ray
from .safety import Airspace, SafetyEnvelope, SafetyParams
from .target_prior import TargetPrior
from .track_loss import LossParams, TrackEvent, TrackLossPolicy
from .vehicle import AttitudeController, Mixer, PositionController, VehicleGains


@dataclass(frozen=True, kw_only=True)
class EstimatorParams:
    """The target filter (constant velocity, white acceleration)."""

    accel_noise: float = 4.0  # acceleration process noise spectral density, (m/s^2)^2 s; range (0, 1000]
    meas_std_m: float = 0.4  # position measurement noise at zero range, m; range (0, 100]
    meas_std_per_m: float = 0.02  # growth of the measurement noise with range, m per m; range [0, 1]
    # while unseen the target is assumed to move steadily (besides the turns of the prior): recovery candidates
    # are filtered, and checked against the prediction since the loss, with this acceleration noise density
    steady_accel_noise: float = 0.5  # (m/s^2)^2 s (the candidate's velocity settles in about 1 s); range (0, 1000]


@dataclass(frozen=True, kw_only=True)
class SearchParams:
    """What the vehicle does while the track is lost."""

    climb_m: float = 4.0  # climb this much above the height at the loss to widen the view, m; range [0, 50]
    scan_amplitude_deg: float = 40.0  # gimbal pan swing either side of the last bearing, deg; range [0, 180]
    scan_period_s: float = 4.0  # one full swing left and right, s; range (0, 120]
    scan_tilt_offset_deg: float = 5.0  # the scan looks this much above the last target position, deg; range [-90, 90]


@dataclass(frozen=True, kw_only=True)
class FlightStackParams:
    """Everything the flight stack can be tuned by: the scene's ``[flight]`` table."""

    vehicle: VehicleGains = field(default_factory=VehicleGains)
    gimbal: GimbalGains = field(default_factory=GimbalGains)
    chase: ChaseParams = field(default_factory=ChaseParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    loss: LossParams = field(default_factory=LossParams)
    search: SearchParams = field(default_factory=SearchParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    prior: TargetPrior = field(default_factory=TargetPrior)


@dataclass(frozen=True)
class Platform:
    """The airframe, rotors, gimbal and camera the stack flies (read from the simulator, or a real vehicle).

    Attributes
    ----------
    mass_kg : float
    inertia_kgm2 : ndarray, shape (3,)
        Principal inertia, kg m^2.
    rotor_xy : ndarray, shape (4, 2)
        Rotor hub positions in the body frame, m.
    yaw_moment : ndarray, shape (4,)
        Yaw torque per newton of each rotor's thrust, m (signed).
    max_rotor_thrust_n : float
        Per-rotor thrust limit, N.
    fx, fy, cx, cy : float
        Camera intrinsics, px; (cx, cy) in continuous pixel coordinates.
    width, height : int
        Image size, px.
    pan_range, tilt_range : (float, float)
        Gimbal joint limits, rad.
    """

    mass_kg: float
    inertia_kgm2: np.ndarray
    rotor_xy: np.ndarray
    yaw_moment: np.ndarray
    max_rotor_thrust_n: float
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    pan_range: tuple[float, float] = (-math.pi, math.pi)
    tilt_range: tuple[float, float] = (-0.35, 1.57)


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
        clipped and NaN is 0.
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
class VehicleState:
    """What the vehicle's own sensors say at one control step (world frame, SI)."""

    t: float  # s
    position: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) m/s
    rotation: np.ndarray  # (3, 3) body-to-world
    body_rates: np.ndarray  # (3,) rad/s, body frame
    gimbal: tuple[float, float]  # pan, tilt joint angles, rad
    cam_pos: np.ndarray  # (3,) m
    cam_rot: np.ndarray  # (3, 3) camera-to-world


@dataclass(frozen=True)
class Telemetry:
    """The stack's state worth recording at one instant."""

    mode: str  # "acquire", "chase" or "search"
    lost: bool
    target_est: np.ndarray  # (3,) target position estimate at this instant, m (NaN before the first fix)
    target_vel_est: np.ndarray  # (3,) m/s
    setpoint_pos: np.ndarray  # (3,) last position set-point, m (NaN before the first step)
    setpoint_vel: np.ndarray  # (3,) last velocity feed-forward, m/s
    gimbal_errors: np.ndarray  # (2,) last horizontal, vertical aim errors, rad
    gimbal_rates: np.ndarray  # (2,) last commanded pan, tilt rates, rad/s
    confidence: float  # confidence of the latest measurement, 0-1 (NaN before one)
    verdict: str  # how the latest measurement was judged ("ok", "weak", "gate", "implausible: ...", "size", ...)
    setpoint_yaw: float = math.nan  # last heading set-point, rad (NaN before the first step)


@dataclass(frozen=True)
class Command:
    """The outputs of one control step."""

    motor_thrusts: np.ndarray  # (4,) N
    gimbal_rates: np.ndarray  # (2,) pan, tilt, rad/s
    telemetry: Telemetry


_NAN3 = np.full(3, math.nan)
_HORIZONTAL = [0, 1, 3, 4]  # x, y, vx, vy in the filters' state
_EXTENT_BLEND = 0.1  # weight of each accepted measurement in the remembered target size


def _unit_interval(value: float) -> float:
    """A confidence clipped to [0, 1], NaN as 0."""
    v = float(value)
    return 0.0 if math.isnan(v) else min(max(v, 0.0), 1.0)


class FlightStack:
    """Tracker measurements and vehicle state in, motor thrusts and gimbal rates out.

    Parameters
    ----------
    params : FlightStackParams
    platform : Platform
    airspace : Airspace
    target_kind : str
        "car", "person" or "drone" (picks the target prior).
    confidence_is_evidence : bool
        Whether the tracker's confidence says its box is on the target (its
        ``confidence_is_evidence``, :mod:`tracker.confidence`). False for
        trackers that only report found or lost: a recovery then needs
        ``recover_after_found_only_s`` of evidence, and a candidate that
        cannot be told from the static background does not count.
    """

    def __init__(self, params: FlightStackParams, platform: Platform, airspace: Airspace, target_kind: str, *,
                 confidence_is_evidence: bool = True) -> None:
        self.params = params
        self.platform = platform
        self.confidence_is_evidence = bool(confidence_is_evidence)
        self.target = params.prior.of(target_kind)
        self.position_ctrl = PositionController(platform.mass_kg, params.vehicle,
                                                max_thrust_n=4 * platform.max_rotor_thrust_n)
        self.attitude_ctrl = AttitudeController(platform.inertia_kgm2, params.vehicle)
        self.mixer = Mixer(platform.rotor_xy, platform.yaw_moment, platform.max_rotor_thrust_n)
        self.gimbal = GimbalController(params.gimbal)
        self.chase = ChaseController(params.chase)
        self.envelope = SafetyEnvelope(params.safety, airspace)
        self.policy = TrackLossPolicy(params.loss, recover_after_s=params.loss.recover_after_s
                                      if self.confidence_is_evidence else params.loss.recover_after_found_only_s)
        est = params.estimator
        self.kf = ConstantVelocityKF(accel_noise=est.accel_noise, meas_noise_m=est.meas_std_m)
        self._candidate = ConstantVelocityKF(accel_noise=est.steady_accel_noise, meas_noise_m=est.meas_std_m,
                                             init_vel_std=params.prior.of(target_kind).max_speed_mps)
        self.events: list[TrackEvent] = []
        self.reset_state()

    def reset_state(self) -> None:
        self.mode = "acquire"
        self._kf_time: float | None = None  # frame time the target filter's state refers to, s
        self._cand_time: float | None = None
        self._hold: np.ndarray | None = None  # hold position (acquire, search), m
        self._hold_yaw = 0.0
        self._anchor: tuple[float, np.ndarray] | None = None  # (frame time, estimate) at the loss
        self._extent_m = math.nan  # the target's apparent size (box extent at its range) while tracked, m
        self._seen_moving = False  # the target estimate has moved clearly (found/lost trackers' stop check)
        self._scan_bearing = (0.0, 0.0)  # pan, tilt joint angles towards the last estimate at the loss, rad
        self._search_t0 = 0.0
        self._last_state: VehicleState | None = None
        # (frame time, filter velocity, its standard deviation) at each accepted measurement
        self._vel_history: deque[tuple[float, np.ndarray, float]] = deque()
        self._sp_pos, self._sp_vel, self._sp_yaw = _NAN3, _NAN3, math.nan
        self._gimbal_rates = np.zeros(2)
        self.confidence = math.nan
        self.nis = math.nan  # normalised innovation squared of the latest measurement (chi-square, 3 dof)
        self.verdict = "none"

    # ------------------------------------------------------------ measurements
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
        rng = float(np.linalg.norm(position - m.cam_pos))
        lp = self.params.loss
        if rng > lp.max_range_m:
            return None, math.nan, "implausible: too far"
        if not self.envelope.inside_world(position):
            return None, math.nan, "implausible: outside the world"
        if not tc.airborne:
            extent = max(box[2], box[3])
            lo, hi = pf.fx * tc.min_size_m / rng, pf.fx * tc.size_m / rng
            if not lo * lp.size_ratio_min <= extent <= hi * lp.size_ratio_max:
                return None, math.nan, "implausible: box size"
        est = self.params.estimator
        return position, est.meas_std_m + est.meas_std_per_m * rng, "ok"

    def observe(self, m: Measurement) -> TrackEvent | None:
        """Judge and use one measurement at its availability time; returns a lost/recovered event or None."""
        lp = self.params.loss
        conf = _unit_interval(m.confidence)
        position, std, reason = self.hypothesis(m)
        self.confidence = conf
        if self.policy.lost:
            return self._observe_lost(m, conf, position, std, reason)
        if not self.kf.initialised:
            if position is not None and conf >= lp.min_confidence:
                self.kf.update(position, std)
                self._kf_time = m.frame_time
                self._remember_extent(m, position)
                self.mode = "chase"
            self.verdict = reason if position is None else ("ok" if conf >= lp.min_confidence else "weak")
            return None
        self.kf.predict(m.frame_time - self._kf_time)
        self._kf_time = m.frame_time
        self.nis = self.kf.mahalanobis2(position, std) if position is not None else math.nan
        if position is not None and self.nis > lp.gate_chi2:
            reason = "gate"
        elif position is not None and conf < lp.min_confidence:
            reason = "weak"
        if reason == "ok":
            reason = self._fuse_if_physical(position, std, m.frame_time)
        if reason == "ok" and not self.confidence_is_evidence:
            reason = self._stopped_check()
        good = reason == "ok"
        if good:
            self._remember_extent(m, position)
        self.verdict = reason
        event = self.policy.update(time=m.available_time, frame_time=m.frame_time, good=good, score=m.score,
                                   confidence=conf, reason=reason)
        if event is not None:
            self._seen_moving = False
            self._enter_search(event)
        return self._emit(event)

    def _extent_of(self, m: Measurement, position: np.ndarray) -> float:
        """The box's largest side at the range of ``position``, m (NaN for airborne targets, ranged by size)."""
        if self.target.airborne:
            return math.nan
        return float(max(m.box[2], m.box[3]) * np.linalg.norm(position - m.cam_pos) / self.platform.fx)

    def _remember_extent(self, m: Measurement, position: np.ndarray) -> None:
        extent = self._extent_of(m, position)
        if math.isfinite(extent):
            old = self._extent_m
            self._extent_m = extent if not math.isfinite(old) else old + _EXTENT_BLEND * (extent - old)

    def _observe_lost(self, m: Measurement, conf: float, position, std: float, reason: str) -> TrackEvent | None:
        if position is not None:
            reason = self._recovery_evidence(m, conf, position, std)
        else:
            self._candidate.reset()
        self.verdict = reason
        event = self.policy.update(time=m.available_time, frame_time=m.frame_time, good=reason == "ok",
                                   score=m.score, confidence=conf, reason=reason)
        if event is not None:  # recovered: the candidate track becomes the target estimate
            self.kf.x, self.kf.P = self._candidate.x.copy(), self._candidate.P.copy()
            self._kf_time = self._cand_time
            self._vel_history.clear()
            self._candidate.reset()
            self.chase.reset()
            self.mode = "chase"
        return self._emit(event)

    def _recovery_evidence(self, m: Measurement, conf: float, position: np.ndarray, std: float) -> str:
        """Whether a measurement while lost is evidence of the target: "ok", or why not.

        In order: confident enough (``recover_confidence``); within reach of
        the estimate at the loss at the target's top speed ("gate"); a box
        whose size at its range agrees with the target's size while it was
        tracked and is at least ``recover_min_size_fraction`` of the prior's
        size ("size"); then it joins the candidate track (a new one when it
        is not consistent with it), and that track's position and velocity
        must agree with the target's motion predicted since the loss
        ("motion"). For a tracker whose confidence is no evidence, the
        candidate must also be seen to move ("static": its box stuck on the
        background is the usual way such a tracker is wrong). The policy
        recovers after a run of "ok" lasting ``recover_after_s``
        (``recover_after_found_only_s`` for such trackers).
        """
        lp = self.params.loss
        anchor_t, anchor_pos = self._anchor
        cand = self._candidate
        if conf < lp.recover_confidence:
            cand.reset()
            return "weak"
        reach = lp.recover_gate_m + self.target.max_speed_mps * max(m.frame_time - anchor_t, 0.0)
        if np.linalg.norm((position - anchor_pos)[:2]) > reach:
            cand.reset()
            return "gate"
        extent = self._extent_of(m, position)
        if math.isfinite(extent):
            # the target's size: what it had while tracked, and most of the prior's (a scale that collapsed onto a
            # part of the target shrinks the remembered size with it)
            remembered = not math.isfinite(self._extent_m) or (
                1.0 / lp.recover_size_ratio <= extent / self._extent_m <= lp.recover_size_ratio)
            if not (remembered and extent >= lp.recover_min_size_fraction * self.target.size_m):
                cand.reset()
                return "size"
        consistent = False
        if cand.initialised and m.frame_time - self._cand_time <= lp.candidate_gap_s:
            cand.predict(m.frame_time - self._cand_time)
            consistent = cand.mahalanobis2(position, std) <= lp.gate_chi2
        if not consistent:  # a new candidate track starts here
            cand.reset()
            self.policy.restart_run()
        self._fuse(cand, position, std)
        self._cand_time = m.frame_time
        if self._prediction_distance2(m.frame_time) > lp.recover_gate_chi2:
            return "motion"
        if not self.confidence_is_evidence and self._candidate_speed2() < lp.recover_moving_chi2:
            return "static"
        return "ok"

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
        xp, Pp = self.kf.predicted(span, accel_noise=self.params.estimator.steady_accel_noise)
        cand = self._candidate
        idx = _HORIZONTAL
        y = (cand.x - xp)[idx]
        S = (cand.P + Pp)[np.ix_(idx, idx)]
        sigma_turn = self.target.turn_velocity_change(float(np.hypot(xp[3], xp[4])), span) / 3.0
        S[0:2, 0:2] += (sigma_turn * span / 2) ** 2 * np.eye(2)
        S[2:4, 2:4] += sigma_turn**2 * np.eye(2)
        return float(y @ np.linalg.solve(S, y))

    def _stopped_check(self) -> str:
        """For trackers whose confidence is no evidence: "static" once a target seen moving comes to a stop.

        Such a tracker's box stuck on the background, at the image centre
        while the gimbal aims at the estimate it makes, is indistinguishable
        from a target that braked to a halt (``occlusion`` with ``mil``: the
        estimate slowed from 5 m/s to rest over 1-3 s while the car drove
        on). So a stop counts as bad evidence; the loss follows after
        ``lost_after_s``, and a recovery needs the candidate to move again.
        """
        lp = self.params.loss
        v = self.kf.x[3:5]
        speed2 = float(v @ np.linalg.solve(self.kf.P[3:5, 3:5], v))
        if speed2 >= lp.moving_chi2:
            self._seen_moving = True
        elif self._seen_moving and speed2 <= lp.stopped_chi2:
            return "static"
        return "ok"

    def _candidate_speed2(self) -> float:
        """Squared Mahalanobis distance of the candidate's horizontal velocity from standing still (2 dof)."""
        cand = self._candidate
        v = cand.x[3:5]
        return float(v @ np.linalg.solve(cand.P[3:5, 3:5], v))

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
        lp = self.params.loss
        x, P = self.kf.x.copy(), self.kf.P.copy()
        self._fuse(self.kf, position, std)
        hist = self._vel_history
        while hist and frame_time - hist[0][0] > lp.accel_window_s:
            hist.popleft()
        v = self.kf.x[3:6]
        for t_ref, v_ref, sigma_ref in hist:  # every span from a quarter of the window up to the window
            age = frame_time - t_ref
            if age < 0.25 * lp.accel_window_s:
                break
            speed = float(np.linalg.norm(v_ref))
            along_max, across_max = self.target.velocity_change_limits(speed, age)
            tol = lp.accel_slack_mps + sigma_ref
            dv = v - v_ref
            # the speed itself changes by at most the along-path limit, whatever the turn
            physical = abs(float(np.linalg.norm(v)) - speed) <= self.target.max_accel_mps2 * age + tol
            if physical and speed > sigma_ref:
                along = float(dv @ v_ref) / speed
                across = float(np.linalg.norm(dv - along * v_ref / speed))
                physical = abs(along) <= along_max + tol and across <= across_max + tol
            elif physical:
                physical = float(np.linalg.norm(dv)) <= along_max + tol
            if not physical:
                self.kf.x, self.kf.P = x, P
                return "implausible: acceleration"
        hist.append((frame_time, self.kf.x[3:6].copy(), math.sqrt(float(np.trace(self.kf.P[3:6, 3:6])) / 3)))
        return "ok"

    def _fuse(self, kf: ConstantVelocityKF, position: np.ndarray, std: float) -> None:
        kf.update(position, std)
        # the estimate stays on the town's ground and within what the target can do
        kf.x[0:3] = self.envelope.clamp_target(kf.x[0:3])
        speed = float(np.linalg.norm(kf.x[3:6]))
        if speed > self.target.max_speed_mps:
            kf.x[3:6] *= self.target.max_speed_mps / speed

    def _enter_search(self, event: TrackEvent) -> None:
        self.mode = "search"
        self._anchor = (event.frame_time, self.kf.position)
        st = self._last_state
        self._candidate.reset()
        if st is None:
            return
        self._hold = st.position.copy()
        self._hold[2] += self.params.search.climb_m
        self._hold_yaw = _yaw_of(st.rotation)
        # joint angles that look at the last estimate from where the vehicle holds
        rel = self.kf.position - self._hold
        pan = math.atan2(rel[1], rel[0]) - self._hold_yaw
        pan = math.atan2(math.sin(pan), math.cos(pan))
        tilt = math.atan2(-rel[2], max(float(np.hypot(rel[0], rel[1])), 1e-3))
        tilt -= math.radians(self.params.search.scan_tilt_offset_deg)
        self._scan_bearing = (pan, tilt)
        self._search_t0 = st.t

    def _emit(self, event: TrackEvent | None) -> TrackEvent | None:
        if event is not None:
            self.events.append(event)
        return event

    # ------------------------------------------------------------ estimate
    def estimate_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Target position and velocity (3,) extrapolated to time ``t``, NaN before the first fix."""
        if not self.kf.initialised:
            return _NAN3.copy(), _NAN3.copy()
        dt = t - self._kf_time
        pos = self.kf.x[0:3] + dt * self.kf.x[3:6]
        return self.envelope.clamp_target(pos), self.kf.x[3:6].copy()

    def telemetry(self, t: float) -> Telemetry:
        """The stack's state at time ``t`` (estimate extrapolated to ``t``)."""
        est, vel = self.estimate_at(t)
        return Telemetry(mode=self.mode, lost=self.policy.lost, target_est=est, target_vel_est=vel,
                         setpoint_pos=self._sp_pos.copy(), setpoint_vel=self._sp_vel.copy(),
                         gimbal_errors=np.asarray(self.gimbal.last_errors, float), gimbal_rates=self._gimbal_rates.copy(),
                         confidence=self.confidence, verdict=self.verdict, setpoint_yaw=self._sp_yaw)

    # ------------------------------------------------------------ control
    def step(self, state: VehicleState, dt: float) -> Command:
        """One control step: behaviour, safety envelope, cascade, mixer and gimbal."""
        self._last_state = state
        if self._hold is None:
            self._hold = state.position.copy()
            self._hold_yaw = _yaw_of(state.rotation)
        if self.mode == "chase":
            est, vel = self.estimate_at(state.t)
            # the estimate is the target's visual centre; the chase geometry is relative to its origin
            origin = est - np.array([0.0, 0.0, self.target.centre_height_m])
            sp = self.chase.update(origin, vel, state.position, state.t, dt)
            pos_sp, vel_ff, yaw_sp = sp.position, sp.velocity, sp.yaw
            self.gimbal.set_target_ray(_unit(est - state.cam_pos))
        else:
            pos_sp, vel_ff, yaw_sp = self._hold, np.zeros(3), self._hold_yaw
            if self.mode == "search":
                s = self.params.search
                phase = 2 * math.pi * (state.t - self._search_t0) / s.scan_period_s
                pan = self._scan_bearing[0] + math.radians(s.scan_amplitude_deg) * math.sin(phase)
                pf = self.platform
                self.gimbal.hold_angles(min(max(pan, pf.pan_range[0]), pf.pan_range[1]),
                                        min(max(self._scan_bearing[1], pf.tilt_range[0]), pf.tilt_range[1]))
            else:
                self.gimbal.hold_angles(*state.gimbal)
        pos_sp, vel_ff = self.envelope.apply(pos_sp, vel_ff, state.position, state.velocity, dt)
        att = self.position_ctrl.update(pos_sp, vel_ff, yaw_sp, state.position, state.velocity, dt)
        torque = self.attitude_ctrl.update(att.rotation, state.rotation, state.body_rates, dt)
        # collective along the current body z; the tilted part of the wanted force is the attitude loop's job
        thrust = max(att.thrust * float(state.rotation[:, 2] @ att.rotation[:, 2]), 0.0)
        motors = self.mixer.mix(thrust, torque)
        rates = np.array(self.gimbal.update(state.cam_rot, state.gimbal, state.body_rates, dt))
        self._sp_pos, self._sp_vel, self._sp_yaw, self._gimbal_rates = pos_sp, vel_ff, yaw_sp, rates
        return Command(motor_thrusts=motors, gimbal_rates=rates, telemetry=self.telemetry(state.t))


def _yaw_of(rot: np.ndarray) -> float:
    return math.atan2(rot[1, 0], rot[0, 0])


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
