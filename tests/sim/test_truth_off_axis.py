"""The truth box off the optical axis: boxed by what lies in the view frustum, never by points beside or behind the camera."""

import mujoco
import numpy as np
import pytest

from scenes.loader import SceneError, load_scene
from sim.sensors.camera import Intrinsics, intrinsics_of, project
from sim.sensors.truth import NEAR_M, FrameTruth, GroundTruth, TargetNotInView, clip_to_rect, initial_box
from sim.world.trajectory import TargetState

_K = Intrinsics.from_fov(160, 120, 65.0)
_WIDE = Intrinsics.from_fov(160, 120, 150.0)  # 75 deg each side: a target 60 deg off the axis is in view
# the camera at the origin looks along world +x, up +z: columns are its right, up and backward axes
_CAM_ROT = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
_STILL = TargetState(position=np.zeros(3), velocity=np.zeros(3), yaw=0.0, speed=0.0)


def _target(half: tuple[float, float, float], K: Intrinsics = _K):
    """A box target (half sizes ``half``, m) on a mocap body, and its ground truth with rays."""
    xml = f"""<mujoco><visual><global offwidth="160" offheight="120"/></visual><worldbody>
      <camera name="truth" pos="0 0 0"/>
      <body name="target" mocap="true"><geom type="box" size="{half[0]} {half[1]} {half[2]}"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    body = model.body("target").id
    return model, data, GroundTruth(model, body, np.flatnonzero(model.geom_bodyid == body), 0, K)


def _place(model, data, pos, yaw_deg: float = 0.0) -> None:
    data.mocap_pos[0] = pos
    half = np.radians(yaw_deg) / 2
    data.mocap_quat[0] = [np.cos(half), 0.0, 0.0, np.sin(half)]
    mujoco.mj_forward(model, data)


def _off_axis(angle_deg: float, distance: float) -> np.ndarray:
    """A point ``angle_deg`` off the camera's axis (to its left, level with it), ``distance`` m away."""
    a = np.radians(angle_deg)
    return distance * np.array([np.cos(a), np.sin(a), 0.0])


def _corners(data, half) -> np.ndarray:
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    return (signs * half) @ data.xmat[1].reshape(3, 3).T + data.xpos[1]


def _box_of(uv: np.ndarray, K: Intrinsics) -> np.ndarray:
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    return np.array([lo[0] + 1, lo[1] + 1, hi[0] - lo[0], hi[1] - lo[1]])


def test_a_target_60_degrees_off_axis_in_a_wide_view_is_boxed_by_its_projected_corners():
    half = (1.0, 0.5, 0.5)
    model, data, truth = _target(half, _WIDE)
    _place(model, data, _off_axis(60.0, 10.0), yaw_deg=20.0)
    tr = truth.measure(data, np.zeros(3), _CAM_ROT, _STILL)
    uv, depth = project(_corners(data, half), np.zeros(3), _CAM_ROT, _WIDE)
    assert np.all(depth > 1.0) and np.all(uv >= 0) and np.all(uv <= [160, 120])  # wholly in view
    assert np.allclose(tr.box, _box_of(uv, _WIDE), atol=1e-9)
    # 60 deg to the left: the 60-degree ray lands in it, left of the middle
    u = _WIDE.cx - _WIDE.fx * np.tan(np.radians(60.0))
    assert tr.box[0] - 1 < u < tr.box[0] - 1 + tr.box[2] < _WIDE.cx
    assert tr.in_frame and tr.visible_fraction == 1.0


def _in_view_samples(data, half, K: Intrinsics, n: int = 321) -> np.ndarray:
    """Image points of a dense grid over the box's faces that are beyond the near plane and in the image."""
    g = np.linspace(-1.0, 1.0, n)
    a, b = (m.ravel() for m in np.meshgrid(g, g))
    faces = []
    for axis in range(3):
        for side in (-1.0, 1.0):
            f = np.empty((len(a), 3))
            f[:, axis] = side
            f[:, [i for i in range(3) if i != axis]] = np.column_stack([a, b])
            faces.append(f)
    local = np.vstack(faces) * half
    world = local @ data.xmat[1].reshape(3, 3).T + data.xpos[1]
    uv, depth = project(world, np.zeros(3), _CAM_ROT, K)
    keep = (depth > NEAR_M) & np.all((uv >= 0) & (uv <= [K.width, K.height]), axis=1)
    return uv[keep]


