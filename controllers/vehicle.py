"""Quadrotor cascade: position/velocity PID -> thrust vector and attitude, attitude P -> body-rate PID, X mixer."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .pid import PID, PIDGains
from .small_vectors import clip, cross3, floats, hypot, norm3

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
        """Compute thrust and attitude set-points (world frame, SI).

        On Python floats, bit-identical to the array formulas
        (:mod:`controllers.small_vectors`).
        """
        g = self.gains
        kp = g.pos_kp
        (sx, sy, sz), (fx, fy, fz), (px, py, pz), (vx, vy, vz) = (floats(pos_sp), floats(vel_ff), floats(pos),
                                                                  floats(vel))
        wx, wy, wz = kp[0] * (sx - px) + fx, kp[1] * (sy - py) + fy, kp[2] * (sz - pz) + fz  # velocity set-point
        speed = float(hypot(wx, wy))
        if speed > g.max_speed_mps:
            s = g.max_speed_mps / speed
            wx, wy = wx * s, wy * s
        wz = min(max(wz, -g.max_descent_mps), g.max_climb_mps)
        pid = self._vel
        ax = pid[0].update(wx - vx, dt, measurement=vx)
        ay = pid[1].update(wy - vy, dt, measurement=vy)
        az = pid[2].update(wz - vz, dt, measurement=vz)
        horiz = float(hypot(ax, ay))
        if horiz > g.max_accel_mps2:
            s = g.max_accel_mps2 / horiz
            ax, ay = ax * s, ay * s
        m = self.mass
        fx, fy, fz = m * (ax + 0.0), m * (ay + 0.0), m * (az + GRAVITY)
        fz = max(fz, 0.2 * m * GRAVITY)
        # tilt limit: keep the vertical component, shrink the horizontal one
        max_h = fz * math.tan(math.radians(g.max_tilt_deg))
        fh = float(hypot(fx, fy))
        if fh > max_h:
            s = max_h / fh
            fx, fy = fx * s, fy * s
            fh = max_h
        if math.hypot(fh, fz) > self.max_force:
            # thrust saturates: keep what holds the altitude, give up horizontal force
            fz = min(fz, self.max_force)
            room = math.sqrt(max(self.max_force**2 - fz**2, 0.0))
            if fh > room:
                s = room / fh
                fx, fy = fx * s, fy * s
        thrust = norm3(fx, fy, fz)
        zx, zy, zz = fx / thrust, fy / thrust, fz / thrust
        cx, cy = math.cos(yaw_sp), math.sin(yaw_sp)  # x_c = (cx, cy, 0)
        yx, yy, yz = cross3(zx, zy, zz, cx, cy, 0.0)
        n = norm3(yx, yy, yz)
        yx, yy, yz = yx / n, yy / n, yz / n
        xx, xy, xz = cross3(yx, yy, yz, zx, zy, zz)
        rotation = np.array([[xx, yx, zx], [xy, yy, zy], [xz, yz, zz]])
        return AttitudeTarget(thrust=thrust, rotation=rotation, accel=np.array([ax, ay, az]))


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
        self._max_rate_list = self._max_rate.tolist()  # the same values as Python floats
        self._inertia_list = self.inertia.tolist()

    def reset(self) -> None:
        for p in self._rate:
            p.reset()

    def rate_setpoint(self, rot_sp: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Body-rate set-point (3,), rad/s, from the geometric attitude error."""
        return np.array(self._rate_setpoint(rot_sp, rot))

    def _rate_setpoint(self, rot_sp: np.ndarray, rot: np.ndarray) -> tuple[float, float, float]:
        # e = 0.5 (R_sp^T R - R^T R_sp), its vee (e21, e02, e10); the products stay numpy's matmul
        a, b = (rot_sp.T @ rot).tolist(), (rot.T @ rot_sp).tolist()
        kp, hi = self.gains.att_kp, self._max_rate_list
        return (clip(-kp[0] * (0.5 * (a[2][1] - b[2][1])), -hi[0], hi[0]),
                clip(-kp[1] * (0.5 * (a[0][2] - b[0][2])), -hi[1], hi[1]),
                clip(-kp[2] * (0.5 * (a[1][0] - b[1][0])), -hi[2], hi[2]))

    def update(self, rot_sp: np.ndarray, rot: np.ndarray, rates: np.ndarray, dt: float) -> np.ndarray:
        """Body torque (3,), N m: inertia times the rate PIDs' acceleration, plus the gyroscopic w x (I w)."""
        sx, sy, sz = self._rate_setpoint(rot_sp, rot)
        wx, wy, wz = floats(rates)
        pid = self._rate
        ax = pid[0].update(sx - wx, dt, measurement=wx)
        ay = pid[1].update(sy - wy, dt, measurement=wy)
        az = pid[2].update(sz - wz, dt, measurement=wz)
        ix, iy, iz = self._inertia_list
        cx, cy, cz = cross3(wx, wy, wz, ix * wx, iy * wy, iz * wz)
        return np.array([ix * ax + cx, iy * ay + cy, iz * az + cz])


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
        # the three input vectors (roll/pitch torque, yaw torque, collective), their zeros set once, and the outputs
        self._io, self._out = np.zeros((3, 4)), np.empty((3, 4))

    def mix(self, thrust: float, torque: np.ndarray) -> np.ndarray:
        """Per-rotor thrusts (4,), N, within [0, max_thrust].

        Yaw torque is shed first, then collective thrust is shifted so that
        the roll/pitch differential fits; only then are rotors clipped.
        """
        inv, io = self.inverse, self._io
        io[0, 1], io[0, 2], io[1, 3], io[2, 0] = torque[0], torque[1], torque[2], thrust
        # the same three matrix-vector products as before (numpy's matmul), then Python floats
        f_rp = np.matmul(inv, io[0], out=self._out[0]).tolist()
        f_yaw = np.matmul(inv, io[1], out=self._out[1]).tolist()
        f_t = np.matmul(inv, io[2], out=self._out[2]).tolist()
        base = [t + r for t, r in zip(f_t, f_rp)]
        lo, hi = 0.0, self.max_thrust
        # largest yaw share that keeps every rotor in range
        scale = 1.0
        for b, y in zip(base, f_yaw):
            if y > 0 and b + y > hi:
                scale = min(scale, max((hi - b) / y, 0.0))
            elif y < 0 and b + y < lo:
                scale = min(scale, max((lo - b) / y, 0.0))
        f = [b + scale * y for b, y in zip(base, f_yaw)]
        if max(f) - min(f) <= hi - lo:
            if max(f) > hi:
                d = max(f) - hi
                f = [x - d for x in f]
            if min(f) < lo:
                d = lo - min(f)
                f = [x + d for x in f]
        return np.array([clip(x, lo, hi) for x in f])

