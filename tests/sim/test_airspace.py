"""The safety envelope's airspace built from the one model of the solids."""

import numpy as np
import pytest

from controllers.safety import SafetyEnvelope, SafetyParams
from sim.world.airspace import airspace_of_town
from sim.world.layout import Building, ParkedCar, Prop, Town, Tree
from sim.world.solids import Obstacles


def _town():
    return Town(road_lines=np.array([-20.0, 20.0]), road_width=8.0, half_extent=30.0,
                buildings=[Building((10.0, 10.0), (6.0, 6.0, 9.0), 0)], trees=[Tree((-10.0, 10.0), 3.0, 2.0)],
                parked_cars=[ParkedCar((0.0, -10.0), 0.5, (1.0, 0.0, 0.0))], props=[Prop("lamp", (-10.0, -10.0), 0.0)])


def test_buildings_are_footprints_and_every_other_solid_a_disc():
    town = _town()
    air = airspace_of_town(town)
    np.testing.assert_array_equal(air.bounds, [-30.0, 30.0, -30.0, 30.0])
    np.testing.assert_allclose(air.footprints, [[6.85, 13.15, 6.85, 13.15]])  # the roof's overhang included
    np.testing.assert_allclose(air.roofs, [9.3])  # the roof slab on top of the walls
    ob = Obstacles.of_town(town)
    assert len(air.discs) == len(ob) - 1  # parked car, the lamp's arm, pole and base, trunk, canopy
    canopy = air.discs[np.argmax(air.discs[:, 3])]
    np.testing.assert_allclose(canopy, [-10.0, 10.0, 2.0, 3.0 + 1.55 * 2.0])
    car = air.discs[np.argmin(np.hypot(air.discs[:, 0], air.discs[:, 1] + 10.0))]
    np.testing.assert_allclose(car, [0.0, -10.0, np.hypot(2.2, 0.9), 1.6])


def test_the_envelope_keeps_a_set_point_clear_of_the_town_tree():
    air = airspace_of_town(_town())
    p = SafetyParams(min_height_m=2.0)
    env = SafetyEnvelope(p, air)
    top = 3.0 + 1.55 * 2.0 + p.obstacle_clearance_m
    pos, _ = env.apply(np.array([-10.0, 20.0, 3.0]), np.zeros(3), np.array([-10.0, 4.0, top]), np.zeros(3), 1 / 120)
    assert pos[2] == pytest.approx(top)
    assert env.min_altitude(np.array([0.0, 4.0]), np.array([0.0, 20.0])) == pytest.approx(p.min_height_m)
