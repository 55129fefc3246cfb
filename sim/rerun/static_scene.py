"""The MuJoCo world's static geometry as rerun primitives and textured meshes, logged once under ``world/static``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import mujoco
import numpy as np

from sim.rerun import paths
from sim.world.spec import merged_mesh_name

if TYPE_CHECKING:
    import rerun as rr

# Side of each texture copy in the 3-D view, px. The 3-D view is context around the camera's view: at 384 px
# World v2's five material textures take 2.2 MB raw instead of 8.8 MB at 768 px (most of a 60 s log's budget).
TEXTURE_PX = 384


def _geom_colors(model, geoms: np.ndarray) -> list[tuple[int, int, int]]:
    """Display colour per geom: its material's texture mean times the material colour, else the geom rgba."""
    out = []
    for g in geoms:
        mat = int(model.geom_matid[g])
        if mat < 0:
            out.append(tuple(int(255 * c) for c in model.geom_rgba[g, :3]))
            continue
        rgb = np.asarray(model.mat_rgba[mat, :3], float)
        tex = int(model.mat_texid[mat, 1]) if model.mat_texid.ndim == 2 else int(model.mat_texid[mat])
        if tex >= 0:
            n, adr = model.tex_nchannel[tex], model.tex_adr[tex]
            size = model.tex_width[tex] * model.tex_height[tex] * n
            rgb = rgb * model.tex_data[adr:adr + size].reshape(-1, n)[:, :3].mean(axis=0) / 255.0
        out.append(tuple(int(255 * c) for c in np.clip(rgb, 0, 1)))
    return out


def _texture(model, tex: int) -> np.ndarray:
    """Texture ``tex`` as (TEXTURE_PX, TEXTURE_PX, 3) uint8 RGB."""
    h, w, n = model.tex_height[tex], model.tex_width[tex], model.tex_nchannel[tex]
    img = model.tex_data[model.tex_adr[tex]:model.tex_adr[tex] + h * w * n].reshape(h, w, n)[:, :, :3]
    return cv2.resize(img, (TEXTURE_PX, TEXTURE_PX), interpolation=cv2.INTER_AREA)


def _log_mesh(rec: "rr.RecordingStream", model, data, geoms: list[int], name: str) -> None:
    """Static mesh geoms of one material (a town mesh's tiles, or one mesh) as one textured Mesh3D named ``name``."""
    import rerun as rr

    mat = int(model.geom_matid[geoms[0]])
    if mat >= 0 and (model.mat_rgba[mat, 3] < 1.0 or model.mat_emission[mat] > 0):
        return  # semi-transparent overlays (shadows) and the emissive sky dome would hide the 3-D view
    tex = int(model.mat_texid[mat, 1]) if mat >= 0 else -1
    parts, textured = [], tex >= 0
    for g in geoms:
        mesh = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        verts = model.mesh_vert[v0:v0 + nv] @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        faces = model.mesh_face[f0:f0 + nf]
        t0 = model.mesh_texcoordadr[mesh]
        textured &= t0 >= 0
        if textured:
            # texture coordinates are indexed per face corner: one vertex per distinct (position, uv) corner
            uv = model.mesh_texcoord[t0:t0 + model.mesh_texcoordnum[mesh]][model.mesh_facetexcoord[f0:f0 + nf]]
            parts.append(np.concatenate([verts[faces].reshape(-1, 3), uv.reshape(-1, 2)], axis=1))
        else:
            parts.append(np.concatenate([verts[faces].reshape(-1, 3), np.zeros((3 * nf, 2))], axis=1))
    vertices, index = np.unique(np.concatenate(parts).astype(np.float32), axis=0, return_inverse=True)
    triangles = index.reshape(-1, 3).astype(np.uint32)
    if textured:
        rec.log(f"{paths.STATIC}/{name}", rr.Mesh3D(vertex_positions=vertices[:, :3], vertex_texcoords=vertices[:, 3:],
                                                    triangle_indices=triangles, albedo_texture=_texture(model, tex)),
                static=True)
    else:
        rec.log(f"{paths.STATIC}/{name}", rr.Mesh3D(vertex_positions=vertices[:, :3], triangle_indices=triangles,
                                                    albedo_factor=_geom_colors(model, np.array(geoms[:1]))[0]),
                static=True)


