"""World v2: meshes built in code, the merged town, animated movers, soft sun-cast shadows and image detail."""

import dataclasses
import math

import cv2
import mujoco
import numpy as np
import pytest

from scenes.loader import load_scene
from sim.sensors.camera import CameraRenderer
from sim.world import World, place_behind_target
from sim.world import models, town_mesh
from sim.world.meshes import MeshBuilder, convex_hull_2d, extrude_profile, offset_polygon, rot_z
from sim.world.textures import Atlas


def _face_normals(mb: MeshBuilder) -> tuple[np.ndarray, np.ndarray]:
    v, _, f = mb.arrays()
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return np.cross(b - a, c - a), (a + b + c) / 3


@pytest.mark.parametrize("build", [
    lambda mb: mb.box((1.0, 0.5, 0.3), (2.0, 1.0, 0.5), rot=rot_z(0.4)),
    lambda mb: mb.cylinder(0.4, 0.7, (2.0, 1.0, 0.5), segments=10),
    lambda mb: mb.ellipsoid((0.6, 0.4, 0.5), (2.0, 1.0, 0.5)),
    lambda mb: extrude_profile(mb, np.array(models.CAR_STYLES[0].body) + [2.0, 0.5], 0.8, (0, 0, 1, 1),
                               [(0, 0, 1, 1)] * len(models.CAR_STYLES[0].body), y0=1.0),
])
def test_closed_shapes_face_outwards(build):
    mb = MeshBuilder()
    build(mb)
    normals, centroids = _face_normals(mb)
    centre = 0.5 * np.add(*mb.bounds())
    keep = np.linalg.norm(normals, axis=1) > 1e-9  # degenerate pole triangles of the ellipsoid
    outward = np.einsum("ij,ij->i", normals[keep], centroids[keep] - centre)
    assert np.all(outward > 0)
    _, uv, _ = mb.arrays()
    assert uv.min() >= 0 and uv.max() <= 1


def test_hull_and_offset_polygon():
    pts = np.random.default_rng(0).normal(size=(200, 2))
    hull = convex_hull_2d(pts)
    area = lambda p: 0.5 * abs(np.dot(p[:, 0], np.roll(p[:, 1], 1)) - np.dot(p[:, 1], np.roll(p[:, 0], 1)))  # noqa: E731
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    assert np.isclose(area(offset_polygon(square, 0.5)), 9.0) and np.isclose(area(offset_polygon(square, -0.5)), 1.0)
    def turn(i):  # z of the cross product of consecutive edges: positive everywhere for a convex CCW polygon
        a, b = hull[(i + 1) % len(hull)] - hull[i], hull[(i + 2) % len(hull)] - hull[i]
        return a[0] * b[1] - a[1] * b[0]

    assert area(hull) > 0 and all(turn(i) > 0 for i in range(len(hull)))
    assert all(np.any(np.all(np.isclose(pts, p), axis=1)) for p in hull)  # hull vertices are input points


def test_atlas_rects_stay_inside_their_cells_and_the_atlas_fills_up():
    atlas = Atlas(cells=2, cell_px=16)
    rects = [atlas.put(f"c{k}", np.full((16, 16, 3), 40 * k)) for k in range(4)]
    for k, (u0, v0, u1, v1) in enumerate(rects):
        i, j = divmod(k, 2)
        assert j / 2 < u0 < u1 < (j + 1) / 2 and i / 2 < v0 < v1 < (i + 1) / 2
    assert atlas.image[20, 4, 0] == 80  # cell 2 is row 1, column 0
    with pytest.raises(ValueError):
        atlas.put("c4", np.zeros((16, 16, 3)))


def test_night_shadows_are_longer_not_wider_and_lighter():
    day = load_scene("chase_car").environment
    night = load_scene("night_low_light").environment
    from sim.world.layout import shadow_offset

    car = models.car_mesh(_atlas_with_movers(), 0, 0).arrays()[0]
    lengths = []
    for env in (day, night):
        off = shadow_offset(env)
        hull = town_mesh.cast_polygon(car, off)
        along = off / np.linalg.norm(off)
        across = np.array([-along[1], along[0]])
        # every vertex slides away from the sun by its height / tan(elevation); nothing grows sideways
        assert np.ptp(hull @ along) == pytest.approx(np.ptp(car[:, :2] @ along + car[:, 2] * np.linalg.norm(off)))
        assert np.ptp(hull @ across) == pytest.approx(np.ptp(car[:, :2] @ across))
        lengths.append(np.ptp(hull @ along))
    assert lengths[1] > lengths[0] + 3.0  # the 12 deg dusk sun stretches a 1.5 m car's shadow by metres
    assert town_mesh.layer_alpha(night) < town_mesh.layer_alpha(day)


def _atlas_with_movers() -> Atlas:
    atlas = Atlas(cells=8, cell_px=32)
    models.add_atlas_cells(atlas, np.random.default_rng(0), [(0.8, 0.1, 0.1)], [(0.2, 0.3, 0.8)], [(0.1, 0.1, 0.2)],
                           (0.9, 0.5, 0.1))
    return atlas


@pytest.fixture(scope="module")
def person_world():
    cfg = load_scene("person_walk", {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256,
                                     "environment.pedestrians": 2})
    return World(cfg)


