"""Loading and validating scene TOML files into :class:`SceneConfig` trees."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import re
import tomllib
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from .config import UAV123_ATTRIBUTES, SceneConfig

SCENES_DIR = Path(__file__).resolve().parent
# Sub-folders of scenes/ whose files are shipped scenes too: scenes/<group>/<stem>.toml is named "<group>_<stem>"
# (and loads as "<group>/<stem>" as well).
SCENE_GROUPS = ("uav123",)
MAX_RESOLUTION_PX = 4096  # off-screen buffer limit the world is built with
# The ground-truth visibility pass renders this many pixels (sim.sensors.truth.GroundTruth's visibility_size)
# into the same off-screen buffer as the camera, so a smaller camera cannot be rendered.
TRUTH_RENDER_PX = (160, 120)  # width, height
MAX_SEED = 2**63 - 1  # sim.seeds.MAX_SEED: SeedSequence entropy must be a non-negative 63-bit integer here
MAX_DURATION_S = 3600.0  # one simulated hour: longer runs are a typo, and s(t) tables grow with the duration
MAX_SPEED_MPS = 100.0  # target speeds: a random walk's length and s(t) tables grow with speed * duration
MAX_COORD_M = 10_000.0  # waypoint coordinates: the spline is sampled every 5 cm
MIN_PATH_M = 0.1  # a waypoint path shorter than this has no direction to move along
MAX_ALTITUDE_M = 500.0  # heights above the ground (target, chase, ceiling): the legal ceiling for small UAVs is 120 m
MAX_WIND_MPS = 30.0  # mean wind per axis (a storm; small UAVs stop flying near 15 m/s)
MAX_NESTING = 12  # tables and arrays a scene file may nest (the format needs 5: target.trajectory.waypoints[i][j])
# Names end up in folder names and in the MJCF model attribute: no path separators, quotes or markup.
_UNSAFE_NAME = re.compile(r'[/\\"<>&\x00-\x1f\x7f]')


class SceneError(ValueError):
    """A scene file is unusable; the message names the file and the key path."""


def _type_name(tp) -> str:
    if get_origin(tp) is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if get_origin(tp) is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type_name(args[0])}"
        return f"list of {len(args)} numbers"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp, where: str, base=None):
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SceneError(f"{where}: expected a table, got {type(value).__name__}")
        return _build(tp, value, where, base)
    if origin is Literal:
        if value not in get_args(tp):
            raise SceneError(f"{where}: {value!r} is not one of {_type_name(tp)}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise SceneError(f"{where}: expected {_type_name(tp)}, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise SceneError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SceneError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(f"{where}: expected a string, got {value!r}")
        return value
    raise SceneError(f"{where}: unsupported field type {tp}")


def _build(cls, data: dict, where: str, base=None):
    """``cls`` from a table; keys the table leaves out keep ``base``'s values (else the field defaults).

    ``base`` matters where a field's default is an instance with its own values, such as
    ``flight.prior.car``: a table that sets only ``size_m`` keeps the car's other values.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise SceneError(f"{where}{'.' if where else ''}{unknown[0]}: unknown key (known: {', '.join(fields)})")
    kwargs = {}
    for name, value in data.items():
        f = fields[name]
        sub_base = getattr(base, name) if base is not None else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        kwargs[name] = _convert(value, hints[name], f"{where}{'.' if where else ''}{name}",
                                sub_base if dataclasses.is_dataclass(hints[name]) else None)
    if base is not None:
        kwargs = {**{n: getattr(base, n) for n in fields if n not in kwargs}, **kwargs}
    missing = [n for n, f in fields.items() if n not in kwargs and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise SceneError(f"{where}{'.' if where else ''}{missing[0]}: required key missing")
    return cls(**kwargs)


def _in(lo: float, hi: float, unit: str = "", *, lo_open: bool = False, hi_open: bool = False):
    """(predicate, requirement) for a number in [lo, hi] (``lo_open``/``hi_open``: that end excluded)."""
    def ok(v) -> bool:
        return (lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)
    return ok, f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{' ' + unit if unit else ''}"


def _each(lo: float, hi: float, unit: str = "", **open_ends):
    """(predicate, requirement) for a vector whose every value is in [lo, hi]."""
    one, requirement = _in(lo, hi, unit, **open_ends)
    return (lambda v: all(one(x) for x in v)), f"each {requirement}"


def _knots(max_t: float, lo: float, hi: float, unit: str, what: str, *, allow_empty: bool = False):
    """(predicate, requirement) for (time s, value) knots: increasing times in [0, max_t], values in [lo, hi]."""
    def ok(v) -> bool:
        return ((allow_empty or len(v) >= 1) and all(0 <= t <= max_t and lo <= x <= hi for t, x in v)
                and all(b[0] > a[0] for a, b in zip(v, v[1:])))
    return ok, (f"needs {'' if allow_empty else '>= 1 '}(time, {what}) knots with increasing times in "
                f"[0, {max_t:g}] s and {what}s in [{lo:g}, {hi:g}] {unit}")


_POSITIVE = dict(lo_open=True)
# Every number a scene can set, with the range a real vehicle, gimbal, camera, town or tracker could have; a test
# (tests/scenes/test_loader.py) keeps this table complete. Relations between fields (the start inside the geofence,
# a ramp's floor below its top, ...) are checked in :func:`validate`. (key path, predicate, requirement).
_RANGES: tuple[tuple[str, Any, str], ...] = (
    ("seed", lambda v: 0 <= v <= MAX_SEED, "must be in [0, 2**63-1]"),
    ("attributes", lambda v: all(a in UAV123_ATTRIBUTES for a in v) and len(set(v)) == len(v),
     f"must name each attribute once, from: {', '.join(UAV123_ATTRIBUTES)}"),
    ("relative_size_pct", lambda v: v == () or (len(v) == 2 and 0 < v[0] < v[1] <= 100),
     "must be [] (not declared) or [low, high] % with 0 < low < high <= 100"),
    ("duration_s", *_in(0, MAX_DURATION_S, "s", lo_open=True)),
    ("latency_frames", *_in(0, 30, "frames")),
    ("rates.physics_hz", *_in(0, 20_000, "Hz", lo_open=True)),
    ("rates.control_hz", *_in(0, 5_000, "Hz", lo_open=True)),
    ("rates.camera_hz", *_in(0, 1_000, "Hz", lo_open=True)),
    # vehicle: from a 100 g micro quadrotor to a 20 kg heavy lifter
    ("vehicle.mass_kg", *_in(0.1, 20, "kg")),
    ("vehicle.arm_m", *_in(0.05, 1.0, "m")),
    ("vehicle.inertia_kgm2", *_each(1e-5, 10, "kg m^2")),
    ("vehicle.thrust_to_weight", *_in(1.2, 6)),
    ("vehicle.motor_tau_s", *_in(0.005, 0.2, "s")),
    ("vehicle.yaw_moment_per_thrust_m", *_in(0.001, 0.1, "m")),
    ("vehicle.drag_ns_per_m", *_each(0, 10, "N s/m")),
    ("vehicle.start_pos_m", *_each(-MAX_COORD_M, MAX_COORD_M, "m")),
    ("vehicle.start_yaw_deg", *_in(-360, 360, "deg")),
    ("gimbal.pan_range_deg", lambda v: -360 <= v[0] < v[1] <= 360, "must be (low, high) in [-360, 360] deg"),
    ("gimbal.tilt_range_deg", lambda v: -90 <= v[0] < v[1] <= 90, "must be (low, high) in [-90, 90] deg"),
    ("gimbal.max_rate_dps", *_in(0, 2000, "deg/s", **_POSITIVE)),
    ("gimbal.max_torque_nm", *_in(0, 10, "N m", **_POSITIVE)),
    ("gimbal.servo_gain_nms", *_in(0, 1, "N m s/rad", **_POSITIVE)),
    ("gimbal.damping_nms", *_in(0, 1, "N m s/rad")),
    ("gimbal.armature_kgm2", *_in(0, 0.01, "kg m^2")),
    ("gimbal.pan_link_mass_kg", *_in(0.005, 2, "kg")),
    ("gimbal.tilt_link_mass_kg", *_in(0.005, 2, "kg")),
    ("gimbal.start_pan_deg", *_in(-360, 360, "deg")),
    ("gimbal.start_tilt_deg", *_in(-90, 90, "deg")),
    ("camera.width", lambda v: TRUTH_RENDER_PX[0] <= v <= MAX_RESOLUTION_PX,
     f"must be in [{TRUTH_RENDER_PX[0]}, {MAX_RESOLUTION_PX}] px (the off-screen buffer also holds the "
     f"{TRUTH_RENDER_PX[0]}x{TRUTH_RENDER_PX[1]} ground-truth render)"),
    ("camera.height", lambda v: TRUTH_RENDER_PX[1] <= v <= MAX_RESOLUTION_PX,
     f"must be in [{TRUTH_RENDER_PX[1]}, {MAX_RESOLUTION_PX}] px (the off-screen buffer also holds the "
     f"{TRUTH_RENDER_PX[0]}x{TRUTH_RENDER_PX[1]} ground-truth render)"),
    ("camera.hfov_deg", *_in(10, 150, "deg")),
    ("target.color", lambda v: all(0 <= c <= 1 for c in v), "must be RGB in [0, 1]"),
    ("target.trajectory.speed_profile", *_knots(MAX_DURATION_S, 0, MAX_SPEED_MPS, "m/s", "speed")),
    ("target.trajectory.waypoints", lambda v: all(abs(c) <= MAX_COORD_M for w in v for c in w),
     f"coordinates must be within +-{MAX_COORD_M:g} m"),
    ("target.trajectory.cruise_speed_mps", *_in(0, MAX_SPEED_MPS, "m/s", **_POSITIVE)),
    ("target.trajectory.turn_speed_mps", *_in(0, MAX_SPEED_MPS, "m/s", **_POSITIVE)),
    ("target.trajectory.altitude_m", *_in(0, MAX_ALTITUDE_M, "m")),
    ("environment.blocks", *_in(1, 8)),
    ("environment.block_size_m", *_in(15, 200, "m")),
    ("environment.road_width_m", *_in(3, 20, "m")),
    ("environment.buildings_per_block", *_in(0, 6)),
    ("environment.trees", *_in(0, 200)),
    ("environment.distractor_cars", *_in(0, 40)),
    ("environment.lookalike_cars", *_in(0, 40)),
    ("environment.pedestrians", *_in(0, 40)),
    ("environment.shadow_map_px", *_in(256, 8192, "px")),
    ("environment.texture_px", *_in(256, 4096, "px")),
    ("environment.texture_px", lambda v: v % 64 == 0, "must be a multiple of 64 (8 x 8 atlas cells)"),
    ("environment.sun_elevation_deg", *_in(5, 90, "deg")),
    ("environment.sun_azimuth_deg", *_in(-360, 360, "deg")),
    ("environment.light_change_period_s", lambda v: v == 0 or 1 <= v <= MAX_DURATION_S,
     f"must be 0 (off) or in [1, {MAX_DURATION_S:g}] s"),
    ("environment.light_change_amplitude", *_in(0, 1)),
    ("environment.ambient", *_in(0, 1)),
    ("environment.sun_intensity", *_in(0, 2)),
    ("environment.sky_brightness", *_in(0, 1)),
    ("environment.haze", *_in(0, 1)),
    ("environment.visibility_m", lambda v: v == 0 or 50 <= v <= 100000, "must be 0 (off) or in [50, 100000] m"),
    ("disturbances.mount_stiffness_nm_per_rad", *_in(0, 10_000, "N m/rad", **_POSITIVE)),
    ("disturbances.mount_damping_nms", *_in(0, 10, "N m s/rad")),
    ("disturbances.imbalance_gmm", *_in(0, 1000, "g mm")),
    ("disturbances.harmonics", lambda v: 1 <= len(v) <= 8 and all(0 <= a <= 10 for a in v),
     "needs 1-8 relative amplitudes, each in [0, 10]"),
    ("disturbances.hover_rotor_rpm", *_in(500, 30000, "rpm")),
    ("disturbances.wind_mps", *_each(-MAX_WIND_MPS, MAX_WIND_MPS, "m/s")),
    ("disturbances.gust_std_mps", *_in(0, 15, "m/s")),
    ("disturbances.gust_tau_s", *_in(0.05, 600, "s")),
    ("disturbances.blur_subframes", *_in(1, 32)),
    ("disturbances.exposure_ms", *_in(0, 100, "ms", **_POSITIVE)),
    ("disturbances.sensor_noise_std", *_in(0, 100)),
    ("disturbances.exposure_gain", *_in(0.05, 10)),
    ("disturbances.jpeg_quality", lambda v: 0 <= v <= 100, "must be in [0, 100] (0 = off)"),
    ("onboard.speed_factor", *_in(0, 100, "times slower than this machine", **_POSITIVE)),
    ("onboard.cost_ms", *_in(0, 60_000, "ms (0 = calibrate before the flight)")),
    ("onboard.calibration_frames", *_in(1, 1000, "frames")),
    ("onboard.calibration_warmup", *_in(0, 1000, "frames")),
    ("onboard.transport_ms", *_in(0, 10_000, "ms")),
    # the onboard autonomy: gains a real cascade could run with, limits a real airframe could reach
    ("flight.vehicle.pos_kp", *_each(0, 20, "1/s", **_POSITIVE)),
    ("flight.vehicle.vel_kp", *_each(0, 50, "1/s", **_POSITIVE)),
    ("flight.vehicle.vel_ki", *_each(0, 50, "1/s^2")),
    ("flight.vehicle.max_speed_mps", *_in(0, 50, "m/s", **_POSITIVE)),
    ("flight.vehicle.max_climb_mps", *_in(0, 20, "m/s", **_POSITIVE)),
    ("flight.vehicle.max_descent_mps", *_in(0, 20, "m/s", **_POSITIVE)),
    ("flight.vehicle.max_accel_mps2", *_in(0, 50, "m/s^2", **_POSITIVE)),
    ("flight.vehicle.thrust_headroom", *_in(0.3, 1)),
    ("flight.vehicle.max_tilt_deg", *_in(0, 80, "deg", lo_open=True, hi_open=True)),
    ("flight.vehicle.att_kp", *_each(0, 50, "1/s", **_POSITIVE)),
    ("flight.vehicle.rate_kp", *_each(0, 200, "1/s", **_POSITIVE)),
    ("flight.vehicle.rate_ki", *_each(0, 200, "1/s^2")),
    ("flight.vehicle.rate_kd", *_each(0, 10)),
    ("flight.vehicle.max_rate_dps", *_each(0, 2000, "deg/s", **_POSITIVE)),
    ("flight.gimbal.kp", *_in(0, 100, "1/s", **_POSITIVE)),
    ("flight.gimbal.ki", *_in(0, 100, "1/s^2")),
    ("flight.gimbal.kd", *_in(0, 10)),
    ("flight.gimbal.derivative_tau_s", *_in(0, 1, "s", **_POSITIVE)),
    ("flight.gimbal.max_rate_dps", *_in(0, 2000, "deg/s", **_POSITIVE)),
    ("flight.gimbal.integral_limit_dps", *_in(0, 2000, "deg/s")),
    ("flight.chase.standoff_distance_m", *_in(0, 200, "m")),
    ("flight.chase.standoff_height_m", *_in(1, MAX_ALTITUDE_M, "m", **_POSITIVE)),
    ("flight.chase.orbit_radius_m", *_in(1, 200, "m", **_POSITIVE)),
    ("flight.chase.orbit_rate_dps", *_in(-180, 180, "deg/s")),
    ("flight.chase.min_speed_for_heading_mps", *_in(0, 10, "m/s")),
    ("flight.chase.heading_blend_per_s", *_in(0, 100, "1/s", **_POSITIVE)),
    ("flight.chase.height_profile", *_knots(MAX_DURATION_S, 1.000001, MAX_ALTITUDE_M, "m", "height",
                                            allow_empty=True)),
    ("flight.estimator.accel_noise", *_in(0, 1000, "(m/s^2)^2 s", **_POSITIVE)),
    ("flight.estimator.meas_std_m", *_in(0, 100, "m", **_POSITIVE)),
    ("flight.estimator.meas_std_per_m", *_in(0, 1, "m per m")),
    ("flight.estimator.steady_accel_noise", *_in(0, 1000, "(m/s^2)^2 s", **_POSITIVE)),
    ("flight.loss.min_confidence", *_in(0, 1)),
    ("flight.loss.lost_after_s", *_in(0, 60, "s", **_POSITIVE)),
    ("flight.loss.clear_after_good", *_in(1, 1000)),
    ("flight.loss.gate_chi2", *_in(0, 1000, **_POSITIVE)),
    ("flight.loss.accel_window_s", *_in(0, 10, "s", **_POSITIVE)),
    ("flight.loss.accel_slack_mps", *_in(0, 10, "m/s")),
    ("flight.loss.max_range_m", *_in(0, 2000, "m", **_POSITIVE)),
    ("flight.loss.size_ratio_max", *_in(1, 100)),
    ("flight.loss.size_ratio_min", *_in(0, 1, lo_open=True)),
    ("flight.loss.min_extent_of_first", *_in(0, 1)),
    ("flight.loss.stopped_chi2", *_in(0, 1000)),
    ("flight.loss.moving_chi2", *_in(0, 1000)),
    ("flight.loss.recover_confidence", *_in(0, 1)),
    ("flight.loss.recover_after_s", *_in(0, 60, "s")),
    ("flight.loss.recover_after_found_only_s", *_in(0, 60, "s")),
    ("flight.loss.recover_size_ratio", *_in(1, 100)),
    ("flight.loss.recover_min_size_fraction", *_in(0, 1)),
    ("flight.loss.recover_gate_chi2", *_in(0, 1000, **_POSITIVE)),
    ("flight.loss.recover_moving_chi2", *_in(0, 1000)),
    ("flight.loss.candidate_gap_s", *_in(0, 10, "s", **_POSITIVE)),
    ("flight.loss.recover_gate_m", *_in(0, 500, "m", **_POSITIVE)),
    ("flight.search.climb_m", *_in(0, 50, "m")),
    ("flight.search.scan_amplitude_deg", *_in(0, 180, "deg")),
    ("flight.search.scan_period_s", *_in(0, 120, "s", **_POSITIVE)),
    ("flight.search.scan_tilt_offset_deg", *_in(-90, 90, "deg")),
    ("flight.safety.min_height_m", *_in(1, 100, "m")),
    ("flight.safety.building_margin_m", *_in(0, 50, "m")),
    ("flight.safety.lookahead_s", *_in(0, 10, "s")),
    ("flight.safety.climb_first_tolerance_m", *_in(0, 50, "m")),
    ("flight.safety.geofence_margin_m", *_in(0, 100, "m")),
    ("flight.safety.max_height_m", *_in(1, MAX_ALTITUDE_M, "m")),
    ("flight.safety.max_speed_mps", *_in(0, 50, "m/s", **_POSITIVE)),
    ("flight.safety.max_accel_mps2", *_in(0, 50, "m/s^2", **_POSITIVE)),
    ("flight.safety.target_margin_m", *_in(0, 100, "m")),
    ("flight.safety.obstacle_clearance_m", *_in(0, 20, "m")),
    *((f"flight.prior.{kind}.{key}", *rng) for kind in ("car", "person", "drone") for key, rng in (
        ("size_m", _in(0, 50, "m", **_POSITIVE)),
        ("min_size_m", _in(0, 50, "m", **_POSITIVE)),
        ("centre_height_m", _in(0, 10, "m")),
        ("max_speed_mps", _in(0, MAX_SPEED_MPS, "m/s", **_POSITIVE)),
        ("max_accel_mps2", _in(0, 100, "m/s^2", **_POSITIVE)),
        ("min_turn_radius_m", _in(0, 1000, "m", **_POSITIVE)),
        ("max_lateral_accel_mps2", _in(0, 100, "m/s^2", **_POSITIVE)))),
)


def get_path(obj, path: str):
    """Value at a dotted key path of a config tree."""
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _path_length_m(points: tuple[tuple[float, ...], ...], closed: bool) -> float:
    """Length of the polyline through ``points`` (x, y[, z]; a missing z counts as 0), m."""
    pts = [tuple(w) + (0.0,) * (3 - len(w)) for w in points]
    if closed:
        pts = pts + pts[:1]
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))


