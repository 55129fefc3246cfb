"""A small pure-numpy quadrotor with a kinematic 2-axis gimbal camera, for testing the flight stack without GL."""

from __future__ import annotations

import math

import numpy as np

from controllers.flight_stack import Measurement, Platform, VehicleState

GRAVITY = 9.81
# camera at pan = tilt = 0: looks along body +x; columns are its x (right), y (up), z (backward) axes
_CAM0 = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def platform(width: int = 320, height: int = 240, hfov_deg: float = 65.0) -> Platform:
    """The simulator's default airframe (1.62 kg, 0.22 m arms, thrust-to-weight 2) and a small camera."""
    arm, mass = 0.22, 1.62
    angles = np.radians([45.0, 135.0, 225.0, 315.0])
    fx = width / 2 / math.tan(math.radians(hfov_deg) / 2)
    return Platform(mass_kg=mass, inertia_kgm2=np.array([0.016, 0.016, 0.028]),
                    rotor_xy=np.column_stack([arm * np.cos(angles), arm * np.sin(angles)]),
                    yaw_moment=np.array([-0.016, 0.016, -0.016, 0.016]), max_rotor_thrust_n=2.0 * mass * GRAVITY / 4,
                    fx=fx, fy=fx, cx=width / 2, cy=height / 2, width=width, height=height,
                    pan_range=(-math.radians(170), math.radians(170)), tilt_range=(-math.radians(20), math.radians(90)))


class Plant:
    """Rigid-body quadrotor (motor lag, linear drag) with a rate-controlled pan/tilt gimbal, integrated at ``hz``."""

    def __init__(self, pf: Platform, position=(0.0, 0.0, 12.0), tilt_deg: float = 40.0, hz: int = 600,
                 motor_tau_s: float = 0.03, drag: float = 0.25) -> None:
        self.pf, self.dt, self.tau, self.drag = pf, 1.0 / hz, motor_tau_s, drag
        self.pos = np.array(position, float)
        self.vel = np.zeros(3)
        self.R = np.eye(3)
        self.omega = np.zeros(3)
        self.pan, self.tilt = 0.0, math.radians(tilt_deg)
        self.thrust = np.full(4, pf.mass_kg * GRAVITY / 4)
        self.cmd = self.thrust.copy()
        self.gimbal_rates = np.zeros(2)
        xy = pf.rotor_xy
        self.alloc = np.vstack([np.ones(4), xy[:, 1], -xy[:, 0], pf.yaw_moment])
        self.t = 0.0
        self.min_z = self.pos[2]

    def cam_rot(self) -> np.ndarray:
        return self.R @ rot_z(self.pan) @ rot_y(self.tilt) @ _CAM0

    def state(self) -> VehicleState:
        return VehicleState(t=self.t, position=self.pos.copy(), velocity=self.vel.copy(), rotation=self.R.copy(),
                            body_rates=self.omega.copy(), gimbal=(self.pan, self.tilt), cam_pos=self.pos.copy(),
                            cam_rot=self.cam_rot())

    def apply(self, motor_thrusts: np.ndarray, gimbal_rates: np.ndarray) -> None:
        self.cmd = np.clip(motor_thrusts, 0.0, self.pf.max_rotor_thrust_n)
        self.gimbal_rates = np.clip(gimbal_rates, -math.radians(200), math.radians(200))

    def advance(self, seconds: float) -> None:
        pf, dt = self.pf, self.dt
        J = pf.inertia_kgm2
        for _ in range(int(round(seconds / dt))):
            self.thrust += (self.cmd - self.thrust) * (dt / self.tau)
            wrench = self.alloc @ self.thrust
            acc = self.R[:, 2] * wrench[0] / pf.mass_kg - np.array([0.0, 0.0, GRAVITY]) - self.drag * self.vel / pf.mass_kg
            self.vel += acc * dt
            self.pos += self.vel * dt
            domega = (wrench[1:] - np.cross(self.omega, J * self.omega)) / J
            self.omega += domega * dt
            self.R = self.R @ (np.eye(3) + _skew(self.omega * dt))
            u, _, vt = np.linalg.svd(self.R)  # keep it a rotation
            self.R = u @ vt
            self.pan = min(max(self.pan + self.gimbal_rates[0] * dt, pf.pan_range[0]), pf.pan_range[1])
            self.tilt = min(max(self.tilt + self.gimbal_rates[1] * dt, pf.tilt_range[0]), pf.tilt_range[1])
            self.t += dt
            self.min_z = min(self.min_z, self.pos[2])


def box_of(pf: Platform, cam_pos: np.ndarray, cam_rot: np.ndarray, point: np.ndarray, size_m: float) -> np.ndarray:
    """1-based x, y, w, h box of a target of extent ``size_m`` centred on ``point`` (NaN behind the camera)."""
    pc = cam_rot.T @ (np.asarray(point, float) - cam_pos)
    depth = -pc[2]
    if depth <= 0.1:
        return np.full(4, math.nan)
    u, v = pf.cx + pf.fx * pc[0] / depth, pf.cy - pf.fy * pc[1] / depth
    side = pf.fx * size_m / depth
    return np.array([u - side / 2 + 1, v - side / 2 + 1, side, side])


def measure(pf: Platform, plant: Plant, point: np.ndarray, size_m: float, confidence: float, latency_s: float = 0.0,
            box: np.ndarray | None = None) -> Measurement:
    """A measurement of ``point`` from the plant's camera now with ``confidence`` (0-1), available ``latency_s`` later."""
    st = plant.state()
    b = box_of(pf, st.cam_pos, st.cam_rot, point, size_m) if box is None else box
    return Measurement(frame_time=plant.t, available_time=plant.t + latency_s, box=b, score=confidence,
                       confidence=confidence, cam_pos=st.cam_pos, cam_rot=st.cam_rot)


def pixel_offset(pf: Platform, plant: Plant, point: np.ndarray) -> float:
    """Distance of ``point``'s projection from the image centre, px (inf behind the camera)."""
    b = box_of(pf, plant.pos, plant.cam_rot(), point, 1.0)
    if not np.all(np.isfinite(b)):
        return math.inf
    return math.hypot(b[0] - 1 + b[2] / 2 - pf.cx, b[1] - 1 + b[3] / 2 - pf.cy)
