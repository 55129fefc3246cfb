"""The classic flight stack as a policy of :class:`ActiveTrackingEnv`: tracker, filter, chase and PID, per frame."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from controllers.flight_stack import FlightStack, Measurement, VehicleState
from controllers.velocity_command import heading_yaw, world_to_heading

from ..loop.oracle import ORACLE_SCORE

_NAN4 = np.full(4, math.nan)


def stack_for(env, tracker: str) -> FlightStack:
    """A fresh :class:`FlightStack` for the env's current episode, for ``tracker``'s kind of confidence."""
    cfg = env.cfg
    evidence = True if tracker == "oracle" else env._tracking.confidence_is_evidence
    return FlightStack(cfg.flight, env.platform, env.airspace, cfg.target.kind, confidence_is_evidence=evidence)


def measurement_of(row: dict, box: np.ndarray, score: float, confidence: float, available_time: float) -> Measurement:
    """The stack's measurement of the frame ``row`` (an env ``info``) describes, usable at ``available_time`` (s)."""
    st = row["vehicle_state"]
    return Measurement(frame_time=row["t"], available_time=available_time, box=np.asarray(box, float),
                       score=float(score), confidence=float(confidence), cam_pos=st["cam_pos"],
                       cam_rot=st["cam_rot"])


def _state_of(st: dict) -> VehicleState:
    return VehicleState(t=st["t"], position=st["position"], velocity=st["velocity"], rotation=st["rotation"],
                        body_rates=st["body_rates"], gimbal=(float(st["gimbal"][0]), float(st["gimbal"][1])),
                        cam_pos=st["cam_pos"], cam_rot=st["cam_rot"])


class FlightStackPolicy:
    """:class:`controllers.flight_stack.FlightStack` driven by a tracker, acting through the env's action space.

    Each step it hands the stack the tracker result that the scene's latency
    has let through (the frame ``env.track_delay_frames`` back), steps the
    stack once for the frame interval, and maps what the stack asks for onto
    the action: its gimbal rates; the velocity its position loop would
    command (``pos_kp * (set-point - position) + feed-forward``) in the
    heading frame; and a yaw rate towards its heading set-point. It reads
    what ``uavtrack run``'s flight stack reads: the tracker's result (the
    env's ``track_*`` figures) and the vehicle state (``info["vehicle_state"]``,
    the simulator's exact state, with no navigation error, as the runner's);
    the oracle alone reads the ground-truth box.

    Parameters
    ----------
    env : gymnasium.Env
        An :class:`ActiveTrackingEnv` (wrapped or not).
    tracker : str, optional
        ``"oracle"`` (works with any env), or the env's own tracker (the env
        runs it on the full-resolution frame). Default: the env's tracker, or
        the oracle when it has none.

    Raises
    ------
    ValueError
        A tracker other than the oracle that the env does not run.
    """

    def __init__(self, env, tracker: str | None = None) -> None:
        base = env.unwrapped
        spec = tracker if tracker is not None else (base.tracker or "oracle")
        if spec != "oracle" and spec != base.tracker:
            raise ValueError(f"FlightStackPolicy(tracker={spec!r}) reads the env's tracker results: make the env with "
                             f"tracker={spec!r} (it runs {base.tracker!r})")
        self.env, self.tracker = base, spec
        self._oracle = spec == "oracle"
        self.stack: FlightStack | None = None

    def reset(self, obs, info) -> None:
        """Start an episode (call after ``env.reset``, with what it returned)."""
        env = self.env
        self.stack = stack_for(env, self.tracker)
        self._rows: deque[dict] = deque(maxlen=env.track_delay_frames + 1)
        self._dt = 1.0 / env.cfg.rates.camera_hz
        self._gains = env.cfg.flight.vehicle

    def act(self, obs, info) -> np.ndarray:
        """The action (6,) float32 for the frame ``obs`` and ``info`` describe."""
        if self.stack is None:
            raise RuntimeError("call reset(obs, info) before act()")
        self._rows.append(info)
        if len(self._rows) == self._rows.maxlen:  # the frame whose result is usable now
            row = self._rows[0]
            box, score, confidence = self._result(row)
            self.stack.observe(measurement_of(row, box, score, confidence, info["t"]))
        state = _state_of(info["vehicle_state"])
        self.stack.step(state, self._dt)
        return self._action(state, self.stack.telemetry(state.t))

    def _result(self, row: dict) -> tuple[np.ndarray, float, float]:
        """(box (4,), raw score, confidence 0-1) of the frame ``row`` describes: the oracle's, or the env's tracker's."""
        if self._oracle:  # the ground-truth box, found while it projects into the image
            box = row["truth"]["box"]
            if box is None or not np.all(np.isfinite(box)):
                return _NAN4, 0.0, 0.0
            return np.asarray(box, float), ORACLE_SCORE, 1.0
        if not row["tracked"]:
            return _NAN4, math.nan, math.nan
        box = np.array([row[c] for c in ("track_x", "track_y", "track_w", "track_h")], dtype=float)  # None -> NaN
        score = math.nan if row["score"] is None else float(row["score"])
        confidence = math.nan if row.get("confidence") is None else float(row["confidence"])
        return box, score, confidence

    def _action(self, state: VehicleState, tel) -> np.ndarray:
        g = self._gains
        if np.all(np.isfinite(tel.setpoint_pos)):
            v = np.asarray(g.pos_kp) * (tel.setpoint_pos - state.position) + tel.setpoint_vel
        else:
            v = np.zeros(3)
        speed = math.hypot(v[0], v[1])
        if speed > g.max_speed_mps:
            v[:2] *= g.max_speed_mps / speed
        v[2] = min(max(v[2], -g.max_descent_mps), g.max_climb_mps)
        yaw = heading_yaw(state.rotation)
        yaw_err = math.remainder(tel.setpoint_yaw - yaw, 2 * math.pi) if math.isfinite(tel.setpoint_yaw) else 0.0
        return self.env.action_scale.to_action(tel.gimbal_rates, world_to_heading(v, yaw), g.att_kp[2] * yaw_err)