def validate(cfg: SceneConfig, source: str) -> SceneConfig:
    """Check value ranges and rate divisibility; raises :class:`SceneError`."""
    if not cfg.name or _UNSAFE_NAME.search(cfg.name) or cfg.name.startswith(".") or len(cfg.name) > 100:
        raise SceneError(f"{source}: name: {cfg.name!r} is not usable in a folder name (1-100 characters, "
                         "not starting with '.', no path separators, quotes, <, >, & or control characters)")
    for path, ok, requirement in _RANGES:
        value = get_path(cfg, path)
        if not ok(value):
            raise SceneError(f"{source}: {path}: {value!r} {requirement}")
    r = cfg.rates
    if r.physics_hz % r.control_hz:
        raise SceneError(f"{source}: rates.control_hz: {r.control_hz} Hz does not divide physics_hz {r.physics_hz} Hz "
                         "(the physics step must divide the control step)")
    if r.control_hz % r.camera_hz:
        raise SceneError(f"{source}: rates.camera_hz: {r.camera_hz} Hz does not divide control_hz {r.control_hz} Hz "
                         "(the control step must divide the frame interval)")
    steps = cfg.latency_frames * r.control_hz / r.camera_hz
    if abs(steps - round(steps)) > 1e-9:
        raise SceneError(f"{source}: latency_frames: {cfg.latency_frames} frames is {steps:g} control steps; "
                         f"it must be a whole number of control steps (multiples of {r.camera_hz / r.control_hz:g} frames)")
    if cfg.duration_s * r.camera_hz < 1:
        raise SceneError(f"{source}: duration_s: {cfg.duration_s:g} s is shorter than one frame "
                         f"({1 / r.camera_hz:.4g} s at camera_hz {r.camera_hz})")
    _check_relations(cfg, source)
    dist = cfg.disturbances
    if dist.motion_blur == "subframes" and dist.exposure_ms / 1000.0 > 1.0 / r.camera_hz:
        raise SceneError(f"{source}: disturbances.exposure_ms: {dist.exposure_ms} ms exceeds the frame interval")
    traj = cfg.target.trajectory
    if traj.kind == "waypoints":
        if len(traj.waypoints) < 2:
            raise SceneError(f"{source}: target.trajectory.waypoints: need at least 2 points")
        if any(len(w) not in (2, 3) for w in traj.waypoints):
            raise SceneError(f"{source}: target.trajectory.waypoints: each point is [x, y] or [x, y, z]")
        length = _path_length_m(traj.waypoints, traj.closed)
        if length < MIN_PATH_M:
            raise SceneError(f"{source}: target.trajectory.waypoints: the path through them is {length:.3g} m long "
                             f"(the points coincide); it needs at least {MIN_PATH_M:g} m")
    if cfg.target.kind == "drone" and traj.altitude_m < 1.0 and not any(len(w) == 3 for w in traj.waypoints):
        raise SceneError(f"{source}: target.trajectory.altitude_m: a drone target needs altitude_m >= 1 or 3-D waypoints")
    return cfg


