import hashlib

import mujoco
import numpy as np
import pytest

from scenes.loader import load_scene
from sim.sensors.camera import CameraRenderer, Intrinsics, project
from sim.sensors.truth import GroundTruth
from sim.world import SimulationDiverged, World


@pytest.fixture(scope="module")
def world(small_scene):
    return World(small_scene)


def test_vehicle_parameters(world):
    cfg = world.cfg.vehicle
    assert 1.2 <= world.mass <= 1.8
    assert abs(4 * world.rotors.max_thrust / (world.mass * 9.81) - cfg.thrust_to_weight) < 1e-6
    # motor lag is MuJoCo actuator dynamics (a first-order filter), not Python
    m = world.model
    assert all(m.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_FILTER for i in world.motor_ids)
    assert np.allclose(m.actuator_dynprm[world.motor_ids, 0], cfg.motor_tau_s)
    yaw = m.actuator_gear[world.motor_ids, 5]
    assert np.isclose(yaw.sum(), 0) and np.all(np.abs(yaw) == cfg.yaw_moment_per_thrust_m)


def test_hover_drifts_less_than_1cm_in_5s(world):
    world.reset()
    start = world.uav_position()
    world.set_motor_thrusts(np.full(4, world.rotors.hover_thrust))
    world.set_gimbal_rates(0.0, 0.0)
    steps = int(5.0 / world.dt)
    world.step(steps)
    assert np.linalg.norm(world.uav_position() - start) < 0.01


def test_motor_lag_time_constant(world):
    world.reset()
    tau = world.cfg.vehicle.motor_tau_s
    target = world.rotors.hover_thrust * 1.5
    world.set_motor_thrusts(np.full(4, target))
    world.step(int(round(tau / world.dt)))
    rise = (world.motor_thrusts()[0] - world.rotors.hover_thrust) / (target - world.rotors.hover_thrust)
    assert abs(rise - (1 - np.exp(-1))) < 0.03


def test_linear_drag_decays_velocity(world):
    world.reset()
    world.data.qvel[0] = 5.0
    world.step(int(1.0 / world.dt))
    # m dv/dt = -c v: v(1 s) = 5 exp(-c/m)
    expect = 5.0 * np.exp(-world.cfg.vehicle.drag_ns_per_m[0] / world.mass)
    assert abs(world.uav_velocity()[0] - expect) < 0.05


def test_gimbal_rate_limit(world):
    world.reset()
    world.set_gimbal_rates(100.0, 0.0)  # far beyond the limit
    world.step(int(0.3 / world.dt))
    rate = world.gimbal_rates()[0]
    assert rate <= world.servo_rate_limit * 1.001 and rate > 0.5 * world.servo_rate_limit


def _reference_step(world, n, external_force, cams):
    """``World.step`` as first written, with per-step arrays (the compiled path must match it bit for bit)."""
    from .test_disturbances import _array_body_wrench

    d, b, vib = world.data, world.uav_body, world.vibration
    drag = np.asarray(world.cfg.vehicle.drag_ns_per_m, float)
    for _ in range(n):
        air = world.wind.step(world.dt) if world.wind.active else 0.0
        force = -drag * (d.qvel[0:3] - air)
        if external_force is not None:
            force = force + external_force
        torque = np.cross(d.subtree_com[b] - d.xipos[b], force)
        if vib.active:
            vib.phase, f_body, t_body = _array_body_wrench(vib, vib.phase, d.act[world.motor_act], world.dt)
            rot = d.xmat[b].reshape(3, 3)
            force = force + rot @ f_body
            torque = torque + rot @ t_body
        d.xfrc_applied[b, 0:3] = force
        d.xfrc_applied[b, 3:6] = torque
        mujoco.mj_step(world.model, d)
        cams.append(d.cam_xmat[world.camera_id].reshape(3, 3).copy())


