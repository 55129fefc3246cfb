"""The gimbal camera: intrinsics, GL context checks and off-screen rendering."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import mujoco
import numpy as np

from scenes.config import SceneConfig

from ..world.spec import CULLED_GROUP, FOG_FLAG, VEHICLE_GROUP


class RenderError(RuntimeError):
    """No usable off-screen GL context, or a resolution the model cannot render."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; (cx, cy) is in continuous coordinates (0 = left/top edge)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> "Intrinsics":
        fx = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
        return cls(width=width, height=height, fx=fx, fy=fx, cx=width / 2, cy=height / 2)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2 * math.atan(self.height / 2 / self.fy))

    def scaled(self, width: int, height: int) -> "Intrinsics":
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)


def project(points_world: np.ndarray, cam_pos: np.ndarray, cam_rot: np.ndarray, K: Intrinsics):
    """Project world points into the image.

    Parameters
    ----------
    points_world : ndarray, shape (N, 3), m
    cam_pos : ndarray, shape (3,)
    cam_rot : ndarray, shape (3, 3)
        Columns are the camera's x (right), y (up) and z (backward) axes.
    K : Intrinsics

    Returns
    -------
    uv : ndarray, shape (N, 2)
        Continuous pixel coordinates (0 at the left/top edge).
    depth : ndarray, shape (N,)
        Distance along the optical axis, m (<= 0 behind the camera).
    """
    pc = (points_world - cam_pos) @ cam_rot
    depth = -pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K.cx + K.fx * pc[:, 0] / depth
        v = K.cy - K.fy * pc[:, 1] / depth
    return np.column_stack([u, v]), depth


def check_gl(model: mujoco.MjModel, width: int, height: int) -> None:
    """Fail early, with the fix, if off-screen rendering cannot work.

    Raises
    ------
    RenderError
    """
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise RenderError(f"resolution {width}x{height} exceeds the model's off-screen buffer "
                          f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}; raise <visual><global offwidth/offheight>")
    backend = os.environ.get("MUJOCO_GL", "")
    try:
        _probe(model)
    except Exception as exc:  # the GL stacks raise many unrelated types
        if backend == "egl" and _fall_back_to_osmesa(model):
            return
        raise RenderError(
            f"cannot create an off-screen GL context with MUJOCO_GL={backend!r} ({type(exc).__name__}: {exc}). "
            "Fix: install Mesa EGL (apt-get install libegl1 libgl1-mesa-dri) and use MUJOCO_GL=egl, "
            "or install OSMesa (apt-get install libosmesa6) and set MUJOCO_GL=osmesa") from None


def _probe(model: mujoco.MjModel) -> None:
    mujoco.Renderer(model, 16, 16).close()


def _fall_back_to_osmesa(model: mujoco.MjModel) -> bool:
    """Switch MuJoCo to OSMesa when EGL was only our default, not the user's choice; True if it renders."""
    import sim

    if sim.GL_CHOSEN_BY_USER:
        return False
    try:
        from mujoco.osmesa import GLContext
        from mujoco.rendering.classic import gl_context

        gl_context.GLContext = GLContext
        os.environ["MUJOCO_GL"] = "osmesa"
        _probe(model)
        return True
    except Exception:  # noqa: BLE001 - any failure means no fallback
        return False


