"""Quadrotor cascade: position/velocity PID -> thrust vector and attitude, attitude P -> body-rate PID, X mixer."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .pid import PID, PIDGains

GRAVITY = 9.81


@dataclass(frozen=True, kw_only=True)
class VehicleGains:
    """Gains of the vehicle cascade (defaults chosen in :mod:`controllers.design`)."""

    pos_kp: tuple[float, float, float] = (1.0, 1.0, 1.6)  # position error -> velocity set-point, 1/s; (0, 20] each
    vel_kp: tuple[float, float, float] = (2.0, 2.0, 3.0)  # velocity error -> acceleration, 1/s; range (0, 50] each
    vel_ki: tuple[float, float, float] = (0.3, 0.3, 0.8)  # integral of velocity error, 1/s^2; range [0, 50] each
    max_speed_mps: float = 14.0  # horizontal velocity set-point limit, m/s; range (0, 50]
    max_climb_mps: float = 4.0  # upward velocity set-point limit, m/s; range (0, 20]
    max_descent_mps: float = 2.0  # downward velocity set-point limit, m/s; range (0, 20]
    max_accel_mps2: float = 6.0  # horizontal acceleration limit, m/s^2; range (0, 50]
    thrust_headroom: float = 0.85  # share of the rotors' thrust the position loop may use (rest: attitude); [0.3, 1]
    max_tilt_deg: float = 35.0  # attitude set-point tilt limit, deg; range (0, 80)
    att_kp: tuple[float, float, float] = (5.0, 5.0, 2.5)  # attitude error -> body rate, 1/s; range (0, 50] each
    rate_kp: tuple[float, float, float] = (14.0, 14.0, 6.0)  # rate error -> angular acceleration, 1/s; (0, 200] each
    rate_ki: tuple[float, float, float] = (2.0, 2.0, 1.0)  # 1/s^2; range [0, 200] each
    rate_kd: tuple[float, float, float] = (0.0, 0.0, 0.0)  # s^0; range [0, 10] each
    max_rate_dps: tuple[float, float, float] = (220.0, 220.0, 120.0)  # body-rate limits, deg/s; (0, 2000] each


@dataclass(frozen=True)
class AttitudeTarget:
    """Output of the position loop."""

    thrust: float  # collective thrust, N
    rotation: np.ndarray  # (3, 3) desired body-to-world rotation
    accel: np.ndarray = field(default_factory=lambda: np.zeros(3))  # commanded acceleration, m/s^2


class PositionController:
    """Position -> velocity -> acceleration -> (collective thrust, desired attitude).

    Parameters
    ----------
    mass : float
        Vehicle mass, kg.
    gains : VehicleGains
    max_thrust_n : float
        Total thrust of all rotors at full power, N (inf: unlimited). When the
        wanted force exceeds ``thrust_headroom`` of it, the vertical component
        is kept and the horizontal one shrinks: altitude first.
    """

    def __init__(self, mass: float, gains: VehicleGains = VehicleGains(), max_thrust_n: float = math.inf) -> None:
        self.mass = mass
        self.gains = gains
        self.max_force = gains.thrust_headroom * max_thrust_n
        lim = gains.max_accel_mps2
        self._vel = [PID(PIDGains(kp=gains.vel_kp[i], ki=gains.vel_ki[i], integral_limit=0.5 * lim, output_limit=lim))
                     for i in range(3)]

    def reset(self) -> None:
        for p in self._vel:
            p.reset()

    def update(self, pos_sp: np.ndarray, vel_ff: np.ndarray, yaw_sp: float, pos: np.ndarray, vel: np.ndarray,
               dt: float) -> AttitudeTarget:
        """Compute thrust and attitude set-points (world frame, SI)."""
        g = self.gains
        vel_sp = np.asarray(g.pos_kp) * (pos_sp - pos) + vel_ff
        speed = float(np.hypot(vel_sp[0], vel_sp[1]))
        if speed > g.max_speed_mps:
            vel_sp[:2] *= g.max_speed_mps / speed
        vel_sp[2] = min(max(vel_sp[2], -g.max_descent_mps), g.max_climb_mps)
        err = vel_sp - vel
        acc = np.array([self._vel[i].update(err[i], dt, measurement=vel[i]) for i in range(3)])
        horiz = float(np.hypot(acc[0], acc[1]))
        if horiz > g.max_accel_mps2:
            acc[:2] *= g.max_accel_mps2 / horiz
        force = self.mass * (acc + np.array([0.0, 0.0, GRAVITY]))
        force[2] = max(force[2], 0.2 * self.mass * GRAVITY)
        # tilt limit: keep the vertical component, shrink the horizontal one
        max_h = force[2] * math.tan(math.radians(g.max_tilt_deg))
        fh = float(np.hypot(force[0], force[1]))
        if fh > max_h:
            force[:2] *= max_h / fh
            fh = max_h
        if math.hypot(fh, force[2]) > self.max_force:
            # thrust saturates: keep what holds the altitude, give up horizontal force
            force[2] = min(force[2], self.max_force)
            room = math.sqrt(max(self.max_force**2 - force[2] ** 2, 0.0))
            if fh > room:
                force[:2] *= room / fh
        z_b = force / np.linalg.norm(force)
        x_c = np.array([math.cos(yaw_sp), math.sin(yaw_sp), 0.0])
        y_b = np.cross(z_b, x_c)
        y_b /= np.linalg.norm(y_b)
        x_b = np.cross(y_b, z_b)
        return AttitudeTarget(thrust=float(np.linalg.norm(force)), rotation=np.column_stack([x_b, y_b, z_b]), accel=acc)


class AttitudeController:
    """Attitude P on the rotation error, then a body-rate PID; output is body torque, N m.

    Parameters
    ----------
    inertia : (3,) array
        Principal inertia of the vehicle, kg m^2.
    gains : VehicleGains
    """

    def __init__(self, inertia, gains: VehicleGains = VehicleGains()) -> None:
        self.inertia = np.asarray(inertia, float)
        self.gains = gains
        self._rate = [PID(PIDGains(kp=gains.rate_kp[i], ki=gains.rate_ki[i], kd=gains.rate_kd[i],
                                   integral_limit=5.0, output_limit=80.0)) for i in range(3)]
        self._max_rate = np.radians(gains.max_rate_dps)

    def reset(self) -> None:
        for p in self._rate:
            p.reset()

    def rate_setpoint(self, rot_sp: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Body-rate set-point (3,), rad/s, from the geometric attitude error."""
        e = 0.5 * (rot_sp.T @ rot - rot.T @ rot_sp)
        err = np.array([e[2, 1], e[0, 2], e[1, 0]])
        return np.clip(-np.asarray(self.gains.att_kp) * err, -self._max_rate, self._max_rate)

    def update(self, rot_sp: np.ndarray, rot: np.ndarray, rates: np.ndarray, dt: float) -> np.ndarray:
        """Body torque (3,), N m."""
        sp = self.rate_setpoint(rot_sp, rot)
        alpha = np.array([self._rate[i].update(sp[i] - rates[i], dt, measurement=rates[i]) for i in range(3)])
        return self.inertia * alpha + np.cross(rates, self.inertia * rates)