def _check_relations(cfg: SceneConfig, source: str) -> None:
    """Checks between fields: each field alone is in range, but together they must describe something real."""
    def refuse(path: str, message: str):
        raise SceneError(f"{source}: {path}: {message}")

    inertia = cfg.vehicle.inertia_kgm2
    for i, axis in enumerate("xyz"):
        if inertia[i] > inertia[i - 1] + inertia[i - 2] + 1e-12:
            refuse("vehicle.inertia_kgm2", f"{inertia!r}: the {axis} moment exceeds the sum of the other two, which "
                   "no rigid body has (principal moments obey the triangle inequality)")
    safety = cfg.flight.safety
    if safety.min_height_m > safety.max_height_m:
        refuse("flight.safety.min_height_m", "above flight.safety.max_height_m")
    half = cfg.environment.ground_half_extent_m
    fence = half - safety.geofence_margin_m
    if fence <= 0:
        refuse("flight.safety.geofence_margin_m", f"{safety.geofence_margin_m:g} m leaves no room inside the town's "
               f"ground (half side {half:g} m)")
    x, y, z = cfg.vehicle.start_pos_m
    if max(abs(x), abs(y)) > fence:
        refuse("vehicle.start_pos_m", f"{cfg.vehicle.start_pos_m!r} is outside the geofence: x and y must be within "
               f"+-{fence:g} m (the town's ground is +-{half:g} m, less flight.safety.geofence_margin_m "
               f"{safety.geofence_margin_m:g} m)")
    if not 0.5 < z <= safety.max_height_m:
        refuse("vehicle.start_pos_m", f"{cfg.vehicle.start_pos_m!r}: the start height must be in (0.5, "
               f"{safety.max_height_m:g}] m (above the ground, at most flight.safety.max_height_m)")
    gimbal = cfg.gimbal
    for name, start, (lo, hi) in (("start_pan_deg", gimbal.start_pan_deg, gimbal.pan_range_deg),
                                  ("start_tilt_deg", gimbal.start_tilt_deg, gimbal.tilt_range_deg)):
        if not lo <= start <= hi:
            limits = name.replace("start_", "").replace("_deg", "_range_deg")
            refuse(f"gimbal.{name}", f"{start:g} deg is outside gimbal.{limits} [{lo:g}, {hi:g}] deg")
    for kind in ("car", "person", "drone"):
        prior = cfg.flight.prior.of(kind)
        if prior.min_size_m > prior.size_m:
            refuse(f"flight.prior.{kind}.min_size_m", f"{prior.min_size_m:g} m exceeds size_m {prior.size_m:g} m")
    traj = cfg.target.trajectory
    outside = [w for w in traj.waypoints if max(abs(w[0]), abs(w[1])) > half]
    if outside:
        refuse("target.trajectory.waypoints", f"{list(outside[0])!r} is outside the town's ground (x and y within "
               f"+-{half:g} m for environment.blocks {cfg.environment.blocks} of {cfg.environment.block_size_m:g} m)")
    too_high = [w for w in traj.waypoints if len(w) == 3 and not 0 <= w[2] <= MAX_ALTITUDE_M]
    if too_high:
        refuse("target.trajectory.waypoints", f"{list(too_high[0])!r}: heights must be in [0, {MAX_ALTITUDE_M:g}] m")


