"""Target routes: the trajectories of the target and the traffic, kept in free space.

Ground targets follow the road grid (cars in the right-hand lane, people on
the sidewalks); airborne targets fly a 3-D spline. The target's trajectory is
checked against the town's static geometry when it is built (buildings with
their roofs, tree trunks and canopies, parked cars; :mod:`sim.world.solids`): a path that passes
through any of it, or a ground target that leaves the road network, is a
:class:`scenes.loader.SceneError` naming the scene file, the key path and the
segment. Parked cars are the exception: the layout parks them at random
beside the kerbs, so those in a ground target's lane are taken away instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.config import SceneConfig
from scenes.loader import SceneError, resolve_scene_path

from .layout import Town
from .solids import TARGET_BOUNDS, Obstacles, box_surface_points  # noqa: F401  (re-exported: the planner's names)
from .trajectory import (PathTrajectory, catmull_rom, catmull_rom_segments, offset_right, round_corners,
                         s_from_curvature, s_from_time_profile)

_ACCEL_MPS2 = 2.0  # random-walk acceleration limit, m/s^2
GROUND_MARGIN_M = 0.1  # gap a ground target keeps from static geometry, m
AIR_CLEARANCE_M = 2.0  # gap an airborne target keeps from buildings and trees, m
SIDEWALK_WIDTH_M = 2.0  # paved band beside each road (as painted by sim.world.layout), m
_CHECK_STEP_M = 0.25  # spacing of the free-space checks along a path, m
_SURFACE_STEP_M = 0.3  # spacing of the samples on the target's bounding box, m
_LANE_KNOT_M = 3.0  # ground waypoint polylines are split into pieces at most this long before the spline, m
_RANDOM_WALK_TRIES = 25  # random walks drawn for the target before giving up on a free one


def road_network_mask(town: Town, xy: np.ndarray, half_width: float) -> np.ndarray:
    """(S,) whether each (x, y) lies within ``half_width`` m of a road centre line, inside the grid, bool."""
    lines = town.road_lines
    lo, hi = lines[0] - half_width, lines[-1] + half_width
    near_x = np.min(np.abs(xy[:, 0:1] - lines[None]), axis=1) <= half_width
    near_y = np.min(np.abs(xy[:, 1:2] - lines[None]), axis=1) <= half_width
    in_x = (xy[:, 0] >= lo) & (xy[:, 0] <= hi)
    in_y = (xy[:, 1] >= lo) & (xy[:, 1] <= hi)
    return (near_x & in_y) | (near_y & in_x)


@dataclass(frozen=True)
class Collision:
    """Where a path first leaves free space."""

    sample: int  # index into the dense curve
    point: np.ndarray  # (3,) world point, m
    what: str  # the solid it enters, or "leaves the road network"
    solid: int | None = None  # index of that solid in Obstacles.names; None when it leaves the road network


def find_collision(curve: np.ndarray, kind: str, town: Town, obstacles: Obstacles | None = None,
                   length_m: float | None = None) -> Collision | None:
    """The first place a target of ``kind`` moving along ``curve`` meets static geometry, or None.

    Parameters
    ----------
    curve : ndarray, shape (M, 3)
        Dense path of the target's body origin, m.
    kind : {"car", "person", "drone"}
    town : Town
    obstacles : Obstacles, optional
        Defaults to :meth:`Obstacles.of_town`.
    length_m : float, optional
        Only the first ``length_m`` m of the path are driven (default all).

    Notes
    -----
    Cars must keep their centre on the asphalt and people within the
    roads and sidewalks; both keep :data:`GROUND_MARGIN_M` from static
    geometry. Airborne targets keep :data:`AIR_CLEARANCE_M`.
    """
    obstacles = obstacles or Obstacles.of_town(town)
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if length_m is not None:
        curve, s = curve[s <= length_m + 1e-9], s[s <= length_m + 1e-9]
    take = np.unique(np.searchsorted(s, np.arange(0.0, s[-1] + 1e-9, _CHECK_STEP_M)).clip(0, len(s) - 1))
    tangent = np.gradient(curve[:, :2], axis=0) if len(curve) > 1 else np.array([[1.0, 0.0]])
    yaws = np.arctan2(tangent[take, 1], tangent[take, 0])
    centres = curve[take]
    if kind in ("car", "person"):
        half_width = town.road_width / 2 + (0.0 if kind == "car" else SIDEWALK_WIDTH_M)
        off = np.flatnonzero(~road_network_mask(town, centres[:, :2], half_width))
        if len(off):
            where = "asphalt" if kind == "car" else "roads and sidewalks"
            return Collision(int(take[off[0]]), centres[off[0]],
                             f"leaves the road network (a {kind} keeps to the {where})")
    half, centre_z = TARGET_BOUNDS[kind]
    margin = AIR_CLEARANCE_M if kind == "drone" else GROUND_MARGIN_M
    cloud = box_surface_points(half, centre_z, _SURFACE_STEP_M)
    # street furniture stands on the sidewalks people walk and is lower than a drone target flies: the planner
    # keeps the routes it chose before the furniture became solid
    hit = obstacles.first_hit(centres, yaws, cloud, margin, float(np.hypot(half[0], half[1])),
                              skip_kinds=("street prop",))
    if hit is None:
        return None
    pose, solid, point = hit
    return Collision(int(take[pose]), point, f"passes through {obstacles.names[solid]}", solid)


def split_polyline(points: np.ndarray, closed: bool, max_piece_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert evenly spaced points so no piece of the polyline is longer than ``max_piece_m``.

    Returns
    -------
    knots : ndarray, shape (K, D)
        The original points with the inserted ones.
    parent : ndarray of int, shape (K,)
        For each piece starting at ``knots[k]`` (the closing one included),
        the original segment it belongs to.
    """
    pts = np.asarray(points, float)
    ends = np.vstack([pts[1:], pts[:1]]) if closed else pts[1:]
    knots, parent = [], []
    for i, (a, b) in enumerate(zip(pts, ends)):
        n = max(int(np.ceil(np.linalg.norm(b - a) / max_piece_m)), 1)
        f = np.arange(n)[:, None] / n
        knots.append(a + f * (b - a))
        parent += [i] * n
    if not closed:
        knots.append(pts[-1:])
        parent.append(len(pts) - 2)
    return np.vstack(knots), np.array(parent, np.int64)


