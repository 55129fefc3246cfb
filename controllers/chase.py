"""Chase: target position from a box, a constant-velocity Kalman filter, and the ideal standoff/orbit set-point."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .small_vectors import norm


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


_EYE3 = np.eye(3)  # read only


class ConstantVelocityKF:
    """Kalman filter on [x, y, z, vx, vy, vz] with white-acceleration process noise.

    Parameters
    ----------
    accel_noise : float
        Process noise spectral density of the acceleration, (m/s^2)^2 s.
    meas_noise_m : float
        Default position measurement standard deviation, m.
    init_vel_std : float
        Velocity standard deviation of the first fix (which starts the filter at rest), m/s.
    """

    def __init__(self, accel_noise: float = 4.0, meas_noise_m: float = 0.8, init_vel_std: float = 2.0) -> None:
        self.q = accel_noise
        self.r = meas_noise_m**2
        self.init_vel_var = init_vel_std**2
        self._H = np.hstack([np.eye(3), np.zeros((3, 3))])
        self.reset()

    def reset(self) -> None:
        self.x: np.ndarray | None = None
        self.P = np.eye(6)

    @property
    def initialised(self) -> bool:
        return self.x is not None

    def transition(self, dt: float, accel_noise: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """State transition F (6, 6) and process noise Q (6, 6) over ``dt`` s (``accel_noise`` overrides the filter's)."""
        eye3 = _EYE3
        F = np.eye(6)
        F[0:3, 3:6] = dt * eye3
        q = self.q if accel_noise is None else accel_noise
        Q = np.zeros((6, 6))
        Q[0:3, 0:3] = q * dt**3 / 3 * eye3
        Q[0:3, 3:6] = Q[3:6, 0:3] = q * dt**2 / 2 * eye3
        Q[3:6, 3:6] = q * dt * eye3
        return F, Q

    def predict(self, dt: float) -> None:
        if self.x is None or dt <= 0:
            return
        F, Q = self.transition(dt)
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q

    def predicted(self, dt: float, accel_noise: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """State (6,) and covariance (6, 6) ``dt`` s ahead, without changing the filter.

        ``accel_noise`` replaces the filter's process noise density for this prediction, (m/s^2)^2 s.
        """
        F, Q = self.transition(max(dt, 0.0), accel_noise)
        return F @ self.x, F @ self.P @ F.T + Q

    def innovation(self, z: np.ndarray, meas_std_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Innovation y (3,) and its covariance S (3, 3) of a position measurement at the filter's time."""
        r = self.r if meas_std_m is None else meas_std_m**2
        return z - self.x[0:3], self.P[0:3, 0:3] + r * _EYE3

    def mahalanobis2(self, z: np.ndarray, meas_std_m: float | None = None) -> float:
        """Squared Mahalanobis distance of ``z`` from the prediction (chi-square, 3 dof)."""
        y, S = self.innovation(z, meas_std_m)
        return float(y @ np.linalg.solve(S, y))

    def update(self, z: np.ndarray, meas_std_m: float | None = None) -> None:
        """Fuse a position measurement (3,), m (the first one initialises the filter at rest)."""
        r = self.r if meas_std_m is None else meas_std_m**2
        if self.x is None:
            self.x = np.concatenate([z, np.zeros(3)])
            self.P = np.diag([r] * 3 + [self.init_vel_var] * 3)
            return
        H = self._H
        S = self.P[0:3, 0:3] + r * _EYE3
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (z - self.x[0:3])
        self.P = (np.eye(6) - K @ H) @ self.P

    @property
    def position(self) -> np.ndarray:
        return self.x[0:3].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.x[3:6].copy()


@dataclass(frozen=True, kw_only=True)
class ChaseParams:
    """What the vehicle aims for relative to the target: the scene's ``[flight.chase]`` table."""

    mode: Literal["standoff", "orbit"] = "standoff"
    standoff_distance_m: float = 14.0  # horizontal distance behind the target, m; range [0, 200]
    standoff_height_m: float = 12.0  # height above the target, m; range (1, 500]
    orbit_radius_m: float = 15.0  # orbit radius, m; range (1, 200]
    orbit_rate_dps: float = 10.0  # orbit angular rate, deg/s; range [-180, 180]
    min_speed_for_heading_mps: float = 0.8  # below this the "behind" direction is held, m/s; range [0, 10]
    heading_blend_per_s: float = 1.5  # how fast the standoff direction turns to the new "behind", 1/s; (0, 100]
    # scripted altitude sweep: (time s, height above target m) knots replacing standoff_height_m;
    # times increasing in [0, 3600], heights in (1, 500]
    height_profile: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class ChaseSetpoint:
    position: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) feed-forward, m/s
    yaw: float  # rad


def chase_height(p: ChaseParams, t: float) -> float:
    """Wanted height above the target at mission time ``t``, m (scripted profile or the fixed standoff height)."""
    if not p.height_profile:
        return p.standoff_height_m
    return float(np.interp(t, [k[0] for k in p.height_profile], [k[1] for k in p.height_profile]))


def behind_direction(p: ChaseParams, target_vel: np.ndarray, vehicle_rel: np.ndarray) -> np.ndarray:
    """Unit (2,) direction from the target to where the vehicle should be, for this instant alone.

    Standoff: opposite the target's horizontal velocity when it moves faster
    than ``min_speed_for_heading_mps``; otherwise, and always in orbit mode,
    the vehicle's current bearing from the target (``vehicle_rel``, (2,)).
    """
    speed = float(math.hypot(target_vel[0], target_vel[1]))
    if p.mode == "standoff" and speed > p.min_speed_for_heading_mps:
        return -np.asarray(target_vel[:2], float) / speed
    rel = np.asarray(vehicle_rel[:2], float)
    n = norm(rel)
    return rel / n if n > 1e-6 else np.array([-1.0, 0.0])


def ideal_position(p: ChaseParams, target_pos: np.ndarray, direction: np.ndarray, t: float) -> np.ndarray:
    """The ideal vehicle position (3,), m: ``direction`` (unit (2,)) from the target at the mode's radius and height.

    The chase controller calls it with its smoothed direction; the standoff
    metric with :func:`behind_direction` of the true target state.
    """
    radius = p.orbit_radius_m if p.mode == "orbit" else p.standoff_distance_m
    return np.array([target_pos[0] + radius * direction[0], target_pos[1] + radius * direction[1],
                     target_pos[2] + chase_height(p, t)])


def standoff_error(p: ChaseParams, vehicle_pos: np.ndarray, target_pos: np.ndarray, target_vel: np.ndarray,
                   t: float) -> float:
    """Distance of the vehicle from its ideal chase position given the (true) target state, m."""
    rel = np.asarray(vehicle_pos[:2], float) - np.asarray(target_pos[:2], float)
    ideal = ideal_position(p, target_pos, behind_direction(p, target_vel, rel), t)
    return float(np.linalg.norm(np.asarray(vehicle_pos, float) - ideal))


class ChaseController:
    """Turns the target estimate into a vehicle set-point with velocity feed-forward."""

    def __init__(self, params: ChaseParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._behind: np.ndarray | None = None  # smoothed unit vector from the target towards the vehicle's place
        self._orbit_angle: float | None = None

    def update(self, target_pos: np.ndarray, target_vel: np.ndarray, vehicle_pos: np.ndarray, t: float,
               dt: float) -> ChaseSetpoint:
        """Set-point at mission time ``t`` (s) for a target estimate; ``dt`` is the control step, s."""
        p = self.params
        rel = vehicle_pos[:2] - target_pos[:2]
        if p.mode == "orbit":
            if self._orbit_angle is None:
                self._orbit_angle = math.atan2(rel[1], rel[0])
            self._orbit_angle += math.radians(p.orbit_rate_dps) * dt
            a = self._orbit_angle
            direction = np.array([math.cos(a), math.sin(a)])
            tangential = math.radians(p.orbit_rate_dps) * p.orbit_radius_m * np.array([-math.sin(a), math.cos(a)])
            vel = np.array([*(target_vel[:2] + tangential), target_vel[2]])
        else:
            want = behind_direction(p, target_vel, rel if self._behind is None else self._behind)
            if self._behind is None:
                self._behind = want
            else:
                # turn the standoff direction smoothly so target turns do not whip the vehicle around
                blend = min(1.0, p.heading_blend_per_s * dt)
                b = (1 - blend) * self._behind + blend * want
                self._behind = b / max(norm(b), 1e-9)
            direction = self._behind
            vel = np.asarray(target_vel, float).copy()
        pos = ideal_position(p, target_pos, direction, t)
        to_target = target_pos[:2] - vehicle_pos[:2]
        return ChaseSetpoint(position=pos, velocity=vel, yaw=math.atan2(to_target[1], to_target[0]))
