"""The strike check: the vehicle's real extent against the town's solids, the movers and the ground."""

import math

import numpy as np
import pytest

from scenes.loader import SceneError, load_scene
from scenes.config import VehicleConfig
from sim.world.layout import Building, ParkedCar, Prop, Town, Tree
from sim.world.solids import Obstacles
from sim.world.strike import EXTENT_STEP_M, StrikeCheck, check_start_position, vehicle_extent

_SMALL = {"environment.texture_px": 256, "camera.width": 160, "camera.height": 120}
_VEHICLE = VehicleConfig()
_TIP_M = _VEHICLE.arm_m + 0.12  # centre to the farthest rotor tip, along a rotor's direction, m
_LEVEL = np.eye(3)


def _rot(yaw=0.0, roll=0.0):
    """Body-to-world rotation: yaw about z after a roll about x, rad."""
    cy, sy, cr, sr = math.cos(yaw), math.sin(yaw), math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ rx


@pytest.fixture(scope="module")
def town():
    return Town(road_lines=np.array([-20.0, 20.0]), road_width=8.0, half_extent=30.0,
                buildings=[Building((10.0, 10.0), (6.0, 6.0, 9.0), 0)],
                trees=[Tree((-10.0, 10.0), 3.0, 2.0)],
                parked_cars=[ParkedCar((0.0, -10.0), 0.5, (1.0, 0.0, 0.0))],
                props=[Prop("lamp", (-10.0, -10.0), 0.0)])


@pytest.fixture(scope="module")
def check(town):
    return StrikeCheck(Obstacles.of_town(town), vehicle_extent(_VEHICLE), ["the target"], ["target"])


def test_the_extent_covers_the_rotor_tips_densely():
    ext = vehicle_extent(_VEHICLE)
    horizontal = np.hypot(ext[:, 0], ext[:, 1])
    assert horizontal.max() == pytest.approx(_TIP_M, abs=1e-9)
    gaps = np.sqrt(((ext[:, None] - ext[None]) ** 2).sum(axis=2))
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min(axis=1).max() <= EXTENT_STEP_M
    assert ext[:, 2].min() < -0.15  # the gimbal hangs lowest


def test_a_point_inside_each_solid_kind_is_named(town, check):
    ob = check.obstacles
    samples = {"building": ((10.0, 10.0, 5.0), "building 0 "), "parked car": ((0.0, -10.0, 1.0), "parked car 0 "),
               "trunk": ((-10.0, 10.0, 1.5), "tree 0 trunk "),
               "canopy": ((-10.0, 10.0, 3.0 + 0.7 * 2.0), "tree 0 canopy "),
               "street prop": ((-10.0, -10.0, 3.0), "street lamp 0 ")}
    one_point = StrikeCheck(ob, np.zeros((1, 3)), ground=False)
    for kind, (p, name) in samples.items():
        i = int(ob.which(np.array([p]))[0])
        assert i >= 0 and ob.kinds[i] == kind and ob.names[i].startswith(name), (kind, i)
        hit = one_point.check(2.5, np.array(p), _LEVEL)
        assert hit is not None and hit.kind == kind and hit.what == ob.names[i] and hit.t == 2.5
        np.testing.assert_array_equal(hit.point, p)
    assert ob.which(np.array([[0.0, 0.0, 5.0]]))[0] == -1
    assert check.check(0.0, np.array([0.0, 0.0, 5.0]), _LEVEL) is None
    # the lamp's arm reaches over the road: the head, 1.2 m out from the pole at 5.9 m, is solid
    assert ob.kinds[int(ob.which(np.array([[-8.8, -10.0, 5.9]]))[0])] == "street prop"


def test_a_rotor_tip_in_a_trunk_strikes_and_a_pose_10_cm_clear_does_not(check):
    axis = np.array([-10.0, 10.0])
    u = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])  # the front-left rotor's direction at yaw 0
    centre = np.r_[axis - u * (0.18 + _TIP_M - 0.02), 1.5]  # the tip 2 cm inside the 0.18 m trunk
    hit = check.check(1.0, centre, _LEVEL)
    assert hit is not None and "tree 0 trunk" in hit.what and hit.kind == "trunk"
    assert np.linalg.norm(hit.point[:2] - centre[:2]) > 0.3  # a rotor tip struck, not the centre
    assert np.hypot(*(centre[:2] - axis)) > 0.18 + 0.3  # the centre itself is 0.32 m from the bark
    clear = np.r_[axis - u * (0.18 + _TIP_M + 0.10), 1.5]
    assert check.check(1.0, clear, _LEVEL) is None
    # yaw is honoured: turned 45 deg, no rotor points at the trunk and the same centre is clear
    assert check.check(1.0, centre, _rot(yaw=math.pi / 4)) is None