def test_town_is_a_handful_of_merged_meshes(small_scene):
    # camera.cull = false: the town as merged meshes (the default cuts them into tiles, tests/sim/test_culling.py)
    world = World(dataclasses.replace(small_scene, camera=dataclasses.replace(small_scene.camera, cull=False)))
    m = world.model
    static = [g for g in range(m.ngeom) if m.body_mocapid[m.geom_bodyid[g]] < 0 and m.geom_bodyid[g] == 0]
    assert 4 <= len(static) <= 8
    assert all(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in static)
    cam = CameraRenderer(m, world.camera_id, 160, 120)
    place_behind_target(world, 5.0)
    cam.render(world.data)
    assert cam.renderer.scene.ngeom < 90  # the old town drew 278 geoms
    cam.close()
    # look-alikes: a parked and a driving car share the target's body style and paint (band 0)
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, m.geom_dataid[g]) for g in range(m.ngeom)
             if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith("traffic")}
    target_mesh = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, m.geom_dataid[world.target_geoms[0]])
    assert target_mesh in names
    style = int(target_mesh.split("car")[1].split("_")[0])
    assert any(pc.style == style and np.allclose(pc.color, small_scene.target.color) for pc in world.town.parked_cars)


def test_walkers_swing_their_limbs_and_stand_still_when_stopped(person_world):
    w = person_world
    legs = [g for g in w.target_geoms if mujoco.mj_id2name(w.model, mujoco.mjtObj.mjOBJ_GEOM, g).endswith("leg_l")]
    assert len(legs) == 1 and len(w.target_geoms) == 5  # torso + four limbs, all of the target body

    rest = np.empty(9)
    mujoco.mju_quat2Mat(rest, w.model.mesh_quat[w.model.geom_dataid[legs[0]]])

    def leg_tilt(t):
        """Angle between the leg and its rest pose in the walker's frame, deg."""
        place_behind_target(w, t)
        rel = w.data.xmat[w.target_body].reshape(3, 3).T @ w.data.geom_xmat[legs[0]].reshape(3, 3)
        d = rest.reshape(3, 3).T @ rel
        return math.degrees(math.acos(np.clip((np.trace(d) - 1) / 2, -1, 1)))

    walking = [leg_tilt(10.0 + 0.1 * k) for k in range(8)]
    assert max(walking) > 10.0 and np.ptp(walking) > 5.0  # the leg swings through the gait
    assert leg_tilt(28.0) < 1.0  # speed 0 between 26 s and 30 s: legs hang straight


def test_target_drone_spins_its_props():
    cfg = load_scene("drone_chase", {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256})
    w = World(cfg)
    names = [mujoco.mj_id2name(w.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in w.target_geoms]
    prop = w.target_geoms[names.index("target_prop0")]
    assert sum(n.startswith("target_prop") and not n.endswith("blur") for n in names) == 4
    place_behind_target(w, 3.0)
    a = w.data.geom_xmat[prop].reshape(3, 3).copy()
    hub_a = w.data.geom_xpos[prop] - w.data.xpos[w.target_body]
    place_behind_target(w, 3.002)
    b = w.data.geom_xmat[prop].reshape(3, 3)
    hub_b = w.data.geom_xpos[prop] - w.data.xpos[w.target_body]
    turned = math.degrees(math.acos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)))
    assert turned > 20  # about 68 deg in 2 ms at 95 rev/s
    assert np.linalg.norm(hub_a - hub_b) < 0.05  # spinning in place on its hub


def test_mover_shadow_follows_heading_and_falls_away_from_the_sun(person_world):
    w = person_world
    shadow = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_BODY, "target_shadow")
    g = int(np.flatnonzero(w.model.geom_bodyid == shadow)[0])
    meshes = set()
    for t in np.linspace(1.0, 59.0, 60):
        place_behind_target(w, float(t))
        meshes.add(int(w.model.geom_dataid[g]))
        centre = w.data.geom_xpos[g][:2] - w.data.xpos[w.target_body][:2]
        from sim.world.layout import shadow_offset

        assert centre @ shadow_offset(w.cfg.environment) > 0  # displaced away from the sun
    assert len(meshes) >= 4  # walking around a block: several heading bins


@pytest.mark.rendering
def test_frames_carry_fine_structure_without_noise():
    """The realism floor of issue 10 at the 2x-downscaled scale, on three clean chase_car frames."""
    cfg = load_scene("chase_car")
    w = World(cfg)
    cam = CameraRenderer(w.model, w.camera_id, cfg.camera.width, cfg.camera.height)
    dx, lap = [], []
    for t in (5.0, 25.0, 45.0):
        place_behind_target(w, t)
        grey = cv2.cvtColor(cam.render(w.data), cv2.COLOR_RGB2GRAY).astype(np.float32)
        half = cv2.resize(grey, (320, 240), interpolation=cv2.INTER_AREA)
        dx.append(np.mean(np.abs(np.diff(half, axis=1))))
        lap.append(cv2.Laplacian(half, cv2.CV_32F, ksize=1).var())
    cam.close()
    assert np.median(dx) >= 3.5 and np.median(lap) >= 430, (dx, lap)


@pytest.mark.parametrize("key, value", [("environment.haze", 1.5), ("environment.visibility_m", 10.0),
                                        ("environment.lookalike_cars", -1), ("environment.texture_px", 1000)])
def test_bad_environment_values_name_the_key(key, value):
    from scenes.loader import SceneError

    with pytest.raises(SceneError, match=key):
        load_scene("chase_car", {key: value})