@pytest.mark.parametrize("what", ["qvel", "qpos"])
def test_a_state_mujoco_resets_ends_the_flight_at_the_steps_end(small_scene, what):
    world = World(small_scene)
    world.step(12)
    t_start = world.data.time
    getattr(world.data, what)[:] = 1e12  # MuJoCo warns, resets MjData (state and clock to 0) and steps on
    with pytest.raises(SimulationDiverged, match=rf"bad {what}; MuJoCo reset the state\) by t={t_start + 10 * world.dt:.3f}$"):
        world.step(10)
    assert world.data.time < t_start  # the reset it would otherwise have flown on from


def test_step_is_bit_identical_to_the_array_formulas():
    import copy

    cfg = load_scene("vibration", {"environment.texture_px": 256, "camera.width": 160, "camera.height": 120,
                                   "disturbances.wind_mps": [2.0, -1.0, 0.0], "disturbances.gust_std_mps": 1.5})
    world = World(cfg)
    world.data.qvel[0:3] = [1.0, -0.5, 0.3]
    mujoco.mj_forward(world.model, world.data)
    start = mujoco.MjData(world.model)
    mujoco.mj_copyData(start, world.model, world.data)
    phase, gust, rng = world.vibration.phase.copy(), world.wind.gust.copy(), copy.deepcopy(world.wind.rng)
    n = cfg.rates.physics_hz // cfg.rates.control_hz
    plan = [(world.rotors.hover_thrust * (1 + 0.3 * np.sin([k, k + 1, k + 2, k + 3])),
             np.array([0.4, 0.0, -0.2]) if k % 3 == 0 else None) for k in range(12)]
    runs = []
    for compiled in (False, True):
        mujoco.mj_copyData(world.data, world.model, start)
        world.vibration.phase, world.wind.gust, world.wind.rng = phase.copy(), gust.copy(), copy.deepcopy(rng)
        cams, block = [], np.empty((n, 3, 3))
        for thrusts, force in plan:
            world.set_motor_thrusts(thrusts)
            if compiled:
                world.step(n, external_force=force, camera_out=block)
                cams.extend(block.copy())
            else:
                _reference_step(world, n, force, cams)
        runs.append((world.data.qpos.copy(), world.data.qvel.copy(), world.data.act.copy(),
                     world.data.xfrc_applied.copy(), np.array(cams), world.vibration.phase.copy()))
    assert np.abs(runs[0][1][:3]).max() > 0.1  # it moved, and the vibration and gusts acted
    for ref, new in zip(*runs):
        assert np.array_equal(ref, new)


def test_intrinsics_from_fov():
    K = Intrinsics.from_fov(640, 480, 65.0)
    assert np.isclose(2 * np.degrees(np.arctan(320 / K.fx)), 65.0)
    assert (K.cx, K.cy) == (320, 240) and K.fx == K.fy


@pytest.mark.rendering
def test_known_point_projects_within_1px():
    xml = """<mujoco><visual><global offwidth="640" offheight="480"/><headlight ambient="1 1 1"/></visual>
    <worldbody><camera name="c" pos="0.3 -0.2 5" xyaxes="0.96 0.28 0 -0.2 0.68 0.7" fovy="{fovy}"/>
    <geom type="sphere" size="0.03" pos="1.1 2.7 0.4" rgba="1 1 1 1"/></worldbody></mujoco>"""
    K = Intrinsics.from_fov(640, 480, 65.0)
    model = mujoco.MjModel.from_xml_string(xml.format(fovy=K.vfov_deg))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = CameraRenderer(model, 0, 640, 480)
    img = cam.render(data)
    ys, xs = np.nonzero(img[..., 0] > 40)
    measured = np.array([xs.mean() + 0.5, ys.mean() + 0.5])  # pixel centres, continuous coordinates
    uv, depth = project(np.array([[1.1, 2.7, 0.4]]), data.cam_xpos[0], data.cam_xmat[0].reshape(3, 3), K)
    assert depth[0] > 0
    assert np.linalg.norm(uv[0] - measured) < 1.0


