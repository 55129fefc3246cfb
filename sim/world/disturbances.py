"""Physical disturbances: rotor imbalance vibration and wind with gusts.

The per-physics-step arithmetic runs in small numba kernels into
preallocated buffers. Each kernel repeats the array formula it replaced
operation for operation (same operands, same order, no fused multiply-add),
so its results are bit-identical to that formula; ``tests/sim/test_disturbances.py``
pins this against the array formula.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from scenes.config import DisturbanceConfig


@njit(cache=True)
def _rotor_wrench(act: np.ndarray, act_idx: np.ndarray, phase: np.ndarray, spin: np.ndarray, omega_hover: float,
                  hover_thrust: float, imbalance: float, harmonics: np.ndarray, r: np.ndarray, dt: float,
                  out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Advance ``phase`` (4,) in place and write the body-frame force ``out[0]`` and torque ``out[1]``, (2, 3)."""
    two_pi = 2 * math.pi
    fx = fy = tx = ty = tz = 0.0
    for j in range(4):
        a = act[act_idx[j]]
        omega = omega_hover * math.sqrt((a if a > 0.0 else 0.0) / hover_thrust)
        phase[j] = (phase[j] + spin[j] * omega * dt) % two_pi
        w2 = imbalance * (omega * omega)
        cx = 0.0
        cy = 0.0
        for h in range(harmonics.shape[0]):
            ang = (h + 1.0) * phase[j]
            mag = w2 * harmonics[h]
            cx += mag * math.cos(ang)
            cy += mag * math.sin(ang)
        # f = (cx, cy, 0) at the hub r: torque r x f
        rx, ry, rz = r[j, 0], r[j, 1], r[j, 2]
        fx += cx
        fy += cy
        tx += ry * 0.0 - rz * cy
        ty += rz * cx - rx * 0.0
        tz += rx * cy - ry * cx
    out[0, 0], out[0, 1], out[0, 2] = fx, fy, 0.0
    out[1, 0], out[1, 1], out[1, 2] = tx, ty, tz


@njit(cache=True)
def _gusts(gust: np.ndarray, decay: float, gain: float, normals: np.ndarray, mean: np.ndarray,
           out: np.ndarray) -> None:  # pragma: no cover - compiled
    """OU steps over the rows of ``normals`` (n, 3): ``gust`` advances in place; ``out`` (n, 3) = mean + gust."""
    for k in range(normals.shape[0]):
        for i in range(3):
            gust[i] = decay * gust[i] + gain * normals[k, i]
            out[k, i] = mean[i] + gust[i]


class RotorVibration:
    """Imbalance forces of the four rotors, applied to the airframe every physics step.

    Each rotor spins at ``hover_rpm * sqrt(thrust / hover_thrust)``; its
    imbalance ``m e`` produces a force of ``m e w^2`` rotating in the rotor
    plane at the rotor's angle (and harmonics ``h * angle`` with the given
    relative amplitudes), applied at the rotor hub.

    Parameters
    ----------
    cfg : DisturbanceConfig
    rotor_xy : ndarray, shape (4, 2)
        Hub positions in the body frame, m.
    spin : ndarray, shape (4,)
        +1 for counter-clockwise rotors, -1 for clockwise.
    hover_thrust : float
        Per-rotor thrust at hover, N.
    rng : numpy.random.Generator
        Draws the initial rotor phases.
    """

    def __init__(self, cfg: DisturbanceConfig, rotor_xy: np.ndarray, spin: np.ndarray, hover_thrust: float,
                 rng: np.random.Generator) -> None:
        self.imbalance = cfg.imbalance_gmm * 1e-6  # kg m
        self.harmonics = np.asarray(cfg.harmonics, float)
        self.omega_hover = cfg.hover_rotor_rpm * 2 * math.pi / 60.0
        self.hover_thrust = float(hover_thrust)
        self.r = np.ascontiguousarray(np.column_stack([rotor_xy, np.full(4, 0.03)]), float)
        self.spin = np.asarray(spin, float)
        self.phase = rng.uniform(0, 2 * math.pi, 4)
        self._all = np.arange(4)
        self._wrench = np.empty((2, 3))

    @property
    def active(self) -> bool:
        return self.imbalance > 0

    @staticmethod
    def warm_up() -> None:
        """Load (or compile) the compiled kernel on scratch values, so that the first physics step does not."""
        _rotor_wrench(np.zeros(4), np.arange(4), np.zeros(4), np.zeros(4), 1.0, 1.0, 0.0, np.ones(1), np.zeros((4, 3)),
                      1e-3, np.empty((2, 3)))

    def rotor_speeds(self, thrusts: np.ndarray) -> np.ndarray:
        """Rotor angular speeds (4,), rad/s."""
        return self.omega_hover * np.sqrt(np.maximum(thrusts, 0.0) / self.hover_thrust)

    def wrench_into(self, act: np.ndarray, act_idx: np.ndarray, dt: float, out: np.ndarray) -> None:
        """Advance the rotor phases by ``dt``; write the body-frame force (N) and torque (N m) into ``out`` (2, 3).

        ``act[act_idx]`` are the four rotor thrusts, N (MuJoCo's actuator
        activations, read in place: no copy).
        """
        _rotor_wrench(act, act_idx, self.phase, self.spin, self.omega_hover, self.hover_thrust, self.imbalance,
                      self.harmonics, self.r, dt, out)

    def body_wrench(self, thrusts: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance the rotor phases by ``dt`` and return (force, torque) in the body frame, (3,) each."""
        self.wrench_into(np.asarray(thrusts, float), self._all, dt, self._wrench)
        return self._wrench[0].copy(), self._wrench[1].copy()


class Wind:
    """Mean wind plus Ornstein-Uhlenbeck gusts per axis (seeded), world frame, m/s."""

    def __init__(self, cfg: DisturbanceConfig, rng: np.random.Generator) -> None:
        self.mean = np.asarray(cfg.wind_mps, float)
        self.std = cfg.gust_std_mps
        self.tau = cfg.gust_tau_s
        self.rng = rng
        self.gust = np.zeros(3)
        self.active = bool(np.any(self.mean != 0) or self.std > 0)  # read every World.step: kept, not recomputed

    @staticmethod
    def warm_up() -> None:
        """Load (or compile) the compiled gust kernel on scratch values, so that the first physics step does not."""
        _gusts(np.zeros(3), 0.5, 0.1, np.zeros((1, 3)), np.zeros(3), np.empty((1, 3)))

    def fill(self, dt: float, out: np.ndarray) -> np.ndarray:
        """Advance the gusts by ``len(out)`` steps of ``dt`` and write the wind velocity after each into ``out`` (n, 3).

        The same values, in the same order, as ``len(out)`` calls of
        :meth:`step` (one block of normal draws is the same stream as
        three at a time). Returns ``out``.
        """
        if self.std > 0:
            decay = math.exp(-dt / self.tau)
            _gusts(self.gust, decay, self.std * math.sqrt(1 - decay * decay), self.rng.standard_normal(out.shape),
                   self.mean, out)
        else:
            np.add(self.mean, self.gust, out=out)
        return out

    def step(self, dt: float) -> np.ndarray:
        """Advance the gusts by ``dt`` (exact OU discretisation) and return the wind velocity (3,)."""
        return self.fill(dt, np.empty((1, 3)))[0]
