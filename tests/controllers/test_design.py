"""Loop margins from python-control, and MuJoCo's gimbal step against the prediction."""

import math

import numpy as np
import pytest

from controllers.design import attitude_report, gimbal_report, predicted_gimbal_step
from controllers.gimbal import GimbalController


@pytest.fixture(scope="module")
def world():
    import sim  # noqa: F401
    from scenes.loader import load_scene
    from sim.world import World

    return World(load_scene("chase_car", {"environment.texture_px": 256}))


def test_gimbal_margins(world):
    for joint, (inertia, damping, kv) in world.gimbal_axis_params().items():
        rep = gimbal_report(inertia, damping, kv, world.cfg.rates.control_hz, joint)
        assert rep.phase_margin_deg >= 45 and rep.gain_margin_db >= 6, rep


def test_attitude_margins(world):
    cfg = world.cfg.vehicle
    for axis in (0, 1, 2):
        for rep in attitude_report(cfg.inertia_kgm2[axis], cfg.motor_tau_s, world.cfg.rates.control_hz, axis):
            assert rep.phase_margin_deg >= 45 and rep.gain_margin_db >= 6, rep


def _metrics(t, y, final):
    y = np.asarray(y) / final
    rise = t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]
    return rise, max(0.0, (y.max() - 1.0) * 100)


@pytest.mark.parametrize("joint", ["pan", "tilt"])
def test_mujoco_gimbal_step_matches_prediction(world, joint):
    world.reset()
    rates = world.cfg.rates
    dt = 1.0 / rates.control_hz
    start = world.gimbal_angles()
    step = math.radians(10.0)
    hold = (start[0] + step, start[1]) if joint == "pan" else (start[0], start[1] + step)
    ctrl = GimbalController()
    ctrl.hold_angles(*hold)
    idx = 0 if joint == "pan" else 1
    t, y = [0.0], [0.0]
    for k in range(int(1.5 * rates.control_hz)):
        world.set_motor_thrusts(np.full(4, world.rotors.hover_thrust))
        _, cam_rot = world.camera_pose()
        world.set_gimbal_rates(*ctrl.update(cam_rot, world.gimbal_angles(), world.uav_body_rates(), dt))
        world.step(rates.physics_hz // rates.control_hz)
        t.append((k + 1) * dt)
        y.append(world.gimbal_angles()[idx] - start[idx])
    inertia, damping, kv = world.gimbal_axis_params()[joint]
    tp, yp = predicted_gimbal_step(inertia, damping, kv, rates.control_hz, duration_s=1.5)
    rise_sim, over_sim = _metrics(np.array(t), y, step)
    rise_pred, over_pred = _metrics(tp, yp, 1.0)
    assert abs(rise_sim - rise_pred) <= 0.2 * rise_pred, (rise_sim, rise_pred)
    assert abs(over_sim - over_pred) <= max(0.2 * over_pred, 1.0), (over_sim, over_pred)
