"""Triangle meshes built in code: boxes, cylinders, ellipsoids, quads and polygons with atlas texture coordinates.

A :class:`MeshBuilder` accumulates triangles in one frame; static geometry
of one material is merged into a single builder (then cut into a few
spatial tiles, :mod:`sim.world.tiles`). Every face gets its own vertices (flat shading, per-face
texture coordinates). Texture coordinates address a texture atlas: a
``Rect`` is (u0, v0, u1, v1) in [0, 1], with v = 0 at the image's top row.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

Rect = tuple[float, float, float, float]  # (u0, v0, u1, v1), texture units
FULL: Rect = (0.0, 0.0, 1.0, 1.0)


def rot_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``yaw`` rad."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(pitch: float) -> np.ndarray:
    """(3, 3) rotation about +y by ``pitch`` rad."""
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(roll: float) -> np.ndarray:
    """(3, 3) rotation about +x by ``roll`` rad."""
    c, s = math.cos(roll), math.sin(roll)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _uv_of(rect: Rect, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Map unit coordinates (a along u, b along v, both in [0, 1]) into ``rect``."""
    u0, v0, u1, v1 = rect
    return np.column_stack([u0 + (u1 - u0) * a, v0 + (v1 - v0) * b])


class MeshBuilder:
    """Accumulates triangles with texture coordinates.

    Notes
    -----
    Shapes are added in the builder's frame; ``pos`` and ``rot`` place a
    shape (its centre) in that frame.
    """

    def __init__(self) -> None:
        self._verts: list[np.ndarray] = []
        self._uvs: list[np.ndarray] = []
        self._faces: list[np.ndarray] = []
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def add(self, verts: np.ndarray, uvs: np.ndarray, faces: np.ndarray) -> "MeshBuilder":
        """Append raw triangles: verts (N, 3) m, uvs (N, 2), faces (M, 3) indices into ``verts``."""
        verts = np.asarray(verts, float).reshape(-1, 3)
        self._verts.append(verts)
        self._uvs.append(np.asarray(uvs, float).reshape(-1, 2))
        self._faces.append(np.asarray(faces, np.int64).reshape(-1, 3) + self._n)
        self._n += len(verts)
        return self

    def merge(self, other: "MeshBuilder", pos=(0.0, 0.0, 0.0), rot: np.ndarray | None = None) -> "MeshBuilder":
        """Append ``other``'s triangles, transformed by ``rot`` then ``pos``."""
        if len(other) == 0:
            return self
        v, uv, f = other.arrays()
        if rot is not None:
            v = v @ np.asarray(rot).T
        return self.add(v + np.asarray(pos, float), uv, f)

    def quad(self, corners: np.ndarray, rect: Rect = FULL) -> "MeshBuilder":
        """A quad from 4 corners (counter-clockwise seen from its front), texture ``rect`` corner to corner."""
        uv = _uv_of(rect, np.array([0.0, 1.0, 1.0, 0.0]), np.array([1.0, 1.0, 0.0, 0.0]))
        return self.add(corners, uv, [[0, 1, 2], [0, 2, 3]])

    def ground_rect(self, x0: float, y0: float, x1: float, y1: float, z: float, rect: Rect = FULL,
                    rot90: int = 0) -> "MeshBuilder":
        """An upward-facing axis-aligned rectangle at height ``z``; ``rot90`` quarter-turns of its texture."""
        corners = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
        a = np.array([0.0, 1.0, 1.0, 0.0])
        b = np.array([1.0, 1.0, 0.0, 0.0])
        for _ in range(rot90 % 4):
            a, b = 1.0 - b, a
        return self.add(corners, _uv_of(rect, a, b), [[0, 1, 2], [0, 2, 3]])

    def box(self, half, pos=(0.0, 0.0, 0.0), rot: np.ndarray | None = None, rect: Rect | dict = FULL,
            faces: str = "xXyYzZ") -> "MeshBuilder":
        """A box of half extents ``half`` (3,), m.

        ``rect`` is one rect for every face or a dict by face letter
        (``x``/``X`` the -x/+x faces, and so on, with ``"side"`` as the default
        for x and y faces and ``"top"``/``"bottom"`` for z). ``faces`` lists
        the faces to emit (drop the bottom of things standing on the ground).
        """
        hx, hy, hz = half
        r = np.eye(3) if rot is None else np.asarray(rot)
        p = np.asarray(pos, float)
        # each face: origin corner, u axis, v axis (v points down the texture), so that u x v points outwards
        spec = {
            "X": ((hx, -hy, hz), (0, 2 * hy, 0), (0, 0, -2 * hz)),
            "x": ((-hx, hy, hz), (0, -2 * hy, 0), (0, 0, -2 * hz)),
            "Y": ((hx, hy, hz), (-2 * hx, 0, 0), (0, 0, -2 * hz)),
            "y": ((-hx, -hy, hz), (2 * hx, 0, 0), (0, 0, -2 * hz)),
            "Z": ((-hx, hy, hz), (2 * hx, 0, 0), (0, -2 * hy, 0)),
            "z": ((-hx, -hy, -hz), (2 * hx, 0, 0), (0, 2 * hy, 0)),
        }
        for letter in faces:
            o, du, dv = (np.asarray(a, float) for a in spec[letter])
            if isinstance(rect, dict):
                key = "top" if letter == "Z" else "bottom" if letter == "z" else "side"
                fr = rect.get(letter, rect.get(key, FULL))
            else:
                fr = rect
            corners = np.array([o, o + du, o + du + dv, o + dv])
            uv = _uv_of(fr, np.array([0.0, 1.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0, 1.0]))
            self.add(corners @ r.T + p, uv, [[0, 2, 1], [0, 3, 2]])
        return self

    def cylinder(self, radius: float, half_height: float, pos=(0.0, 0.0, 0.0), rot: np.ndarray | None = None,
                 rect: Rect = FULL, cap_rect: Rect | None = None, segments: int = 12, caps: bool = True,
                 radius_top: float | None = None) -> "MeshBuilder":
        """A cylinder (or frustum with ``radius_top``) along its local z axis."""
        r = np.eye(3) if rot is None else np.asarray(rot)
        p = np.asarray(pos, float)
        rt = radius if radius_top is None else radius_top
        ang = np.linspace(0.0, 2 * np.pi, segments + 1)
        c, s = np.cos(ang), np.sin(ang)
        bottom = np.column_stack([radius * c, radius * s, np.full_like(c, -half_height)])
        top = np.column_stack([rt * c, rt * s, np.full_like(c, half_height)])
        verts = np.vstack([top, bottom])
        uv = np.vstack([_uv_of(rect, ang / (2 * np.pi), np.zeros_like(ang)), _uv_of(rect, ang / (2 * np.pi), np.ones_like(ang))])
        n = segments + 1
        faces = [[i, i + 1 + n, i + 1] for i in range(segments)] + [[i, i + n, i + 1 + n] for i in range(segments)]
        self.add(verts @ r.T + p, uv, faces)
        if caps:
            cr = cap_rect or rect
            for z, rad, flip in ((half_height, rt, False), (-half_height, radius, True)):
                ring = np.column_stack([rad * c[:-1], rad * s[:-1], np.full(segments, z)])
                ring = np.vstack([[0.0, 0.0, z], ring])
                cuv = _uv_of(cr, np.r_[0.5, 0.5 + 0.5 * c[:-1]], np.r_[0.5, 0.5 - 0.5 * s[:-1]])
                f = [[0, 1 + i, 1 + (i + 1) % segments] for i in range(segments)]
                if flip:
                    f = [[a, c_, b] for a, b, c_ in f]
                self.add(ring @ r.T + p, cuv, f)
        return self

    def ellipsoid(self, radii, pos=(0.0, 0.0, 0.0), rot: np.ndarray | None = None, rect: Rect = FULL,
                  segments: int = 12, rings: int = 7, jitter: np.ndarray | None = None) -> "MeshBuilder":
        """A latitude-longitude ellipsoid; ``jitter`` (rings+1, segments+1) scales the radius (lumpy canopies)."""
        r = np.eye(3) if rot is None else np.asarray(rot)
        lon = np.linspace(0.0, 2 * np.pi, segments + 1)
        lat = np.linspace(-np.pi / 2, np.pi / 2, rings + 1)
        la, lo = np.meshgrid(lat, lon, indexing="ij")
        scale = 1.0 if jitter is None else jitter
        pts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1) * scale[..., None] if \
            jitter is not None else np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1)
        pts = pts * np.asarray(radii, float)
        uv = _uv_of(rect, (lo / (2 * np.pi)).ravel(), (1.0 - (la + np.pi / 2) / np.pi).ravel())
        w = segments + 1
        faces = []
        for i in range(rings):
            for j in range(segments):
                a, b = i * w + j, i * w + j + 1
                c_, d = a + w, b + w
                faces += [[a, b, d], [a, d, c_]]
        return self.add(pts.reshape(-1, 3) @ r.T + np.asarray(pos, float), uv, faces)

    def polygon(self, points: np.ndarray, z: float, rect: Rect = FULL, extent: tuple[float, float, float, float] | None = None
                ) -> "MeshBuilder":
        """An upward-facing convex polygon (K, 2) at height ``z``, texture mapped by its bounding box or ``extent``."""
        pts = np.asarray(points, float)
        x0, y0, x1, y1 = extent or (pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())
        a = (pts[:, 0] - x0) / max(x1 - x0, 1e-9)
        b = (y1 - pts[:, 1]) / max(y1 - y0, 1e-9)
        verts = np.column_stack([pts, np.full(len(pts), z)])
        faces = [[0, i, i + 1] for i in range(1, len(pts) - 1)]
        return self.add(verts, _uv_of(rect, a, b), faces)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(verts (N, 3) m, uvs (N, 2), faces (M, 3) int)."""
        if not self._verts:
            return np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 3), np.int64)
        return np.vstack(self._verts), np.vstack(self._uvs), np.vstack(self._faces)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (3,), upper (3,)) corners of the axis-aligned bounding box, m."""
        v = self.arrays()[0]
        return v.min(axis=0), v.max(axis=0)


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of (N, 2) points, (K, 2) (fewer than 3 rows when degenerate)."""
    pts = np.asarray(points, np.float64)
    if len(pts) < 3:
        return pts
    origin = pts.mean(axis=0)  # float32 hulls near the origin keep sub-millimetre precision
    hull = cv2.convexHull((pts - origin).astype(np.float32)).reshape(-1, 2).astype(np.float64) + origin
    if len(hull) >= 3 and _signed_area(hull) < 0:
        hull = hull[::-1]
    return hull


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def offset_polygon(hull: np.ndarray, distance: float) -> np.ndarray:
    """Grow a convex counter-clockwise polygon (K, 2) outward by ``distance`` m (shrink when negative)."""
    prev, nxt = np.roll(hull, 1, axis=0), np.roll(hull, -1, axis=0)
    d1, d2 = hull - prev, nxt - hull
    n1 = np.column_stack([d1[:, 1], -d1[:, 0]])  # outward normals of the incoming and outgoing edges
    n2 = np.column_stack([d2[:, 1], -d2[:, 0]])
    n1 /= np.linalg.norm(n1, axis=1, keepdims=True) + 1e-12
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True) + 1e-12
    bis = n1 + n2
    bis /= np.linalg.norm(bis, axis=1, keepdims=True) + 1e-12
    cos_half = np.maximum(np.einsum("ij,ij->i", bis, n1), 0.3)  # caps the mitre at sharp corners
    out = hull + bis * (distance / cos_half)[:, None]
    if distance < 0:  # a shrink larger than the polygon collapses it towards its centre, never inverts it
        c = hull.mean(axis=0)
        flipped = np.einsum("ij,ij->i", out - c, hull - c) <= 0
        out[flipped] = c + 0.05 * (hull[flipped] - c)
    return out


def sky_dome(radius: float, below_deg: float, rect: Rect, segments: int = 24, rings: int = 10
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A dome seen from inside, from the zenith to ``below_deg`` under the horizon: (verts, uvs, faces).

    Texture v runs from the zenith (0) to the lowest ring (1), u around the azimuth.
    """
    lat = np.radians(np.linspace(90.0, -below_deg, rings + 1))
    lon = np.linspace(0.0, 2 * np.pi, segments + 1)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    verts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1).reshape(-1, 3) * radius
    uv = _uv_of(rect, (lo / (2 * np.pi)).ravel(), np.repeat(np.linspace(0.0, 1.0, rings + 1), segments + 1))
    w = segments + 1
    faces = []
    for i in range(rings):
        for j in range(segments):
            a, b = i * w + j, i * w + j + 1
            faces += [[a, b, b + w], [a, b + w, a + w]]  # counter-clockwise seen from the centre
    return verts, uv, np.array(faces)


