"""Active visual tracking as a Gymnasium environment on the same world and loop as ``uavtrack run``.

One step is one camera frame. The action (gimbal rates, a heading-frame
velocity and a yaw rate, each in [-1, 1]) is held over the frame interval
while the control steps fly it through the safety envelope and the vehicle
cascade (:class:`controllers.velocity_command.VelocityCommand`) and the
physics runs at its own rate; then the next frame is captured and its ground
truth measured. The world, the sensors, the truth and the per-frame figures
are the runner's own (:mod:`sim.world`, :mod:`sim.sensors`,
:func:`sim.loop.runner.frame_row`), and so is the frame interval that flies
and exposes them (:class:`sim.loop.frame_interval.FrameInterval`).
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import replace
from pathlib import Path

import cv2
import gymnasium
import numpy as np
from gymnasium import spaces

from controllers.flight_stack import Telemetry, VehicleState
from controllers.velocity_command import VelocityCommand, heading_yaw, world_to_heading
from scenes.loader import MAX_RESOLUTION_PX, load_scene

from ..loop.frame_interval import FlightTimes, FrameInterval, vehicle_state
from ..loop.frame_row import row_values
from ..loop.onboard import OnboardTimeline
from ..loop.oracle import Oracle
from ..loop.runner import frame_row, platform_of
from ..loop.seam import InlineTracker, open_seam
from ..loop.tracker_process import TrackerProcess, TrackerProcessConfig
from ..seeds import MAX_SEED
from ..sensors.camera import Intrinsics, check_gl, intrinsics_of
from ..sensors.capture import Capture
from ..sensors.truth import GroundTruth, initial_box
from ..world import SimulationDiverged, VehicleStruck, World
from ..world.airspace import airspace_of_town
from ..world.spec import offscreen_size
from ..world.strike import StrikeCheck
from .action import ActionScale
from .reward import RewardTerms, RewardWeights, reference_size_px, tracking_reward

# frames.csv columns that are wall times: left out of ``info`` (they differ from run to run), kept in ``env.timing``
WALL_TIME_COLUMNS = ("render_ms", "truth_ms", "track_ms", "control_ms")
_NAN2, _NAN3 = np.full(2, math.nan), np.full(3, math.nan)


def build_tracker(spec: str | None, cn_table="auto", frame_shape: tuple[int, ...] | None = None,
                  config: TrackerProcessConfig = TrackerProcessConfig(synchronous=True)
                  ) -> InlineTracker | TrackerProcess | Oracle | None:
    """The tracker seam for ``spec``: None, ``"oracle"`` (the ground truth, its own seam) or any tracker spec.

    A built-in runs in this process; a user's tracker (an entry point or a
    module spec) in a synchronous process of its own for frames of
    ``frame_shape`` (H, W, 3), so nothing of the environment (its truth
    included) is in its reach.
    """
    if spec is None:
        return None
    if spec == "oracle":
        return Oracle()
    from tracker.specs import classify, is_isolated

    if frame_shape is None and is_isolated(classify(spec)):
        raise ValueError(f"tracker {spec!r} runs in a process of its own, which needs the frame shape")
    seam = open_seam(spec, frame_shape, pipelined=False, config=config, cn_table=cn_table)
    try:
        seam.wait_ready()
    except BaseException:
        seam.close()
        raise
    return seam


def _checked_action(action) -> np.ndarray:
    """``action`` as float64 (6,) clipped to [-1, 1]; ValueError (one line) unless it is shape (6,), real and finite.

    A (2, 3) or (1, 6) array is refused rather than flattened, and a complex
    one rather than losing its imaginary part.
    """
    try:
        a = np.asarray(action)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (6,) or a.dtype.kind not in "iuf":
        got = "an unreadable value" if a is None else f"shape {a.shape}, dtype {a.dtype}"
        raise ValueError(f"action must be 6 finite numbers (shape (6,), real): got {got}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        values = np.array2string(a, separator=", ")
        raise ValueError(f"action must be 6 finite numbers (shape (6,), real): got {values}")
    return np.clip(a, -1.0, 1.0)


def _finite_or_none(values: dict) -> dict:
    """``values`` with NaN floats as None (Gymnasium compares infos with ``==``, and NaN != NaN)."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in values.items()}


