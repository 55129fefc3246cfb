"""Scene configuration: frozen dataclasses that scene TOML files map onto 1:1."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from controllers.chase import ChaseParams
from controllers.flight_stack import FlightStackParams


@dataclass(frozen=True, kw_only=True)
class RatesConfig:
    """Simulation rates. Each must divide the next: physics -> control -> camera."""

    physics_hz: int = 600  # physics step rate, Hz; range (0, 20000]
    control_hz: int = 120  # vehicle/gimbal controller rate, Hz; range (0, 5000]
    camera_hz: int = 30  # camera frame rate, Hz; range (0, 1000]


@dataclass(frozen=True, kw_only=True)
class VehicleConfig:
    """X-configuration quadrotor."""

    mass_kg: float = 1.4  # airframe mass without the gimbal, kg; range [0.1, 20]
    arm_m: float = 0.22  # centre-to-rotor distance, m; range [0.05, 1]
    # airframe principal inertia, kg m^2; [1e-5, 10] each, none above the sum of the other two (a rigid body)
    inertia_kgm2: tuple[float, float, float] = (0.016, 0.016, 0.028)
    thrust_to_weight: float = 2.0  # total max thrust / total weight; range [1.2, 6]
    motor_tau_s: float = 0.03  # first-order motor lag time constant, s; range [0.005, 0.2]
    yaw_moment_per_thrust_m: float = 0.016  # rotor drag torque per newton of thrust, m; range [0.001, 0.1]
    drag_ns_per_m: tuple[float, float, float] = (0.25, 0.25, 0.35)  # linear drag, world x, y, z, N s/m; [0, 10] each
    # initial position, m (world): x, y inside the geofence (the town's ground less
    # flight.safety.geofence_margin_m), z in (0.5, flight.safety.max_height_m]
    start_pos_m: tuple[float, float, float] = (-14.0, 0.0, 12.0)
    start_yaw_deg: float = 0.0  # initial heading, deg; range [-360, 360]


@dataclass(frozen=True, kw_only=True)
class GimbalConfig:
    """Two-axis gimbal (pan, then tilt) on velocity servos."""

    pan_range_deg: tuple[float, float] = (-170.0, 170.0)  # pan joint limits, deg; range -360 <= low < high <= 360
    tilt_range_deg: tuple[float, float] = (-20.0, 90.0)  # tilt limits, deg (+ looks down); -90 <= low < high <= 90
    max_rate_dps: float = 200.0  # servo rate limit, deg/s; range (0, 2000]
    max_torque_nm: float = 0.3  # servo torque limit, N m; range (0, 10]
    servo_gain_nms: float = 0.02  # velocity servo gain kv, N m s/rad; range (0, 1]
    damping_nms: float = 0.002  # joint viscous damping, N m s/rad; range [0, 1]
    armature_kgm2: float = 2e-4  # reflected motor inertia per joint, kg m^2; range [0, 0.01]
    pan_link_mass_kg: float = 0.12  # pan link mass, kg; range [0.005, 2]
    tilt_link_mass_kg: float = 0.10  # tilt link + camera mass, kg; range [0.005, 2]
    start_pan_deg: float = 0.0  # initial pan, deg; inside pan_range_deg
    start_tilt_deg: float = 35.0  # initial tilt, deg; inside tilt_range_deg


@dataclass(frozen=True, kw_only=True)
class CameraConfig:
    """Pinhole camera on the tilt link."""

    width: int = 640  # image width, px; range [160, 4096] (the 160x120 truth render shares the buffer)
    height: int = 480  # image height, px; range [120, 4096]
    hfov_deg: float = 65.0  # horizontal field of view, deg; range [10, 150]
    # the static town is cut into tiles, and the camera draws only the tiles and movers in its view (all of them
    # with environment.shadows = "mapped"); false: the town as one merged mesh per material, everything drawn
    # (the drawing before tiles, pixel for pixel)
    cull: bool = True


@dataclass(frozen=True, kw_only=True)
class TrajectoryConfig:
    """How the target moves.

    ``waypoints``: a Catmull-Rom spline through ``waypoints`` (x, y[, z]),
    traversed with the piecewise-linear ``speed_profile`` of (time s,
    speed m/s) knots. ``random_walk``: a seeded walk on the road network at
    ``cruise_speed_mps``, slowing for turns.
    """

    kind: Literal["waypoints", "random_walk"] = "waypoints"
    waypoints: tuple[tuple[float, ...], ...] = ()  # spline knots, m (world); x, y inside the town, z optional in [0, 500]
    closed: bool = True  # loop the spline
    # (time s, speed m/s) knots: times increasing in [0, 3600], speeds in [0, 100]
    speed_profile: tuple[tuple[float, float], ...] = ((0.0, 6.0),)
    cruise_speed_mps: float = 6.0  # random-walk straight-line speed, m/s; range (0, 100]
    turn_speed_mps: float = 3.0  # random-walk speed through turns, m/s; range (0, 100]
    altitude_m: float = 0.0  # height of the target's origin above ground, m; range [0, 500]


@dataclass(frozen=True, kw_only=True)
class TargetConfig:
    """The tracked object."""

    kind: Literal["car", "person", "drone"] = "car"
    color: tuple[float, float, float] = (0.75, 0.1, 0.1)  # body colour, RGB 0-1; range [0, 1] each
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)


GROUND_MARGIN_M = 45.0  # finely tiled grass beyond the outer ring road, m (coarser fields continue to the horizon)


@dataclass(frozen=True, kw_only=True)
class EnvironmentConfig:
    """The town around the target."""

    blocks: int = 3  # city blocks per side of the road grid; range [1, 8]
    block_size_m: float = 40.0  # road centre-line spacing, m; range [15, 200]
    road_width_m: float = 7.0  # asphalt width, m; range [3, 20]
    buildings_per_block: int = 2  # buildings per block; range [0, 6]
    trees: int = 24  # trees placed along roads and in parks; range [0, 200]
    distractor_cars: int = 6  # other cars (parked or driving); range [0, 40]
    # of those, cars with the target car's body style and paint (half parked, half driving); range [0, 40]
    lookalike_cars: int = 2
    pedestrians: int = 6  # other pedestrians; range [0, 40]
    street_furniture: bool = True  # lamp posts, signs, benches, bins and bus stops along the sidewalks
    # "baked": soft semi-transparent shadow meshes cast along the sun (static ones merged, movers' follow them);
    # "mapped": MuJoCo's real-time shadow map (about +40 ms per 640x480 frame on llvmpipe); "off".
    shadows: Literal["baked", "mapped", "off"] = "baked"
    shadow_map_px: int = 1024  # shadow map side when shadows = "mapped", px; range [256, 8192]
    # texture atlas side (8 x 8 cells; a ground cell covers 4 m), px; [256, 4096], a multiple of 64
    texture_px: int = 2048
    sun_elevation_deg: float = 55.0  # sun elevation, deg; range [5, 90]
    sun_azimuth_deg: float = 30.0  # sun azimuth from +x, deg; range [-360, 360]
    light_change_period_s: float = 0.0  # period of a slow brightness oscillation, s (0 = off); 0 or [1, 3600]
    light_change_amplitude: float = 0.0  # relative brightness swing, 0-1; range [0, 1]
    ambient: float = 0.35  # ambient light level, 0-1; range [0, 1]
    sun_intensity: float = 1.0  # scale of the sun's diffuse light (night scenes: low); range [0, 2]
    sky_brightness: float = 1.0  # scale of the sky colours; range [0, 1]
    haze: float = 0.25  # share of the sky fading into the haze colour at the horizon (MuJoCo map.haze); [0, 1]
    # distance at which aerial haze (linear fog to the haze colour) is complete, m; 0 = off
    # (fog costs about 14 % more CPU per frame on llvmpipe)
    visibility_m: float = 0.0  # 0 or [50, 100000]

    @property
    def ground_half_extent_m(self) -> float:
        """Half side of the town's square ground, centred on the origin, m (the geofence is inside it)."""
        return self.blocks * self.block_size_m / 2 + GROUND_MARGIN_M


