"""The simulated world: MuJoCo model and data, named read-outs and kinematic targets."""

from __future__ import annotations

import copy
import math
from collections import OrderedDict
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from scenes.config import SceneConfig

from ..seeds import stream

from . import models
from .layout import build_town
from .routes import random_walk_trajectory, scene_source, target_trajectory
from .solids import Obstacles
from .spec import GRAVITY, ROTOR_ANGLES_DEG, ROTOR_YAW_SIGN, SHADOW_BINS, VEHICLE_GROUP, Composition, build
from .strike import Strike, check_start_position
from .trajectory import PathTrajectory, TargetState


class SimulationDiverged(RuntimeError):
    """The physics became invalid (NaN state, crash, instability)."""


class VehicleStruck(SimulationDiverged):
    """The vehicle's extent entered a solid (:class:`sim.world.strike.StrikeCheck`): the flight ends as a crash.

    A divergence by type, so whatever ends a flight on one ends it on a
    strike; the runner names it ``VehicleStruck`` and records the strike.

    Parameters
    ----------
    strike : Strike
        What was struck, when and where.
    """

    def __init__(self, strike: Strike) -> None:
        p = strike.position
        super().__init__(f"struck {strike.what} at t={strike.t:.3f} s, vehicle at "
                         f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m")
        self.strike = strike


@dataclass(frozen=True)
class RotorGeometry:
    """Where the rotors are and how their thrust maps to body torques."""

    positions: np.ndarray  # (4, 2) x, y in the body frame, m
    yaw_moment: np.ndarray  # (4,) yaw torque per newton of thrust, m (signed)
    max_thrust: float  # per rotor, N
    hover_thrust: float  # per rotor for the whole vehicle's weight, N


@njit(cache=True)
def _airframe_wrench(qvel: np.ndarray, subtree_com: np.ndarray, xipos: np.ndarray, air: np.ndarray, extra: np.ndarray,
                     has_extra: bool, neg_drag: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Drag relative to the air (plus ``extra``) into ``out[0:3]``, N, and its moment into ``out[3:6]``, N m.

    ``xfrc_applied`` acts at the airframe's COM (``xipos``); the moment
    moves the force to the whole vehicle's COM (``subtree_com``, gimbal
    included). The operations are those of ``-drag * (v - air) (+ extra)``
    and ``numpy.cross(com - xipos, force)``, in their order.
    """
    f0 = neg_drag[0] * (qvel[0] - air[0])
    f1 = neg_drag[1] * (qvel[1] - air[1])
    f2 = neg_drag[2] * (qvel[2] - air[2])
    if has_extra:
        f0 = f0 + extra[0]
        f1 = f1 + extra[1]
        f2 = f2 + extra[2]
    l0 = subtree_com[0] - xipos[0]
    l1 = subtree_com[1] - xipos[1]
    l2 = subtree_com[2] - xipos[2]
    out[0], out[1], out[2] = f0, f1, f2
    out[3] = l1 * f2 - l2 * f1
    out[4] = l2 * f0 - l0 * f2
    out[5] = l0 * f1 - l1 * f0


@njit(cache=True)
def _all_finite(a: np.ndarray, b: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``numpy.isfinite(a).all() and numpy.isfinite(b).all()`` without the temporaries."""
    for x in a:
        if not np.isfinite(x):
            return False
    for x in b:
        if not np.isfinite(x):
            return False
    return True


class _StepBuffers:
    """Views into ``MjData`` and scratch arrays that :meth:`World.step` reuses every physics step.

    The views stay valid for the life of the ``MjData`` (``mj_resetData``
    keeps its buffers).
    """

    def __init__(self, world: "World", max_steps: int) -> None:
        d, b = world.data, world.uav_body
        self.qpos = d.qpos  # (nq,) world position first
        self.qvel = d.qvel  # (nv,) world linear velocity first
        # live views of the warnings on which MuJoCo resets MjData (state and clock) and steps on: .number counts them
        W = mujoco.mjtWarning
        self.resets = (("qpos", d.warning[W.mjWARN_BADQPOS]), ("qvel", d.warning[W.mjWARN_BADQVEL]),
                       ("qacc", d.warning[W.mjWARN_BADQACC]))
        self.subtree_com = d.subtree_com[b]  # (3,) whole vehicle's COM, m
        self.xipos = d.xipos[b]  # (3,) airframe COM, m
        self.xmat = d.xmat[b].reshape(3, 3)  # body-to-world rotation
        self.xfrc = d.xfrc_applied[b]  # (6,) world force N, torque N m
        self.act = d.act  # rotor thrusts at motor_act, N
        self.cam_xmat = d.cam_xmat[world.camera_id].reshape(3, 3)
        self.cam_xpos = d.cam_xpos[world.camera_id]  # (3,) m
        self.neg_drag = -np.asarray(world.cfg.vehicle.drag_ns_per_m, float)  # (3,) N s/m
        self.no_force = np.zeros(3)
        self.air = np.empty((max_steps, 3))  # wind per step, m/s
        self.still = np.zeros((max_steps, 3))
        self.body_wrench = np.empty((2, 3))  # vibration force N and torque N m, body frame
        self.body_force, self.body_torque = self.body_wrench  # row views
        self.rotated = np.empty(6)  # the same in the world frame
        self.world_force, self.world_torque = self.rotated[:3], self.rotated[3:]
        # load (or compile) the kernels now, inside World(cfg), which runs while a tracker child warms up,
        # rather than at the first step
        scratch = np.zeros(6)
        _airframe_wrench(scratch, scratch, scratch, scratch, scratch, False, scratch, scratch)
        _all_finite(scratch, scratch)
        world.vibration.warm_up()
        world.wind.warm_up()


@dataclass(frozen=True)
class _StaticBuild:
    """What a World builds from its config and seed alone: identical for every run of the same scene and seed."""

    town: object
    target_path: PathTrajectory
    spec: mujoco.MjSpec
    composition: Composition
    model: mujoco.MjModel  # as compiled; never stepped (each World steps its own copy)


_STATIC_BUILDS: OrderedDict[SceneConfig, _StaticBuild] = OrderedDict()
_static_cache_size = 0  # builds kept per process; 0: none (each World builds its own)


def cache_static_builds(size: int) -> int:
    """Keep the last ``size`` static builds in this process, so runs of the same scene and seed share them.

    A sweep worker flies every tracker in the same (parameter set, seed) one
    after another: the town, the target's path, the spec and the compiled
    model are the same for each, and building them is most of a World's
    construction. Each World then steps a copy of the compiled model (the
    animation writes into its model), and every stream it draws from during
    a run is created afresh, so a run from the cache is bit-identical to a
    run built from scratch. 0 (the default) turns the cache off and empties it.
    Returns the previous size, so a caller can put it back.
    """
    global _static_cache_size
    if size < 0:
        raise ValueError(f"cache size must be >= 0, got {size}")
    previous, _static_cache_size = _static_cache_size, size
    while len(_STATIC_BUILDS) > size:
        _STATIC_BUILDS.popitem(last=False)
    return previous


def _static_build(cfg: SceneConfig) -> tuple[_StaticBuild, bool]:
    """The static build of ``cfg`` and whether it came from the cache (then its model must be copied)."""
    hit = _STATIC_BUILDS.get(cfg) if _static_cache_size else None
    if hit is not None:
        _STATIC_BUILDS.move_to_end(cfg)
        return hit, True
    layout_rng, compose_rng, tex_rng, target_rng = (stream(cfg.seed, n) for n in ("layout", "compose", "textures",
                                                                                   "target_path"))
    look_rng = stream(cfg.seed, "target_look")
    target_style = int(look_rng.integers(0, len(models.CAR_STYLES)))
    town = build_town(cfg.environment, layout_rng, props_rng=stream(cfg.seed, "street_props"),
                      furniture=cfg.environment.street_furniture,
                      n_styles=len(models.CAR_STYLES),
                      lookalike=(tuple(cfg.target.color), target_style) if cfg.target.kind == "car" else None)
    target_path = target_trajectory(cfg, town, target_rng)  # before the model: it may unpark cars
    check_start_position(cfg, Obstacles.of_town(town), scene_source(cfg))
    spec, composition = build(cfg, town, compose_rng, tex_rng, target_style)
    try:
        model = spec.compile()
    except ValueError as exc:  # a combination the loader's ranges let through: one line, not a traceback
        from scenes.loader import SceneError

        raise SceneError(f"scene {cfg.name!r}: MuJoCo cannot build the model: {' '.join(str(exc).split())}") from None
    built = _StaticBuild(town=town, target_path=target_path, spec=spec, composition=composition, model=model)
    if _static_cache_size:
        _STATIC_BUILDS[cfg] = built
        while len(_STATIC_BUILDS) > _static_cache_size:
            _STATIC_BUILDS.popitem(last=False)
    return built, _static_cache_size > 0


def _distance_table(path: PathTrajectory, duration_s: float, dt: float = 0.2) -> np.ndarray:
    """(3, K) times s, distance travelled m and speed m/s along ``path``, for gait phases that depend on t alone."""
    ts = np.arange(0.0, duration_s + 2 * dt, dt)
    speed = np.array([path.state(float(t)).speed for t in ts])
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    return np.vstack([ts, dist, speed])


class World:
    """A built scene: model, data and the kinematics of everything that moves.

    Parameters
    ----------
    cfg : SceneConfig

    Notes
    -----
    All MuJoCo name lookups happen here, once. The seed drives the layout,
    textures, target and distractor paths through independent streams.
    """

    def __init__(self, cfg: SceneConfig) -> None:
        from scenes.loader import validate

        self.cfg = validate(cfg, f"scene {cfg.name!r}")  # also configs built in code: rates must divide
        static, shared = _static_build(self.cfg)  # see cache_static_builds
        self.town, self.target_path, self.spec = static.town, static.target_path, static.spec
        self.composition: Composition = static.composition
        self.model = copy.deepcopy(static.model) if shared else static.model
        self.data = mujoco.MjData(self.model)
        m = self.model
        name = lambda kind, n: mujoco.mj_name2id(m, kind, n)  # noqa: E731
        self.uav_body = name(mujoco.mjtObj.mjOBJ_BODY, "uav")
        self.camera_id = name(mujoco.mjtObj.mjOBJ_CAMERA, "gimbal_cam")
        self.truth_camera_id = name(mujoco.mjtObj.mjOBJ_CAMERA, "truth_cam")
        # what the camera leaves out of a frame it is not in (camera.cull): the static town's tiles, and the geoms
        # of every moving body but the vehicle's own; none with mapped shadows (what casts a shadow into the view
        # may stand outside it)
        cull = self.cfg.camera.cull and self.cfg.environment.shadows != "mapped"
        self.cull_geoms = (np.array([name(mujoco.mjtObj.mjOBJ_GEOM, g) for g in self.composition.static_geoms], int)
                           if cull else np.zeros(0, int))
        moving = (m.geom_bodyid != 0) & (m.geom_group != VEHICLE_GROUP)
        self.cull_moving = np.flatnonzero(moving) if cull else np.zeros(0, int)
        self.target_body = name(mujoco.mjtObj.mjOBJ_BODY, "target")
        self.target_mocap = int(m.body_mocapid[self.target_body])
        self.target_geoms = np.flatnonzero(m.geom_bodyid == self.target_body)
        pan, tilt = name(mujoco.mjtObj.mjOBJ_JOINT, "pan"), name(mujoco.mjtObj.mjOBJ_JOINT, "tilt")
        self._pan_q, self._tilt_q = int(m.jnt_qposadr[pan]), int(m.jnt_qposadr[tilt])
        self._pan_v, self._tilt_v = int(m.jnt_dofadr[pan]), int(m.jnt_dofadr[tilt])
        self.pan_range = tuple(m.jnt_range[pan])
        self.tilt_range = tuple(m.jnt_range[tilt])
        self.motor_ids = np.array([name(mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor{i}") for i in range(4)])
        self.servo_ids = np.array([name(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_servo") for j in ("pan", "tilt")])
        self.motor_act = np.array([m.actuator_actadr[i] for i in self.motor_ids])
        self.mass = float(m.body_subtreemass[self.uav_body])
        max_thrust = float(m.actuator_ctrlrange[self.motor_ids[0], 1])
        self.rotors = RotorGeometry(
            positions=np.array([[self.cfg.vehicle.arm_m * math.cos(math.radians(a)),
                                 self.cfg.vehicle.arm_m * math.sin(math.radians(a))] for a in ROTOR_ANGLES_DEG]),
            yaw_moment=np.array(ROTOR_YAW_SIGN) * cfg.vehicle.yaw_moment_per_thrust_m,
            max_thrust=max_thrust, hover_thrust=self.mass * GRAVITY / 4)
        self.servo_rate_limit = float(m.actuator_ctrlrange[self.servo_ids[0], 1])
        self.dt = float(m.opt.timestep)

        self.traffic = [(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n),
                         random_walk_trajectory(self.town, rng, float(rng.uniform(4, 8)), 3.0, cfg.duration_s,
                                                lane_offset=self.town.road_width / 4))
                        for n, rng in zip(self.composition.distractor_cars,
                                          (stream(cfg.seed, "traffic_car", i)
                                           for i in range(len(self.composition.distractor_cars))))]
        walker_rngs = [stream(cfg.seed, "pedestrian", i) for i in range(len(self.composition.distractor_people))]
        self.traffic += [(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n),
                          random_walk_trajectory(self.town, rng, float(rng.uniform(0.9, 1.6)), 0.8, cfg.duration_s,
                                                 lane_offset=self.town.road_width / 2 + 1.0))
                         for n, rng in zip(self.composition.distractor_people, walker_rngs)]
        # (mocap id, path) of everything that moves kinematically, target first
        self._mocap_paths = [(self.target_mocap, self.target_path),
                             *((int(m.body_mocapid[b]), path) for b, path in self.traffic)]
        self._init_animation()
        self._base_sun = m.light_diffuse[0].copy()
        from .disturbances import RotorVibration, Wind

        vib_rng, wind_rng = stream(cfg.seed, "vibration"), stream(cfg.seed, "wind")
        self.vibration = RotorVibration(cfg.disturbances, self.rotors.positions, -np.array(ROTOR_YAW_SIGN),
                                        self.rotors.hover_thrust, vib_rng)
        self.wind = Wind(cfg.disturbances, wind_rng)
        self.camera_rotations: list[np.ndarray] = []  # camera orientation after every physics step
        self.record_camera = False
        self._io = _StepBuffers(self, cfg.rates.physics_hz // cfg.rates.control_hz)
        self.reset()

    # -------------------------------------------------------------- state
    def reset(self) -> None:
        """Initial state: hovering at the start pose with motors spun up, gimbal at its start angles."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._pan_q] = math.radians(self.cfg.gimbal.start_pan_deg)
        d.qpos[self._tilt_q] = math.radians(self.cfg.gimbal.start_tilt_deg)
        d.act[self.motor_act] = self.rotors.hover_thrust
        d.ctrl[self.motor_ids] = self.rotors.hover_thrust
        self.update_kinematics(0.0)
        mujoco.mj_forward(m, d)

    # ---------------------------------------------------------- animation
    def _init_animation(self) -> None:
        """Look up the animated geoms once: limbs, propellers and the movers' shadow outlines."""
        m = self.model
        gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        paths = {"target": self.target_path, **{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b): p
                                                 for b, p in self.traffic}}
        # rest offsets: a geom's compiled pose is its joint position plus its mesh's recentring offset
        self._walkers = []  # per walking mover: (distance table, its limbs)
        self._props = []  # (geom, hub (3,), mesh offset, mesh quat, spin sign)
        for mv in self.composition.movers:
            if mv.limbs:
                # (geom pos view (3,), geom quat view (4,), joint (3,), mesh offset (3,), mesh quat (4,), part)
                limbs = []
                for geom, joint in mv.limbs:
                    g = gid(geom)
                    mesh = int(m.geom_dataid[g])
                    limbs.append((m.geom_pos[g], m.geom_quat[g], np.array(joint, float), m.mesh_pos[mesh].copy(),
                                  m.mesh_quat[mesh].copy(), geom[len(mv.body) + 1:]))
                self._walkers.append((_distance_table(paths[mv.body], self.cfg.duration_s), limbs))
            for k, (geom, hub) in enumerate(mv.props):
                g = gid(geom)
                mesh = int(m.geom_dataid[g])
                self._props.append((g, np.array(hub), m.mesh_pos[mesh].copy(), m.mesh_quat[mesh].copy(),
                                    1.0 if k % 2 == 0 else -1.0))
        self._rot, self._quat, self._offset = np.empty((3, 3)), np.empty(4), np.empty(3)  # scratch
        self._shadow_offset = np.zeros(2)
        self._shadows = []  # (shadow mocap id, mover mocap id, shadow geom, mesh ids per bin)
        if self.cfg.environment.shadows == "baked":
            from .layout import shadow_offset

            self._shadow_offset = shadow_offset(self.cfg.environment)
            for mv in self.composition.movers:
                meshes = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MESH, n)
                                   for n in self.composition.shadow_meshes[mv.shape]])
                self._shadows.append((int(m.body_mocapid[bid(f"{mv.body}_shadow")]), int(m.body_mocapid[bid(mv.body)]),
                                      gid(f"{mv.body}_shadow"), meshes))

    def _animate(self, t: float) -> None:
        """Walk cycles, spinning propellers and shadows for the movers' poses at ``t``."""
        m, d = self.model, self.data
        rot, q, off_now = self._rot, self._quat, self._offset
        rot9 = rot.reshape(9)
        qy = np.zeros(4)
        for table, limbs in self._walkers:  # one gait phase per walker, shared by its limbs
            phase = 2 * np.pi * np.interp(t, table[0], table[1]) / models.STRIDE_M
            speed = float(np.interp(t, table[0], table[2]))
            angles = models.walk_angles(phase, speed)
            for geom_pos, geom_quat, joint, off, mquat, part in limbs:
                angle = angles[part]
                # a forward swing (toes ahead) is a negative pitch about +y
                qy[0], qy[2] = math.cos(angle / 2), -math.sin(angle / 2)
                mujoco.mju_quat2Mat(rot9, qy)
                np.add(joint, np.matmul(rot, off, out=off_now), out=geom_pos)
                mujoco.mju_mulQuat(geom_quat, qy, mquat)
        for g, hub, off, mquat, sign in self._props:
            spin = sign * 2 * np.pi * 95.0 * t + 0.7 * g  # about 5700 rpm
            qz = np.array([math.cos(spin / 2), 0.0, 0.0, math.sin(spin / 2)])
            mujoco.mju_quat2Mat(rot9, qz)
            m.geom_pos[g] = hub + rot @ off
            mujoco.mju_mulQuat(q, qz, mquat)
            m.geom_quat[g] = q
        for shadow_mid, mover_mid, g, meshes in self._shadows:
            pos = d.mocap_pos[mover_mid]
            qm = d.mocap_quat[mover_mid]
            yaw = 2.0 * math.atan2(qm[3], qm[0])
            k = int(round(yaw / (2 * np.pi) * SHADOW_BINS)) % SHADOW_BINS
            mesh = meshes[k]
            m.geom_dataid[g] = mesh
            m.geom_pos[g] = m.mesh_pos[mesh]
            m.geom_quat[g] = m.mesh_quat[mesh]
            # the outline is cast from the mover's own height; an airborne mover's shadow falls further away
            d.mocap_pos[shadow_mid, :2] = pos[:2] + pos[2] * self._shadow_offset
            d.mocap_pos[shadow_mid, 2] = 0.03

    @property
    def time(self) -> float:
        return float(self.data.time)

    def set_motor_thrusts(self, thrusts: np.ndarray) -> None:
        """Commanded thrust per rotor, N (clipped to the actuator range by MuJoCo)."""
        self.data.ctrl[self.motor_ids] = thrusts

    def set_gimbal_rates(self, pan_rate: float, tilt_rate: float) -> None:
        """Commanded gimbal joint rates, rad/s (clipped to the servo limit)."""
        self.data.ctrl[self.servo_ids[0]] = pan_rate
        self.data.ctrl[self.servo_ids[1]] = tilt_rate

    def update_kinematics(self, t: float) -> None:
        """Move the target and distractors to time ``t`` and vary the light."""
        d = self.data
        mocap_pos, mocap_quat = d.mocap_pos, d.mocap_quat
        for mid, path in self._mocap_paths:
            st = path.state(t)
            mocap_pos[mid] = st.position
            quat = mocap_quat[mid]
            quat[0], quat[1], quat[2], quat[3] = math.cos(st.yaw / 2), 0.0, 0.0, math.sin(st.yaw / 2)  # yaw about z
        self._animate(t)
        env = self.cfg.environment
        if env.light_change_period_s > 0 and env.light_change_amplitude > 0:
            gain = 1.0 + env.light_change_amplitude * math.sin(2 * math.pi * t / env.light_change_period_s)
            self.model.light_diffuse[0] = self._base_sun * gain

    def sync_kinematics(self) -> None:
        """Recompute positions, cameras and lights from qpos and mocap (after mj_step they lag one step)."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def step(self, n: int, external_force: np.ndarray | None = None, on_step=None,
             camera_out: np.ndarray | None = None) -> None:
        """Advance ``n`` physics steps with drag relative to the wind, rotor vibration and an optional extra force.

        Parameters
        ----------
        n : int
            Physics steps.
        external_force : ndarray, shape (3,), optional
            Extra world-frame force on the vehicle, N, held over the ``n`` steps.
        on_step : callable, optional
            ``on_step(time)`` after each step (sub-exposure rendering).
        camera_out : ndarray, shape (>= n, 3, 3), optional
            Receives the camera-to-world rotation after each step (the jitter meter's samples).

        Raises
        ------
        SimulationDiverged
            On a NaN state, a crash into the ground or MuJoCo instability warnings.

        Notes
        -----
        The wrench is evaluated every step, as before, from preallocated
        views of ``MjData`` (no per-step arrays): a compiled kernel for the
        drag, its lever and the rotor imbalance, and numpy's ``matmul``
        (the same BLAS call as before) to rotate the body-frame vibration
        into the world. The state after each step is bit-identical to the
        array formulas this replaced.
        """
        m, d = self.model, self.data
        vib, io = self.vibration, self._io
        if self.wind.active:
            air = self.wind.fill(self.dt, io.air[:n] if n <= len(io.air) else np.empty((n, 3)))
        else:
            air = io.still[:n] if n <= len(io.still) else np.zeros((n, 3))
        extra = io.no_force if external_force is None else np.asarray(external_force, float)
        has_extra = external_force is not None
        shaking, mj_step, matmul = vib.active, mujoco.mj_step, np.matmul
        t_start = d.time
        qvel, com, ipos, neg_drag, xfrc, xmat = io.qvel, io.subtree_com, io.xipos, io.neg_drag, io.xfrc, io.xmat
        for i in range(n):
            _airframe_wrench(qvel, com, ipos, air[i], extra, has_extra, neg_drag, xfrc)
            if shaking:
                vib.wrench_into(io.act, self.motor_act, self.dt, io.body_wrench)
                matmul(xmat, io.body_force, out=io.world_force)  # the BLAS call the array formula made
                matmul(xmat, io.body_torque, out=io.world_torque)
                xfrc += io.rotated
            mj_step(m, d)
            if camera_out is not None:
                camera_out[i] = io.cam_xmat
            if self.record_camera:
                self.camera_rotations.append(io.cam_xmat.copy())
            if on_step is not None:
                on_step(d.time)
        if not _all_finite(io.qpos, io.qvel):
            raise SimulationDiverged(f"NaN state at t={d.time:.3f}")
        for what, warning in io.resets:
            if warning.number > 0:  # MuJoCo reset the state and its clock: the time is the steps' end on the run's
                raise SimulationDiverged(f"MuJoCo instability (bad {what}; MuJoCo reset the state) by "
                                         f"t={t_start + n * self.dt:.3f}")
        if io.qpos[2] < 0.15:
            raise SimulationDiverged(f"crash into the ground at t={d.time:.3f}")

    # ----------------------------------------------------------- read-outs
    def uav_position(self) -> np.ndarray:
        """(3,) world position, m."""
        return self.data.qpos[0:3].copy()

    def uav_rotation(self) -> np.ndarray:
        """(3, 3) body-to-world rotation."""
        return self.data.xmat[self.uav_body].reshape(3, 3).copy()

    def uav_quat(self) -> np.ndarray:
        """(4,) w, x, y, z."""
        return self.data.qpos[3:7].copy()

    def uav_velocity(self) -> np.ndarray:
        """(3,) world linear velocity, m/s."""
        return self.data.qvel[0:3].copy()

    def uav_body_rates(self) -> np.ndarray:
        """(3,) body-frame angular velocity, rad/s."""
        return self.data.qvel[3:6].copy()

    def gimbal_angles(self) -> tuple[float, float]:
        """(pan, tilt) joint angles, rad; positive tilt looks down."""
        return float(self.data.qpos[self._pan_q]), float(self.data.qpos[self._tilt_q])

    def gimbal_rates(self) -> tuple[float, float]:
        """(pan, tilt) joint rates, rad/s."""
        return float(self.data.qvel[self._pan_v]), float(self.data.qvel[self._tilt_v])

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera position (3,) and rotation (3, 3) whose columns are its x (right), y (up), z (backward) axes."""
        return self.data.cam_xpos[self.camera_id].copy(), self.data.cam_xmat[self.camera_id].reshape(3, 3).copy()

    def vehicle_readout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[float, float], np.ndarray,
                                       np.ndarray]:
        """The read-outs a control step's vehicle state takes, at once, from views of ``MjData`` kept from the start.

        Returns
        -------
        position, velocity, rotation, body_rates, gimbal_angles, camera position, camera rotation
            Copies, as :meth:`uav_position`, :meth:`uav_velocity`, :meth:`uav_rotation`,
            :meth:`uav_body_rates`, :meth:`gimbal_angles` and :meth:`camera_pose` give them.
        """
        io = self._io
        q, v = io.qpos, io.qvel
        gimbal = float(q[self._pan_q]), float(q[self._tilt_q])
        return q[0:3].copy(), v[0:3].copy(), io.xmat.copy(), v[3:6].copy(), gimbal, io.cam_xpos.copy(), io.cam_xmat.copy()

    def target_state(self, t: float | None = None) -> TargetState:
        """Target kinematics at ``t`` (default: now)."""
        return self.target_path.state(self.time if t is None else t)

    def gimbal_axis_params(self) -> dict[str, tuple[float, float, float]]:
        """Per joint: (effective inertia kg m^2, damping N m s/rad, servo gain N m s/rad), from the model.

        The inertia is the joint-space mass-matrix diagonal at the current
        pose, so it includes the links below the joint and the armature.
        """
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, full)
        out = {}
        for joint, dof, act in (("pan", self._pan_v, self.servo_ids[0]), ("tilt", self._tilt_v, self.servo_ids[1])):
            out[joint] = (float(full[dof, dof]), float(self.model.dof_damping[dof]),
                          float(self.model.actuator_gainprm[act, 0]))
        return out

    def motor_thrusts(self) -> np.ndarray:
        """(4,) current (lagged) rotor thrusts, N."""
        return self.data.act[self.motor_act].copy()
