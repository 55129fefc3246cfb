"""Spatial tiles of the static town meshes, so the camera can skip the ones it cannot see.

A merged town mesh is drawn whole in every frame wherever the camera looks.
:func:`split_into_tiles` cuts one into pieces by the ground position of each
triangle's centroid (a k-d split at the median, along the longer side,
until a piece has few enough vertices or is small), keeping each
triangle's vertices, texture coordinates and order. The camera then draws
only the tiles whose bounding boxes meet its view frustum
(:class:`sim.sensors.camera.FrustumCull`).
"""

from __future__ import annotations

import numpy as np

TILE_MAX_VERTICES = 1500  # a tile with more vertices than this is split again
TILE_MIN_SIDE_M = 12.0  # ... unless its triangles' centroids span less than this, m
MIN_VERTICES = 4  # MuJoCo compiles no mesh with fewer: a split that would leave one is not made


def split_into_tiles(verts: np.ndarray, uvs: np.ndarray, faces: np.ndarray,
                     max_vertices: int = TILE_MAX_VERTICES, min_side_m: float = TILE_MIN_SIDE_M
                     ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The tiles of one mesh, each as (verts (n, 3) m, uvs (n, 2), faces (m, 3) indices into its own verts).

    Every triangle lands in exactly one tile, in its original order; a vertex
    shared by triangles of two tiles is copied into both.

    Parameters
    ----------
    verts : ndarray, shape (N, 3)
        Vertex positions, m (world frame).
    uvs : ndarray, shape (N, 2)
        Texture coordinates per vertex.
    faces : ndarray, shape (M, 3)
        Vertex indices per triangle.
    """
    faces = np.asarray(faces, np.int64)
    if len(faces) == 0:
        return []
    centroid_xy = verts[faces].mean(axis=1)[:, :2]  # (M, 2)
    pending, leaves = [np.arange(len(faces))], []
    while pending:
        idx = pending.pop()
        n_vertices = len(np.unique(faces[idx]))
        span = np.ptp(centroid_xy[idx], axis=0) if len(idx) > 1 else np.zeros(2)
        if n_vertices <= max_vertices or span.max() < min_side_m:
            leaves.append(idx)
            continue
        axis = int(np.argmax(span))
        cut = float(np.median(centroid_xy[idx, axis]))
        below = centroid_xy[idx, axis] <= cut
        if (below.all() or not below.any()  # every centroid on the cut: no split possible
                or min(len(np.unique(faces[idx[below]])), len(np.unique(faces[idx[~below]]))) < MIN_VERTICES):
            leaves.append(idx)
            continue
        pending += [idx[~below], idx[below]]  # stable: each side keeps the triangles' order
    leaves.sort(key=lambda idx: int(idx[0]))  # tiles in the order of their first triangle
    tiles = []
    for idx in leaves:
        used, local = np.unique(faces[idx], return_inverse=True)
        tiles.append((verts[used], uvs[used], local.reshape(-1, 3)))
    return tiles