@dataclass(frozen=True, kw_only=True)
class DisturbanceConfig:
    """Physical and image disturbances (all off by default)."""

    mount_compliant: bool = False  # gimbal on a roll/pitch spring mount instead of rigidly on the airframe
    mount_stiffness_nm_per_rad: float = 6.0  # mount torsional stiffness, N m/rad; range (0, 10000]
    mount_damping_nms: float = 0.004  # mount torsional damping, N m s/rad; range [0, 10]
    imbalance_gmm: float = 0.0  # rotor imbalance (mass x eccentricity) per rotor, g mm; range [0, 1000]
    harmonics: tuple[float, ...] = (1.0, 0.35)  # relative amplitudes of 1x, 2x, ... the rotor frequency; 1-8 in [0, 10]
    hover_rotor_rpm: float = 5400.0  # rotor speed at hover thrust, rpm (speed ~ sqrt(thrust)); range [500, 30000]
    wind_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)  # mean wind, world frame, m/s; range [-30, 30] each
    gust_std_mps: float = 0.0  # Ornstein-Uhlenbeck gust standard deviation per axis, m/s; range [0, 15]
    gust_tau_s: float = 2.0  # gust correlation time, s; range [0.05, 600]
    motion_blur: Literal["off", "subframes", "kernel"] = "off"  # exposure averaging or its cheap approximation
    blur_subframes: int = 4  # renders averaged over the exposure ("subframes"); range [1, 32]
    exposure_ms: float = 8.0  # exposure time, ms; range (0, 100]
    sensor_noise_std: float = 0.0  # additive Gaussian noise, 0-255 units; range [0, 100]
    exposure_gain: float = 1.0  # brightness multiplier (exposure change); range [0.05, 10]
    jpeg_quality: int = 0  # JPEG-compress frames at this quality before tracking (0 = off); range [0, 100]