def _nesting_depth(data) -> tuple[int, str]:
    """How deep tables and arrays nest in parsed TOML, and the key path to the deepest point (iterative)."""
    deepest, where = 0, ""
    stack = [(data, 0, "")]
    while stack:
        node, depth, path = stack.pop()
        if depth > deepest:
            deepest, where = depth, path
        if depth > MAX_NESTING:
            break
        if isinstance(node, dict):
            stack.extend((v, depth + 1, f"{path}.{k}" if path else str(k)) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, depth + 1, f"{path}[{i}]") for i, v in enumerate(node))
    return deepest, where


def _set_path(data: dict, path: str, value, source: str) -> None:
    """Set ``path`` in parsed TOML ``data``; a table value merges into the table there (see :func:`_merge`)."""
    parts = path.split(".")
    node = data
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise SceneError(f"{source}: {path}: {part} is not a table")
        node = child
    last = parts[-1]
    if isinstance(value, dict) and isinstance(node.get(last), dict):
        _merge(node[last], value)
    else:
        node[last] = copy.deepcopy(value)  # later overrides merge into it: never into the caller's value


def _merge(table: dict, value: dict) -> None:
    """Merge ``value`` into ``table`` in place: its keys win, tables in both merge recursively."""
    for key, sub in value.items():
        if isinstance(sub, dict) and isinstance(table.get(key), dict):
            _merge(table[key], sub)
        else:
            table[key] = copy.deepcopy(sub)


