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


def test_no_tile_is_too_small_for_mujoco():
    # 700 triangles of a wall on x = 0 and one off it: a median cut would leave that one as a 3-vertex tile
    rng = np.random.default_rng(3)
    wall = np.column_stack([np.zeros(2100), rng.uniform(-50, 50, 2100), rng.uniform(0, 10, 2100)])
    verts = np.vstack([wall, [[20.0, 0.0, 0.0], [21.0, 0.0, 0.0], [20.0, 1.0, 0.0]]])
    faces = np.arange(len(verts)).reshape(-1, 3)
    tiles = split_into_tiles(verts, np.zeros((len(verts), 2)), faces, max_vertices=1500, min_side_m=1.0)
    assert sum(len(f) for _, _, f in tiles) == len(faces) and min(len(v) for v, _, _ in tiles) >= 4
    spec = mujoco.MjSpec()
    for i, (v, uv, f) in enumerate(tiles):
        spec.add_mesh(name=f"t{i}", uservert=v.ravel().tolist(), userface=f.ravel().tolist(),
                      inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"t{i}", contype=0, conaffinity=0)
    spec.compile()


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
    assert len(tiled.cull_geoms) > 20 and len(merged.cull_geoms) == len(merged.cull_moving) == 0
    faces = lambda w, names: sum(w.model.mesh_facenum[w.model.geom(n).dataid[0]] for n in names)  # noqa: E731
    assert faces(tiled, tiled.composition.static_geoms) == faces(merged, merged.composition.static_geoms)
    cams = [CameraRenderer.for_world(w, 160, 120) for w in (tiled, merged)]
    tile_ids = set(tiled.cull_geoms.tolist())
    scores, drawn = [], []
    for t in (2.0, 9.0, 16.0, 23.0):
        pictures = []
        for w, cam in zip((tiled, merged), cams):
            place_behind_target(w, t)
            pictures.append(cam.render(w.data).astype(float))
            scene = cam.renderer.scene
            ids = [scene.geoms[i].objid for i in range(scene.ngeom) if scene.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM]
            drawn.append({"tiles": sum(i in tile_ids for i in ids) if w is tiled else 0,
                          "movers": sum(w.model.geom_bodyid[i] != 0 for i in ids)})
        mse = np.mean((pictures[0] - pictures[1]) ** 2)
        scores.append(np.inf if mse == 0 else 10 * np.log10(255**2 / mse))
    for cam in cams:
        cam.close()
    assert np.median(scores) >= 45.0, scores
    # most tiles and movers are out of view: the tiled scene draws at most 70 % of its tiles, and fewer movers
    assert max(d["tiles"] for d in drawn[0::2]) < 0.7 * len(tiled.cull_geoms), drawn
    assert all(a["movers"] < b["movers"] for a, b in zip(drawn[0::2], drawn[1::2])), drawn


_SHADOW_XML = """<mujoco><visual><global offwidth="160" offheight="120"/></visual>
<asset><mesh name="small" vertex="-0.5 -0.5 0  0.5 -0.5 0  0 0.5 0  0 0 0.1"/>
  <mesh name="long" vertex="-6 -0.5 0  0.5 -0.5 0  0 0.5 0  0 0 0.1"/></asset>
<worldbody><camera name="cam" pos="0 0 10" xyaxes="1 0 0 0 0 1" fovy="45"/>
  <body name="shadow" mocap="true" pos="19 30 10"><geom name="shadow" type="mesh" mesh="small"/></body>
</worldbody></mujoco>"""


def test_a_mover_that_swaps_its_mesh_is_tested_with_the_mesh_it_shows():
    # the movers' shadows switch among outlines with the heading: a longer one reaches into the view
    model = mujoco.MjModel.from_xml_string(_SHADOW_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cull = FrustumCull(model, 0, 160, 120, [], [0])
    assert cull.outside(data).tolist() == [True]  # 19 m out at 30 m: past the 16.6 m half width by more than 0.5 m
    model.geom_dataid[0] = 1  # the long outline: it reaches 6 m back towards the view
    assert cull.outside(data).tolist() == [False]