class FrustumCull:
    """Which geoms lie wholly outside a camera's view frustum.

    Static world-body geoms are tested by their world-frame bounding boxes
    (from MuJoCo's ``geom_aabb`` and their fixed poses, precomputed), moving
    ones by their bounding spheres where they are now: a mesh geom's from the
    mesh it shows now (the movers' shadows swap meshes with the heading), any
    other's ``geom_rbound``. Each
    test is against the frustum's four sides and the plane through the
    camera facing backwards, widened by a small margin, so a geom that could
    show a single pixel is kept. A test costs one (N, 5) product.

    Parameters
    ----------
    model : MjModel
    camera_id : int
    width, height : int
        The rendered image, px (the frustum's aspect).
    geom_ids : ndarray of int, shape (N,)
        World-body geoms to test (the static town's tiles).
    moving_ids : ndarray of int, shape (M,), optional
        Geoms of moving bodies to test (the movers and their shadows).
    """

    MARGIN_M = 0.05  # each box and sphere grown by this, m
    MARGIN_TAN = 1.02  # the frustum's half-angle tangents widened by this factor

    def __init__(self, model: mujoco.MjModel, camera_id: int, width: int, height: int, geom_ids,
                 moving_ids=()) -> None:
        self.model, self.camera_id = model, camera_id
        self.static_ids = np.asarray(geom_ids, np.int64)
        self.moving_ids = np.asarray(moving_ids, np.int64)
        if np.any(model.geom_bodyid[self.static_ids] != 0):
            raise ValueError("frustum culling by fixed boxes is for static world-body geoms only")
        self.geom_ids = np.concatenate([self.static_ids, self.moving_ids])
        self._is_mesh = model.geom_type[self.moving_ids] == mujoco.mjtGeom.mjGEOM_MESH
        self._rbound = model.geom_rbound[self.moving_ids] + self.MARGIN_M
        # each mesh's farthest vertex from its frame, m (+ margin): indexed by the mesh a geom shows at the time
        ends = np.append(model.mesh_vertadr, model.nmeshvert)
        self._mesh_radius = np.array([np.linalg.norm(model.mesh_vert[a:b], axis=1).max() if b > a else 0.0
                                      for a, b in zip(ends[:-1], ends[1:])]) + self.MARGIN_M
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)  # (8, 3)
        lo, hi = [], []
        for g in self.static_ids:
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            box = model.geom_aabb[g]
            world = (box[:3] + corners * box[3:]) @ rot.reshape(3, 3).T + model.geom_pos[g]
            lo.append(world.min(axis=0))
            hi.append(world.max(axis=0))
        lo, hi = np.array(lo).reshape(-1, 3), np.array(hi).reshape(-1, 3)
        self.centres, self.halves = (lo + hi) / 2, (hi - lo) / 2 + self.MARGIN_M
        tan_v = math.tan(math.radians(model.cam_fovy[camera_id]) / 2) * self.MARGIN_TAN
        tan_h = tan_v * width / height
        # outward normals in camera coordinates (x right, y up, z backward): right, left, top, bottom, behind
        self.normals_cam = np.array([[1, 0, tan_h], [-1, 0, tan_h], [0, 1, tan_v], [0, -1, tan_v], [0, 0, 1.0]])

    def outside(self, data: mujoco.MjData) -> np.ndarray:
        """(N + M,) bool: the geom (static ones first, then moving) lies wholly outside the camera's frustum now."""
        rot = data.cam_xmat[self.camera_id].reshape(3, 3)  # columns: the camera's axes in the world
        normals = self.normals_cam @ rot.T  # (5, 3), world
        unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        cam = data.cam_xpos[self.camera_id]
        boxes = (self.centres - cam) @ normals.T - self.halves @ np.abs(normals).T
        radii = self._rbound.copy()
        radii[self._is_mesh] = self._mesh_radius[self.model.geom_dataid[self.moving_ids[self._is_mesh]]]
        spheres = (data.geom_xpos[self.moving_ids] - cam) @ unit.T - radii[:, None]
        return np.concatenate([np.any(boxes > 0.0, axis=1), np.any(spheres > 0.0, axis=1)])


class CameraRenderer:
    """Renders the gimbal camera into a preallocated RGB buffer, hiding the vehicle itself.

    Parameters
    ----------
    model : MjModel
    camera_id : int
    width, height : int
        Output size, px.
    segmentation : bool
        Render (object id, object type) instead of colour.
    cull_geoms : ndarray of int, optional
        Static world-body geoms (the town's tiles, ``World.cull_geoms``) that
        are left out of a frame whose view frustum they do not meet
        (:class:`FrustumCull`); none by default.
    cull_moving : ndarray of int, optional
        The same for geoms of moving bodies (``World.cull_moving``), tested by
        their bounding spheres where they are at each frame.
    """

    def __init__(self, model: mujoco.MjModel, camera_id: int, width: int, height: int, segmentation: bool = False,
                 cull_geoms=(), cull_moving=()) -> None:
        self.renderer = mujoco.Renderer(model, height, width)
        self.camera_id = camera_id
        self.option = mujoco.MjvOption()
        self.option.geomgroup[VEHICLE_GROUP] = 0
        self.option.geomgroup[CULLED_GROUP] = 0
        self.cull = (FrustumCull(model, camera_id, width, height, cull_geoms, cull_moving)
                     if len(cull_geoms) or len(cull_moving) else None)
        if segmentation:
            self.renderer.enable_segmentation_rendering()
            self.buffer = np.empty((height, width, 2), np.int32)
        else:
            self.buffer = np.empty((height, width, 3), np.uint8)
            # aerial haze of World models (colour passes only: fog would tint segmentation ids)
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, FOG_FLAG) >= 0:
                self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = True

    @classmethod
    def for_world(cls, world, width: int, height: int) -> "CameraRenderer":
        """The gimbal camera of a :class:`sim.world.World` at ``width`` x ``height``, culling as its scene says."""
        return cls(world.model, world.camera_id, width, height, cull_geoms=world.cull_geoms,
                   cull_moving=world.cull_moving)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """Render the current state; returns the internal buffer (overwritten by the next call)."""
        cull = self.cull
        if cull is None:
            self.renderer.update_scene(data, camera=self.camera_id, scene_option=self.option)
        else:  # culled geoms sit in the hidden group only while the scene is built (not thread-safe: the model's)
            groups = cull.model.geom_group
            saved = groups[cull.geom_ids].copy()
            try:
                groups[cull.geom_ids[cull.outside(data)]] = CULLED_GROUP
                self.renderer.update_scene(data, camera=self.camera_id, scene_option=self.option)
            finally:
                groups[cull.geom_ids] = saved
        return self.renderer.render(out=self.buffer)

    def close(self) -> None:
        self.renderer.close()


def intrinsics_of(cfg: SceneConfig) -> Intrinsics:
    c = cfg.camera
    return Intrinsics.from_fov(c.width, c.height, c.hfov_deg)
