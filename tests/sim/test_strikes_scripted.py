"""Scripted strikes through the closed loop: straight into a building side, a trunk, a canopy and a parked car.

Each flight is ``uavtrack run``'s :class:`ClosedLoop` with its flight stack's
command replaced by a fixed heading-frame velocity flown through the env's
:class:`VelocityCommand` (the envelope's obstacle rule off, floor at 1 m), from
a start chosen in the town so that the first solid on the straight line is
the one aimed at. The run must end ``crashed`` (:func:`stats.outcome` on its
summary, as a sweep records it), name the solid in ``summary["strike"]``,
and strike within one control step of the contact time computed here from
the same solid's exact shape along the flown poses.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from controllers.velocity_command import VelocityCommand
from scenes.loader import load_scene
from sim.experiments import stats
from sim.loop.frame_interval import vehicle_state
from sim.loop.record import summarise
from sim.loop.runner import ClosedLoop, RunOptions, platform_of
from sim.world.airspace import airspace_of_town
from sim.world.model import World
from sim.world.solids import TARGET_BOUNDS, Obstacles
from sim.world.strike import vehicle_extent

from tests.sim.strike_paths import approach, clearance_of

# chase_car at 160x120, the target parked at its first waypoint, one parked car (and one driving, as
# distractor_cars = 2 makes), nobody walking; the envelope's obstacle rule off and its floor at 1 m
SCENE = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256,
         "environment.distractor_cars": 2, "environment.pedestrians": 0, "duration_s": 6.0,
         "target.trajectory.speed_profile": [[0.0, 0.0]], "flight.safety.avoid": "none",
         "flight.safety.min_height_m": 1.0}
SPEED_MPS = 3.0  # forward command, m/s


class _Scripted(ClosedLoop):
    """The closed loop flying a fixed heading-frame velocity through the safety envelope; it keeps each pose."""

    def __init__(self, cfg, velocity) -> None:
        super().__init__(cfg, RunOptions(tracker="oracle"))
        self.command = VelocityCommand(cfg.flight, platform_of(self.world, self.K), airspace_of_town(self.world.town))
        self.command.reset(vehicle_state(self.world, 0.0))
        self.velocity = np.asarray(velocity, float)
        self.poses: list[tuple[float, np.ndarray]] = []  # (t s, qpos[0:7]) at each control step's start

    def _control_step(self, step, state):
        self.poses.append((step * self.interval.dt_ctrl, self.world.data.qpos[0:7].copy()))
        out = self.command.step(state, self.velocity, 0.0, self.interval.dt_ctrl)
        return out.motor_thrusts, np.zeros(2)


@pytest.fixture(scope="module")
def town():
    cfg = load_scene("chase_car", SCENE)
    w = World(cfg)
    target = w.target_state(0.0)
    half, dz = TARGET_BOUNDS["car"]
    box = np.array([[*target.position[:2], target.position[2] + dz, *half, target.yaw]])
    return w.town, Obstacles.of_town(w.town), box


@pytest.mark.rendering
@pytest.mark.parametrize("kind", ["building", "trunk", "canopy", "parked car"])
def test_a_straight_flight_into_the_solid_crashes_naming_it_within_a_control_step(town, kind):
    _, ob, target_box = town
    i, start, yaw = approach(ob, target_box, kind, vehicle_extent(load_scene("chase_car", SCENE).vehicle))
    cfg = load_scene("chase_car", {**SCENE, "vehicle.start_pos_m": [float(v) for v in start],
                                   "vehicle.start_yaw_deg": math.degrees(yaw)})
    loop = _Scripted(cfg, [SPEED_MPS, 0.0, 0.0])
    rec = loop.run()
    summary = summarise(rec)
    assert rec.error is not None and rec.error.startswith("VehicleStruck: struck " + ob.names[i]), rec.error
    assert stats.outcome({"summary": summary, "error": rec.error}) == stats.CRASHED
    strike = summary["strike"]
    assert strike["what"] == ob.names[i] and strike["kind"] == kind
    assert rec.strike == strike and set(strike) == {"what", "kind", "t_s", "position_m", "point_m"}

    ext = vehicle_extent(cfg.vehicle)
    rot9 = np.empty(9)

    def clearance(q: np.ndarray) -> float:
        mujoco.mju_quat2Mat(rot9, q[3:7])
        return clearance_of(ob, i, q[0:3] + ext @ rot9.reshape(3, 3).T)

    dt = 1.0 / cfg.rates.control_hz
    t_prev, q_prev = loop.poses[-1]  # the last control step's start: the check after it found open air
    q_hit = loop.world.data.qpos[0:7].copy()  # the pose the strike was found at
    np.testing.assert_allclose(strike["position_m"], q_hit[0:3])
    g_prev, g_hit = clearance(q_prev), clearance(q_hit)
    assert g_prev > 0.0 >= g_hit
    # the contact between the two control steps, by the clearance's zero crossing
    t_contact = t_prev + dt * g_prev / (g_prev - g_hit)
    assert strike["t_s"] == pytest.approx(t_prev + dt, abs=1e-9)
    assert 0.0 <= strike["t_s"] - t_contact <= dt
    # the vehicle flew the line it was aimed along (no other solid could have been met first)
    assert abs(math.remainder(math.atan2(q_hit[1] - start[1], q_hit[0] - start[0]) - yaw, 2 * math.pi)) < 0.05
    # earlier control steps were all clear of it
    assert all(clearance(q) > 0.0 for _, q in loop.poses)
