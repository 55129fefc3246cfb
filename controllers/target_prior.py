"""What the flight stack assumes about each kind of target: size, centre height and what it can physically do."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True, kw_only=True)
class TargetClass:
    """Prior knowledge about one kind of target.

    Its motion limits bound how much its velocity can change over a span of
    time, from the speed it had at the start (:meth:`max_velocity_change`):
    along the path by ``max_accel_mps2``, and across it by a turn no tighter
    than ``min_turn_radius_m`` and no harder than ``max_lateral_accel_mps2``.
    So a car that pulls v^2/r through a corner at speed is plausible, and the
    same sideways pull from a car that crawls is not.
    """

    size_m: float  # largest extent, m (range from box size for airborne targets, box-size plausibility)
    min_size_m: float  # smallest extent seen from any side, m (box-size plausibility)
    centre_height_m: float  # height of the visual centre above the ground, m (0 for airborne targets)
    airborne: bool = False  # range from box size instead of intersecting the ray with the ground
    max_speed_mps: float  # fastest it can move, m/s
    max_accel_mps2: float  # hardest it can speed up or brake along its path, m/s^2
    min_turn_radius_m: float  # tightest path curvature radius it can drive at any speed, m
    max_lateral_accel_mps2: float  # hardest sideways (centripetal) acceleration, m/s^2

    def max_turn_rate(self, speed_mps: float) -> float:
        """Fastest heading change at ``speed_mps``, rad/s: min(v / r_min, a_lat / v)."""
        v = max(speed_mps, 1e-6)
        return min(v / self.min_turn_radius_m, self.max_lateral_accel_mps2 / v)

    def turn_velocity_change(self, speed_mps: float, span_s: float) -> float:
        """Largest change of the velocity vector from turning alone over ``span_s`` s at start speed ``speed_mps``, m/s.

        The heading turns at most at the fastest turn rate of the speeds the
        target can slow down to within the span (a turn at a higher speed
        first needs the speed-up that :meth:`max_velocity_change` counts
        along the path), and ``|u1 - u0| = 2 sin(dpsi / 2)``.
        """
        s0 = max(speed_mps, 0.0)
        lo = max(s0 - self.max_accel_mps2 * span_s, 0.0)
        # the turn rate peaks where both turn limits meet, at sqrt(a_lat r_min)
        knee = math.sqrt(self.max_lateral_accel_mps2 * self.min_turn_radius_m)
        turn = min(self.max_turn_rate(min(max(knee, lo), s0)) * span_s, math.pi)
        return 2.0 * s0 * math.sin(turn / 2)

    def max_velocity_change(self, speed_mps: float, span_s: float) -> float:
        """Largest change of the velocity vector over ``span_s`` s from speed ``speed_mps``, m/s.

        With s the speed and u the heading, ``v1 - v0 = (s1 - s0) u1 + s0 (u1 - u0)``:
        the speed changes by at most ``max_accel_mps2 * span_s``, and the turn
        adds :meth:`turn_velocity_change`.
        """
        return self.max_accel_mps2 * span_s + self.turn_velocity_change(speed_mps, span_s)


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