def unpark_cars_in_the_way(town: Town, curve: np.ndarray, kind: str, length_m: float | None = None) -> list[int]:
    """Remove from ``town`` the parked cars a ground target moving along ``curve`` would drive through.

    The layout parks cars at random beside the kerbs, inside the lane a
    scene's car drives; the scene's route wins over the random layout.

    Returns
    -------
    list of int
        Indices (into the original ``town.parked_cars``) of the cars removed.
    """
    if kind == "drone" or not town.parked_cars:
        return []
    keep = list(range(len(town.parked_cars)))
    removed = []
    for _ in range(len(keep)):
        only_parked = Town(road_lines=town.road_lines, road_width=town.road_width, half_extent=town.half_extent,
                           parked_cars=[town.parked_cars[i] for i in keep])
        hit = find_collision(curve, kind, only_parked, Obstacles.of_town(only_parked), length_m)
        if hit is None or hit.solid is None:
            break
        index = keep.pop(hit.solid)  # this town has only parked cars, so solids are indexed like ``keep``
        removed.append(index)
    town.parked_cars = [town.parked_cars[i] for i in sorted(keep)]
    return sorted(removed)


def scene_source(cfg: SceneConfig) -> str:
    """How errors name the scene: the shipped file's path, else the file name the loader took the name from."""
    path = resolve_scene_path(cfg.name)
    return str(path) if path.is_file() else f"{cfg.name}.toml"


def _fmt(p) -> str:
    return "[" + ", ".join(f"{v:.2f}" for v in p) + "]"