@pytest.mark.parametrize("angle_deg", [60.0, 85.0])
def test_a_long_target_reaching_behind_the_camera_is_boxed_by_its_part_in_view(angle_deg):
    # a 24 m bus whose middle is beside the camera: half of it is behind the camera, and only its far end is in
    # the 65-degree view; the old box spread over the whole image
    half = (12.0, 1.0, 1.5)
    model, data, truth = _target(half)
    _place(model, data, _off_axis(angle_deg, 6.0) + [6.0, 0.0, 0.0])
    uv, depth = project(_corners(data, half), np.zeros(3), _CAM_ROT, _K)
    assert depth.min() < 0 < depth.max()  # it does reach behind the camera
    tr = truth.measure(data, np.zeros(3), _CAM_ROT, _STILL)
    seen = _in_view_samples(data, half, _K)
    assert len(seen) > 100
    expected = _box_of(seen, _K)
    assert np.allclose(tr.box, expected, atol=1.0), (tr.box, expected)  # the grid steps 7.5 cm
    assert tr.box[2] < 0.8 * 160 and tr.box[3] < 0.8 * 120  # not the whole image
    assert tr.visible_fraction == 1.0  # nothing hides it


@pytest.mark.parametrize("angle_deg", [85.0, 95.0, 180.0])
@pytest.mark.parametrize("half", [(1.0, 0.5, 0.5), (3.0, 1.0, 0.8)])
def test_a_target_outside_the_view_or_behind_the_camera_is_not_in_frame(angle_deg, half):
    # long along the optical axis, beside the camera: at 85 and 95 degrees the boxes reach across the camera's plane
    # (the (3, 1, 0.8) one at both distances); none is in the 65-degree view
    model, data, truth = _target(half)
    for distance in (10.0, 24.0):
        _place(model, data, _off_axis(angle_deg, distance))
        tr = truth.measure(data, np.zeros(3), _CAM_ROT, _STILL)
        assert np.all(np.isnan(tr.box)), (angle_deg, distance, tr.box)
        assert not tr.in_frame
        assert tr.visible_fraction == 0.0  # the visible share of what is in view: none
        with pytest.raises(TargetNotInView, match="not in the camera's view"):
            initial_box(tr, "scene.toml")


def test_the_box_of_a_target_straddling_the_camera_plane_at_85_degrees_was_the_whole_image():
    # the case of the issue in miniature: a car-sized box 10 m away, parallel to the optical axis, half behind the camera
    model, data, truth = _target((3.0, 1.0, 0.8))
    _place(model, data, _off_axis(85.0, 10.0))
    _, depth = project(truth.target_points_world(data), np.zeros(3), _CAM_ROT, _K)
    assert depth.min() < 0 < depth.max()
    tr = truth.measure(data, np.zeros(3), _CAM_ROT, _STILL)
    assert not np.array_equal(tr.box, [1.0, 1.0, 160.0, 120.0])
    assert np.all(np.isnan(tr.box))


@pytest.mark.rendering
def test_chase_car_started_85_degrees_off_the_car_has_no_target_in_frame_0():
    from sim.loop.frame_interval import vehicle_state
    from sim.world import World

    cfg = load_scene("chase_car", {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256,
                                   "vehicle.start_pos_m": [1.5, -45.5, 4.0]})
    world = World(cfg)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, intrinsics_of(cfg))
    world.sync_kinematics()
    state = vehicle_state(world, 0.0)
    tr = truth.measure(world.data, state.cam_pos, state.cam_rot, world.target_state(0.0))
    truth.close()
    to_target = tr.position - state.cam_pos
    off = np.degrees(np.arccos(-state.cam_rot[:, 2] @ to_target / np.linalg.norm(to_target)))
    assert 80.0 < off < 95.0, off
    assert np.all(np.isnan(tr.box)) and not tr.in_frame and tr.visible_fraction == 0.0
    with pytest.raises(SceneError, match="frame 0 .*not in the camera's view"):
        initial_box(tr, "chase_car.toml")


def test_initial_box_takes_a_seen_box_and_refuses_a_hidden_one():
    seen = FrameTruth(box=np.array([10.0, 20.0, 30.0, 40.0]), box_unclipped=np.array([10.0, 20.0, 30.0, 40.0]),
                      in_frame=True, visible_fraction=0.6, position=np.zeros(3), velocity=np.zeros(3), yaw=0.0,
                      distance=20.0)
    assert initial_box(seen, "s.toml") == (10.0, 20.0, 30.0, 40.0)
    import dataclasses

    assert initial_box(dataclasses.replace(seen, visible_fraction=float("nan")), "s.toml") == (10.0, 20.0, 30.0, 40.0)
    with pytest.raises(TargetNotInView, match="s.toml: frame 0 .*wholly hidden"):
        initial_box(dataclasses.replace(seen, visible_fraction=0.0), "s.toml")


def test_clip_to_rect_cuts_a_polygon_at_the_image_borders():
    tri = np.array([[-100.0, 50.0], [80.0, -20.0], [80.0, 120.0]])
    out = clip_to_rect(tri, np.array([160.0, 120.0]))
    assert out[:, 0].min() == pytest.approx(0.0) and out[:, 1].min() == pytest.approx(0.0)
    assert out[:, 0].max() == pytest.approx(80.0) and out[:, 1].max() == pytest.approx(120.0)
    assert len(clip_to_rect(tri + [500.0, 0.0], np.array([160.0, 120.0]))) == 0
