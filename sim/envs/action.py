"""The environment's action: six numbers in [-1, 1] and what each means in physical units."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.config import SceneConfig

# the order of the action vector's entries
ACTION_NAMES = ("pan_rate", "tilt_rate", "forward", "left", "up", "yaw_rate")


@dataclass(frozen=True)
class ActionScale:
    """What an action of +1 means on each axis (-1 is its negative; the vertical axis is asymmetric).

    Attributes
    ----------
    gimbal_rate : float
        Pan and tilt joint rate at +-1, rad/s (the servo limit).
    horizontal_speed : float
        Forward and left velocity at +-1, m/s (heading frame; the cascade limits their vector sum to the same value).
    climb, descent : float
        Upward velocity at +1 and downward velocity at -1, m/s.
    yaw_rate : float
        Heading rate at +-1, rad/s (counter-clockwise positive).
    """

    gimbal_rate: float
    horizontal_speed: float
    climb: float
    descent: float
    yaw_rate: float

    @classmethod
    def of(cls, cfg: SceneConfig, max_yaw_rate_dps: float) -> "ActionScale":
        """The scene's limits: the gimbal servo, the vehicle cascade and the safety envelope."""
        v = cfg.flight.vehicle
        return cls(gimbal_rate=math.radians(cfg.gimbal.max_rate_dps),
                   horizontal_speed=min(v.max_speed_mps, cfg.flight.safety.max_speed_mps),
                   climb=v.max_climb_mps, descent=v.max_descent_mps, yaw_rate=math.radians(max_yaw_rate_dps))

    def to_command(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Gimbal rates (2,) rad/s, heading-frame velocity (3,) m/s and yaw rate rad/s of an action (6,) in [-1, 1]."""
        a = np.asarray(action, float)
        rates = self.gimbal_rate * a[0:2]
        up = a[4] * (self.climb if a[4] > 0 else self.descent)
        velocity = np.array([self.horizontal_speed * a[2], self.horizontal_speed * a[3], up])
        return rates, velocity, float(self.yaw_rate * a[5])

    def to_action(self, gimbal_rates: np.ndarray, velocity: np.ndarray, yaw_rate: float) -> np.ndarray:
        """The action (6,) float32 of a command (the inverse of :meth:`to_command`), clipped to [-1, 1]."""
        up = velocity[2] / (self.climb if velocity[2] > 0 else self.descent)
        a = np.array([gimbal_rates[0] / self.gimbal_rate, gimbal_rates[1] / self.gimbal_rate,
                      velocity[0] / self.horizontal_speed, velocity[1] / self.horizontal_speed, up,
                      yaw_rate / self.yaw_rate])
        return np.clip(a, -1.0, 1.0).astype(np.float32)
