"""PID with filtered derivative on measurement, integrator clamping and output limits."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class PIDGains:
    """Gains and limits of one PID axis."""

    kp: float  # proportional gain, output units per error unit
    ki: float = 0.0  # integral gain, output units per (error unit * s)
    kd: float = 0.0  # derivative gain, output units per (error unit / s)
    derivative_tau_s: float = 0.02  # first-order filter time constant on the derivative, s
    integral_limit: float = math.inf  # clamp on ki * integral, output units (anti-windup)
    output_limit: float = math.inf  # symmetric clamp on the output, output units


class PID:
    """One PID axis; call :meth:`update` with ``dt`` every control step.

    The derivative acts on the measurement when one is given (no kick on
    set-point steps), otherwise on the error; it is low-pass filtered. The
    integrator is clamped, and it stops integrating while the output
    saturates in the direction of the error (conditional integration).
    """

    def __init__(self, gains: PIDGains) -> None:
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._deriv = 0.0
        self._last: float | None = None

    def update(self, error: float, dt: float, measurement: float | None = None) -> float:
        """Return the command for this step.

        Parameters
        ----------
        error : float
            Set-point minus measurement.
        dt : float
            Time since the last call, s (> 0).
        measurement : float, optional
            The measured value, for derivative-on-measurement.
        """
        if dt <= 0:
            raise ValueError(f"PID.update needs dt > 0, got {dt}")
        g = self.gains
        signal = -measurement if measurement is not None else error
        if self._last is not None and g.kd:
            raw = (signal - self._last) / dt
            alpha = dt / (g.derivative_tau_s + dt)
            self._deriv += alpha * (raw - self._deriv)
        self._last = signal
        unsat = g.kp * error + g.ki * self._integral + g.kd * self._deriv
        saturated = abs(unsat) >= g.output_limit and math.copysign(1.0, unsat) == math.copysign(1.0, error)
        if g.ki and not saturated:
            self._integral += error * dt
            if math.isfinite(g.integral_limit):
                lim = g.integral_limit / abs(g.ki)
                i = self._integral
                i = -lim if -lim > i else i  # max(i, -lim), the builtin's choice; it runs 8 times a control step
                self._integral = lim if lim < i else i  # min(i, lim)
        out = g.kp * error + g.ki * self._integral + g.kd * self._deriv
        lim = g.output_limit
        out = -lim if -lim > out else out  # max(out, -lim)
        return lim if lim < out else out  # min(out, lim)

    @property
    def integral(self) -> float:
        return self._integral
