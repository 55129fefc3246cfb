"""Visibility by ray casting: agreement with the segmentation pass, mesh targets, cameras inside foliage."""

import mujoco
import numpy as np
import pytest

from scenes.loader import load_scene
from sim.sensors.camera import Intrinsics, intrinsics_of
from sim.sensors.truth import GroundTruth, view_basis
from sim.world import World, place_behind_target

_K = Intrinsics.from_fov(160, 120, 65.0)


def _small(name: str, seed: int):
    return load_scene(name, {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256, "seed": seed})


# occlusion: a low chase down a tree-lined road; person_walk: a walker among trees (canopies hide her on seed 2)
@pytest.mark.rendering
@pytest.mark.parametrize("scene, seed, step_s", [("occlusion", 1, 0.25), ("occlusion", 2, 0.25), ("occlusion", 3, 0.25),
                                                 ("person_walk", 1, 0.5), ("person_walk", 2, 0.5),
                                                 ("person_walk", 3, 0.5)])
def test_rays_agree_with_segmentation(scene, seed, step_s):
    cfg = _small(scene, seed)
    world = World(cfg)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, intrinsics_of(cfg))
    rays, seg = [], []
    for t in np.arange(0.0, cfg.duration_s, step_s):
        place_behind_target(world, t)
        pos, rot = world.camera_pose()
        rays.append(truth.ray_visible_fraction(world.data, pos))
        seg.append(truth.segmentation_visible_fraction(world.data, pos, rot))
    truth.close()
    rays, seg = np.array(rays), np.array(seg)
    diff = np.abs(rays - seg)
    if scene == "occlusion" or seed == 2:  # the run must hold real occlusions for the agreement to mean anything
        assert np.sum(seg < 0.8) >= 5 and seg.min() < 0.1, np.round(seg, 2)
    # measured (issue 17, 256 rays): max 0.016-0.033, mean <= 0.004; surface samples (before) reached 0.11
    assert diff.max() <= 0.05, (diff.max(), step_s * np.argmax(diff))
    assert diff.mean() < 0.01


@pytest.mark.rendering
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_camera_inside_a_town_canopy_sees_out_of_it_as_the_renderer_does(seed):
    # World v2 merges every canopy into one mesh of lumpy clumps: from the middle of a tree's canopy (inside its
    # three clumps), the renderer culls their inner faces and shows what lies beyond; the rays must agree
    cfg = _small("occlusion", seed)
    world = World(cfg)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, intrinsics_of(cfg))
    place_behind_target(world, 10.0)
    target = world.data.xpos[world.target_body]
    trees = sorted(world.town.trees, key=lambda tr: np.hypot(*(np.array(tr.center) - target[:2])))[:6]
    veg = [world.model.geom(n).id for n in world.composition.static_geoms if n.startswith("static_vegetation")]
    looked = []
    for tree in trees:
        heights = tree.trunk_height + tree.canopy_radius * np.array([0.7, 0.5, 0.9, 0.3, 1.1])
        inside = [z for z in heights if _inside_mesh(world.model, world.data, veg, np.array([*tree.center, z]))]
        if not inside:
            continue
        pos = np.array([*tree.center, inside[0]])
        look = target - pos
        rot = np.column_stack(view_basis(look)[:2] + (-look / np.linalg.norm(look),))
        ray = truth.ray_visible_fraction(world.data, pos)
        seg = truth.segmentation_visible_fraction(world.data, pos, rot)
        looked.append((ray, seg))
        assert abs(ray - seg) <= 0.05, (tree, ray, seg)
    truth.close()
    # the case is exercised: cameras inside several canopies, the car seen from inside some
    assert len(looked) >= 4 and max(seg for _, seg in looked) > 0.5, looked


def _inside_mesh(model, data, geoms: list[int], point: np.ndarray) -> bool:
    """Whether ``point`` is inside a closed part of meshes ``geoms`` (the tiles of one town mesh): most rays from it
    first meet a face from behind.

    (Parity would not do: a point inside two of a canopy's overlapping clumps crosses an even number of faces.)
    """
    directions = np.vstack([np.eye(3), -np.eye(3), np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T])
    normal = np.zeros(3)
    from_behind = 0
    for d in directions / np.linalg.norm(directions, axis=1, keepdims=True):
        hits = []
        for geom in geoms:
            dist = mujoco.mj_rayMesh(model, data, geom, point, d, normal)
            if dist >= 0:
                hits.append((dist, float(normal @ d)))
        if hits and min(hits)[1] > 0:
            from_behind += 1
    return from_behind > len(directions) // 2


