"""Loop design and analysis with python-control: gimbal axes and the attitude cascade.

Models are built from physical parameters (which :mod:`sim` reads from the
MJCF), discretised at the control rate with a zero-order hold, and checked
for stability margins. The gains here are the controllers' defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from .gimbal import GimbalGains
from .vehicle import VehicleGains


@dataclass(frozen=True)
class LoopReport:
    """Margins and step metrics of one closed loop."""

    name: str
    gain_margin_db: float
    phase_margin_deg: float
    crossover_rad_s: float
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float

    def __str__(self) -> str:
        return (f"{self.name:>14s}: GM {self.gain_margin_db:6.1f} dB  PM {self.phase_margin_deg:5.1f} deg  "
                f"wc {self.crossover_rad_s:6.2f} rad/s  rise {self.rise_time_s:.3f} s  overshoot {self.overshoot_pct:4.1f} %  "
                f"settle {self.settling_time_s:.3f} s")


def _discrete_pi(kp: float, ki: float, dt: float) -> control.TransferFunction:
    """PI as :class:`controllers.pid.PID` computes it: backward-Euler integral, u = kp e + ki I."""
    return control.tf([kp + ki * dt, -kp], [1, -1], dt)


def _report(name: str, loop: control.TransferFunction) -> LoopReport:
    gm, pm, _, _, wgc, _ = control.stability_margins(loop)
    closed = control.feedback(loop, 1)
    info = control.step_info(closed)
    gm_db = 20 * math.log10(gm) if gm is not None and np.isfinite(gm) and gm > 0 else math.inf
    return LoopReport(name=name, gain_margin_db=float(gm_db), phase_margin_deg=float(pm), crossover_rad_s=float(wgc),
                      rise_time_s=float(info["RiseTime"]), overshoot_pct=float(info["Overshoot"]),
                      settling_time_s=float(info["SettlingTime"]))


def gimbal_axis_plant(inertia: float, damping: float, servo_gain: float) -> control.TransferFunction:
    """Joint angle / commanded rate of a velocity-servo axis: kv / (s (J s + b + kv))."""
    return control.tf([servo_gain], [inertia, damping + servo_gain, 0.0])


def gimbal_loop(inertia: float, damping: float, servo_gain: float, control_hz: float,
                gains: GimbalGains = GimbalGains()) -> control.TransferFunction:
    """Discrete open loop of one gimbal axis: PI on angle error driving the rate servo."""
    dt = 1.0 / control_hz
    plant = control.sample_system(gimbal_axis_plant(inertia, damping, servo_gain), dt, method="zoh")
    return _discrete_pi(gains.kp, gains.ki, dt) * plant


def gimbal_report(inertia: float, damping: float, servo_gain: float, control_hz: float, name: str = "gimbal",
                  gains: GimbalGains = GimbalGains()) -> LoopReport:
    return _report(name, gimbal_loop(inertia, damping, servo_gain, control_hz, gains))


def attitude_loops(inertia: float, motor_tau_s: float, control_hz: float, axis: int = 0,
                   gains: VehicleGains = VehicleGains()) -> tuple[control.TransferFunction, control.TransferFunction]:
    """Discrete (rate loop, attitude loop) open-loop transfer functions of one body axis.

    The rate PI commands angular acceleration (scaled by the inertia, so the
    inertia cancels); rotor thrust lags with ``motor_tau_s``. The attitude
    loop is the P gain around the closed rate loop.
    """
    dt = 1.0 / control_hz
    motor = control.tf([1.0], [motor_tau_s, 1.0])
    integrator = control.tf([1.0], [1.0, 0.0])
    rate_plant = control.sample_system(motor * integrator, dt, method="zoh")
    rate_loop = _discrete_pi(gains.rate_kp[axis], gains.rate_ki[axis], dt) * rate_plant
    rate_closed = control.feedback(rate_loop, 1)
    angle_integrator = control.sample_system(integrator, dt, method="zoh")
    att_loop = gains.att_kp[axis] * rate_closed * angle_integrator
    return rate_loop, att_loop


def attitude_report(inertia: float, motor_tau_s: float, control_hz: float, axis: int = 0,
                    gains: VehicleGains = VehicleGains()) -> tuple[LoopReport, LoopReport]:
    rate_loop, att_loop = attitude_loops(inertia, motor_tau_s, control_hz, axis, gains)
    names = "xyz"[axis]
    return _report(f"rate {names}", rate_loop), _report(f"attitude {names}", att_loop)


def predicted_gimbal_step(inertia: float, damping: float, servo_gain: float, control_hz: float,
                          duration_s: float = 1.0, gains: GimbalGains = GimbalGains()) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop unit step of a gimbal axis: (times s, angle)."""
    loop = gimbal_loop(inertia, damping, servo_gain, control_hz, gains)
    closed = control.feedback(loop, 1)
    n = int(duration_s * control_hz)
    resp = control.step_response(closed, T=np.arange(n + 1) / control_hz)
    return np.asarray(resp.time), np.asarray(resp.outputs).reshape(-1)
