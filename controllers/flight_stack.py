"""The onboard autonomy in one object: measurements in, motor and gimbal commands out.

``FlightStack.observe`` takes each tracker result when it becomes available
(frame time + latency): the :class:`~controllers.measurement_judge.MeasurementJudge`
judges it (physical plausibility, confidence, innovation gate against the
target filter, the target's dynamics; while lost, recovery evidence) and
fuses the accepted ones, the track-loss policy's timers turn the verdicts
into losses and recoveries, and the stack switches its mode on them (the
state machine: acquire, chase, search). ``FlightStack.step`` runs every control step: it
extrapolates the target estimate to now, picks the behaviour (acquire, chase,
search), passes the set-point through the safety envelope, and runs the
position/attitude cascade, the mixer and the gimbal. Pure numpy: nothing here
knows about MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .chase import ChaseController, ChaseParams, ConstantVelocityKF
from .gimbal import GimbalController, GimbalGains
from .measurement_judge import EstimatorParams, Measurement, MeasurementJudge, unit_confidence
from .safety import Airspace, SafetyEnvelope, SafetyParams
from .small_vectors import norm
from .target_prior import TargetPrior
from .track_loss import LossParams, TrackEvent, TrackLossPolicy
from .vehicle import AttitudeController, Mixer, PositionController, VehicleGains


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
        self._centre_offset = np.array([0.0, 0.0, self.target.centre_height_m])  # target origin to visual centre, m
        self.position_ctrl = PositionController(platform.mass_kg, params.vehicle,
                                                max_thrust_n=4 * platform.max_rotor_thrust_n)
        self.attitude_ctrl = AttitudeController(platform.inertia_kgm2, params.vehicle)
        self.mixer = Mixer(platform.rotor_xy, platform.yaw_moment, platform.max_rotor_thrust_n)
        self.gimbal = GimbalController(params.gimbal)
        self.chase = ChaseController(params.chase)
        self.envelope = SafetyEnvelope(params.safety, airspace)
        self.policy = TrackLossPolicy(params.loss, recover_after_s=params.loss.recover_after_s
                                      if self.confidence_is_evidence else params.loss.recover_after_found_only_s)
        self.judge = MeasurementJudge(params.estimator, params.loss, platform, self.envelope, self.target,
                                      confidence_is_evidence=self.confidence_is_evidence)
        self.events: list[TrackEvent] = []
        self.reset_state()

    def reset_state(self) -> None:
        self.mode = "acquire"
        self._hold: np.ndarray | None = None  # hold position (acquire, search), m
        self._hold_yaw = 0.0
        self._scan_bearing = (0.0, 0.0)  # pan, tilt joint angles towards the last estimate at the loss, rad
        self._search_t0 = 0.0
        self._last_state: VehicleState | None = None
        self._sp_pos, self._sp_vel, self._sp_yaw = _NAN3, _NAN3, math.nan
        self._gimbal_rates = np.zeros(2)
        self.confidence = math.nan
        self.verdict = "none"
        self.judge.reset()

    @property
    def kf(self) -> ConstantVelocityKF:
        """The target filter (:class:`~controllers.chase.ConstantVelocityKF`, the judge's)."""
        return self.judge.kf

    # ------------------------------------------------------------ measurements
    def hypothesis(self, m: Measurement) -> tuple[np.ndarray | None, float, str]:
        """Target position (3,) that a measurement implies, its noise std (m), and "ok" or why it is implausible."""
        return self.judge.hypothesis(m)

    def observe(self, m: Measurement) -> TrackEvent | None:
        """Judge and use one measurement at its availability time; returns a lost/recovered event or None.

        Acquire: the first plausible, confident measurement starts the target
        filter and the chase. Chase: the judge's verdict feeds the loss
        policy, and a loss starts the search. Search: the verdict on the
        recovery evidence feeds the policy, and a recovery resumes the chase
        from the candidate's track.
        """
        conf = unit_confidence(m.confidence)
        self.confidence = conf
        if self.policy.lost:
            return self._observe_lost(m, conf)
        if not self.judge.initialised:
            self.verdict = self.judge.first_fix(m, conf).verdict
            if self.verdict == "ok":
                self.mode = "chase"
            return None
        reason = self.judge.tracked(m, conf).verdict
        self.verdict = reason
        event = self.policy.update(time=m.available_time, frame_time=m.frame_time, good=reason == "ok", score=m.score,
                                   confidence=conf, reason=reason)
        if event is not None:
            self._enter_search(event)
        return self._emit(event)

    def _observe_lost(self, m: Measurement, conf: float) -> TrackEvent | None:
        judged = self.judge.while_lost(m, conf)
        if judged.new_candidate:
            self.policy.restart_run()
        reason = self.verdict = judged.verdict
        event = self.policy.update(time=m.available_time, frame_time=m.frame_time, good=reason == "ok",
                                   score=m.score, confidence=conf, reason=reason)
        if event is not None:  # recovered: the candidate track becomes the target estimate
            self.judge.recovered()
            self.chase.reset()
            self.mode = "chase"
        return self._emit(event)

    def _enter_search(self, event: TrackEvent) -> None:
        self.mode = "search"
        self.judge.lost(event.frame_time)
        st = self._last_state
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
        return self.judge.estimate_at(t)

    def telemetry(self, t: float) -> Telemetry:
        """The stack's state at time ``t`` (estimate extrapolated to ``t``)."""
        return self._telemetry(*self.estimate_at(t))

    def _telemetry(self, est: np.ndarray, vel: np.ndarray) -> Telemetry:
        """The telemetry with the target estimate and velocity (3,) at its instant, arrays it may keep."""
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
        est = None
        if self.mode == "chase":
            est, vel = self.estimate_at(state.t)  # fresh arrays, nothing below keeps or changes them: telemetry's
            # the estimate is the target's visual centre; the chase geometry is relative to its origin
            origin = est - self._centre_offset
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
        telemetry = self.telemetry(state.t) if est is None else self._telemetry(est, vel)
        return Command(motor_thrusts=motors, gimbal_rates=rates, telemetry=telemetry)


def _yaw_of(rot: np.ndarray) -> float:
    return math.atan2(rot[1, 0], rot[0, 0])


def _unit(v: np.ndarray) -> np.ndarray:
    n = norm(v)
    return v / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
