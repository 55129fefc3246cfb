"""Loading and validating scene TOML files into :class:`SceneConfig` trees."""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import tomllib
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from .config import SceneConfig

SCENES_DIR = Path(__file__).resolve().parent
MAX_RESOLUTION_PX = 4096  # off-screen buffer limit the world is built with
# The ground-truth visibility pass renders this many pixels (sim.sensors.truth.GroundTruth's visibility_size)
# into the same off-screen buffer as the camera, so a smaller camera cannot be rendered.
TRUTH_RENDER_PX = (160, 120)  # width, height
MAX_SEED = 2**63 - 1  # sim.seeds.MAX_SEED: SeedSequence entropy must be a non-negative 63-bit integer here
MAX_DURATION_S = 3600.0  # one simulated hour: longer runs are a typo, and s(t) tables grow with the duration
MAX_SPEED_MPS = 100.0  # target speeds: a random walk's length and s(t) tables grow with speed * duration
MAX_COORD_M = 10_000.0  # waypoint coordinates: the spline is sampled every 5 cm
MIN_PATH_M = 0.1  # a waypoint path shorter than this has no direction to move along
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


def _convert(value: Any, tp, where: str):
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SceneError(f"{where}: expected a table, got {type(value).__name__}")
        return _build(tp, value, where)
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