def extrude_profile(mb: MeshBuilder, profile_xz: np.ndarray, half_width: float, side_rect: Rect,
                    edge_rects: list[Rect], y0: float = 0.0) -> MeshBuilder:
    """Extrude a convex side profile (K, 2) of (x, z) points, counter-clockwise seen from +y, across y.

    The two side faces are fans mapped by the profile's bounding box into
    ``side_rect``; edge ``k`` (from point k to k+1) becomes a quad across the
    width mapped to ``edge_rects[k]``.
    """
    p = np.asarray(profile_xz, float)
    k = len(p)
    x0, z0 = p.min(axis=0)
    x1, z1 = p.max(axis=0)
    a = (p[:, 0] - x0) / (x1 - x0)
    b = (z1 - p[:, 1]) / (z1 - z0)
    for sign in (1.0, -1.0):
        verts = np.column_stack([p[:, 0], np.full(k, y0 + sign * half_width), p[:, 1]])
        # seen from +y, counter-clockwise in (x, z) is clockwise: flip the fan for the +y face
        fan = [[0, i + 1, i] for i in range(1, k - 1)] if sign > 0 else [[0, i, i + 1] for i in range(1, k - 1)]
        mb.add(verts, _uv_of(side_rect, a, b), fan)  # same u on both sides: seams line up across the car
    for i in range(k):
        q0, q1 = p[i], p[(i + 1) % k]
        corners = np.array([[q0[0], y0 - half_width, q0[1]], [q1[0], y0 - half_width, q1[1]],
                            [q1[0], y0 + half_width, q1[1]], [q0[0], y0 + half_width, q0[1]]])
        uv = _uv_of(edge_rects[i], np.array([0.0, 0.0, 1.0, 1.0]), np.array([1.0, 0.0, 0.0, 1.0]))
        mb.add(corners, uv, [[0, 2, 1], [0, 3, 2]])
    return mb
