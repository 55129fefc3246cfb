"""What the flight stack assumes about each kind of target: size, centre height and what it can physically do."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True, kw_only=True)
class TargetClass:
    """Prior knowledge about one kind of target.

    Its motion limits bound how much its velocity can change over a span of
    time from the speed it had at the start (:meth:`velocity_change_limits`):
    its speed by ``max_accel_mps2``, and its heading by a turn no tighter than
    ``min_turn_radius_m`` and no harder than ``max_lateral_accel_mps2``. So a
    car that pulls v^2/r through a corner at speed is plausible, and the same
    sideways pull from a car that crawls is not.
    """

    size_m: float  # largest extent, m (range from box size for airborne targets, box-size plausibility); (0, 50]
    min_size_m: float  # smallest extent seen from any side, m (box-size plausibility); (0, size_m]
    centre_height_m: float  # height of the visual centre above the ground, m (0 for airborne targets); [0, 10]
    airborne: bool = False  # range from box size instead of intersecting the ray with the ground
    max_speed_mps: float  # fastest it can move, m/s
    max_accel_mps2: float  # hardest it can speed up or brake along its path, m/s^2
    min_turn_radius_m: float  # tightest path curvature radius it can drive at any speed, m
    max_lateral_accel_mps2: float  # hardest sideways (centripetal) acceleration, m/s^2

    def max_turn_rate(self, speed_mps: float) -> float:
        """Fastest heading change at ``speed_mps``, rad/s: min(v / r_min, a_lat / v)."""
        v = max(speed_mps, 1e-6)
        return min(v / self.min_turn_radius_m, self.max_lateral_accel_mps2 / v)

    def max_heading_change(self, speed_mps: float, span_s: float) -> float:
        """Largest heading change over ``span_s`` s from speed ``speed_mps``, rad (at most pi).

        The turn rate is the fastest of the speeds the target can slow down to
        within the span (it peaks where both turn limits meet, at
        sqrt(a_lat r_min)); a turn at a higher speed first needs a speed-up,
        which the along-path limit counts.
        """
        s0 = max(speed_mps, 0.0)
        lo = max(s0 - self.max_accel_mps2 * span_s, 0.0)
        knee = math.sqrt(self.max_lateral_accel_mps2 * self.min_turn_radius_m)
        return min(self.max_turn_rate(min(max(knee, lo), s0)) * span_s, math.pi)

    def velocity_change_limits(self, speed_mps: float, span_s: float) -> tuple[float, float]:
        """How far the velocity can move over ``span_s`` s from speed ``speed_mps``: (along, across) its heading, m/s.

        With s the speed and psi the heading change (at most
        :meth:`max_heading_change`), the new velocity relative to the old one
        is ``s1 cos(psi) - s0`` along the old heading and ``s1 sin(psi)``
        across it, with ``|s1 - s0| <= max_accel_mps2 * span_s`` and s1 at most
        ``max_speed_mps``. So braking
        is bounded by the longitudinal limit alone, and a sideways swerve by
        the turn the speed allows: a car at speed may pull v^2/r through a
        corner, a crawling one may not.
        """
        # max_heading_change and max_turn_rate written out, and max(a, b) as "b if b > a else a" (the builtin's
        # own choice, NaN and signed zeros included): this runs some twenty times per tracker measurement
        s0 = 0.0 if 0.0 > speed_mps else speed_mps
        a, r_min, a_lat = self.max_accel_mps2, self.min_turn_radius_m, self.max_lateral_accel_mps2
        dv = a * span_s
        lo = s0 - a * span_s
        lo = 0.0 if 0.0 > lo else lo
        knee = math.sqrt(a_lat * r_min)
        v = lo if lo > knee else knee
        v = s0 if s0 < v else v
        v = 1e-6 if 1e-6 > v else v
        rate, rate_lat = v / r_min, a_lat / v
        rate = rate_lat if rate_lat < rate else rate
        psi = rate * span_s
        psi = math.pi if math.pi < psi else psi
        s_lo = s0 - dv
        s_lo = 0.0 if 0.0 > s_lo else s_lo
        s_hi = s0 + dv
        s_hi = self.max_speed_mps if self.max_speed_mps < s_hi else s_hi
        s_hi = s0 if s0 > s_hi else s_hi
        # ahead: speeding up straight on; behind: braking while turning (turning back past 90 deg, at full speed)
        behind = s0 - (s_lo if psi <= math.pi / 2 else s_hi) * math.cos(psi)
        ahead = s_hi - s0
        return (behind if behind > ahead else ahead), s_hi * math.sin(math.pi / 2 if math.pi / 2 < psi else psi)

    def turn_velocity_change(self, speed_mps: float, span_s: float) -> float:
        """Largest change of the velocity vector from turning alone over ``span_s`` s at ``speed_mps``, m/s."""
        return 2.0 * max(speed_mps, 0.0) * math.sin(self.max_heading_change(speed_mps, span_s) / 2)


@dataclass(frozen=True, kw_only=True)
class TargetPrior:
    """The one table of target sizes, centre heights and limits, by ``target.kind``.

    The car's turn limits are the simulator's, not a road car's: the lane
    splines of ``fast_motion`` take its 90-degree corners at 14 m/s with a
    3.5 m effective radius over a quarter second (13.5 m/s of velocity change
    in 0.25 s), so the prior allows a 3 m radius and 70 m/s^2 sideways.
    """

    car: TargetClass = field(default_factory=lambda: TargetClass(
        size_m=4.4, min_size_m=1.5, centre_height_m=0.75, max_speed_mps=20.0, max_accel_mps2=8.0,
        min_turn_radius_m=3.0, max_lateral_accel_mps2=70.0))
    person: TargetClass = field(default_factory=lambda: TargetClass(
        size_m=1.8, min_size_m=0.4, centre_height_m=0.9, max_speed_mps=6.0, max_accel_mps2=4.0,
        min_turn_radius_m=0.3, max_lateral_accel_mps2=6.0))
    drone: TargetClass = field(default_factory=lambda: TargetClass(
        size_m=0.62, min_size_m=0.15, centre_height_m=0.0, airborne=True, max_speed_mps=16.0, max_accel_mps2=8.0,
        min_turn_radius_m=0.5, max_lateral_accel_mps2=8.0))

    def of(self, kind: str) -> TargetClass:
        """The entry for ``kind`` ("car", "person" or "drone")."""
        if kind not in ("car", "person", "drone"):
            raise ValueError(f"no target prior for kind {kind!r} (car, person, drone)")
        return getattr(self, kind)