def _build(cls, data: dict, where: str):
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise SceneError(f"{where}{'.' if where else ''}{unknown[0]}: unknown key (known: {', '.join(fields)})")
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], f"{where}{'.' if where else ''}{name}")
    missing = [n for n, f in fields.items() if n not in kwargs and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise SceneError(f"{where}{'.' if where else ''}{missing[0]}: required key missing")
    return cls(**kwargs)


# (key path, predicate, requirement) checked after typing.
_RANGES: tuple[tuple[str, Any, str], ...] = (
    ("seed", lambda v: 0 <= v <= MAX_SEED, "must be in [0, 2**63-1]"),
    ("duration_s", lambda v: 0 < v <= MAX_DURATION_S, f"must be in (0, {MAX_DURATION_S:g}] s"),
    ("latency_frames", lambda v: 0 <= v <= 30, "must be in [0, 30] frames"),
    ("rates.physics_hz", lambda v: 0 < v <= 20_000, "must be in (0, 20000] Hz"),
    ("rates.control_hz", lambda v: 0 < v <= 5_000, "must be in (0, 5000] Hz"),
    ("rates.camera_hz", lambda v: 0 < v <= 1_000, "must be in (0, 1000] Hz"),
    ("vehicle.mass_kg", lambda v: 0.1 <= v <= 20, "must be in [0.1, 20] kg"),
    ("vehicle.arm_m", lambda v: 0.05 <= v <= 1.0, "must be in [0.05, 1] m"),
    ("vehicle.inertia_kgm2", lambda v: all(x > 0 for x in v), "must be positive"),
    ("vehicle.thrust_to_weight", lambda v: 1.2 <= v <= 6, "must be in [1.2, 6]"),
    ("vehicle.motor_tau_s", lambda v: 0.005 <= v <= 0.2, "must be in [0.005, 0.2] s"),
    ("vehicle.drag_ns_per_m", lambda v: all(x >= 0 for x in v), "must be >= 0"),
    ("vehicle.start_pos_m", lambda v: v[2] > 0.5, "must start above 0.5 m"),
    ("gimbal.max_rate_dps", lambda v: v > 0, "must be positive"),
    ("gimbal.max_torque_nm", lambda v: v > 0, "must be positive"),
    ("gimbal.servo_gain_nms", lambda v: v > 0, "must be positive"),
    ("gimbal.damping_nms", lambda v: v >= 0, "must be >= 0"),
    ("gimbal.armature_kgm2", lambda v: v >= 0, "must be >= 0"),
    ("gimbal.pan_range_deg", lambda v: v[0] < v[1], "must be (low, high)"),
    ("gimbal.tilt_range_deg", lambda v: v[0] < v[1] and -90 <= v[0] and v[1] <= 90, "must be (low, high) in [-90, 90]"),
    ("camera.width", lambda v: TRUTH_RENDER_PX[0] <= v <= MAX_RESOLUTION_PX,
     f"must be in [{TRUTH_RENDER_PX[0]}, {MAX_RESOLUTION_PX}] px (the off-screen buffer also holds the "
     f"{TRUTH_RENDER_PX[0]}x{TRUTH_RENDER_PX[1]} ground-truth render)"),
    ("camera.height", lambda v: TRUTH_RENDER_PX[1] <= v <= MAX_RESOLUTION_PX,
     f"must be in [{TRUTH_RENDER_PX[1]}, {MAX_RESOLUTION_PX}] px (the off-screen buffer also holds the "
     f"{TRUTH_RENDER_PX[0]}x{TRUTH_RENDER_PX[1]} ground-truth render)"),
    ("camera.hfov_deg", lambda v: 10 <= v <= 150, "must be in [10, 150] deg"),
    ("target.trajectory.speed_profile", lambda v: len(v) >= 1 and all(0 <= s <= MAX_SPEED_MPS for _, s in v)
     and all(b[0] > a[0] for a, b in zip(v, v[1:])),
     f"needs >= 1 (time, speed) knot, increasing times, speeds in [0, {MAX_SPEED_MPS:g}] m/s"),
    ("target.trajectory.waypoints", lambda v: all(abs(c) <= MAX_COORD_M for w in v for c in w),
     f"coordinates must be within +-{MAX_COORD_M:g} m"),
    ("target.trajectory.cruise_speed_mps", lambda v: 0 < v <= MAX_SPEED_MPS, f"must be in (0, {MAX_SPEED_MPS:g}] m/s"),
    ("target.trajectory.turn_speed_mps", lambda v: 0 < v <= MAX_SPEED_MPS, f"must be in (0, {MAX_SPEED_MPS:g}] m/s"),
    ("target.trajectory.altitude_m", lambda v: v >= 0, "must be >= 0"),
    ("target.color", lambda v: all(0 <= c <= 1 for c in v), "must be RGB in [0, 1]"),
    ("environment.blocks", lambda v: 1 <= v <= 8, "must be in [1, 8]"),
    ("environment.block_size_m", lambda v: 15 <= v <= 200, "must be in [15, 200] m"),
    ("environment.road_width_m", lambda v: 3 <= v <= 20, "must be in [3, 20] m"),
    ("environment.buildings_per_block", lambda v: 0 <= v <= 6, "must be in [0, 6]"),
    ("environment.trees", lambda v: 0 <= v <= 200, "must be in [0, 200]"),
    ("environment.distractor_cars", lambda v: 0 <= v <= 40, "must be in [0, 40]"),
    ("environment.pedestrians", lambda v: 0 <= v <= 40, "must be in [0, 40]"),
    ("environment.shadow_map_px", lambda v: 256 <= v <= 8192, "must be in [256, 8192]"),
    ("environment.texture_px", lambda v: 256 <= v <= 4096, "must be in [256, 4096]"),
    ("environment.sun_elevation_deg", lambda v: 5 <= v <= 90, "must be in [5, 90] deg"),
    ("environment.light_change_amplitude", lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    ("environment.light_change_period_s", lambda v: v >= 0, "must be >= 0"),
    ("environment.ambient", lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    ("environment.sun_intensity", lambda v: 0 <= v <= 2, "must be in [0, 2]"),
    ("environment.sky_brightness", lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    ("environment.haze", lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    ("environment.visibility_m", lambda v: v == 0 or 50 <= v <= 100000, "must be 0 (off) or in [50, 100000] m"),
    ("environment.lookalike_cars", lambda v: 0 <= v <= 40, "must be in [0, 40]"),
    ("environment.texture_px", lambda v: v % 64 == 0, "must be a multiple of 64 (8 x 8 atlas cells)"),
    ("flight.chase.standoff_distance_m", lambda v: v >= 0, "must be >= 0"),
    ("flight.chase.standoff_height_m", lambda v: v > 1, "must be > 1 m"),
    ("flight.chase.orbit_radius_m", lambda v: v > 1, "must be > 1 m"),
    ("flight.chase.min_speed_for_heading_mps", lambda v: v >= 0, "must be >= 0"),
    ("flight.chase.heading_blend_per_s", lambda v: v > 0, "must be positive"),
    ("flight.chase.height_profile", lambda v: all(h > 1 for _, h in v) and all(b[0] > a[0] for a, b in zip(v, v[1:])),
     "needs increasing times and heights > 1 m"),
    ("flight.estimator.accel_noise", lambda v: v > 0, "must be positive"),
    ("flight.estimator.meas_std_m", lambda v: v > 0, "must be positive"),
    ("flight.estimator.meas_std_per_m", lambda v: v >= 0, "must be >= 0"),
    ("flight.estimator.steady_accel_noise", lambda v: v > 0, "must be positive"),
    ("flight.loss.min_confidence", lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    ("flight.loss.recover_confidence", lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    ("flight.loss.lost_after_s", lambda v: v > 0, "must be positive"),
    ("flight.loss.recover_after_s", lambda v: v >= 0, "must be >= 0"),
    ("flight.loss.recover_after_found_only_s", lambda v: v >= 0, "must be >= 0"),
    ("flight.loss.recover_size_ratio", lambda v: v >= 1, "must be >= 1"),
    ("flight.loss.recover_min_size_fraction", lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    ("flight.loss.recover_gate_chi2", lambda v: v > 0, "must be positive"),
    ("flight.loss.recover_moving_chi2", lambda v: v >= 0, "must be >= 0"),
    ("flight.loss.gate_chi2", lambda v: v > 0, "must be positive"),
    ("flight.loss.max_range_m", lambda v: v > 0, "must be positive"),
    ("flight.loss.size_ratio_max", lambda v: v >= 1, "must be >= 1"),
    ("flight.loss.size_ratio_min", lambda v: 0 < v <= 1, "must be in (0, 1]"),
    ("flight.loss.stopped_chi2", lambda v: v >= 0, "must be >= 0"),
    ("flight.loss.moving_chi2", lambda v: v >= 0, "must be >= 0"),
    ("flight.loss.recover_gate_m", lambda v: v > 0, "must be positive"),
    *((f"flight.prior.{kind}.{key}", lambda v: v > 0, "must be positive") for kind in ("car", "person", "drone")
      for key in ("size_m", "min_size_m", "max_speed_mps", "max_accel_mps2", "min_turn_radius_m",
                  "max_lateral_accel_mps2")),
    ("flight.search.climb_m", lambda v: 0 <= v <= 50, "must be in [0, 50] m"),
    ("flight.search.scan_amplitude_deg", lambda v: 0 <= v <= 180, "must be in [0, 180] deg"),
    ("flight.search.scan_period_s", lambda v: v > 0, "must be positive"),
    ("flight.safety.min_height_m", lambda v: v >= 1, "must be >= 1 m"),
    ("flight.safety.building_margin_m", lambda v: v >= 0, "must be >= 0"),
    ("flight.safety.lookahead_s", lambda v: v >= 0, "must be >= 0"),
    ("flight.safety.geofence_margin_m", lambda v: v >= 0, "must be >= 0"),
    ("flight.safety.max_speed_mps", lambda v: v > 0, "must be positive"),
    ("flight.safety.max_accel_mps2", lambda v: v > 0, "must be positive"),
    ("flight.vehicle.max_speed_mps", lambda v: v > 0, "must be positive"),
    ("flight.vehicle.max_tilt_deg", lambda v: 0 < v < 80, "must be in (0, 80) deg"),
    ("flight.vehicle.thrust_headroom", lambda v: 0.3 <= v <= 1, "must be in [0.3, 1]"),
    ("flight.gimbal.max_rate_dps", lambda v: v > 0, "must be positive"),
    ("disturbances.mount_stiffness_nm_per_rad", lambda v: v > 0, "must be positive"),
    ("disturbances.mount_damping_nms", lambda v: v >= 0, "must be >= 0"),
    ("disturbances.imbalance_gmm", lambda v: 0 <= v <= 1000, "must be in [0, 1000] g mm"),
    ("disturbances.harmonics", lambda v: len(v) >= 1 and all(a >= 0 for a in v), "needs >= 1 amplitude >= 0"),
    ("disturbances.hover_rotor_rpm", lambda v: 500 <= v <= 30000, "must be in [500, 30000] rpm"),
    ("disturbances.gust_std_mps", lambda v: v >= 0, "must be >= 0"),
    ("disturbances.gust_tau_s", lambda v: v > 0, "must be positive"),
    ("disturbances.blur_subframes", lambda v: 1 <= v <= 32, "must be in [1, 32]"),
    ("disturbances.exposure_ms", lambda v: 0 < v <= 100, "must be in (0, 100] ms"),
    ("disturbances.sensor_noise_std", lambda v: 0 <= v <= 100, "must be in [0, 100]"),
    ("disturbances.exposure_gain", lambda v: 0.05 <= v <= 10, "must be in [0.05, 10]"),
    ("disturbances.jpeg_quality", lambda v: 0 <= v <= 100, "must be in [0, 100] (0 = off)"),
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
    if cfg.flight.safety.min_height_m > cfg.flight.safety.max_height_m:
        raise SceneError(f"{source}: flight.safety.min_height_m: above flight.safety.max_height_m")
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


def _set_path(data: dict, path: str, value, source: str) -> None:
    parts = path.split(".")
    node = data
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise SceneError(f"{source}: {path}: {part} is not a table")
        node = child
    node[parts[-1]] = value


def scene_from_dict(data: dict, source: str, overrides: dict[str, Any] | None = None) -> SceneConfig:
    """Build and validate a scene from parsed TOML, applying dotted-path overrides first."""
    data = copy.deepcopy(data)
    for path, value in (overrides or {}).items():
        _set_path(data, path, value, source)
    try:
        cfg = _build(SceneConfig, data, "")
    except SceneError as exc:
        raise SceneError(f"{source}: {exc}") from None
    return validate(cfg, source)


def resolve_scene_path(name_or_path: str | Path) -> Path:
    """A scene name (``chase_car``) or a path to a ``.toml`` file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return SCENES_DIR / f"{name_or_path}.toml"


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
    data.setdefault("name", path.stem)
    return scene_from_dict(data, str(path), overrides)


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


def list_scene_names() -> list[str]:
    """Names of the scenes shipped in ``scenes/``."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.toml"))
