"""The static town cut into tiles, and the camera leaving out the tiles outside its view (``camera.cull``)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from scenes.loader import SceneError, load_scene
from sim.sensors.camera import CameraRenderer, FrustumCull
from sim.world import World, place_behind_target
from sim.world.tiles import split_into_tiles


def _grid_mesh(n: int = 40, side_m: float = 200.0):
    """An n x n grid of quads over a square, as (verts, uvs, faces)."""
    xs = np.linspace(-side_m / 2, side_m / 2, n + 1)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    verts = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    uvs = verts[:, :2] / side_m + 0.5
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return verts, uvs, faces


def test_tiles_hold_every_triangle_once_in_order_with_its_own_vertices_and_texture():
    verts, uvs, faces = _grid_mesh()
    tiles = split_into_tiles(verts, uvs, faces, max_vertices=200, min_side_m=1.0)
    assert len(tiles) >= 8
    original = {tuple(np.r_[verts[f].ravel(), uvs[f].ravel()]) for f in faces}
    seen = []
    for v, uv, f in tiles:
        assert len(v) <= 200 and f.min() >= 0 and f.max() < len(v)
        tri = [tuple(np.r_[v[t].ravel(), uv[t].ravel()]) for t in f]
        seen += tri
    assert len(seen) == len(faces) and set(seen) == original  # every triangle exactly once, bit for bit
    # within a tile, the triangles keep the mesh's order (the draw order of a merged mesh)
    order = {t: k for k, t in enumerate(tuple(np.r_[verts[f].ravel(), uvs[f].ravel()]) for f in faces)}
    for v, uv, f in tiles:
        ranks = [order[tuple(np.r_[v[t].ravel(), uv[t].ravel()])] for t in f]
        assert ranks == sorted(ranks)


def test_a_small_mesh_stays_one_tile():
    verts, uvs, faces = _grid_mesh(n=4)
    (v, uv, f), = split_into_tiles(verts, uvs, faces)
    assert np.array_equal(v, verts) and np.array_equal(uv, uvs) and np.array_equal(f, faces)


_XML = """<mujoco><visual><global offwidth="160" offheight="120"/></visual><worldbody>
  <light pos="0 0 50" dir="0 0 -1"/>
  <camera name="cam" pos="0 0 10" xyaxes="1 0 0 0 0 1" fovy="45"/>
  <geom name="ahead" type="box" size="1 1 1" pos="0 30 10" rgba="1 0 0 1"/>
  <geom name="behind" type="box" size="1 1 1" pos="0 -30 10" rgba="0 1 0 1"/>
  <geom name="left" type="box" size="1 1 1" pos="-60 30 10" rgba="0 0 1 1"/>
  <geom name="edge" type="box" size="2 2 2" pos="13.5 30 10" rgba="1 1 0 1"/>
  <geom name="below" type="box" size="1 1 1" pos="0 30 -20" rgba="0 1 1 1"/>
  <body name="mover_ahead" mocap="true" pos="5 20 8"><geom name="mover_ahead" type="sphere" size="0.5"/></body>
  <body name="mover_beside" mocap="true" pos="30 20 8"><geom name="mover_beside" type="sphere" size="0.5"/></body>
</worldbody></mujoco>"""
_STATIC = 5  # the first five geoms are the world body's


@pytest.fixture(scope="module")
def boxes():
    model = mujoco.MjModel.from_xml_string(_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_the_frustum_keeps_what_the_camera_sees_and_drops_what_is_behind_or_beside_it(boxes):
    model, data = boxes
    ids = np.arange(model.ngeom)
    cull = FrustumCull(model, 0, 160, 120, ids[:_STATIC], ids[_STATIC:])
    # the camera looks along +y; at 30 m its half width is 30 * tan(22.5 deg) * 4/3 = 16.6 m, half height 12.4 m
    assert dict(zip([model.geom(i).name for i in ids], cull.outside(data).tolist())) == {
        "ahead": False, "behind": True, "left": True, "edge": False, "below": True,
        "mover_ahead": False, "mover_beside": True}
    # a mover is tested where it is now
    data.mocap_pos[1] = [-5.0, 20.0, 8.0]
    mujoco.mj_forward(model, data)
    assert not cull.outside(data)[-1]
    data.mocap_pos[1] = [30.0, 20.0, 8.0]
    mujoco.mj_forward(model, data)


@pytest.mark.rendering
def test_culling_geoms_out_of_view_changes_no_pixel_and_draws_fewer(boxes):
    model, data = boxes
    whole = CameraRenderer(model, 0, 160, 120)
    ids = np.arange(model.ngeom)
    culled = CameraRenderer(model, 0, 160, 120, cull_geoms=ids[:_STATIC], cull_moving=ids[_STATIC:])
    a = whole.render(data).copy()
    b = culled.render(data)
    assert np.array_equal(a, b) and a[:, :, 0].max() > 200  # the red box ahead is drawn both ways
    assert culled.renderer.scene.ngeom == whole.renderer.scene.ngeom - 4
    assert list(model.geom_group) == [0] * model.ngeom  # the culled group is never left set
    whole.close()
    culled.close()


def test_the_frustum_is_for_static_geoms_only():
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><camera name='c'/><body mocap='true'><geom size='1'/></body></worldbody></mujoco>")
    with pytest.raises(ValueError, match="static world-body geoms"):
        FrustumCull(model, 0, 160, 120, [0])


def test_cull_is_a_boolean_scene_value():
    assert load_scene("chase_car").camera.cull is True
    with pytest.raises(SceneError, match="camera.cull"):
        load_scene("chase_car", {"camera.cull": 1})


_SMALL = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}


@pytest.mark.rendering
def test_the_tiled_town_renders_as_the_merged_one():
    tiled = World(load_scene("chase_car", _SMALL))
    merged = World(load_scene("chase_car", {**_SMALL, "camera.cull": False}))
    assert len(tiled.cull_geoms) > 20 and len(merged.cull_geoms) == 0
    faces = lambda w, names: sum(w.model.mesh_facenum[w.model.geom(n).dataid[0]] for n in names)  # noqa: E731
    assert faces(tiled, tiled.composition.static_geoms) == faces(merged, merged.composition.static_geoms)
    cams = [CameraRenderer(w.model, w.camera_id, 160, 120, cull_geoms=w.cull_geoms) for w in (tiled, merged)]
    scores, drawn = [], []
    for t in (2.0, 9.0, 16.0, 23.0):
        pictures = []
        for w, cam in zip((tiled, merged), cams):
            place_behind_target(w, t)
            pictures.append(cam.render(w.data).astype(float))
            drawn.append(cam.renderer.scene.ngeom)
        mse = np.mean((pictures[0] - pictures[1]) ** 2)
        scores.append(np.inf if mse == 0 else 10 * np.log10(255**2 / mse))
    for cam in cams:
        cam.close()
    assert np.median(scores) >= 45.0, scores
    # the same movers and sky both ways: what the tiled scene draws beyond them are the tiles in view
    others = [d - len(merged.composition.static_geoms) for d in drawn[1::2]]
    tiles_drawn = [d - o for d, o in zip(drawn[0::2], others)]
    assert max(tiles_drawn) < 0.7 * len(tiled.cull_geoms), (tiles_drawn, len(tiled.cull_geoms))
