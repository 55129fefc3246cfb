import math

import numpy as np

from controllers.chase import (ChaseController, ChaseParams, ConstantVelocityKF, ground_intersection, range_from_size,
                               standoff_error)
from controllers.gimbal import GimbalController, pixel_to_ray, ray_angle_errors
from controllers.track_loss import LossParams, TrackLossPolicy


def test_ground_intersection():
    p = ground_intersection(np.array([0.0, 0.0, 10.0]), np.array([1.0, 0.0, -1.0]) / math.sqrt(2), 0.0)
    np.testing.assert_allclose(p, [10.0, 0.0, 0.0], atol=1e-12)
    assert ground_intersection(np.zeros(3) + [0, 0, 10], np.array([0, 0, 1.0]), 0.0) is None


def test_range_from_size():
    assert range_from_size(50, 20, 500.0, 1.0) == 10.0


def test_kalman_converges_to_constant_velocity():
    kf = ConstantVelocityKF(meas_noise_m=0.5)
    rng = np.random.default_rng(0)
    late = []
    for k in range(300):
        t = k / 30
        kf.predict(1 / 30)
        kf.update(np.array([2.0 * t, -1.0 * t, 0.0]) + rng.normal(0, 0.5, 3))
        if k >= 240:
            late.append(kf.velocity)
    np.testing.assert_allclose(np.mean(late, axis=0), [2.0, -1.0, 0.0], atol=0.2)
    assert np.linalg.norm(kf.position - [2.0 * 299 / 30, -299 / 30, 0]) < 0.6


def test_standoff_behind_moving_target_with_feedforward():
    c = ChaseController(ChaseParams(standoff_distance_m=10, standoff_height_m=5))
    sp = c.update(np.array([0.0, 0, 0]), np.array([3.0, 0, 0]), np.array([-10.0, 0, 5]), 0.0, 0.01)
    np.testing.assert_allclose(sp.position, [-10, 0, 5], atol=1e-9)
    np.testing.assert_allclose(sp.velocity, [3, 0, 0])
    assert abs(sp.yaw) < 1e-9


def test_orbit_moves_around_target():
    c = ChaseController(ChaseParams(mode="orbit", orbit_radius_m=10, orbit_rate_dps=90, standoff_height_m=5))
    a = c.update(np.zeros(3), np.zeros(3), np.array([10.0, 0, 5]), 0.5, 0.5)
    assert math.isclose(np.linalg.norm(a.position[:2]), 10) and a.position[1] > 6  # 45 deg on
    assert math.isclose(np.linalg.norm(a.velocity[:2]), math.radians(90) * 10)


def test_pixel_ray_angles():
    ray = pixel_to_ray(420.0, 240.0, 500.0, 500.0, 320.0, 240.0)
    h, v = ray_angle_errors(ray)
    assert math.isclose(h, math.atan(100 / 500)) and abs(v) < 1e-12


def test_gimbal_pans_towards_a_target_on_the_right():
    g = GimbalController()
    cam_rot = np.column_stack([[0, -1, 0], [0, 0, 1], [-1, 0, 0]]).astype(float)  # looking along +x
    ray_world = cam_rot @ pixel_to_ray(500.0, 240.0, 500.0, 500.0, 320.0, 240.0)
    g.set_target_ray(ray_world)
    pan_rate, tilt_rate = g.update(cam_rot, (0.0, 0.0), np.zeros(3), 0.01)
    assert pan_rate < 0 and abs(tilt_rate) < 1e-9  # pan is CCW-positive: turn right
    pan_ff, _ = g.update(cam_rot, (0.0, 0.0), np.array([0, 0, 0.5]), 0.01)
    assert pan_ff < pan_rate - 0.4  # body yaw rate fed forward


def test_standoff_metric_is_the_controllers_ideal_set_point():
    p = ChaseParams(standoff_distance_m=10, standoff_height_m=5, height_profile=((0.0, 5.0), (10.0, 15.0)))
    c = ChaseController(p)
    tgt, vel = np.array([3.0, 4.0, 0.0]), np.array([0.0, 2.0, 0.0])
    sp = c.update(tgt, vel, np.array([3.0, -6.0, 10.0]), 5.0, 0.01)
    np.testing.assert_allclose(sp.position, [3.0, -6.0, 10.0])  # behind the target, height from the profile at 5 s
    assert standoff_error(p, sp.position, tgt, vel, 5.0) == 0.0
    assert math.isclose(standoff_error(p, sp.position + [0, 0, 2.0], tgt, vel, 5.0), 2.0)
    # a standing target: only the radial distance counts (any bearing is fine)
    assert math.isclose(standoff_error(p, np.array([13.0, 4.0, 10.0]), tgt, np.zeros(3), 5.0), 0.0, abs_tol=1e-12)


def test_kalman_gate_separates_a_consistent_from_a_jumping_measurement():
    kf = ConstantVelocityKF(accel_noise=1.0, meas_noise_m=0.5)
    for k in range(60):
        kf.predict(1 / 30)
        kf.update(np.array([2.0 * k / 30, 0.0, 0.0]))
    kf.predict(1 / 30)
    assert kf.mahalanobis2(np.array([2.0 * 60 / 30, 0.0, 0.0])) < 3.0
    assert kf.mahalanobis2(np.array([2.0 * 60 / 30, 5.0, 0.0])) > 50.0


def _judge(policy, t, good):
    return policy.update(time=t + 1 / 30, frame_time=t, good=good, score=1.0, confidence=1.0 if good else 0.0,
                         reason="ok" if good else "weak")


def test_track_loss_events():
    m = TrackLossPolicy(LossParams(lost_after_s=0.5, recover_after_s=0.2, clear_after_good=3))
    events = [_judge(m, k / 30, k < 30 or k > 70) for k in range(100)]
    kinds = [(e.kind, round(e.frame_time, 3)) for e in events if e]
    assert kinds == [("lost", 1.5), ("recovered", 2.567)]  # 15 frames after the first bad one; 6 after the first good
    assert events[45].time == events[45].frame_time + 1 / 30  # decided when the measurement became available


def test_a_single_good_frame_does_not_clear_a_bad_run():
    m = TrackLossPolicy(LossParams(lost_after_s=0.5, clear_after_good=3))
    pattern = [True] * 5 + [False, False, False, True] * 6  # one lucky frame in every four
    events = [_judge(m, k / 30, g) for k, g in enumerate(pattern)]
    assert [e.kind for e in events if e] == ["lost"]
    m2 = TrackLossPolicy(LossParams(lost_after_s=0.5, clear_after_good=3))
    pattern = [True] * 5 + [False, False, True, True, True] * 6  # three good in a row each time: never lost
    assert not any(_judge(m2, k / 30, g) for k, g in enumerate(pattern))
