"""Per-frame ground truth: projected target box, visibility (ray casting or segmentation), pose and velocity."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from scenes.loader import SceneError

from .camera import CameraRenderer, Intrinsics, project
from ..world.meshes import convex_hull_2d
from ..world.spec import VEHICLE_GROUP
from ..world.trajectory import TargetState

_RING = 16  # samples around round geoms
_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)  # plain int: comparing arrays with the enum object is slow
VISIBILITY_RAYS = 256  # rays per frame at most: a grid over the target's angular extent
# a hit this close before the target's surface (met by the same ray, cast at the target alone) is that surface:
# only rounding, since both casts meet the same triangle; a car touching the target is in front of it
_RAY_SLACK_M = 1e-5  # m
_RAY_SLACK_REL = 1e-7  # ... plus this fraction of the distance
_MAX_HIDDEN = 4  # rounds of seeing through primitive geoms that enclose the camera
_MAX_PASSES = 16  # faces one ray may pass that the renderer does not draw (culled back faces, inside the near plane)
_PASS_STEP_M = 1e-4  # a re-cast ray starts this far past the face it passed, m
_MAX_TAN = 4.0  # the grid's half-extent is capped at tan(76 deg) (a target reaching behind the camera)
NEAR_M = 0.05  # the box is of the target's part beyond this depth, m; in frame means its centre is beyond it too


def _unit_sphere(n_lon: int = _RING, n_lat: int = 9) -> np.ndarray:
    lon = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat)
    lo, la = np.meshgrid(lon, lat)
    return np.column_stack([(np.cos(la) * np.cos(lo)).ravel(), (np.cos(la) * np.sin(lo)).ravel(), np.sin(la).ravel()])


def geom_surface_points(gtype: int, size: np.ndarray, mesh_vertices: np.ndarray | None = None) -> np.ndarray:
    """Points on a geom's surface, in the geom frame, shape (N, 3), m.

    Boxes give their corners; round shapes a dense ring/sphere sampling,
    scaled out by 1/cos(pi/16) so the polygon encloses the true outline;
    meshes their vertices (``mesh_vertices``, in the geom frame).
    """
    if gtype == mujoco.mjtGeom.mjGEOM_MESH:
        if mesh_vertices is None:
            raise ValueError("a mesh geom needs its vertices")
        return np.asarray(mesh_vertices, float)
    out = 1.0 / np.cos(np.pi / _RING)
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        sx, sy, sz = size
        return np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return _unit_sphere() * size[0] * out
    if gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return _unit_sphere() * size[:3] * out
    ang = np.linspace(0, 2 * np.pi, _RING, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(_RING)]) * size[0] * out
    if gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return np.vstack([ring + [0, 0, size[1]], ring - [0, 0, size[1]]])
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        cap = _unit_sphere() * size[0] * out
        return np.vstack([cap + [0, 0, size[1]], cap - [0, 0, size[1]]])
    raise ValueError(f"no surface sampling for geom type {gtype}")


def points_inside_geom(gtype: int, size: np.ndarray, local: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """(N,) whether points in a geom's frame lie strictly inside a primitive geom (by ``tol`` m), bool.

    Meshes (and planes, height fields) report False: a mesh that encloses the
    camera is seen through face by face instead (:meth:`GroundTruth._cast`),
    since one merged mesh (or one tile of it) holds many of a town's canopies
    and hiding it whole would hide the other trees too.
    """
    p = np.atleast_2d(local)
    if gtype == mujoco.mjtGeom.mjGEOM_BOX:
        return np.all(np.abs(p) < size[:3] - tol, axis=1)
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.linalg.norm(p, axis=1) < size[0] - tol
    if gtype == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return np.sum((p / (size[:3] - tol)) ** 2, axis=1) < 1.0
    if gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return (np.hypot(p[:, 0], p[:, 1]) < size[0] - tol) & (np.abs(p[:, 2]) < size[1] - tol)
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(p[:, 2], -size[1], size[1])
        return np.linalg.norm(p - np.column_stack([np.zeros((len(p), 2)), z]), axis=1) < size[0] - tol
    return np.zeros(len(p), bool)


def clip_to_rect(polygon: np.ndarray, size: np.ndarray) -> np.ndarray:
    """A convex polygon (K, 2) clipped to the rectangle [0, w] x [0, h] (``size`` = (w, h)), (M, 2).

    One pass per border (Sutherland-Hodgman); fewer than 3 points in, the
    points inside are returned (a degenerate outline: a segment or a point).
    """
    poly = np.asarray(polygon, float)
    if len(poly) < 3:
        keep = np.all((poly >= 0) & (poly <= size), axis=1)
        return poly[keep]
    for axis, bound, sign in ((0, 0.0, 1.0), (0, size[0], -1.0), (1, 0.0, 1.0), (1, size[1], -1.0)):
        if not len(poly):
            break
        d = sign * (poly[:, axis] - bound)  # >= 0: on the image's side of this border
        nxt, dn = np.roll(poly, -1, axis=0), np.roll(d, -1)
        out = []
        for a, b, da, db in zip(poly, nxt, d, dn):
            if da >= 0:
                out.append(a)
            if (da >= 0) != (db >= 0):  # the edge crosses the border
                out.append(a + (da / (da - db)) * (b - a))
        poly = np.array(out).reshape(-1, 2)
    return poly


def view_basis(forward: np.ndarray, up_hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and forward unit vectors of a view looking along ``forward`` (world frame).

    ``up_hint`` (default world z, or world x when looking straight up or
    down) fixes the roll.
    """
    f = np.asarray(forward, float) / max(float(np.linalg.norm(forward)), 1e-12)
    hint = np.array([0.0, 0.0, 1.0]) if up_hint is None else np.asarray(up_hint, float)
    right = np.cross(f, hint)
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(f, [1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    return right, np.cross(right, f), f


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth of one frame.

    Attributes
    ----------
    box : ndarray, shape (4,)
        x, y, w, h of the projected target clipped to the image, 1-based px
        (the UAV123 convention); NaN when nothing of it projects into view.
    box_unclipped : ndarray, shape (4,)
        The same before clipping.
    in_frame : bool
        The target's centre is in front of the camera and inside the image.
    visible_fraction : float
        Visible part of the target's projected outline, 0-1 (by ray casting
        or a low-res segmentation pass); NaN when not measured this frame.
    position, velocity : ndarray, shape (3,)
        Target pose origin and velocity, world frame, m and m/s.
    yaw : float
        Target heading, rad.
    distance : float
        Camera-to-target-centre distance, m.
    """

    box: np.ndarray
    box_unclipped: np.ndarray
    in_frame: bool
    visible_fraction: float
    position: np.ndarray
    velocity: np.ndarray
    yaw: float
    distance: float


class TargetNotInView(SceneError):
    """The scene's first frame holds no target to start a tracker on."""


def initial_box(truth: FrameTruth, source: str) -> tuple[float, float, float, float]:
    """The box a tracker starts on: frame 0's truth box, refused when it is not a box of the target seen.

    Parameters
    ----------
    truth : FrameTruth
        Frame 0's truth.
    source : str
        The scene (its file), named in the error.

    Returns
    -------
    box : tuple of 4 float
        x, y, w, h, 1-based px.

    Raises
    ------
    TargetNotInView
        Nothing of the target projects into the image, or the part that
        does is wholly hidden (a tracker started there would learn the
        occluder): the scene's start must be changed, no tracker is to blame.
    """
    box = np.asarray(truth.box, float)
    where = f"{source}: frame 0 (t = 0 s)"
    if not (np.all(np.isfinite(box)) and box[2] > 0 and box[3] > 0):
        raise TargetNotInView(f"{where}: the target is not in the camera's view (at {truth.distance:.1f} m), so no "
                              "tracker can start on it; move vehicle.start_pos_m or aim the gimbal at it")
    if truth.visible_fraction == 0.0:  # NaN: not measured, the box stands
        raise TargetNotInView(f"{where}: the target is in view but wholly hidden, so no tracker can start on it; "
                              "move vehicle.start_pos_m")
    return tuple(float(v) for v in box)


class GroundTruth:
    """Projects the target's geometry each frame and measures how much of it is occluded.

    Parameters
    ----------
    model : MjModel
    target_body : int
    target_geoms : ndarray of int
        Every geom of the target (all its bodies).
    truth_camera_id : int
        A spare camera that the segmentation method re-aims at the target
        and zooms to it each frame, so occlusion is measured at a useful
        resolution however small the target is on screen.
    intrinsics : Intrinsics
        Full-resolution camera intrinsics.
    visibility_size : (int, int) or None
        (width, height) of the segmentation pass; None disables visibility.
    visibility : {"rays", "segmentation"}
        How the visible fraction is measured: rays from the camera to
        samples on the target's surface (default), or the segmentation pass.
    n_rays : int
        Rays per frame for the ray method: a grid of about this many cells
        over the target's angular extent, cast at the target alone (its
        outline) and then, for the cells on the outline, at the whole scene.
    """

    def __init__(self, model: mujoco.MjModel, target_body: int, target_geoms: np.ndarray, truth_camera_id: int,
                 intrinsics: Intrinsics, visibility_size: tuple[int, int] | None = (160, 120),
                 visibility: Literal["rays", "segmentation"] = "rays", n_rays: int = VISIBILITY_RAYS) -> None:
        if visibility not in ("rays", "segmentation"):
            raise ValueError(f"visibility must be 'rays' or 'segmentation', got {visibility!r}")
        self.K = intrinsics
        self.target_body = target_body
        self.target_geoms = np.asarray(target_geoms)
        self.visibility = visibility if visibility_size is not None else None
        per_geom, local_geom = [], []
        for g in self.target_geoms:
            verts = None
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = int(model.geom_dataid[g])
                v0 = int(model.mesh_vertadr[mesh])
                verts = model.mesh_vert[v0:v0 + int(model.mesh_vertnum[mesh])]
            local = geom_surface_points(int(model.geom_type[g]), model.geom_size[g], verts)
            local_geom.append(local)
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            per_geom.append(local @ rot.reshape(3, 3).T + model.geom_pos[g])
        self.points_body = np.vstack(per_geom)  # (N, 3) in the target body frame, moving parts at rest
        # moving parts (limbs, propellers) are posed per frame: keep each sample in its own geom's frame
        self._points_geom = np.vstack(local_geom)
        self._point_geom = np.repeat(self.target_geoms, [len(p) for p in per_geom])
        ends = np.cumsum([len(p) for p in per_geom])
        self._geom_spans = list(zip((ends - np.diff(ends, prepend=0)).tolist(), ends.tolist()))  # each geom's rows
        centre = 0.5 * (self.points_body.min(axis=0) + self.points_body.max(axis=0))
        self.centre_body = centre
        self._model = model
        self._truth_cam = truth_camera_id
        self._seg = None
        self._seg_size = visibility_size or (160, 120)
        self._init_rays(model, n_rays)

    def _init_rays(self, model: mujoco.MjModel, n_rays: int) -> None:
        """The ray grid's size and buffers, the geom flags and groups the casts use."""
        if n_rays < 4:
            raise ValueError(f"n_rays must be >= 4, got {n_rays}")
        self.n_rays = int(n_rays)  # rays per frame, at most (the grid over the target's angular extent)
        self._is_target = np.zeros(model.ngeom + 1, bool)  # index -1 (no hit) lands on the spare last entry
        self._is_target[self.target_geoms] = True
        self._is_mesh = np.append(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH, False)
        self.znear = float(model.vis.map.znear * model.stat.extent)  # the renderer's near clipping plane, m
        self._geomgroup = np.ones(mujoco.mjNGROUP, np.uint8)
        self._geomgroup[VEHICLE_GROUP] = 0  # the camera's own airframe, hidden from it as in the render
        self._ray_id = np.empty(self.n_rays, np.int32)
        self._ray_dist = np.empty(self.n_rays)
        self._ray_vec = np.empty((self.n_rays, 3))
        self._ray_normal = np.empty((self.n_rays, 3))  # surface normal at each hit
        self._target_id = np.empty(self.n_rays, np.int32)
        self._target_dist = np.empty(self.n_rays)
        self._one_normal = np.empty(3)
        # a spare group no ray sees: geoms around the camera are moved there (the renderer culls their inner
        # faces), and the target alone is moved there for the cast that finds its outline
        self._hidden_group = mujoco.mjNGROUP - 1
        self._geomgroup[self._hidden_group] = 0
        self._only_hidden = np.zeros(mujoco.mjNGROUP, np.uint8)
        self._only_hidden[self._hidden_group] = 1
        if np.any(model.geom_group == self._hidden_group) and self.visibility is not None:
            raise ValueError(f"visibility needs geom group {self._hidden_group} free (the model uses it)")
        self._model_groups = model.geom_group.copy()

    def _cast(self, data: mujoco.MjData, cam_pos: np.ndarray, n: int, cutoff: float, forward: np.ndarray) -> None:
        """Cast the first ``n`` rays of ``self._ray_vec`` from ``cam_pos`` into the id and distance buffers.

        A ray passes what the renderer does not draw, and is re-cast from just
        beyond it: a mesh face seen from behind (back faces are culled, so a
        camera inside a merged canopy sees out of it) and any surface nearer
        than the near clipping plane (depth along ``forward`` under
        ``self.znear``: a camera a few cm from a canopy's clump sees through it).
        """
        m, vec = self._model, self._ray_vec[:n]
        mujoco.mj_multiRay(m, data, cam_pos, vec.reshape(-1), self._geomgroup, 1, -1,
                           self._ray_id[:n], self._ray_dist[:n], self._ray_normal[:n].reshape(-1), n, cutoff)
        ids, dist = self._ray_id[:n], self._ray_dist[:n]
        cos = vec @ forward  # depth per metre along each ray
        near = np.where(cos > 1e-9, self.znear / np.maximum(cos, 1e-9), 0.0)  # distance to the near plane, m
        undrawn = self._undrawn(ids, dist, np.einsum("ij,ij->i", self._ray_normal[:n], vec), near)
        gid = np.empty(1, np.int32)
        for r in np.flatnonzero(undrawn):
            travelled = float(dist[r])
            for _ in range(_MAX_PASSES):
                travelled = max(travelled + _PASS_STEP_M, float(near[r]))
                d = mujoco.mj_ray(m, data, cam_pos + travelled * vec[r], vec[r], self._geomgroup, 1, -1, gid,
                                  self._one_normal)
                if d < 0:
                    ids[r], dist[r] = -1, -1.0
                    break
                travelled += d
                ids[r], dist[r] = gid[0], travelled
                if not self._undrawn(gid, np.array([travelled]), np.array([self._one_normal @ vec[r]]),
                                     near[r:r + 1])[0]:
                    break

    def _undrawn(self, ids: np.ndarray, dist: np.ndarray, facing: np.ndarray, near: np.ndarray) -> np.ndarray:
        """(K,) which ray hits on other geoms than the target's the renderer does not draw, bool.

        ``facing`` is the hit normal dotted with the ray (> 0: a back face),
        ``near`` each ray's distance to the near plane, m.
        """
        blocker = (ids >= 0) & ~self._is_target[ids]
        back = (facing > 0) & self._is_mesh[ids]
        return blocker & (back | (dist < near))

    def ray_grid(self, data: mujoco.MjData, cam_pos: np.ndarray) -> np.ndarray:
        """Unit directions of a regular grid over the target's angular extent from ``cam_pos``, (K, 3), K <= n_rays.

        The grid lies on the image plane of a view aimed at the target's
        middle (as the segmentation pass's camera is), cells square, spanning
        the box of the target's projected outline points: every cell is about
        the same solid angle, as pixels are.
        """
        return self._grid(self.target_points_world(data), np.asarray(cam_pos, float))

    def _grid(self, pts: np.ndarray, cam_pos: np.ndarray) -> np.ndarray:
        right, up, fwd = view_basis(pts.mean(axis=0) - cam_pos)
        rel = pts - cam_pos
        depth = np.maximum(rel @ fwd, 1e-6)
        tx = np.clip(rel @ right / depth, -_MAX_TAN, _MAX_TAN)
        ty = np.clip(rel @ up / depth, -_MAX_TAN, _MAX_TAN)
        x0, x1, y0, y1 = tx.min(), tx.max(), ty.min(), ty.max()
        aspect = max(x1 - x0, 1e-9) / max(y1 - y0, 1e-9)
        ny = int(np.clip(round(np.sqrt(self.n_rays / aspect)), 1, self.n_rays))
        nx = max(self.n_rays // ny, 1)
        u = x0 + (np.arange(nx) + 0.5) / nx * (x1 - x0)
        v = y0 + (np.arange(ny) + 0.5) / ny * (y1 - y0)
        vec = fwd + np.repeat(u, ny)[:, None] * right + np.tile(v, nx)[:, None] * up
        return vec / np.linalg.norm(vec, axis=1, keepdims=True)

    def ray_visible_fraction(self, data: mujoco.MjData, cam_pos: np.ndarray,
                             cam_forward: np.ndarray | None = None) -> float:
        """Visible fraction of the target by ray casting (``mj_multiRay``) from ``cam_pos``.

        Rays go through a grid over the target's angular extent
        (:meth:`ray_grid`) and are cast at the scene. Those whose first hit
        is the target are on its outline and visible; the others are cast
        again at the target alone: those that meet it are on the outline too,
        hidden by what they met first. The fraction is the visible share of
        the outline rays: visible over outline area, as the segmentation pass
        counts pixels. What the renderer does not draw does not block: mesh
        back faces, surfaces nearer than the near plane, primitive geoms
        around the camera.

        Parameters
        ----------
        data : MjData
        cam_pos : ndarray, shape (3,)
            Camera position, world frame, m.
        cam_forward : ndarray, shape (3,), optional
            The camera's optical axis (unit), which places the near plane;
            default: towards the target, as the segmentation pass aims.
        """
        cam_pos = np.asarray(cam_pos, float)
        pts = self.target_points_world(data)
        vec = self._grid(pts, cam_pos)
        if cam_forward is None:
            cam_forward = pts.mean(axis=0) - cam_pos
        forward = np.asarray(cam_forward, float) / max(float(np.linalg.norm(cam_forward)), 1e-12)
        n = len(vec)
        self._ray_vec[:n] = vec
        cutoff = float(np.linalg.norm(pts - cam_pos, axis=1).max()) + 1.0
        self._cast(data, cam_pos, n, cutoff, forward)
        hit = self._ray_id[:n]
        blocker = (hit >= 0) & ~self._is_target[hit]
        # a camera inside a primitive geom (a canopy it flies through) sees through it: the renderer culls the
        # inner faces, so the truth must ignore that geom too (several canopies can overlap there); meshes are
        # seen through face by face in _cast, since one mesh (a tile of the town's) holds many canopies
        hidden: list[int] = []
        groups = self._model.geom_group
        try:
            for _ in range(_MAX_HIDDEN):
                around = [int(g) for g in np.unique(hit[blocker]) if self._contains(data, int(g), cam_pos)]
                if not around:
                    break
                hidden += around
                groups[around] = self._hidden_group
                self._cast(data, cam_pos, n, cutoff, forward)
                blocker = (hit >= 0) & ~self._is_target[hit]
        finally:
            groups[hidden] = self._model_groups[hidden]
        seen = int(np.count_nonzero((hit >= 0) & ~blocker))  # first hit the target: on the outline, visible
        rest = np.flatnonzero(~((hit >= 0) & ~blocker))
        behind = self._target_hits(data, cam_pos, vec[rest])  # (len(rest),) distance to the target, -1: misses it
        on_outline = behind >= 0
        # met first something else, clearly before the target: hidden (a car touching it is in front of it)
        before = self._ray_dist[rest] < behind * (1 - _RAY_SLACK_REL) - _RAY_SLACK_M
        hidden_rays = blocker[rest] & on_outline & before
        outline = seen + int(np.count_nonzero(on_outline))
        if outline == 0:
            return 0.0
        return float(1.0 - np.count_nonzero(hidden_rays) / outline)

    def _target_hits(self, data: mujoco.MjData, cam_pos: np.ndarray, vec: np.ndarray) -> np.ndarray:
        """(K,) distance along each ray ``vec`` (K, 3) to the target cast alone, m; -1 where it misses the target.

        The target's geoms are moved, for this cast only, into the group no
        other ray sees, and the cast sees that group alone.
        """
        k = len(vec)
        if k == 0:
            return np.zeros(0)
        groups = self._model.geom_group
        try:
            groups[self.target_geoms] = self._hidden_group
            mujoco.mj_multiRay(self._model, data, cam_pos, np.ascontiguousarray(vec).reshape(-1), self._only_hidden,
                               1, -1, self._target_id[:k], self._target_dist[:k], None, k, 1e10)
        finally:
            groups[self.target_geoms] = self._model_groups[self.target_geoms]
        return np.where(self._target_id[:k] >= 0, self._target_dist[:k], -1.0)

    def _contains(self, data: mujoco.MjData, g: int, point: np.ndarray) -> bool:
        """Whether primitive geom ``g`` encloses ``point`` (meshes: False, see :meth:`_cast`)."""
        if self._is_mesh[g]:
            return False
        rel = (point - data.geom_xpos[g]) @ data.geom_xmat[g].reshape(3, 3)
        return bool(points_inside_geom(int(self._model.geom_type[g]), self._model.geom_size[g], rel, tol=0.0)[0])

    def target_points_world(self, data: mujoco.MjData) -> np.ndarray:
        """Target surface samples in the world frame, (N, 3), m (each part at its current pose)."""
        rot = data.geom_xmat[self._point_geom].reshape(-1, 3, 3)
        return np.einsum("nij,nj->ni", rot, self._points_geom) + data.geom_xpos[self._point_geom]

    def measure(self, data: mujoco.MjData, cam_pos: np.ndarray, cam_rot: np.ndarray, state: TargetState,
                visibility: bool = True) -> FrameTruth:
        """Ground truth for the current ``data`` (call after kinematics are up to date).

        The box is that of the target's part inside the view frustum: each
        geom's outline (the hull of its samples) is cut at ``NEAR_M`` before
        the camera and at the image's borders before its box is taken, so a
        target beside or behind the camera, or reaching behind it, is never
        boxed by points that cannot be seen.
        """
        K = self.K
        pts = self.target_points_world(data)
        uv, depth = project(pts, cam_pos, cam_rot, K)
        centre_w = data.xmat[self.target_body].reshape(3, 3) @ self.centre_body + data.xpos[self.target_body]
        cuv, cdepth = project(centre_w[None, :], cam_pos, cam_rot, K)
        in_front = depth > NEAR_M
        nan4 = np.full(4, np.nan)
        box, raw = nan4, nan4
        size = np.array([K.width, K.height], float)
        if in_front.any():
            p = uv[in_front]
            lo, hi = p.min(axis=0), p.max(axis=0)
            if in_front.all() and np.all(lo >= 0) and np.all(hi <= size):  # wholly in view: nothing to cut
                clo, chi = lo, hi
            else:
                lo, hi, clo, chi = self._frustum_extent(pts, uv, depth, in_front, cam_pos, cam_rot, size)
            raw = np.array([lo[0] + 1, lo[1] + 1, hi[0] - lo[0], hi[1] - lo[1]])
            if np.all(chi > clo):
                box = np.array([clo[0] + 1, clo[1] + 1, chi[0] - clo[0], chi[1] - clo[1]])
        in_frame = bool(cdepth[0] > NEAR_M and 0 <= cuv[0, 0] < K.width and 0 <= cuv[0, 1] < K.height)
        vis = float("nan")
        if visibility and self.visibility is not None:
            if not np.isfinite(box).all():  # nothing of it in the image: nothing of it is seen
                vis = 0.0
            elif self.visibility == "rays":
                vis = self.ray_visible_fraction(data, cam_pos, -cam_rot[:, 2])  # MuJoCo cameras look along -z
            else:
                vis = self.segmentation_visible_fraction(data, cam_pos, cam_rot)
        return FrameTruth(box=box, box_unclipped=raw, in_frame=in_frame, visible_fraction=vis,
                          position=np.asarray(state.position, float), velocity=np.asarray(state.velocity, float),
                          yaw=float(state.yaw), distance=float(np.linalg.norm(centre_w - cam_pos)))

    def _frustum_extent(self, pts: np.ndarray, uv: np.ndarray, depth: np.ndarray, in_front: np.ndarray,
                        cam_pos: np.ndarray, cam_rot: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, ...]:
        """Image extents of the target cut at the near plane: before (lo, hi) and after (clo, chi) the image's borders.

        Per geom, the outline of what lies beyond ``NEAR_M`` is projected
        (:meth:`_near_plane_cut` adds where the outline crosses the plane);
        that convex polygon is clipped to the image rectangle, and the boxes
        of the clipped polygons are joined. ``clo >= chi`` somewhere when no
        part is in the image. Extents are (2,) x, y px, 0 at the left/top edge.
        """
        pc = (pts - cam_pos) @ cam_rot  # camera frame: x right, y up, z backward
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        clo, chi = np.full(2, np.inf), np.full(2, -np.inf)
        for start, stop in self._geom_spans:
            front = in_front[start:stop]
            if not front.any():
                continue
            p = uv[start:stop][front]
            if not front.all():
                p = np.vstack([p, self._near_plane_cut(pc[start:stop], depth[start:stop], front)])
            glo, ghi = p.min(axis=0), p.max(axis=0)
            lo, hi = np.minimum(lo, glo), np.maximum(hi, ghi)
            if np.all(glo >= 0) and np.all(ghi <= size):
                inside = p
            else:
                inside = clip_to_rect(convex_hull_2d(p), size)
            if len(inside):
                clo, chi = np.minimum(clo, inside.min(axis=0)), np.maximum(chi, inside.max(axis=0))
        if not np.all(np.isfinite(clo)):
            clo, chi = np.zeros(2), np.zeros(2)  # nothing in the image: an empty extent
        return lo, hi, np.clip(clo, 0, size), np.clip(chi, 0, size)

    def _near_plane_cut(self, pc: np.ndarray, depth: np.ndarray, front: np.ndarray) -> np.ndarray:
        """Image points, (M, 2) px, where one geom's outline crosses the plane ``NEAR_M`` before the camera.

        ``pc`` are the geom's samples in the camera frame (N, 3), m, ``depth``
        theirs (N,), ``front`` which lie beyond the plane (N,). The samples
        enclose the geom, so its hull cut by the plane is the hull of the
        samples beyond it and of the points where the segments from those to
        the samples before it cross it. Samples behind the camera are never
        projected (they would land mirrored).
        """
        K = self.K
        pf, pb = pc[front], pc[~front]
        df, db = depth[front], depth[~front]
        t = (df[:, None] - NEAR_M) / (df[:, None] - db[None, :])  # (F, B) in (0, 1]: where depth is NEAR_M
        cross = pf[:, None, :2] + t[..., None] * (pb[None, :, :2] - pf[:, None, :2])  # (F, B, 2) x, y, m
        return np.column_stack([K.cx + K.fx * cross[..., 0].ravel() / NEAR_M,
                                K.cy - K.fy * cross[..., 1].ravel() / NEAR_M])

    def _aim_truth_camera(self, data, pts_world, cam_pos, cam_rot) -> tuple[Intrinsics, np.ndarray]:
        """Point the spare camera at the target, zoomed to fit it; returns its intrinsics and rotation."""
        w, h = self._seg_size
        forward = pts_world.mean(axis=0) - cam_pos
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, cam_rot[:, 1])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        rot = np.column_stack([right, up, -forward])
        pc = (pts_world - cam_pos) @ rot
        depth = np.maximum(-pc[:, 2], 1e-6)
        tan_x = np.abs(pc[:, 0] / depth).max()
        tan_y = np.abs(pc[:, 1] / depth).max()
        half = 1.15 * max(tan_y, tan_x * h / w)
        fovy = float(np.clip(np.degrees(2 * np.arctan(half)), 0.5, 150.0))
        data.cam_xpos[self._truth_cam] = cam_pos
        data.cam_xmat[self._truth_cam] = rot.reshape(-1)
        self._model.cam_fovy[self._truth_cam] = fovy
        fy = (h / 2) / np.tan(np.radians(fovy) / 2)
        return Intrinsics(w, h, fy, fy, w / 2, h / 2), rot

    def segmentation_visible_fraction(self, data: mujoco.MjData, cam_pos: np.ndarray, cam_rot: np.ndarray) -> float:
        """Visible fraction from a low-resolution segmentation pass through the spare camera.

        Target pixels of the scene over target pixels of the target rendered
        alone (its outline, drawn by the same rasteriser, so the two counts
        share their edge pixels). The renderer is made on first use, so
        ray-only runs never pay for its GL context.
        """
        if self._seg is None:
            w, h = self._seg_size
            self._seg = CameraRenderer(self._model, self._truth_cam, w, h, segmentation=True)
        self._aim_truth_camera(data, self.target_points_world(data), cam_pos, cam_rot)
        visible = self._target_pixels(self._seg.render(data))
        groups, option = self._model.geom_group, self._seg.option
        shown = option.geomgroup.copy()
        try:
            groups[self.target_geoms] = self._hidden_group
            option.geomgroup[:] = self._only_hidden
            expected = self._target_pixels(self._seg.render(data))
        finally:
            groups[self.target_geoms] = self._model_groups[self.target_geoms]
            option.geomgroup[:] = shown
        if expected == 0:
            return 0.0 if visible == 0 else 1.0
        return float(min(visible / expected, 1.0))

    def _target_pixels(self, seg: np.ndarray) -> int:
        return int(np.count_nonzero((seg[..., 1] == _GEOM) & np.isin(seg[..., 0], self.target_geoms)))

    def close(self) -> None:
        if self._seg is not None:
            self._seg.close()