def test_tilt_is_honoured_against_the_ground(check):
    low = np.array([0.0, 0.0, 0.2])  # the gimbal's swept box reaches 0.156 m below the centre
    assert check.check(0.0, low, _LEVEL) is None
    rolled = _rot(roll=math.radians(60))
    hit = check.check(0.5, low, rolled)
    assert hit is not None and hit.what == "the ground" and hit.kind == "ground"
    body = rolled.T @ (hit.point - low)
    assert hit.point[2] < 0.0 and np.hypot(body[0], body[1]) > 0.3  # a rotor tip, swung down by the roll
    assert check.check(0.0, np.array([0.0, 0.0, 0.1]), _LEVEL).what == "the ground"
    no_ground = StrikeCheck(check.obstacles, check.extent, ground=False)
    assert no_ground.check(0.0, np.array([0.0, 0.0, 0.1]), _LEVEL) is None


def test_moving_boxes_strike_with_their_yaw(check):
    car = np.array([[5.0, -5.0, 0.8, 2.25, 0.95, 0.8, 0.0]])  # the target car, its box centre 0.8 m up
    over_roof = np.array([5.0, -5.0, 1.6 + 0.1])
    hit = check.check(3.0, over_roof, _LEVEL, car)
    assert hit is not None and hit.what == "the target" and hit.kind == "target"
    assert hit.point[2] < 1.6  # the gimbal entered the roof
    assert check.check(3.0, over_roof + [0.0, 0.0, 0.2], _LEVEL, car) is None
    beside_bonnet = np.array([5.0 + 1.8, -5.0, 1.0])
    assert check.check(3.0, beside_bonnet, _LEVEL, car).what == "the target"
    turned = car.copy()
    turned[0, 6] = math.pi / 2  # across the road: the bonnet's place is open air
    assert check.check(3.0, beside_bonnet, _LEVEL, turned) is None
    assert check.check(3.0, beside_bonnet, _LEVEL, None) is None


def test_the_world_check_reads_the_movers_and_strikes_the_target():
    from sim.world.model import World

    w = World(load_scene("chase_car", _SMALL))
    sc = StrikeCheck.of_world(w)
    movers = sc.movers(w)
    assert movers.shape == (len(sc.mover_names), 7) and sc.mover_names[0] == "the target"
    assert sc.check(0.0, w.uav_position(), w.uav_rotation(), movers) is None  # the start is open air
    target = w.target_state(0.0)
    np.testing.assert_allclose(movers[0, :2], target.position[:2])
    assert movers[0, 6] == pytest.approx(math.remainder(target.yaw, 2 * math.pi), abs=1e-9)
    hit = sc.check(0.0, target.position + [0.0, 0.0, 1.0], _LEVEL, movers)
    assert hit is not None and hit.what == "the target"
    assert hit.as_dict()["what"] == "the target" and len(hit.as_dict()["position_m"]) == 3


def test_a_start_inside_a_building_is_refused_naming_file_key_and_solid():
    from sim.world.model import World

    with pytest.raises(SceneError, match=r"chase_car\.toml: vehicle\.start_pos_m: \[1\.5, 2, 4\] puts the vehicle "
                                         r"inside building \d+"):
        World(load_scene("chase_car", {**_SMALL, "vehicle.start_pos_m": [1.5, 2.0, 4.0]}))


def test_a_start_a_rotor_tip_from_a_trunk_is_refused(town):
    ob = Obstacles.of_town(town)
    # turned 45 deg, one rotor points along +x, at the trunk
    cfg = load_scene("chase_car", {"vehicle.start_pos_m": [-10.0 - 0.18 - _TIP_M + 0.05, 10.0, 1.5],
                                   "vehicle.start_yaw_deg": 45.0})
    with pytest.raises(SceneError, match=r"here\.toml: vehicle\.start_pos_m: .* inside tree 0 trunk"):
        check_start_position(cfg, ob, "here.toml")
    clear = load_scene("chase_car", {"vehicle.start_pos_m": [-10.0 - 0.18 - _TIP_M - 0.2, 10.0, 1.5],
                                     "vehicle.start_yaw_deg": 45.0})
    check_start_position(clear, ob, "here.toml")
