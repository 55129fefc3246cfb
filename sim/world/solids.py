"""The one model of the town's solids: boxes, cylinders and ellipsoids, named.

Four users share it (docs/design.md, "one model of the solids"): the
target's route planner (:mod:`sim.world.routes`), the safety envelope's
airspace (:mod:`sim.world.airspace`), the strike check and the loader's
start-position check (:mod:`sim.world.strike`). The visual meshes of
:mod:`sim.world.town_mesh` are for pictures only; the solids here follow
their outlines (the same constants), slightly generous where a mesh is
lumpy. Every point-inside test goes through :meth:`Obstacles.inside`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .layout import Prop, Town

# Bounding box of each target kind in its body frame: half extents (x forward, y left, z up), m, and the
# height of the box centre above the body origin, m (cars and people stand on the ground; drones are centred).
TARGET_BOUNDS: dict[str, tuple[tuple[float, float, float], float]] = {
    "car": ((2.25, 0.95, 0.8), 0.8), "person": ((0.25, 0.3, 0.9), 0.9), "drone": ((0.4, 0.4, 0.12), 0.0)}
# Static geometry as sim.world builds it from the layout.
_ROOF_OVERHANG_M = 0.15  # roof slab beyond the facade on each side, m
_ROOF_THICKNESS_M = 0.3  # roof slab on top of the building's height, m
_TRUNK_RADIUS_M = 0.18  # m
_CANOPY_FLATTEN = 0.85  # canopy vertical / horizontal radius
_CANOPY_RAISE = 0.7  # canopy centre above the trunk top, in canopy radii
_PARKED_HALF_M = (2.2, 0.9, 0.8)  # parked car bounding half extents, m (origin on the ground)
# Street furniture (sim.world.town_mesh.props) in the prop's frame (+x faces the road), m:
# boxes (centre x, y, z, half x, y, z) and upright cylinders (x, y, radius, bottom, top).
_PROP_BOXES: dict[str, tuple[tuple[float, ...], ...]] = {
    "lamp": ((0.725, 0.0, 5.915, 0.775, 0.12, 0.075),),  # arm and head, from the pole to 1.5 m over the road
    "sign": ((0.05, 0.0, 2.45, 0.02, 0.3, 0.3),),  # the sign's face
    "bench": ((-0.0125, 0.0, 0.475, 0.2325, 0.9, 0.475),),  # seat, back rest and legs
    "bin": (),
    "bus_stop": ((0.0, 0.0, 1.25, 0.7, 1.6, 1.25),),  # roof, glass, posts and bench
}
_PROP_CYLINDERS: dict[str, tuple[tuple[float, ...], ...]] = {
    "lamp": ((0.0, 0.0, 0.08, 0.0, 6.0), (0.0, 0.0, 0.15, 0.0, 0.4)),  # pole (tapers 0.07 -> 0.05) and its base
    "sign": ((0.0, 0.0, 0.04, 0.0, 2.6),),  # pole
    "bench": (),
    "bin": ((0.0, 0.0, 0.27, 0.0, 0.96),),  # bin and lid
    "bus_stop": (),
}
KINDS = ("building", "parked car", "trunk", "canopy", "street prop")  # what each solid can be


def _prop_solids(p: Prop) -> tuple[list[tuple[float, ...]], list[tuple[float, ...]]]:
    """World boxes (cx, cy, cz, hx, hy, hz, yaw) and cylinders (x, y, r, bottom, top) of one prop."""
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    boxes = [(p.center[0] + c * x - s * y, p.center[1] + s * x + c * y, z, hx, hy, hz, p.yaw)
             for x, y, z, hx, hy, hz in _PROP_BOXES[p.kind]]
    cylinders = [(p.center[0] + c * x - s * y, p.center[1] + s * x + c * y, r, lo, hi)
                 for x, y, r, lo, hi in _PROP_CYLINDERS[p.kind]]
    return boxes, cylinders


@dataclass(frozen=True)
class Obstacles:
    """The town's static geometry as simple solids, for point-inside tests.

    Attributes
    ----------
    boxes : ndarray, shape (B, 7)
        Centre x, y, z, half extents x, y, z (m) and yaw (rad) of buildings
        (roof included), parked cars and street furniture.
    cylinders : ndarray, shape (C, 5)
        Axis x, y, radius, bottom z and top z of tree trunks and poles, m.
    ellipsoids : ndarray, shape (E, 6)
        Centre x, y, z and radii x, y, z of tree canopies, m.
    names : list of str
        What each solid is, boxes then cylinders then ellipsoids.
    kinds : tuple of str
        Each solid's kind (one of :data:`KINDS`), in the order of ``names``;
        empty: every solid is a "building" (hand-made obstacles in tests).
    """

    boxes: np.ndarray
    cylinders: np.ndarray
    ellipsoids: np.ndarray
    names: list[str]
    kinds: tuple[str, ...] = ()
    _cos: np.ndarray = field(init=False, repr=False, compare=False)
    _sin: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.boxes) + len(self.cylinders) + len(self.ellipsoids)
        if len(self.names) != n or (self.kinds and len(self.kinds) != n):
            raise ValueError(f"{n} solids but {len(self.names)} names and {len(self.kinds)} kinds")
        if not self.kinds:
            object.__setattr__(self, "kinds", ("building",) * n)
        object.__setattr__(self, "_cos", np.cos(self.boxes[:, 6]))
        object.__setattr__(self, "_sin", np.sin(self.boxes[:, 6]))

    @classmethod
    def of_town(cls, town: Town) -> "Obstacles":
        """Buildings with their roofs, parked cars, street furniture, tree trunks and canopies of ``town``."""
        boxes, box_names, box_kinds = [], [], []
        for i, b in enumerate(town.buildings):
            height = b.size[2] + _ROOF_THICKNESS_M
            boxes.append((b.center[0], b.center[1], height / 2, b.size[0] / 2 + _ROOF_OVERHANG_M,
                          b.size[1] / 2 + _ROOF_OVERHANG_M, height / 2, 0.0))
            box_names.append(f"building {i} (centre ({b.center[0]:.1f}, {b.center[1]:.1f}), {height:.1f} m tall)")
            box_kinds.append("building")
        for i, pc in enumerate(town.parked_cars):
            hx, hy, hz = _PARKED_HALF_M
            boxes.append((pc.center[0], pc.center[1], hz, hx, hy, hz, pc.yaw))
            box_names.append(f"parked car {i} (centre ({pc.center[0]:.1f}, {pc.center[1]:.1f}))")
            box_kinds.append("parked car")
        cylinders, cyl_names, cyl_kinds, ellipsoids, canopy_names = [], [], [], [], []
        for i, tr in enumerate(town.trees):
            cylinders.append((tr.center[0], tr.center[1], _TRUNK_RADIUS_M, 0.0, tr.trunk_height))
            cyl_names.append(f"tree {i} trunk (at ({tr.center[0]:.1f}, {tr.center[1]:.1f}))")
            cyl_kinds.append("trunk")
            r = tr.canopy_radius
            ellipsoids.append((tr.center[0], tr.center[1], tr.trunk_height + _CANOPY_RAISE * r,
                               r, r, _CANOPY_FLATTEN * r))
            canopy_names.append(f"tree {i} canopy (at ({tr.center[0]:.1f}, {tr.center[1]:.1f}), "
                                f"{tr.trunk_height + (_CANOPY_RAISE + _CANOPY_FLATTEN) * r:.1f} m tall)")
        for i, p in enumerate(town.props):
            name = f"street {p.kind.replace('_', ' ')} {i} (at ({p.center[0]:.1f}, {p.center[1]:.1f}))"
            pb, pcyl = _prop_solids(p)
            boxes += pb
            cylinders += pcyl
            box_names += [name] * len(pb)
            cyl_names += [name] * len(pcyl)
            box_kinds += ["street prop"] * len(pb)
            cyl_kinds += ["street prop"] * len(pcyl)
        return cls(boxes=np.array(boxes, float).reshape(-1, 7), cylinders=np.array(cylinders, float).reshape(-1, 5),
                   ellipsoids=np.array(ellipsoids, float).reshape(-1, 6), names=box_names + cyl_names + canopy_names,
                   kinds=tuple(box_kinds + cyl_kinds + ["canopy"] * len(ellipsoids)))

    def __len__(self) -> int:
        return len(self.names)

    def footprint_radius(self) -> np.ndarray:
        """(N,) horizontal bounding radius of each solid around its centre, m."""
        return np.concatenate([np.hypot(self.boxes[:, 3], self.boxes[:, 4]), self.cylinders[:, 2],
                               np.maximum(self.ellipsoids[:, 3], self.ellipsoids[:, 4])])

    def centres_xy(self) -> np.ndarray:
        """(N, 2) horizontal centre of each solid, m."""
        return np.concatenate([self.boxes[:, :2], self.cylinders[:, :2], self.ellipsoids[:, :2]])

    def z_range(self) -> np.ndarray:
        """(N, 2) lowest and highest z of each solid, m."""
        b, c, e = self.boxes, self.cylinders, self.ellipsoids
        return np.concatenate([np.column_stack([b[:, 2] - b[:, 5], b[:, 2] + b[:, 5]]), c[:, 3:5],
                               np.column_stack([e[:, 2] - e[:, 5], e[:, 2] + e[:, 5]])])

    def mask(self, skip_kinds: tuple[str, ...] = ()) -> np.ndarray:
        """(N,) whether each solid counts: its kind is not in ``skip_kinds``, bool."""
        unknown = set(skip_kinds) - set(KINDS)
        if unknown:
            raise ValueError(f"unknown solid kinds {sorted(unknown)}; known: {KINDS}")
        return np.array([k not in skip_kinds for k in self.kinds], bool)

    def inside(self, pts: np.ndarray, solid: np.ndarray, margin: float) -> np.ndarray:
        """Whether each point lies inside its row's solid grown by ``margin``: the one point-inside test.

        Parameters
        ----------
        pts : ndarray, shape (P, K, 3)
            World points, m; row ``p`` is tested against solid ``solid[p]``.
        solid : ndarray of int, shape (P,)
            Indices into :attr:`names`.
        margin : float
            Growth of every solid, m: box half extents, cylinder radius and
            ends, and ellipsoid radii each grow by it.

        Returns
        -------
        ndarray of bool, shape (P, K)
        """
        inside = np.zeros(pts.shape[:2], bool)
        nb, nc = len(self.boxes), len(self.cylinders)
        kind_box = solid < nb
        kind_cyl = (solid >= nb) & (solid < nb + nc)
        kind_ell = solid >= nb + nc
        if kind_box.any():
            i = solid[kind_box]
            inside[kind_box] = in_boxes(pts[kind_box], self.boxes[i], self._cos[i], self._sin[i], margin)
        if kind_cyl.any():
            cy = self.cylinders[solid[kind_cyl] - nb]
            p = pts[kind_cyl]
            rho = np.hypot(p[..., 0] - cy[:, None, 0], p[..., 1] - cy[:, None, 1])
            inside[kind_cyl] = ((rho < cy[:, None, 2] + margin) & (p[..., 2] > cy[:, None, 3] - margin)
                                & (p[..., 2] < cy[:, None, 4] + margin))
        if kind_ell.any():
            el = self.ellipsoids[solid[kind_ell] - nb - nc]
            q = (pts[kind_ell] - el[:, None, :3]) / (el[:, None, 3:6] + margin)
            inside[kind_ell] = np.einsum("pkd,pkd->pk", q, q) < 1.0
        return inside

    def which(self, points: np.ndarray, margin: float = 0.0, skip_kinds: tuple[str, ...] = ()) -> np.ndarray:
        """Which solid, grown by ``margin`` m, contains each world point (N, 3): (N,) lowest index, -1 for none."""
        points = np.atleast_2d(np.asarray(points, float))
        out = np.full(len(points), -1, np.int64)
        if not len(self.names):
            return out
        dist = np.linalg.norm(points[:, None, :2] - self.centres_xy()[None], axis=2)
        near = (dist < self.footprint_radius()[None] + margin) & self.mask(skip_kinds)[None]
        pi, si = np.nonzero(near)  # row-major: each point's candidates in increasing solid index
        if not len(pi):
            return out
        hit = self.inside(points[pi][:, None, :], si, margin)[:, 0]
        pi, si = pi[hit], si[hit]
        first = np.unique(pi, return_index=True)[1]
        out[pi[first]] = si[first]
        return out

    def first_hit(self, centres: np.ndarray, yaws: np.ndarray, cloud: np.ndarray, margin: float,
                  reach: float, skip_kinds: tuple[str, ...] = ()) -> tuple[int, int, np.ndarray] | None:
        """The first pose whose point cloud enters a solid grown by ``margin``.

        Parameters
        ----------
        centres : ndarray, shape (S, 3)
            Target body origins along the path, m.
        yaws : ndarray, shape (S,)
            Target headings, rad.
        cloud : ndarray, shape (K, 3)
            Points of the target in its body frame, m.
        margin : float
            Clearance the target must keep, m.
        reach : float
            Horizontal radius of ``cloud`` around the body origin, m.
        skip_kinds : tuple of str
            Kinds of solid (:data:`KINDS`) that do not count.

        Returns
        -------
        (pose index, solid index, world point) or None
        """
        radius = self.footprint_radius()
        if len(radius) == 0:
            return None
        dist = np.linalg.norm(centres[:, None, :2] - self.centres_xy()[None], axis=2)
        near = dist < radius[None] + reach + margin
        if skip_kinds:
            near &= self.mask(skip_kinds)[None]
        pose_idx, solid_idx = np.nonzero(near)
        if len(pose_idx) == 0:
            return None
        c, s = np.cos(yaws[pose_idx]), np.sin(yaws[pose_idx])
        # (P, K, 3) world points of each candidate pose
        pts = np.stack([c[:, None] * cloud[None, :, 0] - s[:, None] * cloud[None, :, 1],
                        s[:, None] * cloud[None, :, 0] + c[:, None] * cloud[None, :, 1],
                        np.broadcast_to(cloud[None, :, 2], (len(pose_idx), len(cloud)))], axis=2)
        pts += centres[pose_idx][:, None, :]
        inside = self.inside(pts, solid_idx, margin)
        hit = inside.any(axis=1)
        if not hit.any():
            return None
        rows = np.flatnonzero(hit)
        first = rows[np.argmin(pose_idx[rows])]
        point = pts[first][np.argmax(inside[first])]
        return int(pose_idx[first]), int(solid_idx[first]), point


def in_boxes(pts: np.ndarray, boxes: np.ndarray, cos: np.ndarray, sin: np.ndarray, margin: float) -> np.ndarray:
    """Whether points lie inside yawed boxes grown by ``margin``.

    Parameters
    ----------
    pts : ndarray, shape (P, K, 3)
        World points, m; row ``p`` is tested against box ``p``.
    boxes : ndarray, shape (P, 7)
        Centre x, y, z, half extents x, y, z (m) and yaw (rad).
    cos, sin : ndarray, shape (P,)
        Cosine and sine of each box's yaw.
    margin : float
        Growth of each half extent, m.

    Returns
    -------
    ndarray of bool, shape (P, K)
    """
    rel = pts - boxes[:, None, :3]
    cb, sb = cos[:, None], sin[:, None]
    lx = cb * rel[..., 0] + sb * rel[..., 1]
    ly = -sb * rel[..., 0] + cb * rel[..., 1]
    return ((np.abs(lx) < boxes[:, None, 3] + margin) & (np.abs(ly) < boxes[:, None, 4] + margin)
            & (np.abs(rel[..., 2]) < boxes[:, None, 5] + margin))


def box_surface_points(half: tuple[float, float, float], centre_z: float, step: float) -> np.ndarray:
    """Points on the surface of a box, at most ``step`` m apart, (K, 3) m, in the body frame."""
    axes = [np.linspace(-h, h, max(int(np.ceil(2 * h / step)) + 1, 2)) for h in half]
    out = []
    for fixed in range(3):
        a, b = [axes[k] for k in range(3) if k != fixed]
        ga, gb = np.meshgrid(a, b, indexing="ij")
        for sign in (-1.0, 1.0):
            face = np.zeros((ga.size, 3))
            face[:, [k for k in range(3) if k != fixed]] = np.column_stack([ga.ravel(), gb.ravel()])
            face[:, fixed] = sign * half[fixed]
            out.append(face)
    pts = np.unique(np.round(np.vstack(out), 9), axis=0)
    pts[:, 2] += centre_z
    return pts
