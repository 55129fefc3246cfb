"""The safety envelope: limits on the vehicle's set-points that no measurement can break."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .path_floor import PathFloor
from .small_vectors import floats, hypot


@dataclass(frozen=True, kw_only=True)
class SafetyParams:
    """Where and how the vehicle may fly, whatever the target estimate says."""

    min_height_m: float = 5.0  # minimum clearance above the ground and above building roofs, m; range [1, 100]
    building_margin_m: float = 1.0  # margin around a building footprint that counts as the building, m; [0, 50]
    lookahead_s: float = 1.5  # the clearance is kept along the path flown over this time ahead, s; range [0, 10]
    climb_first_tolerance_m: float = 1.0  # this far below the floor ahead: stop and climb first, m; [0, 50]
    geofence_margin_m: float = 5.0  # the vehicle stays this far inside the town's edge, m; range [0, 100]
    max_height_m: float = 80.0  # ceiling above the ground, m; range [1, 500]
    max_speed_mps: float = 15.0  # horizontal speed limit of the set-point (motion and feed-forward), m/s; (0, 50]
    max_accel_mps2: float = 6.0  # horizontal acceleration limit of the set-point's feed-forward, m/s^2; range (0, 50]
    target_margin_m: float = 2.0  # target estimates are clamped this far inside the town's ground, m; range [0, 100]
    # gap kept from the round obstacles (trunks, canopies, parked cars, street furniture): around each one's
    # footprint and above its top, m; range [0, 20]
    obstacle_clearance_m: float = 1.5
    # what the floor rule lifts the set-point over: "all" the static solids the airspace knows, "buildings" the
    # roofs alone (the envelope before issue 24), "none" the ground alone (for strike tests)
    avoid: Literal["all", "buildings", "none"] = "all"


@dataclass(frozen=True)
class Airspace:
    """The world as the flight stack knows it: plain arrays, no simulator types.

    Attributes
    ----------
    bounds : ndarray, shape (4,)
        Ground extent x_min, x_max, y_min, y_max, m (ground at z = 0).
    footprints : ndarray, shape (N, 4)
        Building footprints x_min, x_max, y_min, y_max, m.
    roofs : ndarray, shape (N,)
        Building heights, m.
    discs : ndarray, shape (D, 4)
        Every other static obstacle as an upright round column: centre x,
        y, radius and top height, m (trunks, canopies, parked cars, street
        furniture; standing on the ground). Default none.
    """

    bounds: np.ndarray
    footprints: np.ndarray
    roofs: np.ndarray
    discs: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    GRID_M = 8.0  # side of the cells disc_top looks discs up in, m

    def __post_init__(self) -> None:
        object.__setattr__(self, "_grids", {})  # margin -> disc_top's lookup grid for it

    def _grid(self, margin_m: float) -> tuple[dict[tuple[int, int], list[tuple[float, float, float, float]]],
                                              tuple[int, int, int, int]]:
        """Per grid cell, the discs whose square of half side radius + ``margin_m`` (a hair more) meets it.

        Each disc is (x, y, (radius + margin) ** 2, top) as Python floats,
        highest top first in every cell; and the occupied cells' index bounds
        (ix_min, iy_min, ix_max, iy_max).
        """
        if margin_m not in self._grids:
            grid = {}
            d = np.asarray(self.discs, float).reshape(-1, 4)
            reach = d[:, 2] + margin_m
            entries = zip(d[:, 0].tolist(), d[:, 1].tolist(), (reach * reach).tolist(), d[:, 3].tolist(),
                          (reach + 1e-6).tolist())  # a hair past the exact bound: rounding never drops a disc
            g = self.GRID_M
            for x, y, r2, top, r in entries:
                for ix in range(math.floor((x - r) / g), math.floor((x + r) / g) + 1):
                    for iy in range(math.floor((y - r) / g), math.floor((y + r) / g) + 1):
                        grid.setdefault((ix, iy), []).append((x, y, r2, top))
            for cell in grid.values():
                cell.sort(key=lambda e: -e[3])
            cells = np.array(list(grid), np.int64).reshape(-1, 2)
            # the occupied cells' index bounds: a segment's walk stops there, however far its ends are
            bounds = (tuple(int(v) for v in (*cells.min(axis=0), *cells.max(axis=0))) if len(cells)
                      else (0, 0, -1, -1))
            self._grids[margin_m] = grid, bounds
        return self._grids[margin_m]

    @classmethod
    def open_field(cls, half_extent_m: float) -> "Airspace":
        """A square ground of half side ``half_extent_m`` with no buildings."""
        h = float(half_extent_m)
        return cls(np.array([-h, h, -h, h]), np.zeros((0, 4)), np.zeros(0))

    def floor(self, xy: np.ndarray, margin_m: float) -> np.ndarray:
        """Height of the obstacle under each point of ``xy`` (M, 2), m: a roof (footprint inflated by ``margin_m``) or 0."""
        xy = np.atleast_2d(xy)
        if not len(self.roofs):
            return np.zeros(len(xy))
        f = self.footprints
        inside = ((xy[:, None, 0] >= f[None, :, 0] - margin_m) & (xy[:, None, 0] <= f[None, :, 1] + margin_m)
                  & (xy[:, None, 1] >= f[None, :, 2] - margin_m) & (xy[:, None, 1] <= f[None, :, 3] + margin_m))
        return np.max(np.where(inside, self.roofs[None, :], 0.0), axis=1)

    def disc_top(self, start_xy: np.ndarray, end_xy: np.ndarray, margin_m: float) -> float:
        """Top of the highest disc (radius grown by ``margin_m``) that the segment between two points (2,) meets, m.

        -inf when it meets none. The distance is exact along the segment,
        so a trunk between two samples of a long path is not missed.
        """
        if not len(self.discs):
            return -math.inf
        grid, (ix_min, iy_min, ix_max, iy_max) = self._grid(float(margin_m))
        # on Python floats, for each disc near the segment (its grid cells): u = (rel . seg) / (seg . seg) clipped
        # to [0, 1], gap = rel - u seg, and a hit when gap . gap < (radius + margin)^2; each dot product is
        # x * x' + y * y', two roundings (a BLAS dot may fuse them, so an array formula can differ by an ulp at a
        # disc's very edge)
        x0, y0 = float(start_xy[0]), float(start_xy[1])
        x1, y1 = float(end_xy[0]), float(end_xy[1])
        sx, sy = x1 - x0, y1 - y0
        n2 = sx * sx + sy * sy
        g, eps = self.GRID_M, 1e-6  # eps: slack on every cell bound, far above their rounding
        best = -math.inf
        if not all(map(math.isfinite, (x0, y0, x1, y1))):
            return best  # a NaN or infinite end leaves no finite gap to any disc: the formula meets none
        # the cells the segment passes through: a disc it meets holds the segment's nearest point in its square
        for ix in range(max(math.floor((min(x0, x1) - eps) / g), ix_min),
                        min(math.floor((max(x0, x1) + eps) / g), ix_max) + 1):
            if sx != 0.0:  # the part of the segment over this column of cells
                ta = min(max((ix * g - eps - x0) / sx, 0.0), 1.0)
                tb = min(max(((ix + 1) * g + eps - x0) / sx, 0.0), 1.0)
                ya, yb = y0 + ta * sy, y0 + tb * sy
            else:
                ya, yb = y0, y1
            for iy in range(max(math.floor((min(ya, yb) - eps) / g), iy_min),
                            min(math.floor((max(ya, yb) + eps) / g), iy_max) + 1):
                for cx, cy, r2, top in grid.get((ix, iy), ()):
                    if top <= best:
                        break  # highest first: nothing further in this cell can raise the answer
                    rx, ry = cx - x0, cy - y0
                    u = min(max((rx * sx + ry * sy) / n2, 0.0), 1.0) if n2 > 0 else 0.0
                    gx, gy = rx - u * sx, ry - u * sy
                    if gx * gx + gy * gy < r2:
                        best = top
        return best


class SafetyEnvelope:
    """Clamps position/velocity set-points into the safe airspace.

    Applied after the chase, hold or search behaviour, so it holds whatever
    produced the set-point: the geofence, the minimum height above the ground
    and the buildings along the path ahead, the clearance above the trees,
    parked cars and street furniture along it, the ceiling, and rate limits on
    the set-point's horizontal motion and its velocity feed-forward.
    """

    def __init__(self, params: SafetyParams, airspace: Airspace) -> None:
        self.params = params
        self.airspace = airspace
        b = airspace.bounds
        m = params.geofence_margin_m
        self.fence = np.array([b[0] + m, b[1] - m, b[2] + m, b[3] - m])
        tm = params.target_margin_m
        self.target_box = np.array([b[0] + tm, b[1] - tm, b[2] + tm, b[3] - tm])
        self._fence, self._target_box = self.fence.tolist(), self.target_box.tolist()  # the same, as Python floats
        self._samples = np.linspace(0.0, 1.0, 9)
        self._path_floor = PathFloor(airspace.footprints, airspace.roofs, params.building_margin_m, self._samples)
        self.reset()

    def reset(self) -> None:
        self._last_pos: np.ndarray | None = None
        self._last_vel = np.zeros(3)

    def clamp_target(self, position: np.ndarray) -> np.ndarray:
        """A target position (3,) clamped onto the town's ground, m."""
        tb = self._target_box
        x, y, z = floats(position)
        return np.array([min(max(x, tb[0]), tb[1]), min(max(y, tb[2]), tb[3]),
                         min(max(z, 0.0), self.params.max_height_m)])

    def inside_world(self, position: np.ndarray) -> bool:
        """Whether a target position (3,) lies over the town's ground."""
        tb = self.target_box
        return bool(tb[0] <= position[0] <= tb[1] and tb[2] <= position[1] <= tb[3])

    def min_altitude(self, start_xy: np.ndarray, end_xy: np.ndarray) -> float:
        """Lowest allowed altitude on the straight path between two points (2,), m.

        ``min_height_m`` above the ground and above the roofs within
        ``building_margin_m`` of the path, and ``obstacle_clearance_m``
        above every disc within that clearance of it (as ``avoid`` says).
        """
        p = self.params
        if p.avoid == "none":
            return p.min_height_m
        # = airspace.floor(the sampled path, building_margin_m).max(), bit for bit, without the array overhead
        floor = self._path_floor.highest(start_xy, end_xy) + p.min_height_m
        if p.avoid == "all":
            floor = max(floor, self.airspace.disc_top(start_xy, end_xy, p.obstacle_clearance_m)
                        + p.obstacle_clearance_m)
        return floor

    def apply(self, pos_sp: np.ndarray, vel_ff: np.ndarray, vehicle_pos: np.ndarray, vehicle_vel: np.ndarray,
              dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The safe (position (3,), velocity feed-forward (3,)) set-point for this control step (``dt`` s)."""
        # on Python floats: the same operations as the array formulas, bit for bit (controllers.small_vectors)
        p = self.params
        px, py, pz = floats(pos_sp)
        vx, vy, vz = floats(vel_ff)
        # horizontal feed-forward: speed and acceleration limits
        speed = math.hypot(vx, vy)
        if speed > p.max_speed_mps:
            s = p.max_speed_mps / speed
            vx, vy = vx * s, vy * s
        lx, ly, _ = self._last_vel.tolist()
        dvx, dvy = vx - lx, vy - ly
        step = p.max_accel_mps2 * dt
        n = float(hypot(dvx, dvy))
        if n > step:
            s = step / n
            vx, vy = lx + dvx * s, ly + dvy * s
        f = self._fence
        px = min(max(px, f[0]), f[1])
        py = min(max(py, f[2]), f[3])
        # clearance along where the vehicle is going: to the wanted set-point, and its own motion ahead
        hx, hy = float(vehicle_pos[0]), float(vehicle_pos[1])
        ahead = (hx + p.lookahead_s * float(vehicle_vel[0]), hy + p.lookahead_s * float(vehicle_vel[1]))
        floor = max(self.min_altitude((hx, hy), (px, py)), self.min_altitude((hx, hy), ahead))
        if vehicle_pos[2] < floor - p.climb_first_tolerance_m:
            # altitude first: climb where it is before moving on over higher ground
            px, py = hx, hy
            vx = vy = 0.0
            vz = max(vz, 0.0)
        elif self._last_pos is not None:
            # the set-point itself may not jump: it moves at most at the speed limit
            qx, qy, _ = self._last_pos.tolist()
            dx, dy = px - qx, py - qy
            n = float(hypot(dx, dy))
            reach = p.max_speed_mps * dt
            if n > reach:
                s = reach / n
                px, py = qx + dx * s, qy + dy * s
        pz = min(max(pz, floor), p.max_height_m)
        pos, vel = np.array([px, py, pz]), np.array([vx, vy, vz])
        self._last_pos, self._last_vel = pos.copy(), vel.copy()
        return pos, vel
