"""Gimbal pointing: pixel error -> angle error -> PID rates, with body-rate feed-forward."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .pid import PID, PIDGains
from .small_vectors import norm


@dataclass(frozen=True, kw_only=True)
class GimbalGains:
    """Gains of both gimbal axes (defaults chosen in :mod:`controllers.design`)."""

    kp: float = 8.0  # angle error -> rate, 1/s; range (0, 100]
    ki: float = 1.5  # 1/s^2; range [0, 100]
    kd: float = 0.0  # s^0; range [0, 10]
    derivative_tau_s: float = 0.02  # s; range (0, 1]
    max_rate_dps: float = 200.0  # rate command limit, deg/s; range (0, 2000]
    integral_limit_dps: float = 20.0  # clamp on the integral contribution, deg/s; range [0, 2000]


def pixel_to_ray(u: float, v: float, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Unit ray (3,) in the camera frame (x right, y up, z backward) through pixel (u, v).

    (u, v) are continuous pixel coordinates (0 at the left/top edge).
    """
    d = np.array([(u - cx) / fx, -(v - cy) / fy, -1.0])
    return d / norm(d)


def ray_angle_errors(ray_cam: np.ndarray) -> tuple[float, float]:
    """(horizontal, vertical) angle of a camera-frame ray off the optical axis, rad.

    Positive horizontal = target to the right; positive vertical = below.
    """
    forward = -ray_cam[2]
    return math.atan2(ray_cam[0], forward), math.atan2(-ray_cam[1], forward)


class GimbalController:
    """Keeps a world direction on the optical axis with two PIDs.

    The tracker's box centre is turned into a world-frame ray when its frame
    arrives (:meth:`set_target_ray`); every control step the ray is expressed
    in the current camera frame, so vehicle motion between frames is
    corrected at once. Body rates are fed forward onto the joint axes.
    """

    def __init__(self, gains: GimbalGains = GimbalGains()) -> None:
        self.gains = gains
        lim = math.radians(gains.max_rate_dps)
        ilim = math.radians(gains.integral_limit_dps)
        self._axes = [PID(PIDGains(kp=gains.kp, ki=gains.ki, kd=gains.kd, derivative_tau_s=gains.derivative_tau_s,
                                   integral_limit=ilim, output_limit=lim)) for _ in range(2)]
        self._ray_world: np.ndarray | None = None
        self._hold: tuple[float, float] | None = None
        self.last_errors = (0.0, 0.0)

    def reset(self) -> None:
        for p in self._axes:
            p.reset()
        self._ray_world = None
        self._hold = None

    def set_target_ray(self, ray_world: np.ndarray | None) -> None:
        """World-frame unit ray from the camera to the target (None keeps the last one)."""
        if ray_world is not None:
            self._ray_world = np.asarray(ray_world, float)
            self._hold = None

    def hold_angles(self, pan: float, tilt: float) -> None:
        """Hold these joint angles (track loss) until the next :meth:`set_target_ray`."""
        self._hold = (pan, tilt)

    def update(self, cam_rot: np.ndarray, joint_angles: tuple[float, float], body_rates: np.ndarray,
               dt: float) -> tuple[float, float]:
        """Pan and tilt rate commands, rad/s.

        Parameters
        ----------
        cam_rot : ndarray, shape (3, 3)
            Camera-to-world rotation (columns x right, y up, z backward).
        joint_angles : (pan, tilt), rad
        body_rates : ndarray, shape (3,)
            Vehicle body angular velocity, rad/s.
        dt : float, s
        """
        pan, tilt = joint_angles
        if self._hold is not None:
            e_h, e_v = -(self._hold[0] - pan), self._hold[1] - tilt
        elif self._ray_world is not None:
            e_h, e_v = ray_angle_errors(cam_rot.T @ self._ray_world)
        else:
            e_h = e_v = 0.0
        self.last_errors = (e_h, e_v)
        # pan is a positive rotation about body z (to the left): a target on the right needs negative pan rate
        pan_rate = -self._axes[0].update(e_h, dt)
        if self._hold is None:
            # a pan rate moves the image horizontally by only cos(tilt) of it: schedule the gain
            pan_rate /= max(math.cos(tilt), 0.3)
        tilt_rate = self._axes[1].update(e_v, dt)
        # feed-forward: cancel the vehicle's rotation about each joint axis
        pan_rate -= float(body_rates[2])
        tilt_axis = np.array([-math.sin(pan), math.cos(pan), 0.0])
        tilt_rate -= float(body_rates @ tilt_axis)
        return pan_rate, tilt_rate