def target_trajectory(cfg: SceneConfig, town: Town, rng: np.random.Generator) -> PathTrajectory:
    """The target's trajectory from the scene, checked to stay in free space.

    Call it before the model is composed: parked cars standing in a ground
    target's way are removed from ``town`` (:func:`unpark_cars_in_the_way`).

    Raises
    ------
    SceneError
        The waypoint spline passes through static geometry or leaves the
        road network (naming the segment), or no free random walk was found.
    """
    traj, kind = cfg.target.trajectory, cfg.target.kind
    z0 = traj.altitude_m
    town_obstacles = Obstacles.of_town(town)
    if traj.kind == "waypoints":
        pts = np.array([(w[0], w[1], w[2] if len(w) == 3 else z0) for w in traj.waypoints], float)
        if kind == "drone":
            curve, segment = catmull_rom_segments(pts, traj.closed)
        else:
            # a ground target's waypoints trace its lane: a spline through sparse knots would swing it across the
            # kerb beside long straights (1.8 m on chase_car's loop), so the spline only rounds the corners
            knots, parent = split_polyline(pts, traj.closed, _LANE_KNOT_M)
            curve, piece = catmull_rom_segments(knots, traj.closed)
            segment = parent[piece]
        s_of_t = s_from_time_profile(traj.speed_profile, cfg.duration_s)
        path = PathTrajectory(curve, traj.closed, s_of_t)
        if unpark_cars_in_the_way(town, curve, kind, path.driven_length):
            town_obstacles = Obstacles.of_town(town)
        hit = find_collision(curve, kind, town, town_obstacles, path.driven_length)
        if hit is not None:
            i = int(segment[hit.sample])
            j = (i + 1) % len(pts)
            margin = AIR_CLEARANCE_M if kind == "drone" else GROUND_MARGIN_M
            why = "" if hit.solid is None else f" (a {kind} target keeps {margin} m from buildings and trees)"
            raise SceneError(f"{scene_source(cfg)}: target.trajectory.waypoints: segment {i} "
                             f"(waypoint {i} {_fmt(pts[i])} -> waypoint {j} {_fmt(pts[j])}) {hit.what} "
                             f"at {_fmt(hit.point)} m{why}")
        return path
    lane = town.road_width / 4 if kind != "person" else town.road_width / 2 + SIDEWALK_WIDTH_M / 2
    for _ in range(_RANDOM_WALK_TRIES):
        path = random_walk_trajectory(town, rng, traj.cruise_speed_mps, traj.turn_speed_mps, cfg.duration_s,
                                      lane_offset=lane, altitude=z0)
        parked = list(town.parked_cars)
        if unpark_cars_in_the_way(town, path.curve, kind, path.driven_length):
            town_obstacles = Obstacles.of_town(town)
        if find_collision(path.curve, kind, town, town_obstacles, path.driven_length) is None:
            return path
        town.parked_cars = parked  # this walk is refused anyway: leave the layout as it was
        town_obstacles = Obstacles.of_town(town)
    raise SceneError(f"{scene_source(cfg)}: target.trajectory.kind: no random walk of the {kind} target in "
                     f"{_RANDOM_WALK_TRIES} draws stays clear of buildings and trees "
                     "(try another seed or altitude_m)")


def random_walk_trajectory(town: Town, rng: np.random.Generator, cruise: float, turn: float, duration_s: float,
                           lane_offset: float, altitude: float = 0.0) -> PathTrajectory:
    """A seeded no-U-turn random walk on the road grid, ``lane_offset`` m right of the centre lines."""
    nodes = town.random_walk(rng, min_length_m=cruise * duration_s + 40.0)
    lane = offset_right(nodes, lane_offset)
    pts = round_corners(lane, radius=min(6.0, town.road_width), right_radius=0.35 * town.road_width)
    curve = catmull_rom(np.column_stack([pts, np.full(len(pts), altitude)]), closed=False)
    return PathTrajectory(curve, False, s_from_curvature(curve, cruise, turn, _ACCEL_MPS2, duration_s))
