"""Obstacles that strike: the vehicle's real extent against the town's solids, the movers and the ground.

The vehicle is a cloud of body-frame points on everything that can touch
first (the rotor discs with their tips, the arms, the body and nose boxes
and the gimbal's swept bound), at most :data:`EXTENT_STEP_M` apart, built
once. :class:`StrikeCheck` tests it, at one pose, against the simple
solids of :class:`sim.world.solids.Obstacles` (never the visual meshes),
the moving boxes of the traffic, pedestrians and target, and the ground.
A coarse grid of the solids' horizontal bounds keeps a check in open air
to a dictionary-free list look-up and a few small array operations.
:func:`check_start_position` refuses a scene whose vehicle starts inside
a solid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from scenes.config import SceneConfig, VehicleConfig
from scenes.loader import SceneError

from . import spec as airframe
from .solids import TARGET_BOUNDS, Obstacles, box_surface_points, in_boxes

if TYPE_CHECKING:
    from .model import World

EXTENT_STEP_M = 0.05  # largest gap between neighbouring points of the vehicle's extent, m
START_MARGIN_M = 0.1  # the vehicle's extent keeps this far from every solid at its start pose, m
_CELL_M = 4.0  # side of a cell of the solids' look-up grid, m


def _ring(radius: float, z: float, centre: tuple[float, float], step: float) -> np.ndarray:
    """(n, 3) points on a horizontal circle, chords at most ``step`` m."""
    n = max(int(math.ceil(2 * math.pi * radius / step)), 1) if radius > 0 else 1
    a = 2 * math.pi * np.arange(n) / n
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), np.full(n, z)])


def vehicle_extent(vehicle: VehicleConfig, step: float = EXTENT_STEP_M) -> np.ndarray:
    """Points of the quadrotor's outside in its body frame (x forward, z up), at most ``step`` m apart.

    Parameters
    ----------
    vehicle : VehicleConfig
        Its ``arm_m`` places the rotors; the airframe's shapes are
        :mod:`sim.world.spec`'s (``BODY_HALF_M``, ``PROP_RADIUS_M``, ...).
    step : float
        Largest spacing of the points, m.

    Returns
    -------
    ndarray, shape (K, 3)
        Each rotor disc (its tip circle on both faces and filled rings
        inside), each arm's centre line, the body and nose box surfaces
        and the surface of the box the gimbal's camera link sweeps at any
        pan and tilt, m. The airframe has no rotor guards: the tip circle
        is the outermost ring.
    """
    parts = []
    r_tip, z_prop, half_t = airframe.PROP_RADIUS_M, airframe.PROP_Z_M, airframe.PROP_HALF_THICK_M
    for ang in airframe.ROTOR_ANGLES_DEG:
        a = math.radians(ang)
        hub = (vehicle.arm_m * math.cos(a), vehicle.arm_m * math.sin(a))
        parts += [_ring(r_tip, z_prop - half_t, hub, step), _ring(r_tip, z_prop + half_t, hub, step)]
        n_rings = int(math.ceil(r_tip / step))
        parts += [_ring(r_tip * k / n_rings, z_prop, hub, step) for k in range(n_rings)]
        n_arm = int(math.ceil(vehicle.arm_m / step))
        s = np.arange(n_arm + 1)[:, None] / n_arm
        parts.append(np.column_stack([s * hub[0], s * hub[1], np.zeros_like(s)]))
    parts.append(box_surface_points(airframe.BODY_HALF_M, 0.0, step))
    nose = box_surface_points(airframe.NOSE_HALF_M, airframe.NOSE_POS_M[2], step)
    parts.append(nose + [airframe.NOSE_POS_M[0], airframe.NOSE_POS_M[1], 0.0])
    # the camera link turns about y (tilt) under a pan about z: bound it by the box its corners sweep
    th = airframe.GIMBAL_TILT_HALF_M
    xz = math.hypot(th[0], th[2])
    sweep = (math.hypot(xz, th[1]),) * 2 + (xz,)
    tilt_z = airframe.GIMBAL_PAN_Z_M + airframe.GIMBAL_TILT_DZ_M
    parts.append(box_surface_points(sweep, tilt_z, step))
    return np.unique(np.round(np.vstack(parts), 9), axis=0)


@dataclass(frozen=True)
class Strike:
    """What the vehicle struck, when and where."""

    what: str  # the solid's name (Obstacles.names), "traffic car i", "pedestrian i", "the target" or "the ground"
    kind: str  # the solid's kind (sim.world.solids.KINDS), "traffic car", "pedestrian", "target" or "ground"
    t: float  # sim time, s
    position: np.ndarray  # (3,) vehicle body origin, world, m
    point: np.ndarray  # (3,) the vehicle's point that entered the solid, world, m

    def as_dict(self) -> dict:
        """JSON-ready: what, kind, t_s, position_m, point_m."""
        return {"what": self.what, "kind": self.kind, "t_s": float(self.t),
                "position_m": [float(v) for v in self.position], "point_m": [float(v) for v in self.point]}


class StrikeCheck:
    """Whether the vehicle at a pose touches a solid, a mover or the ground.

    Parameters
    ----------
    obstacles : Obstacles
        The town's static solids.
    extent : ndarray, shape (K, 3)
        The vehicle's points in its body frame, m (:func:`vehicle_extent`).
    mover_names : sequence of str
        Name of each moving box passed to :meth:`check`, in that order.
    mover_kinds : sequence of str, optional
        Kind of each mover (default "mover").
    ground : bool
        Whether an extent point below ``ground_z`` is a strike on the ground.
    ground_z : float
        Height of the ground, m.
    margin_m : float
        Every solid and box grows by this much, m (0: exact contact).
    """

    def __init__(self, obstacles: Obstacles, extent: np.ndarray, mover_names=(), mover_kinds=None, *,
                 ground: bool = True, ground_z: float = 0.0, margin_m: float = 0.0) -> None:
        self.obstacles = obstacles
        self.extent = np.ascontiguousarray(extent, float)
        self.mover_names = tuple(mover_names)
        self.mover_kinds = tuple(mover_kinds) if mover_kinds is not None else ("mover",) * len(self.mover_names)
        self.ground, self.ground_z, self.margin = ground, float(ground_z), float(margin_m)
        self.reach = float(np.max(np.linalg.norm(self.extent, axis=1)))  # bounding sphere of the extent, m
        self._centres = obstacles.centres_xy()
        self._radius = obstacles.footprint_radius()
        zr = obstacles.z_range()
        grow = self.reach + self.margin
        self._bound = self._radius + grow
        self._mocap: np.ndarray | None = None  # set by of_world: where movers() reads the movers' poses
        self._zlo, self._zhi = zr[:, 0] - grow, zr[:, 1] + grow
        self._build_grid()

    def _build_grid(self) -> None:
        """Per grid cell, the solids whose grown horizontal bound reaches into it, as plain Python tuples.

        A cell holds a few solids: testing them one by one in Python costs
        less than numpy's per-call overhead on arrays that small.
        """
        self._origin, self._n, self._cells = (0.0, 0.0), (0, 0), []
        if not len(self._radius):
            return
        lo = (self._centres - self._bound[:, None]).min(axis=0)
        hi = (self._centres + self._bound[:, None]).max(axis=0)
        n = np.maximum(np.ceil((hi - lo) / _CELL_M).astype(int), 1)
        cells: list[list[tuple]] = [[] for _ in range(int(n[0] * n[1]))]
        first = np.floor((self._centres - self._bound[:, None] - lo) / _CELL_M).astype(int).clip(0, n - 1)
        last = np.floor((self._centres + self._bound[:, None] - lo) / _CELL_M).astype(int).clip(0, n - 1)
        for i in range(len(self._radius)):
            entry = (i, float(self._centres[i, 0]), float(self._centres[i, 1]), float(self._bound[i]) ** 2,
                     float(self._zlo[i]), float(self._zhi[i]))
            for ix in range(first[i, 0], last[i, 0] + 1):
                for iy in range(first[i, 1], last[i, 1] + 1):
                    cells[ix * n[1] + iy].append(entry)
        self._origin, self._n = (float(lo[0]), float(lo[1])), (int(n[0]), int(n[1]))
        self._cells = [tuple(c) for c in cells]

    def _candidates(self, position: np.ndarray) -> list[int]:
        """Indices of the solids whose grown bounding cylinder holds ``position`` (3,), in increasing order."""
        nx, ny = self._n
        if not nx:
            return []
        x, y, z = float(position[0]), float(position[1]), float(position[2])
        ix = math.floor((x - self._origin[0]) / _CELL_M)
        iy = math.floor((y - self._origin[1]) / _CELL_M)
        if not (0 <= ix < nx and 0 <= iy < ny):
            return []
        return [i for i, cx, cy, b2, zlo, zhi in self._cells[ix * ny + iy]
                if zlo < z < zhi and (cx - x) ** 2 + (cy - y) ** 2 < b2]

    @classmethod
    def of_world(cls, world: "World", *, ground: bool = True, margin_m: float = 0.0) -> "StrikeCheck":
        """The check for a built world: its town's solids, its vehicle, the target, traffic cars and pedestrians.

        The movers are named in the order :meth:`movers` reads them.
        """
        n_cars = len(world.composition.distractor_cars)
        n_people = len(world.traffic) - n_cars
        names = ["the target"] + [f"traffic car {i}" for i in range(n_cars)] + [f"pedestrian {i}"
                                                                                for i in range(n_people)]
        kinds = ["target"] + ["traffic car"] * n_cars + ["pedestrian"] * n_people
        check = cls(Obstacles.of_town(world.town), vehicle_extent(world.cfg.vehicle), names, kinds, ground=ground,
                    margin_m=margin_m)
        m = world.model
        check._mocap = np.array([world.target_mocap] + [int(m.body_mocapid[b]) for b, _ in world.traffic], np.int64)
        bounds = [TARGET_BOUNDS[world.cfg.target.kind]] + [TARGET_BOUNDS["car"]] * n_cars + \
            [TARGET_BOUNDS["person"]] * n_people
        check._mover_half = np.array([h for h, _ in bounds], float).reshape(-1, 3)
        check._mover_dz = np.array([cz for _, cz in bounds], float)
        check._paths = (world.target_path,) + tuple(path for _, path in world.traffic)
        # the heights each mover's box takes anywhere on its path, grown by the vehicle's reach: a vehicle outside
        # them cannot touch it, and its path is not evaluated
        z = np.array([(float(p.curve[:, 2].min()), float(p.curve[:, 2].max())) for p in check._paths]).reshape(-1, 2)
        grow = check.reach + check.margin
        check._mover_zlo = z[:, 0] + check._mover_dz - check._mover_half[:, 2] - grow
        check._mover_zhi = z[:, 1] + check._mover_dz + check._mover_half[:, 2] + grow
        check._reach_lo = float(check._mover_zlo.min(initial=math.inf))
        check._reach_hi = float(check._mover_zhi.max(initial=-math.inf))
        check._rot9 = np.empty(9)
        return check

    def movers_at(self, t: float, height: float | None = None) -> np.ndarray | None:
        """(M, 7) the movers' boxes at time ``t`` from their paths (as :meth:`movers`), without moving any body.

        Only for a check made by :meth:`of_world`. With ``height`` (the
        vehicle's, m), a mover whose path never brings its box within the
        vehicle's reach of it is not evaluated: its row lies out of reach
        (centre z infinite), and None comes back when every row would.
        """
        if self._mocap is None:
            raise ValueError("StrikeCheck.movers_at needs a check made by StrikeCheck.of_world")
        if height is None:
            rows = range(len(self._paths))
        elif not self._reach_lo < height < self._reach_hi:
            return None
        else:
            rows = np.flatnonzero((self._mover_zlo < height) & (height < self._mover_zhi))
            if not len(rows):
                return None
        out = np.empty((len(self._paths), 7))
        out[:, :2] = 0.0
        out[:, 2] = math.inf
        out[:, 3:6] = self._mover_half
        out[:, 6] = 0.0
        for i in rows:
            st = self._paths[i].state(t)
            out[i, :3] = st.position
            out[i, 2] += self._mover_dz[i]
            out[i, 6] = st.yaw
        return out

    def check_flight(self, world: "World", t: float) -> Strike | None:
        """The strike of the world's vehicle as its physics state stands, at sim time ``t`` (s), or None.

        Only for a check made by :meth:`of_world`. The pose is read from
        ``qpos`` (``xmat`` lags a physics step behind ``mj_step``) and the
        movers from their paths at ``t`` (:meth:`movers_at`): their bodies
        move only when a frame is rendered, and the render state is left
        alone.
        """
        q = world.data.qpos
        movers = self.movers_at(t, float(q[2]))
        if movers is None and not self.ground and not self._candidates(q[0:3]):
            return None  # open air, the usual case: no rotation needed
        mujoco.mju_quat2Mat(self._rot9, q[3:7])
        return self.check(t, q[0:3], self._rot9.reshape(3, 3), movers)

    def movers(self, world: "World") -> np.ndarray:
        """(M, 7) the movers' boxes now (centre x, y, z, half x, y, z m, yaw rad), from the world's mocap poses.

        Only for a check made by :meth:`of_world`; call it after
        ``world.update_kinematics(t)`` so the boxes are at the check's time.
        """
        if self._mocap is None:
            raise ValueError("StrikeCheck.movers needs a check made by StrikeCheck.of_world")
        d = world.data
        pos, quat = d.mocap_pos[self._mocap], d.mocap_quat[self._mocap]
        out = np.empty((len(self._mocap), 7))
        out[:, :3] = pos
        out[:, 2] += self._mover_dz
        out[:, 3:6] = self._mover_half
        out[:, 6] = 2.0 * np.arctan2(quat[:, 3], quat[:, 0])  # the movers turn about z alone
        return out

    def check(self, t: float, position: np.ndarray, rotation: np.ndarray,
              movers: np.ndarray | None = None) -> Strike | None:
        """The strike at this pose, or None.

        Parameters
        ----------
        t : float
            Sim time, s (recorded in the strike).
        position : ndarray, shape (3,)
            Vehicle body origin, world, m.
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation (columns: the body axes in the world).
        movers : ndarray, shape (M, 7), optional
            The moving boxes at ``t`` (centre x, y, z, half x, y, z m, yaw
            rad), in the order of ``mover_names``.

        Returns
        -------
        Strike or None
            Static solids come first (lowest index), then movers, then the
            ground, when the pose touches several.
        """
        position = np.asarray(position, float)
        pts = None
        cand = self._candidates(position)
        if cand:
            cand = np.array(cand, np.int64)
            pts = position + self.extent @ np.asarray(rotation, float).T
            inside = self.obstacles.inside(np.broadcast_to(pts, (len(cand),) + pts.shape), cand, self.margin)
            rows = np.flatnonzero(inside.any(axis=1))
            if len(rows):
                s = int(cand[rows[0]])
                return Strike(self.obstacles.names[s], self.obstacles.kinds[s], float(t), position.copy(),
                              pts[int(np.argmax(inside[rows[0]]))].copy())
        if movers is not None and len(movers):
            grow = self.reach + self.margin
            d = np.hypot(movers[:, 0] - position[0], movers[:, 1] - position[1])
            near = np.flatnonzero((d < np.hypot(movers[:, 3], movers[:, 4]) + grow)
                                  & (np.abs(movers[:, 2] - position[2]) < movers[:, 5] + grow))
            if len(near):
                if pts is None:
                    pts = position + self.extent @ np.asarray(rotation, float).T
                box = movers[near]
                inside = in_boxes(np.broadcast_to(pts, (len(near),) + pts.shape), box, np.cos(box[:, 6]),
                                  np.sin(box[:, 6]), self.margin)
                rows = np.flatnonzero(inside.any(axis=1))
                if len(rows):
                    i = int(near[rows[0]])
                    return Strike(self.mover_names[i], self.mover_kinds[i], float(t), position.copy(),
                                  pts[int(np.argmax(inside[rows[0]]))].copy())
        if self.ground and position[2] - self.reach < self.ground_z + self.margin:
            if pts is None:
                pts = position + self.extent @ np.asarray(rotation, float).T
            low = int(np.argmin(pts[:, 2]))
            if pts[low, 2] < self.ground_z + self.margin:
                return Strike("the ground", "ground", float(t), position.copy(), pts[low].copy())
        return None


def check_start_position(cfg: SceneConfig, obstacles: Obstacles, source: str) -> None:
    """Refuse a scene whose vehicle, at its start pose, is inside a solid grown by :data:`START_MARGIN_M`.

    Raises
    ------
    SceneError
        Naming ``source``, the key path ``vehicle.start_pos_m`` and the solid.
    """
    v = cfg.vehicle
    yaw = math.radians(v.start_yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pts = np.asarray(v.start_pos_m, float) + vehicle_extent(v) @ rot.T
    hit = obstacles.which(pts, START_MARGIN_M)
    if (hit >= 0).any():
        solid = int(hit[hit >= 0].min())
        start = "[" + ", ".join(f"{x:g}" for x in v.start_pos_m) + "]"
        raise SceneError(f"{source}: vehicle.start_pos_m: {start} puts the vehicle inside "
                         f"{obstacles.names[solid]} (its rotors, body and gimbal keep {START_MARGIN_M:g} m from "
                         "every building, tree, parked car and piece of street furniture)")