def log_static_geometry(rec: "rr.RecordingStream", model, data, skip_root: int) -> None:
    """Log every geom that never moves, read from the compiled MjModel, under ``world/static``.

    Planes become a textured quad (the ground with its roads), meshes
    textured meshes, boxes, ellipsoids and cylinders rerun primitives at
    their world poses. Mocap bodies and the subtree of ``skip_root`` (the
    vehicle) are left out.
    """
    import rerun as rr

    body = model.geom_bodyid
    static = (model.body_mocapid[body] < 0) & (model.body_rootid[body] != skip_root)
    kinds = mujoco.mjtGeom
    groups = {kind: np.flatnonzero(static & (model.geom_type == kind))
              for kind in (kinds.mjGEOM_PLANE, kinds.mjGEOM_BOX, kinds.mjGEOM_ELLIPSOID, kinds.mjGEOM_CYLINDER,
                           kinds.mjGEOM_SPHERE, kinds.mjGEOM_CAPSULE)}
    quats = np.empty((model.ngeom, 4))
    q = np.empty(4)
    for g in range(model.ngeom):
        mujoco.mju_mat2Quat(q, data.geom_xmat[g])
        quats[g] = q[[1, 2, 3, 0]]  # rerun's xyzw
    ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXTURE, "ground")
    for g in groups[kinds.mjGEOM_PLANE]:
        half = model.geom_size[g, :2]
        verts = np.array([[-half[0], half[1], 0], [half[0], half[1], 0], [half[0], -half[1], 0],
                          [-half[0], -half[1], 0]]) + data.geom_xpos[g]
        rec.log(f"{paths.STATIC}/ground{g}", rr.Mesh3D(vertex_positions=verts, triangle_indices=[[0, 1, 2], [0, 2, 3]],
                                                       vertex_normals=[[0, 0, 1]] * 4,
                                                       vertex_texcoords=[[0, 0], [1, 0], [1, 1], [0, 1]],
                                                       albedo_texture=_texture(model, ground) if ground >= 0 else None),
                static=True)
    box = groups[kinds.mjGEOM_BOX]
    if box.size:
        rec.log(f"{paths.STATIC}/boxes", rr.Boxes3D(centers=data.geom_xpos[box], half_sizes=model.geom_size[box],
                                                    quaternions=quats[box], colors=_geom_colors(model, box),
                                                    fill_mode="solid"), static=True)
    ell = np.concatenate([groups[kinds.mjGEOM_ELLIPSOID], groups[kinds.mjGEOM_SPHERE]])
    if ell.size:
        sizes = np.where(model.geom_type[ell, None] == kinds.mjGEOM_SPHERE, model.geom_size[ell, :1],
                         model.geom_size[ell])
        rec.log(f"{paths.STATIC}/ellipsoids", rr.Ellipsoids3D(centers=data.geom_xpos[ell], half_sizes=sizes,
                                                             quaternions=quats[ell], colors=_geom_colors(model, ell),
                                                             fill_mode="solid"), static=True)
    meshes: dict[str, list[int]] = {}  # World v2 merges the town into one mesh per material, cut into tiles
    for g in np.flatnonzero(static & (model.geom_type == kinds.mjGEOM_MESH)):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"mesh{g}"
        meshes.setdefault(merged_mesh_name(name), []).append(int(g))
    for name, geoms in meshes.items():
        _log_mesh(rec, model, data, geoms, name)
    cyl = np.concatenate([groups[kinds.mjGEOM_CYLINDER], groups[kinds.mjGEOM_CAPSULE]])
    if cyl.size:
        rec.log(f"{paths.STATIC}/cylinders", rr.Cylinders3D(centers=data.geom_xpos[cyl], radii=model.geom_size[cyl, 0],
                                                           lengths=2 * model.geom_size[cyl, 1], quaternions=quats[cyl],
                                                           colors=_geom_colors(model, cyl), fill_mode="solid"),
                static=True)
