"""Straight flights into the town's solids for the strike tests: where to start, and the exact contact."""

from __future__ import annotations

import math

import numpy as np

from sim.world.solids import Obstacles
from sim.world.strike import StrikeCheck

RUN_UP_M = 3.0  # from the vehicle's reach to the solid's surface at the start, m
CLEAR_M = 0.3  # nothing else comes this close along the line before the aimed solid


def level(yaw: float) -> np.ndarray:
    """Body-to-world rotation (3, 3) of a level vehicle heading ``yaw`` rad."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def clearance_of(ob: Obstacles, i: int, pts: np.ndarray) -> float:
    """Signed clearance of the points (K, 3) from solid ``i``'s exact shape: < 0 when one is inside, m-like."""
    nb, nc = len(ob.boxes), len(ob.cylinders)
    if i < nb:
        cx, cy, cz, hx, hy, hz, yaw = ob.boxes[i]
        c, s = math.cos(yaw), math.sin(yaw)
        rel = pts - [cx, cy, cz]
        lx, ly = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
        return float(np.max([np.abs(lx) - hx, np.abs(ly) - hy, np.abs(rel[:, 2]) - hz], axis=0).min())
    if i < nb + nc:
        x, y, r, lo, hi = ob.cylinders[i - nb]
        rho = np.hypot(pts[:, 0] - x, pts[:, 1] - y)
        return float(np.max([rho - r, lo - pts[:, 2], pts[:, 2] - hi], axis=0).min())
    e = ob.ellipsoids[i - nb - nc]
    q = (pts - e[:3]) / e[3:6]
    return float((np.sqrt(np.einsum("kd,kd->k", q, q)) - 1.0).min())


def approach(ob: Obstacles, target_box: np.ndarray | None, kind: str, ext: np.ndarray, *, height: float | None = None,
             run_up: float = RUN_UP_M):
    """The first solid of ``kind`` (in index order) with a clear straight approach: (index, start (3,), yaw rad).

    The vehicle (extent ``ext`` (K, 3)) flies level along its heading at
    ``height`` m (default: 4 m at a building side, 1 m at a parked car's
    long side, 1.2 m at a trunk, a canopy's centre height); at the start its
    reach is ``run_up`` m from the solid, and along the line no other solid
    and not the parked target (``target_box`` (1, 7), if any) comes within
    :data:`CLEAR_M` before it.
    """
    guard = StrikeCheck(ob, ext, ["the target"], ["target"], ground=False, margin_m=CLEAR_M)
    exact = StrikeCheck(ob, ext, ground=False)
    one_point = StrikeCheck(ob, np.zeros((1, 3)), ground=False)
    centres, z_range = ob.centres_xy(), ob.z_range()
    nb, nc = len(ob.boxes), len(ob.cylinders)
    for i in (j for j, k in enumerate(ob.kinds) if k == kind):
        if kind == "building":
            z, yaws = height or 4.0, [0.0, math.pi / 2, math.pi, -math.pi / 2]
            if z_range[i, 1] < z + 2.0:
                continue
        elif kind == "parked car":
            z, yaw0 = height or 1.0, float(ob.boxes[i, 6])
            yaws = [yaw0 + math.pi / 2, yaw0 - math.pi / 2]  # at its long side
        elif kind == "trunk":
            z, yaws = height or 1.2, [k * math.pi / 4 for k in range(8)]
        else:
            z, yaws = height or float(ob.ellipsoids[i - nb - nc, 2]), [k * math.pi / 4 for k in range(8)]
        for yaw in yaws:
            u = np.array([math.cos(yaw), math.sin(yaw), 0.0])
            centre = np.array([*centres[i], z])
            # the surface along the line, from the centre outwards
            s = np.arange(0.0, 30.0, 0.01)
            inside = np.array([one_point.check(0.0, centre - d * u, np.eye(3)) is not None for d in s])
            if not inside[0]:
                continue
            surface = s[np.argmin(inside)]
            start = centre - (surface + exact.reach + run_up) * u
            rot = level(yaw)
            first = None
            for d in np.arange(0.0, run_up + exact.reach + 0.2, 0.02):
                hit = guard.check(0.0, start + d * u, rot, target_box)
                if hit is not None:
                    first = hit.what
                    break
            if first == ob.names[i]:
                return i, start, yaw
    raise AssertionError(f"no clear approach to any {kind} in the town")