def scene_from_dict(data: dict, source: str, overrides: dict[str, Any] | None = None) -> SceneConfig:
    """Build and validate a scene from parsed TOML, applying dotted-path overrides first, in order.

    A table-valued override merges into the table at its path (the keys it
    names win; the others keep the file's values): ``{"disturbances":
    {"gust_std_mps": 1.0}}`` changes the gusts alone.
    """
    depth, where = _nesting_depth(data)
    if depth > MAX_NESTING:
        shown = where if len(where) <= 60 else where[:60] + "..."
        raise SceneError(f"{source}: {shown}: tables and arrays nest more than {MAX_NESTING} levels deep "
                         "(the scene format needs 5)")
    data = copy.deepcopy(data)
    for path, value in (overrides or {}).items():
        _set_path(data, path, value, source)
    try:
        cfg = _build(SceneConfig, data, "")
    except SceneError as exc:
        raise SceneError(f"{source}: {exc}") from None
    return validate(cfg, source)


def resolve_scene_path(name_or_path: str | Path) -> Path:
    """A scene name (``chase_car``; ``uav123_truck_far`` or ``uav123/truck_far`` for a grouped one) or a path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    top = SCENES_DIR / f"{name_or_path}.toml"
    name = str(name_or_path)
    if not top.is_file():
        for group in SCENE_GROUPS:
            grouped = SCENES_DIR / group / f"{name[len(group) + 1:]}.toml"
            if name.startswith(group + "_") and grouped.is_file():
                return grouped
    return top


def _default_name(path: Path) -> str:
    """The name a scene file gets when it sets none: its stem, prefixed by its group for a grouped shipped one."""
    parent = path.resolve().parent
    for group in SCENE_GROUPS:
        if parent == SCENES_DIR / group:
            return f"{group}_{path.stem}"
    return path.stem


def load_scene(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> SceneConfig:
    """Load a scene by name or path.

    Raises
    ------
    SceneError
        Unknown scene, unreadable TOML, unknown key, wrong type or value out
        of range; the message names the file and the key path.
    """
    path = resolve_scene_path(name_or_path)
    if not path.is_file():
        known = ", ".join(list_scene_names())
        raise SceneError(f"{path}: scene not found (known scenes: {known})")
    data = _parse_toml(path)
    data.setdefault("name", _default_name(path))
    return scene_from_dict(data, str(path), overrides)


def scene_file(name_or_path: str | Path) -> dict[str, str]:
    """Where a run's scene came from: ``{"path": absolute path, "sha256": hex digest of the file's bytes}``.

    The scene's ``name`` says which scene it started from (a file written by
    ``uavtrack scenes show NAME --set ...`` keeps NAME), the digest which
    text flew: two runs of one name with different digests flew different
    scenes.

    Raises
    ------
    SceneError
        The file cannot be read (it was read a moment ago to load the scene).
    """
    path = resolve_scene_path(name_or_path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return {"path": str(path.resolve()), "sha256": hashlib.sha256(raw).hexdigest()}


def read_toml_text(path: Path) -> str:
    """The text of a TOML file, which must be UTF-8 (a leading byte-order mark is accepted).

    Raises
    ------
    SceneError
        Unreadable file, or bytes that are not UTF-8 text (naming UTF-16 when it sees its byte-order mark).
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise SceneError(f"{path}: file is UTF-16 text; TOML files must be UTF-8 (re-save it as UTF-8)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not a UTF-8 text file (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
                         "TOML files must be UTF-8") from None
    if "\x00" in text:
        hint = " (UTF-16 without a byte-order mark?)" if text.count("\x00") * 3 > len(text) else ""
        raise SceneError(f"{path}: not a text file: it contains NUL bytes{hint}; TOML files must be UTF-8")
    return text


def _parse_toml(path: Path) -> dict:
    try:
        return tomllib.loads(read_toml_text(path))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: invalid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise SceneError(f"{path}: invalid TOML: arrays or inline tables nest too deep to parse "
                         f"(the scene format needs 5 levels)") from None


def list_scene_names(group: str | None = None) -> list[str]:
    """Names of the scenes shipped in ``scenes/`` and its groups (``group``: that group's alone, e.g. ``uav123``)."""
    if group is not None:
        if group not in SCENE_GROUPS:
            raise SceneError(f"{group}: no such scene group (known: {', '.join(SCENE_GROUPS)})")
        return sorted(f"{group}_{p.stem}" for p in (SCENES_DIR / group).glob("*.toml"))
    return sorted([p.stem for p in SCENES_DIR.glob("*.toml")]
                  + [f"{g}_{p.stem}" for g in SCENE_GROUPS for p in (SCENES_DIR / g).glob("*.toml")])
