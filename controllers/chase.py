"""Chase: target position from the tracker's box, a constant-velocity Kalman filter, and standoff/orbit set-points."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np


def ground_intersection(cam_pos: np.ndarray, ray_world: np.ndarray, plane_z: float) -> np.ndarray | None:
    """Where a ray meets the horizontal plane z = ``plane_z`` (None if it points up or is parallel)."""
    if ray_world[2] >= -1e-6:
        return None
    t = (plane_z - cam_pos[2]) / ray_world[2]
    return cam_pos + t * ray_world if t > 0 else None


def range_from_size(box_w_px: float, box_h_px: float, focal_px: float, target_size_m: float) -> float:
    """Distance to a target of known extent from its box size (pinhole), m."""
    size_px = max(box_w_px, box_h_px)
    return focal_px * target_size_m / max(size_px, 1e-6)


class ConstantVelocityKF:
    """Kalman filter on [x, y, z, vx, vy, vz] with white-acceleration process noise.

    Parameters
    ----------
    accel_noise : float
        Process noise spectral density of the acceleration, (m/s^2)^2 s.
    meas_noise_m : float
        Position measurement standard deviation, m.
    """

    def __init__(self, accel_noise: float = 4.0, meas_noise_m: float = 0.8) -> None:
        self.q = accel_noise
        self.r = meas_noise_m**2
        self.x: np.ndarray | None = None
        self.P = np.eye(6)

    def reset(self) -> None:
        self.x = None
        self.P = np.eye(6)

    @property
    def initialised(self) -> bool:
        return self.x is not None

    def predict(self, dt: float) -> None:
        if self.x is None:
            return
        F = np.eye(6)
        F[0:3, 3:6] = dt * np.eye(3)
        q = self.q
        Q = np.zeros((6, 6))
        Q[0:3, 0:3] = q * dt**3 / 3 * np.eye(3)
        Q[0:3, 3:6] = Q[3:6, 0:3] = q * dt**2 / 2 * np.eye(3)
        Q[3:6, 3:6] = q * dt * np.eye(3)
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q

    def update(self, z: np.ndarray, r_scale: float = 1.0) -> None:
        """Fuse a position measurement (3,), m."""
        if self.x is None:
            self.x = np.concatenate([z, np.zeros(3)])
            self.P = np.diag([self.r] * 3 + [4.0] * 3)
            return
        H = np.hstack([np.eye(3), np.zeros((3, 3))])
        S = H @ self.P @ H.T + self.r * r_scale * np.eye(3)
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (z - H @ self.x)
        self.P = (np.eye(6) - K @ H) @ self.P

    @property
    def position(self) -> np.ndarray:
        return self.x[0:3].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.x[3:6].copy()


@dataclass(frozen=True, kw_only=True)
class ChaseParams:
    """What the chase controller aims for."""

    mode: Literal["standoff", "orbit"] = "standoff"
    standoff_distance_m: float = 14.0  # horizontal distance behind the target, m
    standoff_height_m: float = 12.0  # height above the target, m
    orbit_radius_m: float = 15.0  # m
    orbit_rate_dps: float = 10.0  # deg/s
    min_speed_for_heading_mps: float = 0.8  # below this the "behind" direction is held, m/s
    height_profile: tuple[tuple[float, float], ...] = ()  # scripted (time s, height m) knots; empty = fixed height


@dataclass(frozen=True)
class ChaseSetpoint:
    position: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) feed-forward, m/s
    yaw: float  # rad


class ChaseController:
    """Turns the target estimate into a vehicle set-point with velocity feed-forward."""

    def __init__(self, params: ChaseParams) -> None:
        self.params = params
        self._behind = None  # unit vector from target towards where the vehicle should be
        self._orbit_angle = None
        self._t = 0.0

    def reset(self) -> None:
        self._behind = None
        self._orbit_angle = None
        self._t = 0.0

    def height(self) -> float:
        """Current height above the target, m (scripted sweep or the fixed standoff height)."""
        prof = self.params.height_profile
        if not prof:
            return self.params.standoff_height_m
        return float(np.interp(self._t, [k[0] for k in prof], [k[1] for k in prof]))

    def update(self, target_pos: np.ndarray, target_vel: np.ndarray, vehicle_pos: np.ndarray, dt: float) -> ChaseSetpoint:
        p = self.params
        self._t += dt
        height = self.height()
        rel = vehicle_pos[:2] - target_pos[:2]
        if p.mode == "orbit":
            if self._orbit_angle is None:
                self._orbit_angle = math.atan2(rel[1], rel[0])
            self._orbit_angle += math.radians(p.orbit_rate_dps) * dt
            a = self._orbit_angle
            offset = p.orbit_radius_m * np.array([math.cos(a), math.sin(a)])
            tangential = math.radians(p.orbit_rate_dps) * p.orbit_radius_m * np.array([-math.sin(a), math.cos(a)])
            pos = np.array([*(target_pos[:2] + offset), target_pos[2] + height])
            vel = np.array([*(target_vel[:2] + tangential), target_vel[2]])
        else:
            speed = float(np.hypot(target_vel[0], target_vel[1]))
            if speed > p.min_speed_for_heading_mps:
                want = -target_vel[:2] / speed
                # turn the standoff direction smoothly so target turns do not whip the vehicle around
                if self._behind is None:
                    self._behind = want
                else:
                    blend = min(1.0, 1.5 * dt)
                    b = (1 - blend) * self._behind + blend * want
                    self._behind = b / max(np.linalg.norm(b), 1e-9)
            elif self._behind is None:
                n = np.linalg.norm(rel)
                self._behind = rel / n if n > 1e-6 else np.array([-1.0, 0.0])
            pos = np.array([*(target_pos[:2] + p.standoff_distance_m * self._behind), target_pos[2] + height])
            vel = np.asarray(target_vel, float).copy()
        to_target = target_pos[:2] - vehicle_pos[:2]
        yaw = math.atan2(to_target[1], to_target[0])
        return ChaseSetpoint(position=pos, velocity=vel, yaw=yaw)