@pytest.mark.rendering
@pytest.mark.parametrize("wall", ['type="box" size="0.01 3 3"', 'type="mesh" mesh="cube"'])
def test_a_surface_inside_the_near_plane_hides_nothing_as_in_the_render(wall):
    # a wall 1.5-3.5 cm from the camera is clipped by the renderer's near plane (5 cm in this model): both see the cube
    xml = f"""<mujoco><statistic extent="100"/><visual><map znear="0.0005"/><global offwidth="160" offheight="120"/>
    </visual><asset><mesh name="cube" vertex="-1 -1 -1  1 -1 -1  -1 1 -1  1 1 -1  -1 -1 1  1 -1 1  -1 1 1  1 1 1"
    scale="0.01 3 3"/></asset><worldbody><camera name="truth" pos="0 0 0" xyaxes="0 -1 0 0 0 1"/>
      <geom name="wall" {wall} pos="0.025 0 0"/>
      <body name="target" pos="10 0 0" mocap="true"><geom type="box" size="1 1 1"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target")
    truth = GroundTruth(model, body, np.flatnonzero(model.geom_bodyid == body), 0, _K)
    assert truth.znear == pytest.approx(0.05)
    rot = data.cam_xmat[0].reshape(3, 3)
    assert truth.segmentation_visible_fraction(data, np.zeros(3), rot) == pytest.approx(1.0, abs=0.01)
    assert truth.ray_visible_fraction(data, np.zeros(3), np.array([1.0, 0.0, 0.0])) == 1.0
    # moved out past the near plane, the same wall hides the cube in both
    model.geom_pos[model.geom("wall").id] = [0.2, 0.0, 0.0]
    mujoco.mj_forward(model, data)
    assert truth.segmentation_visible_fraction(data, np.zeros(3), rot) == 0.0
    assert truth.ray_visible_fraction(data, np.zeros(3), np.array([1.0, 0.0, 0.0])) == 0.0
    truth.close()


def _scene_xml(target: str) -> str:
    return f"""<mujoco><visual><global offwidth="160" offheight="120"/></visual>
    <asset><mesh name="cube" vertex="-1 -1 -1  1 -1 -1  -1 1 -1  1 1 -1  -1 -1 1  1 -1 1  -1 1 1  1 1 1"/></asset>
    <worldbody>
      <camera name="truth" pos="0 0 0" xyaxes="0 -1 0 0 0 1"/>
      <geom name="wall" type="box" size="0.2 3 {{wall}}" pos="5 0 {{wall_z}}"/>
      <canopy_placeholder/>
      <body name="target" pos="10 0 0" mocap="true">{target}</body>
    </worldbody></mujoco>"""


def _fraction(target_geom: str, wall_half_z: float, enclose_camera: bool = False) -> float:
    xml = _scene_xml(target_geom).format(wall=wall_half_z, wall_z=-1.0 - wall_half_z + 1.0)
    xml = xml.replace("<canopy_placeholder/>", '<geom name="canopy" type="ellipsoid" size="2 2 1.5" pos="0.3 0 0"/>'
                      if enclose_camera else "")
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target")
    geoms = np.flatnonzero(model.geom_bodyid == body)
    truth = GroundTruth(model, body, geoms, 0, _K)
    return truth.ray_visible_fraction(data, np.zeros(3))


@pytest.mark.parametrize("target", ['<geom type="box" size="1 1 1"/>', '<geom type="mesh" mesh="cube"/>'])
def test_a_wall_over_the_lower_half_hides_half_of_a_box_or_mesh(target):
    # the wall's top edge is at z = 0: it covers the lower half of the 2 m cube seen from the origin
    assert _fraction(target, 5.0) == pytest.approx(0.5, abs=0.06)
    # a wall lowered out of the line of sight hides nothing
    low = _scene_xml(target).format(wall=0.5, wall_z=-20.0)
    model = mujoco.MjModel.from_xml_string(low.replace("<canopy_placeholder/>", ""))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target")
    truth = GroundTruth(model, body, np.flatnonzero(model.geom_bodyid == body), 0, _K)
    assert truth.ray_visible_fraction(data, np.zeros(3)) == 1.0


def test_a_camera_inside_a_canopy_sees_through_it_as_the_renderer_does():
    # the renderer culls a geom's inner faces, so the canopy around the camera hides nothing
    assert _fraction('<geom type="sphere" size="1"/>', 5.0, enclose_camera=True) == pytest.approx(
        _fraction('<geom type="sphere" size="1"/>', 5.0), abs=1e-9)


@pytest.mark.parametrize("target, share", [('<geom type="sphere" size="1"/>', np.pi / 4),
                                            ('<geom type="box" size="1 1 1"/>', 1.0),
                                            ('<geom type="mesh" mesh="cube"/>', 1.0)])
def test_the_ray_grid_spans_the_target_and_its_outline_rays_meet_it(target, share):
    xml = _scene_xml(target).format(wall=0.5, wall_z=-20.0).replace("<canopy_placeholder/>", "")
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target")
    truth = GroundTruth(model, body, np.flatnonzero(model.geom_bodyid == body), 0, _K, n_rays=400)
    vec = truth.ray_grid(data, np.zeros(3))
    assert 0.9 * 400 <= len(vec) <= 400 and np.allclose(np.linalg.norm(vec, axis=1), 1.0)
    slope = np.abs(vec[:, 1:] / vec[:, :1])  # the target (+-1 m at 10 m) seen along x: within the 1.1/9 cone
    assert slope.max() <= 1.0 / 9.0 + 1e-9
    # a square grid over the outline's box: a sphere fills pi/4 of it, a box seen face on all of it
    outline = np.count_nonzero(truth._target_hits(data, np.zeros(3), vec) >= 0)
    assert outline / len(vec) == pytest.approx(share, abs=0.06)


def test_ground_truth_refuses_an_unknown_visibility_method(small_scene):
    world = World(small_scene)
    with pytest.raises(ValueError, match="rays"):
        GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id,
                    intrinsics_of(small_scene), visibility="pixels")


def test_scene_key_selects_the_visibility_method():
    from scenes.loader import SceneError
    from sim.loop.runner import ClosedLoop, RunOptions

    small = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}
    assert load_scene("chase_car", small).truth.visibility == "rays"
    cfg = load_scene("chase_car", {**small, "truth.visibility": "segmentation"})
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle"))
    assert loop.truth.visibility == "segmentation"
    loop.truth.close()
    loop.capture.close()
    with pytest.raises(SceneError, match="truth.visibility"):
        load_scene("chase_car", {"truth.visibility": "pixels"})