def _iou(a, b):
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0, x2 - x1) * max(0, y2 - y1)
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def _look_at_target(world, t):
    """Place the vehicle at the scene's standoff behind the target (sim.world.poses does it for `render`)."""
    from sim.world import place_behind_target

    place_behind_target(world, t)
    return world.target_state(t)


@pytest.mark.rendering
@pytest.mark.parametrize("scene", ["chase_car", "person_walk", "drone_chase"])
def test_projected_box_matches_full_resolution_segmentation(scene):
    cfg = load_scene(scene, {"environment.texture_px": 512, "environment.trees": 0, "environment.buildings_per_block": 0,
                             "environment.distractor_cars": 0, "environment.pedestrians": 0,
                             "environment.street_furniture": False})
    world = World(cfg)
    c = cfg.camera
    K = Intrinsics.from_fov(c.width, c.height, c.hfov_deg)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, K)
    seg = CameraRenderer(world.model, world.camera_id, c.width, c.height, segmentation=True)
    for t in (5.0, 20.0):
        st = _look_at_target(world, t)
        pos, rot = world.camera_pose()
        ft = truth.measure(world.data, pos, rot, st)
        s = seg.render(world.data)
        ys, xs = np.nonzero((s[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(s[..., 0], world.target_geoms))
        seg_box = (xs.min() + 1, ys.min() + 1, xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)
        assert ft.in_frame and _iou(ft.box, seg_box) >= 0.9, (scene, t, ft.box, seg_box)
        assert ft.visible_fraction > 0.85


@pytest.mark.rendering
def test_occluded_target_has_low_visible_fraction(small_scene):
    world = World(small_scene)
    K = Intrinsics.from_fov(small_scene.camera.width, small_scene.camera.height, small_scene.camera.hfov_deg)
    truth = GroundTruth(world.model, world.target_body, world.target_geoms, world.truth_camera_id, K)
    st = _look_at_target(world, 5.0)
    pos, rot = world.camera_pose()
    clear = truth.measure(world.data, pos, rot, st).visible_fraction
    # park a passing car in the line of sight, half way between camera and target
    body = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "traffic0")
    mid = world.model.body_mocapid[body]
    world.data.mocap_pos[mid] = 0.5 * (pos + st.position) - [0.0, 0.0, 0.8]
    world.data.mocap_quat[mid] = world.data.mocap_quat[world.target_mocap]
    mujoco.mj_forward(world.model, world.data)
    blocked = truth.measure(world.data, pos, rot, st).visible_fraction
    assert clear > 0.85 and blocked < 0.2


@pytest.mark.rendering
def test_same_seed_same_frame_hash(small_scene):
    def frame_hash(cfg):
        world = World(cfg)
        cam = CameraRenderer(world.model, world.camera_id, cfg.camera.width, cfg.camera.height)
        for k in range(20):
            world.update_kinematics(world.time)
            world.set_motor_thrusts(np.full(4, world.rotors.hover_thrust * (1 + 0.01 * np.sin(k))))
            world.step(5)
        world.update_kinematics(world.time)
        mujoco.mj_forward(world.model, world.data)
        return hashlib.sha256(cam.render(world.data).tobytes()).hexdigest()

    from dataclasses import replace

    assert frame_hash(small_scene) == frame_hash(small_scene)
    assert frame_hash(small_scene) != frame_hash(replace(small_scene, seed=small_scene.seed + 1))


@pytest.mark.rendering
def test_render_command_writes_frames_with_truth(tmp_path):
    import json
    import subprocess
    import sys

    import cv2

    res = subprocess.run([sys.executable, "-m", "sim.cli", "render", "chase_car", "--frames", "3", "--out", str(tmp_path),
                          "--quiet"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    img = cv2.imread(str(tmp_path / "000003.png"))
    assert img.shape == (480, 640, 3) and img.std() > 20  # textured, not a flat test card
    rows = json.loads((tmp_path / "truth.json").read_text())
    assert len(rows) == 3 and all(r["in_frame"] and r["visible_fraction"] > 0.8 for r in rows)