class Mixer:
    """X-configuration mixer with saturation that protects roll/pitch authority.

    Parameters
    ----------
    positions : ndarray, shape (4, 2)
        Rotor x, y in the body frame, m.
    yaw_moment : ndarray, shape (4,)
        Yaw torque per newton of each rotor's thrust, m (signed).
    max_thrust : float
        Per-rotor thrust limit, N.
    """

    def __init__(self, positions: np.ndarray, yaw_moment: np.ndarray, max_thrust: float) -> None:
        pos = np.asarray(positions, float)
        self.allocation = np.vstack([np.ones(4), pos[:, 1], -pos[:, 0], np.asarray(yaw_moment, float)])
        self.inverse = np.linalg.inv(self.allocation)
        self.max_thrust = max_thrust

    def mix(self, thrust: float, torque: np.ndarray) -> np.ndarray:
        """Per-rotor thrusts (4,), N, within [0, max_thrust].

        Yaw torque is shed first, then collective thrust is shifted so that
        the roll/pitch differential fits; only then are rotors clipped.
        """
        f_rp = self.inverse @ np.array([0.0, torque[0], torque[1], 0.0])
        f_yaw = self.inverse @ np.array([0.0, 0.0, 0.0, torque[2]])
        f_t = self.inverse @ np.array([thrust, 0.0, 0.0, 0.0])
        base = f_t + f_rp
        lo, hi = 0.0, self.max_thrust
        # largest yaw share that keeps every rotor in range
        scale = 1.0
        for b, y in zip(base, f_yaw):
            if y > 0 and b + y > hi:
                scale = min(scale, max((hi - b) / y, 0.0))
            elif y < 0 and b + y < lo:
                scale = min(scale, max((lo - b) / y, 0.0))
        f = base + scale * f_yaw
        spread = f.max() - f.min()
        if spread <= hi - lo:
            if f.max() > hi:
                f -= f.max() - hi
            if f.min() < lo:
                f += lo - f.min()
        return np.clip(f, lo, hi)