@dataclass(frozen=True, kw_only=True)
class TruthConfig:
    """How the ground truth is measured."""

    # "rays": cast rays from the camera to samples on the target's surface (cheap, any resolution);
    # "segmentation": render a 160x120 segmentation pass through a camera zoomed on the target.
    visibility: Literal["rays", "segmentation"] = "rays"


@dataclass(frozen=True, kw_only=True)
class OnboardConfig:
    """When the onboard computer runs the tracker and when its results reach the flight stack.

    ``fixed``: every frame is tracked and its result lands ``latency_frames``
    after exposure. ``compute``: the tracker takes the newest frame whenever it
    is free, is busy for ``cost_ms * speed_factor`` (frames exposed meanwhile
    are never tracked), and its result lands that long plus ``transport_ms``
    after exposure, on the next control step; all in sim time, so a run
    replays from its recorded ``cost_ms``. ``measured``: the same, from each
    frame's measured wall time instead (not reproducible).
    """

    timing: Literal["fixed", "compute", "measured"] = "fixed"  # what decides which frames are tracked, and when
    speed_factor: float = 1.0  # how many times slower the onboard computer is than this machine; range (0, 100]
    cost_ms: float = 0.0  # tracker cost per frame on this machine, ms; 0 = calibrate before the flight; [0, 60000]
    calibration_frames: int = 30  # frames timed by the calibration (their median is the cost); range [1, 1000]
    calibration_warmup: int = 5  # frames tracked before the timed ones (caches, JIT); range [0, 1000]
    transport_ms: float = 0.0  # link delay from the end of the compute to the flight stack, ms; range [0, 10000]


# The attributes UAV123 (Mueller et al., ECCV 2016, Table 1) tags its sequences with; a scene names those it exercises.
UAV123_ATTRIBUTES = ("scale variation", "aspect ratio change", "low resolution", "fast motion", "full occlusion",
                     "partial occlusion", "out of view", "background clutter", "illumination variation",
                     "viewpoint change", "camera motion", "similar object")


@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """A whole scenario."""

    name: str
    description: str = ""
    # UAV123 attributes the scene exercises (metadata: the simulation ignores it); each one of UAV123_ATTRIBUTES
    attributes: tuple[str, ...] = ()
    # median relative target size sqrt(w h) / sqrt(W H) of the truth box the scene is built for, (low, high) %
    # (metadata, checked by tests and reported by benchmarks/realism.py); () = not declared, else 0 < low < high <= 100
    relative_size_pct: tuple[float, ...] = ()
    seed: int = 0  # seeds every random draw of the scene; range 0 to 2**63-1
    duration_s: float = 60.0  # simulated time, s; range (0, 3600], at least one frame
    # tracker result delay before the flight stack sees it, in camera frame intervals (1 = 33.3 ms at 30 Hz);
    # it must land on a control step: latency_frames * control_hz / camera_hz is a whole number
    latency_frames: float = 1.0  # range [0, 30]
    rates: RatesConfig = field(default_factory=RatesConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    gimbal: GimbalConfig = field(default_factory=GimbalConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    truth: TruthConfig = field(default_factory=TruthConfig)
    flight: FlightStackParams = field(default_factory=FlightStackParams)  # the onboard autonomy's tuning
    onboard: OnboardConfig = field(default_factory=OnboardConfig)  # the tracker's computing time (timing model)

    @property
    def chase(self) -> ChaseParams:
        """The mission geometry (``[flight.chase]``), for readers outside the flight stack."""
        return self.flight.chase

    @property
    def latency_s(self) -> float:
        """Tracker result delay, s."""
        return self.latency_frames / self.rates.camera_hz

    @property
    def latency_control_steps(self) -> int:
        """Tracker result delay in control steps (exact: the loader checks it is whole)."""
        return int(round(self.latency_frames * self.rates.control_hz / self.rates.camera_hz))
