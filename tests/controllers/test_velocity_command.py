"""Velocity commands through the envelope and cascade, on the numpy plant: tracking, floor, geofence, yaw."""

from __future__ import annotations

import math

import numpy as np

from controllers.flight_stack import FlightStackParams
from controllers.safety import Airspace
from controllers.velocity_command import VelocityCommand, heading_to_world, heading_yaw, world_to_heading

from .plant import Plant, platform

CONTROL_HZ = 120


def _fly(plant: Plant, cmd: VelocityCommand, command, seconds: float) -> list[bool]:
    """Fly ``command(t) -> (velocity (3,), yaw_rate)`` for ``seconds``; returns each step's override flag."""
    dt = 1.0 / CONTROL_HZ
    flags = []
    for _ in range(int(round(seconds * CONTROL_HZ))):
        vel, yaw_rate = command(plant.t)
        out = cmd.step(plant.state(), np.asarray(vel, float), yaw_rate, dt)
        flags.append(out.overridden)
        plant.apply(out.motor_thrusts, np.zeros(2))
        plant.advance(dt)
    return flags


def _setup(airspace: Airspace | None = None, position=(0.0, 0.0, 12.0)):
    pf = platform()
    plant = Plant(pf, position=position)
    cmd = VelocityCommand(FlightStackParams(), pf, airspace or Airspace.open_field(200.0))
    cmd.reset(plant.state())
    return plant, cmd


def test_heading_frame_round_trip():
    v = np.array([3.0, -1.0, 0.5])
    for yaw in (0.0, 0.7, -2.9):
        assert np.allclose(world_to_heading(heading_to_world(v, yaw), yaw), v)
    assert np.allclose(heading_to_world(np.array([1.0, 0.0, 0.0]), math.pi / 2), [0.0, 1.0, 0.0], atol=1e-12)


def test_forward_velocity_is_tracked_without_override():
    plant, cmd = _setup()
    flags = _fly(plant, cmd, lambda t: ((5.0, 0.0, 0.0), 0.0), 6.0)
    assert abs(plant.vel[0] - 5.0) < 0.3 and abs(plant.vel[1]) < 0.3 and abs(plant.vel[2]) < 0.3
    assert abs(plant.pos[2] - 12.0) < 0.5
    assert not any(flags[CONTROL_HZ * 2:])  # 5 m/s is inside every limit once the acceleration limit is past


def test_held_descent_stops_at_the_floor():
    plant, cmd = _setup()
    floor = FlightStackParams().safety.min_height_m
    flags = _fly(plant, cmd, lambda t: ((0.0, 0.0, -2.0), 0.0), 8.0)
    assert plant.min_z > floor - 0.3, plant.min_z  # never dragged through the floor by the feed-forward
    assert abs(plant.pos[2] - floor) < 0.3 and abs(plant.vel[2]) < 0.1
    assert flags[-1]  # the envelope says it is holding the command back


def test_geofence_holds_a_vehicle_flying_out():
    half = 40.0
    plant, cmd = _setup(Airspace.open_field(half), position=(25.0, 0.0, 12.0))
    _fly(plant, cmd, lambda t: ((10.0, 0.0, 0.0), 0.0), 8.0)
    fence = half - FlightStackParams().safety.geofence_margin_m
    assert plant.pos[0] < fence + 0.5, plant.pos
    assert abs(plant.vel[0]) < 0.2


def test_building_ahead_is_climbed_over():
    # a 20 m block across the path: the floor ahead is 25 m, the vehicle flies at 12 m
    airspace = Airspace(bounds=np.array([-100.0, 100.0, -100.0, 100.0]),
                        footprints=np.array([[20.0, 40.0, -50.0, 50.0]]), roofs=np.array([20.0]))
    plant, cmd = _setup(airspace)
    lowest_over_roof = math.inf
    dt = 1.0 / CONTROL_HZ
    for _ in range(10 * CONTROL_HZ):
        out = cmd.step(plant.state(), np.array([8.0, 0.0, -1.0]), 0.0, dt)
        plant.apply(out.motor_thrusts, np.zeros(2))
        plant.advance(dt)
        if 20.0 <= plant.pos[0] <= 40.0:  # over the roof
            lowest_over_roof = min(lowest_over_roof, plant.pos[2] - 20.0)
    assert plant.pos[0] > 22.0  # it got over
    assert lowest_over_roof > FlightStackParams().safety.min_height_m - 1.0, lowest_over_roof


def test_yaw_rate_turns_the_heading():
    plant, cmd = _setup()
    rate = math.radians(30.0)
    _fly(plant, cmd, lambda t: ((0.0, 0.0, 0.0), rate), 3.0)
    turned = math.remainder(heading_yaw(plant.R), 2 * math.pi)
    assert abs(turned - math.radians(90.0)) < math.radians(12.0), math.degrees(turned)
