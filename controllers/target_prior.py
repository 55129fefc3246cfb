"""What the flight stack assumes about each kind of target: size, centre height and what it can physically do."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, kw_only=True)
class TargetClass:
    """Prior knowledge about one kind of target."""

    size_m: float  # largest extent, m (range from box size for airborne targets, box-size plausibility); (0, 50]
    min_size_m: float  # smallest extent seen from any side, m (box-size plausibility); (0, size_m]
    centre_height_m: float  # height of the visual centre above the ground, m (0 for airborne targets); [0, 10]
    airborne: bool = False  # range from box size instead of intersecting the ray with the ground
    max_speed_mps: float  # fastest it can move, m/s; (0, 100]
    max_accel_mps2: float  # hardest it can accelerate or brake, m/s^2; (0, 100]


@dataclass(frozen=True, kw_only=True)
class TargetPrior:
    """The one table of target sizes, centre heights and limits, by ``target.kind``."""

    car: TargetClass = field(default_factory=lambda: TargetClass(
        size_m=4.4, min_size_m=1.5, centre_height_m=0.75, max_speed_mps=20.0, max_accel_mps2=8.0))
    person: TargetClass = field(default_factory=lambda: TargetClass(
        size_m=1.8, min_size_m=0.4, centre_height_m=0.9, max_speed_mps=6.0, max_accel_mps2=4.0))
    drone: TargetClass = field(default_factory=lambda: TargetClass(
        size_m=0.62, min_size_m=0.15, centre_height_m=0.0, airborne=True, max_speed_mps=16.0, max_accel_mps2=8.0))

    def of(self, kind: str) -> TargetClass:
        """The entry for ``kind`` ("car", "person" or "drone")."""
        if kind not in ("car", "person", "drone"):
            raise ValueError(f"no target prior for kind {kind!r} (car, person, drone)")
        return getattr(self, kind)