class ActiveTrackingEnv(gymnasium.Env):
    """Keep a moving target in view from a UAV with a gimbal camera.

    Parameters
    ----------
    scene : str or Path
        A scene name (``chase_car``) or a TOML path, as ``uavtrack run`` takes it.
    overrides : dict, optional
        Dotted-path scene overrides, e.g. ``{"disturbances.imbalance_gmm": 400.0}``
        (:func:`scenes.loader.load_scene`).
    obs_size : (int, int)
        Width, height of the observed image, px; it is rendered at this size
        (same vertical field of view as the scene's camera) with the scene's
        degradations. At most the scene camera's width and height (the
        model's off-screen buffer).
    tracker : str, optional
        A tracker registry name or ``"oracle"``: it runs on the full-resolution
        frame and its result becomes the ``track`` observation, ``latency_frames``
        (rounded up) frames late, as the scene's latency delays it for the
        flight stack. With ``onboard.timing = "compute"`` (or ``"measured"``)
        the scene's onboard timing model decides instead
        (:mod:`sim.loop.onboard`): frames exposed while the tracker is busy
        are not tracked, and ``track`` is the newest result that has arrived
        by the frame's exposure; a ``compute`` scene without ``cost_ms`` is
        calibrated once, at the first reset (:attr:`onboard_cost_ms`). None:
        no tracker, no ``track`` entry.
    lost_after_s : float
        The episode terminates when the target's centre has been outside the image this long, s.
    max_steps : int, optional
        Truncate after this many steps (the scene's duration truncates in any case).
    reward_weights : RewardWeights
    max_yaw_rate_dps : float
        Heading rate at action +-1, deg/s.
    render_mode : {None, "rgb_array"}
        ``render()`` returns the last observed image.
    cn_table : ndarray, path, "auto" or None
        Color Names table for CPCF-family trackers.

    Notes
    -----
    Observation (``spaces.Dict``):

    - ``image``: uint8 (H, W, 3) RGB at ``obs_size``;
    - ``gimbal``: float32 (4,) pan, tilt (rad) and their joint rates (rad/s);
    - ``vehicle``: float32 (5,) velocity in the heading frame (forward, left,
      up; m/s), height above the ground (m) and yaw rate (rad/s);
    - ``track`` (with a tracker): float32 (5,) box x, y, w, h as fractions of
      the image width and height (0-based, clipped to the image) and the
      tracker's confidence, 0-1; zeros before the first result and when it
      gave no box.

    Action: float32 (6,) in [-1, 1], in the order of
    :data:`sim.envs.action.ACTION_NAMES` (scaled by :class:`ActionScale`);
    values outside are clipped; another shape, a complex or a non-finite
    value is refused (``ValueError``).

    ``reset(seed=s)`` builds the scene with seed ``s``, the world
    ``uavtrack run --seed s`` flies; without a seed the first episode uses
    the scene's own seed and later ones draw theirs from ``np_random``;
    ``options`` is not used.

    ``info`` holds the frame's ``frames.csv`` figures under the same names
    (None where the CSV has NaN; the wall-time columns are in
    :attr:`timing` instead), and ``truth`` (box, visible fraction,
    in-frame), ``envelope_override`` (the safety envelope changed the
    commanded set-point during the step), ``vehicle_state`` (the
    simulator's exact vehicle state at the exposure: ``t``, ``position``,
    ``velocity``, ``rotation``, ``body_rates``, ``gimbal``, ``cam_pos``,
    ``cam_rot``, as in :class:`controllers.flight_stack.VehicleState`; not an
    estimate: no navigation error is modelled, and ``uavtrack run``'s flight
    stack flies on the same state), ``reward_terms``, ``out_of_view_s``, ``crash`` (None or the reason),
    ``collision`` (None, or the name of the solid or mover the vehicle struck: the episode terminates with the
    crash penalty, as on a divergence) and ``seed``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scene: str | Path = "chase_car", overrides: dict | None = None, *,
                 obs_size: tuple[int, int] = (128, 96), tracker: str | None = None, lost_after_s: float = 2.0,
                 max_steps: int | None = None, reward_weights: RewardWeights = RewardWeights(),
                 max_yaw_rate_dps: float = 60.0, render_mode: str | None = None, cn_table="auto") -> None:
        self.base_cfg = load_scene(scene, overrides)
        if (len(obs_size) != 2 or any(isinstance(v, bool) or int(v) != v for v in obs_size)
                or not all(1 <= v <= MAX_RESOLUTION_PX for v in obs_size)):
            raise ValueError(f"obs_size must be (width, height) in [1, {MAX_RESOLUTION_PX}] px, got {obs_size!r}")
        width, height = (int(v) for v in obs_size)
        buffer_w, buffer_h = offscreen_size(self.base_cfg)
        if width > buffer_w or height > buffer_h:  # refused here, not at the first reset's GL check
            raise ValueError(f"obs_size {width}x{height} exceeds the scene's off-screen buffer {buffer_w}x{buffer_h} "
                             "(its camera.width x camera.height): ask for a smaller obs_size or a larger camera")
        if tracker is not None:
            from sim.loop.tracker_process import check_spec
            from tracker.specs import TrackerSpecError

            try:
                check_spec(tracker, allow_oracle=True)  # a user's module is imported in a process of its own only
            except TrackerSpecError as exc:
                raise ValueError(str(exc)) from None
        if not (math.isfinite(lost_after_s) and lost_after_s > 0):
            raise ValueError(f"lost_after_s must be positive, got {lost_after_s!r}")
        if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1):
            raise ValueError(f"max_steps must be a positive integer or None, got {max_steps!r}")
        if not (math.isfinite(max_yaw_rate_dps) and max_yaw_rate_dps > 0):
            raise ValueError(f"max_yaw_rate_dps must be positive, got {max_yaw_rate_dps!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.obs_size = (width, height)
        self.tracker = tracker
        self.cn_table = cn_table
        self.lost_after_s = float(lost_after_s)
        self.max_steps = None if max_steps is None else int(max_steps)
        self.reward_weights = reward_weights
        self.render_mode = render_mode
        r = self.base_cfg.rates
        self.metadata = {**self.metadata, "render_fps": r.camera_hz}
        self.action_scale = ActionScale.of(self.base_cfg, max_yaw_rate_dps)
        self.n_frames = int(round(self.base_cfg.duration_s * r.camera_hz))  # frames of an episode (steps: one fewer)
        # the frame whose result the scene's latency lets the flight stack use at each frame
        self.track_delay_frames = math.ceil(self.base_cfg.latency_control_steps / (r.control_hz // r.camera_hz))
        obs = {"image": spaces.Box(0, 255, (height, width, 3), np.uint8),
               "gimbal": spaces.Box(-np.inf, np.inf, (4,), np.float32),
               "vehicle": spaces.Box(-np.inf, np.inf, (5,), np.float32)}
        if tracker is not None:
            obs["track"] = spaces.Box(0.0, 1.0, (5,), np.float32)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self.cfg = self.base_cfg  # this episode's scene (its seed set at reset)
        self.world: World | None = None
        self.platform = None  # controllers.flight_stack.Platform of this episode's vehicle
        self.airspace = None  # controllers.safety.Airspace of this episode's town
        self.interval: FrameInterval | None = None  # this episode's frame interval: what each step flies and exposes
        self.timing: dict[str, float] = {}  # the last frame's wall times, ms (frames.csv's *_ms columns + physics_ms)
        self._parts: list = []  # what holds GL contexts or child state, closed at the next reset and at close()
        self._done = True
        self._gl_checked = False
        # the tracker's per-frame cost the compute timing runs on, ms (the scene's, or calibrated at the first reset)
        self.onboard_cost_ms: float | None = None
        self._onboard_calibrated = False

    # ------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) <= MAX_SEED:
                raise ValueError(f"seed must be an integer in [0, 2**63-1], got {seed!r}")
            super().reset(seed=int(seed))
            episode_seed = int(seed)
        elif self._np_random is None:  # first episode without a seed: the scene's own, as ``uavtrack run``
            super().reset(seed=self.base_cfg.seed)
            episode_seed = self.base_cfg.seed
        else:
            super().reset()
            episode_seed = int(self.np_random.integers(0, MAX_SEED))
        self._build(replace(self.base_cfg, seed=episode_seed))
        self._k, self._steps, self._out_frames = 0, 0, 0
        self._last_action = np.zeros(6)
        self._gimbal_rates = np.zeros(2)
        self._setpoint = _NAN3
        self.timing = {}
        obs, info = self._observe(override=False)
        info["reward_terms"] = None
        self._done = False
        return obs, info

    def _build(self, cfg) -> None:
        self._close_parts()
        self.cfg = cfg
        self.world = w = World(cfg)
        w.record_camera = False
        self.K = K = intrinsics_of(cfg)
        width, height = self.obs_size
        if not self._gl_checked:  # the off-screen buffer does not change with the seed: probe GL once
            check_gl(w.model, max(K.width, width), max(K.height, height))  # both renders must fit it
            self._gl_checked = True
        fy = (height / 2) / math.tan(math.radians(K.vfov_deg) / 2)  # MuJoCo keeps the vertical field of view
        self._obs_capture = Capture(w, cfg, Intrinsics(width, height, fy, fy, width / 2, height / 2))
        self._parts.append(self._obs_capture)
        self._frame_capture = None
        if self.tracker is not None and self.tracker != "oracle":  # the tracker sees the full-resolution frame
            self._frame_capture = Capture(w, cfg, K)
            self._parts.append(self._frame_capture)
        self._truth = GroundTruth(w.model, w.target_body, w.target_geoms, w.truth_camera_id, K,
                                  visibility=cfg.truth.visibility)
        self._parts.append(self._truth)
        captures = [self._obs_capture] + ([self._frame_capture] if self._frame_capture is not None else [])
        self.interval = FrameInterval(w, captures, self._truth, strike=StrikeCheck.of_world(w, ground=False))
        self._tracking = build_tracker(self.tracker, self.cn_table, (K.height, K.width, 3))
        if self._tracking is not None:
            self._parts.append(self._tracking)
        self.platform, self.airspace = platform_of(w, K), airspace_of_town(w.town)
        self._command = VelocityCommand(cfg.flight, self.platform, self.airspace)
        self._command.reset(vehicle_state(w, 0.0))
        r = cfg.rates
        self._lost_frames = math.ceil(self.lost_after_s * r.camera_hz - 1e-9)
        self._target_prior = cfg.flight.prior.of(cfg.target.kind)
        self._results: deque = deque(maxlen=self.track_delay_frames + 1)
        self._onboard = self._onboard_timeline(cfg)
        self._arrived: deque = deque()  # onboard timing: (available control step, result), oldest first
        self._held = None  # onboard timing: the newest result that has arrived
        self._image = np.empty((height, width, 3), np.uint8)

    def _onboard_timeline(self, cfg) -> OnboardTimeline:
        """This episode's onboard timing model (a compute scene without a cost is calibrated at the first reset)."""
        o = cfg.onboard
        if o.timing != "compute" or self.tracker is None:
            return OnboardTimeline(cfg)
        if self.onboard_cost_ms is None:
            if o.cost_ms > 0:
                self.onboard_cost_ms = o.cost_ms
            else:
                from ..loop.calibration import calibrate_cost_ms

                self.onboard_cost_ms = calibrate_cost_ms(cfg, self.tracker, cn_table=self.cn_table)
                self._onboard_calibrated = True
        return OnboardTimeline(cfg, cost_ms=self.onboard_cost_ms, calibrated=self._onboard_calibrated)

    def step(self, action):
        if self._done:
            raise RuntimeError("the episode is over (or never started): call reset() first")
        a = _checked_action(action)
        rates, velocity, yaw_rate = self.action_scale.to_command(a)
        self._steps += 1
        try:
            override = self._fly(rates, velocity, yaw_rate)
        except SimulationDiverged as exc:  # the world is no longer valid: the last frame stays the observation
            self._done = True
            info = {**copy.deepcopy(self._last_info), "crash": str(exc), "reward_terms": None,
                    "collision": exc.strike.what if isinstance(exc, VehicleStruck) else None}
            return self._last_obs(), -self.reward_weights.crash, True, False, info
        self._k += 1
        obs, info = self._observe(override)
        terms = self._reward(a)
        info["reward_terms"] = {f: getattr(terms, f) for f in RewardTerms.__dataclass_fields__}
        self._last_action = a
        terminated = self._out_frames >= self._lost_frames
        truncated = not terminated and (self._k >= self.n_frames - 1
                                        or (self.max_steps is not None and self._steps >= self.max_steps))
        self._done = terminated or truncated
        return obs, float(terms.total), terminated, truncated, info

    def _fly(self, rates: np.ndarray, velocity: np.ndarray, yaw_rate: float) -> bool:
        """The control steps and physics of one frame interval; True if the envelope overrode the command."""
        cmd = self._command
        override = False
        out = None

        def control(step: int, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
            nonlocal override, out
            out = cmd.step(state, velocity, yaw_rate, self.interval.dt_ctrl)
            override |= out.overridden
            return out.motor_thrusts, rates

        times = FlightTimes()
        self.interval.fly(self._k, control, times)
        self._gimbal_rates, self._setpoint = rates, out.setpoint_pos
        self.timing = {"control_ms": 1e3 * times.control_s, "physics_ms": 1e3 * times.physics_s}
        return override

    def _observe(self, override: bool) -> tuple[dict, dict]:
        """Capture frame ``k``, measure its truth, track it; the observation and the info."""
        k = self._k
        e = self.interval.expose(k)
        t, state, truth = e.t, e.state, e.truth
        small, frame = e.images[0], e.images[-1]  # the observation; the tracker's frame (the same without one)
        result, track_s = self._track(k, t, frame, truth)
        self._out_frames = 0 if truth.in_frame else self._out_frames + 1
        cv2.cvtColor(small, cv2.COLOR_BGR2RGB, dst=self._image)
        obs = {"image": self._image.copy(), "gimbal": self._gimbal_obs(state), "vehicle": self._vehicle_obs(state)}
        if self._tracking is not None:
            obs["track"] = self._track_obs()
        confidence = float(result.confidence) if result is not None else math.nan
        telemetry = Telemetry(mode="policy", lost=not truth.in_frame, target_est=_NAN3, target_vel_est=_NAN3,
                              setpoint_pos=np.array(self._setpoint, float), setpoint_vel=_NAN3,
                              gimbal_errors=_NAN2, gimbal_rates=np.array(self._gimbal_rates, float),
                              confidence=confidence, verdict="none")
        row = frame_row(k=k, t=t, truth=truth, state=state, telemetry=telemetry, result=result, confidence=confidence,
                        chase=self.cfg.chase, brightness=float(frame[::8, ::8].mean()), render_s=e.render_s,
                        truth_s=e.truth_s, track_s=track_s, control_s=self.timing.get("control_ms", 0.0) / 1e3,
                        result_age_s=self._onboard.result_age(k, t) if self._onboard.active else math.nan)
        values = row_values(row, onboard=self._onboard.active)
        self.timing = {**self.timing, **{c: values.pop(c) for c in WALL_TIME_COLUMNS}}
        box = np.asarray(truth.box, float)
        info = _finite_or_none(values)
        info.update(
            truth={"box": box.copy() if np.all(np.isfinite(box)) else None, "visible": info["visible"],
                   "in_frame": bool(truth.in_frame)},
            envelope_override=bool(override),
            vehicle_state={"t": t, "position": state.position, "velocity": state.velocity,
                           "rotation": state.rotation, "body_rates": state.body_rates,
                           "gimbal": np.asarray(state.gimbal, float), "cam_pos": state.cam_pos,
                           "cam_rot": state.cam_rot},
            out_of_view_s=self._out_frames / self.cfg.rates.camera_hz, crash=None, collision=None, seed=self.cfg.seed)
        self._truth_now = truth
        self._last_obs_value, self._last_info = obs, info
        return obs, info

    def _track(self, k: int, t: float, frame: np.ndarray, truth):
        """Frame ``k``'s tracker result (initialised on the truth at frame 0) and its compute time, s.

        (None, 0.0) without a tracker and on a frame the onboard computer was too busy to take. A tracker is
        started only on a target it can see (:func:`sim.sensors.truth.initial_box`, as ``uavtrack run``).
        """
        if self._tracking is None or not self._onboard.takes(t):
            return None, 0.0
        if isinstance(self._tracking, Oracle):  # the ground truth reaches the oracle alone
            self._tracking.submit(k, frame, truth.box if k == 0 else None, truth_box=truth.box)
        else:
            self._tracking.submit(k, frame, initial_box(truth, self.cfg.name) if k == 0 else None)
        result, seconds = self._tracking.collect()
        if self._onboard.active:
            self._arrived.append((self._onboard.arrival_step(k, t, seconds), result))
        else:
            self._results.append(result)
        return result, seconds

    def _track_obs(self) -> np.ndarray:
        """The newest result the latency lets through, as box fractions and confidence (zeros when none)."""
        out = np.zeros(5, np.float32)
        if self._onboard.active:
            now = self._k * self.interval.ctrl_per_frame
            while self._arrived and self._arrived[0][0] <= now:
                self._held = self._arrived.popleft()[1]
            res = self._held
            if res is None:
                return out
        elif len(self._results) <= self.track_delay_frames:
            return out
        else:
            res = self._results[0]
        box = np.asarray(res.box, float)
        if not np.all(np.isfinite(box)):
            return out
        width, height = self.K.width, self.K.height
        x0, x1 = np.clip([box[0] - 1, box[0] - 1 + box[2]], 0, width)
        y0, y1 = np.clip([box[1] - 1, box[1] - 1 + box[3]], 0, height)
        if x1 <= x0 or y1 <= y0:
            return out
        out[:4] = (x0 / width, y0 / height, (x1 - x0) / width, (y1 - y0) / height)
        out[4] = 0.0 if math.isnan(res.confidence) else res.confidence  # the tracker's own 0-1 confidence
        return out

    def _gimbal_obs(self, state: VehicleState) -> np.ndarray:
        pan_rate, tilt_rate = self.world.gimbal_rates()
        return np.array([state.gimbal[0], state.gimbal[1], pan_rate, tilt_rate], np.float32)

    def _vehicle_obs(self, state: VehicleState) -> np.ndarray:
        v = world_to_heading(state.velocity, heading_yaw(state.rotation))
        yaw_rate = float((state.rotation @ state.body_rates)[2])
        return np.array([v[0], v[1], v[2], state.position[2], yaw_rate], np.float32)

    def _reward(self, action: np.ndarray) -> RewardTerms:
        tr = self._truth_now
        ref = reference_size_px(self.cfg.chase, self._target_prior, self.K.fx, self._k / self.cfg.rates.camera_hz)
        return tracking_reward(tr.box, tr.visible_fraction, tr.in_frame, (self.K.width, self.K.height), ref, action,
                               self._last_action, self.reward_weights)

    def _last_obs(self) -> dict:
        return {k: v.copy() for k, v in self._last_obs_value.items()}

    # ------------------------------------------------------------ the rest
    def render(self):
        if self.render_mode == "rgb_array" and self.world is not None:
            return self._image.copy()
        return None

    def _close_parts(self) -> None:
        for part in reversed(self._parts):
            part.close()
        self._parts = []

    def close(self) -> None:
        self._close_parts()
        self.world = None
        self._done = True
