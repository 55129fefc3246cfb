"""Target trajectories stay in free space; the loader refuses those that do not, naming the segment."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from scenes.loader import SCENES_DIR, SceneError, list_scene_names, load_scene
from sim.world import World
from sim.world.layout import build_town
from sim.world.routes import AIR_CLEARANCE_M, Obstacles, find_collision, target_trajectory, unpark_cars_in_the_way

_SMALL = {"environment.texture_px": 256, "camera.width": 160, "camera.height": 120}
# drone_chase before issue 10: it started inside a 15 m building and spent 16 % of its path inside buildings
_OLD_DRONE_LOOP = [[0.0, 0.0, 8.0], [25.0, -8.0, 10.0], [40.0, 10.0, 12.0], [20.0, 30.0, 9.0], [-10.0, 25.0, 8.0],
                   [-25.0, 5.0, 11.0]]


@pytest.fixture(scope="module")
def chase_world():
    return World(load_scene("chase_car", _SMALL))


@pytest.mark.parametrize("scene", list_scene_names())
def test_every_shipped_scene_keeps_its_target_in_free_space(scene):
    world = World(load_scene(scene, _SMALL))  # raises SceneError if the target's path meets static geometry
    path = world.target_path
    assert find_collision(path.curve, world.cfg.target.kind, world.town, length_m=path.driven_length) is None


def test_a_car_route_through_a_building_is_refused_naming_file_key_and_segment(chase_world):
    b = chase_world.town.buildings[0]
    # from the road line y = -20 straight north through building 0's centre, then back to the start
    waypoints = [[b.center[0], -21.75], [b.center[0] + 0.5, -21.75], [b.center[0], b.center[1]]]
    with pytest.raises(SceneError) as err:
        World(load_scene("chase_car", {**_SMALL, "target.trajectory.waypoints": waypoints}))
    msg = str(err.value)
    assert "chase_car.toml" in msg and "target.trajectory.waypoints: segment 1 " in msg
    assert "leaves the road network" in msg or "building" in msg


def test_parked_cars_in_the_targets_lane_are_taken_away():
    # vibration's town parks a car in its lane at (0.0, 22.4): the route wins, the car goes
    cfg = load_scene("vibration", _SMALL)
    layout = build_town(cfg.environment, np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(5)[0]))
    assert any(np.allclose(pc.center, (0.0, 22.4), atol=0.05) for pc in layout.parked_cars)
    curve = target_trajectory(cfg, build_town(cfg.environment, np.random.default_rng(1)),
                              np.random.default_rng(0)).curve
    assert find_collision(curve, "car", layout) is not None  # the lane is blocked in the layout as generated
    removed = unpark_cars_in_the_way(layout, curve, "car")
    assert len(removed) >= 1 and find_collision(curve, "car", layout) is None
    world = World(cfg)
    assert not any(np.allclose(pc.center, (0.0, 22.4), atol=0.05) for pc in world.town.parked_cars)
    # World v2 merges the parked cars into one static mesh (cut into tiles): it holds exactly the cars left in the layout
    from sim.world import models
    from sim.world.textures import Atlas

    atlas = Atlas(cells=8, cell_px=32)
    models.add_atlas_cells(atlas, np.random.default_rng(0), [(1.0, 0.0, 0.0)], [(1.0, 0.0, 0.0)], [(0.0, 0.0, 0.0)],
                           (1.0, 0.0, 0.0))
    faces = [len(models.car_mesh(atlas, pc.style, 0).arrays()[2]) for pc in world.town.parked_cars]
    tiles = [mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in world.composition.static_geoms
             if n.startswith("static_car")]
    assert tiles and sum(world.model.mesh_facenum[world.model.geom_dataid[g]] for g in tiles) == sum(faces)


@pytest.mark.parametrize("scene", list_scene_names())
def test_routes_are_accepted_whatever_the_seeds_layout(scene):
    cfg = load_scene(scene)
    for seed in range(8):
        town = build_town(cfg.environment, np.random.default_rng(1000 + seed))
        path = target_trajectory(cfg, town, np.random.default_rng(seed))
        assert find_collision(path.curve, cfg.target.kind, town, length_m=path.driven_length) is None


def test_the_old_drone_loop_is_refused_and_needs_its_clearance():
    with pytest.raises(SceneError, match=r"drone_chase.toml: target.trajectory.waypoints: segment 0 .*passes through "
                                         r"building"):
        World(load_scene("drone_chase", {**_SMALL, "target.trajectory.waypoints": _OLD_DRONE_LOOP}))
    # the same loop lifted clear of the tallest roof (18.3 m) by the clearance is accepted
    high = [[x, y, z + 18.3 + AIR_CLEARANCE_M + 0.2] for x, y, z in _OLD_DRONE_LOOP]
    World(load_scene("drone_chase", {**_SMALL, "target.trajectory.waypoints": high}))


def test_drone_clearance_is_enforced_below_a_roof(chase_world):
    town = chase_world.town
    b = max(town.buildings, key=lambda bb: bb.size[2])
    roof = b.size[2] + 0.3
    cx, cy = b.center
    curve = np.column_stack([np.linspace(cx - 30, cx + 30, 1201), np.full(1201, cy), np.full(1201, 0.0)])
    obstacles = Obstacles.of_town(town)
    for height, refused in ((roof + 0.5, True), (roof + AIR_CLEARANCE_M - 0.5, True),
                            (roof + AIR_CLEARANCE_M + 0.6, False)):
        curve[:, 2] = height
        hit = find_collision(curve, "drone", town, obstacles)
        assert (hit is not None) == refused, (height, hit)
        if refused:
            assert "building" in hit.what


def test_random_walk_targets_meet_no_parked_car_and_are_deterministic():
    over = {**_SMALL, "target.trajectory.kind": "random_walk", "environment.distractor_cars": 24}
    cfg = load_scene("chase_car", over)
    a, b = World(cfg), World(cfg)
    ts = np.arange(0.0, cfg.duration_s, 0.5)
    pa = np.array([a.target_state(t).position for t in ts])
    assert np.array_equal(pa, np.array([b.target_state(t).position for t in ts]))
    assert len(a.town.parked_cars) >= 6  # 12 parked by the layout; the few in the walk's lane are taken away
    assert find_collision(a.target_path.curve, "car", a.town, length_m=a.target_path.driven_length) is None
    other = World(load_scene("chase_car", {**over, "seed": cfg.seed + 1}))
    assert not np.array_equal(pa, np.array([other.target_state(t).position for t in ts]))


@pytest.mark.parametrize("scene", ["chase_car", "person_walk", "drone_chase"])
def test_same_scene_and_seed_give_identical_target_trajectories(scene):
    cfg = load_scene(scene, _SMALL)
    a, b = World(cfg), World(cfg)
    assert np.array_equal(a.target_path.curve, b.target_path.curve)
    ts = np.arange(0.0, cfg.duration_s, 0.1)
    assert all(np.array_equal(a.target_state(t).position, b.target_state(t).position) for t in ts)


def test_lane_waypoints_keep_the_car_on_its_lane():
    # chase_car's loop: a spline through the sparse corner knots swung the car 1.8 m over the kerb
    cfg = load_scene("chase_car", {**_SMALL, "environment.distractor_cars": 0})
    town = build_town(cfg.environment, np.random.default_rng(0))
    xy = target_trajectory(cfg, town, np.random.default_rng(0)).curve[:, :2]
    gap_x = np.min(np.abs(xy[:, :1] - town.road_lines[None]), axis=1)
    gap_y = np.min(np.abs(xy[:, 1:] - town.road_lines[None]), axis=1)
    straight = ~((gap_x < 9.0) & (gap_y < 9.0))  # away from the intersections, where the corners are cut
    assert straight.sum() > 0.5 * len(xy)
    assert np.max(np.abs(np.minimum(gap_x, gap_y)[straight] - 1.75)) < 0.3


def test_cli_refuses_a_scene_file_whose_route_hits_a_building_in_one_line(tmp_path):
    text = (SCENES_DIR / "drone_chase.toml").read_text()
    start = text.index("waypoints = [")
    end = text.index("]]", start) + 2
    bad = tmp_path / "bad_drone.toml"
    bad.write_text(text[:start] + f"waypoints = {_OLD_DRONE_LOOP}" + text[end:])
    proc = subprocess.run([sys.executable, "-m", "sim.cli", "render", str(bad), "--frames", "1", "--out",
                           str(tmp_path / "out"), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "bad_drone.toml: target.trajectory.waypoints: segment 0" in lines[0] and "building" in lines[0]
