"""The safety envelope's floor over every static obstacle: buildings, and trees, parked cars and poles as discs."""

import math
from dataclasses import replace

import numpy as np
import pytest

from controllers.safety import Airspace, SafetyEnvelope, SafetyParams

_CANOPY = (0.0, 10.0, 2.5, 9.0)  # x, y, radius, top, m
_POLE = (45.0, 0.0, 0.08, 6.0)  # a lamp post: thin, between two samples of a long path
_DT = 1 / 120


def _airspace():
    return Airspace(bounds=np.array([-100.0, 100.0, -100.0, 100.0]), footprints=np.array([[20.0, 30.0, 20.0, 30.0]]),
                    roofs=np.array([10.0]), discs=np.array([_CANOPY, _POLE]))


def _apply(params, here, sp, vel=(0.0, 0.0, 0.0)):
    env = SafetyEnvelope(params, _airspace())
    return env.apply(np.array(sp, float), np.zeros(3), np.array(here, float), np.array(vel, float), _DT)


def test_a_path_through_a_canopy_is_raised_above_its_top_plus_the_clearance():
    p = SafetyParams()
    top = _CANOPY[3] + p.obstacle_clearance_m
    # low beside the tree, the set-point across it: stop and climb first
    pos, vel = _apply(p, (0.0, 0.0, 7.0), (0.0, 20.0, 7.0))
    np.testing.assert_allclose(pos, [0.0, 0.0, top])
    assert vel[1] == 0.0
    # high enough already: it moves on, never below canopy top + clearance
    pos, _ = _apply(p, (0.0, 0.0, top), (0.0, 20.0, 7.0))
    assert pos[1] > 0.0 and pos[2] == pytest.approx(top)
    # the vehicle's own motion ahead counts too: flying at the tree with a set-point short of it
    pos, _ = _apply(p, (0.0, 0.0, top - 0.5), (0.0, 0.5, top - 0.5), vel=(0.0, 6.0, 0.0))
    assert pos[2] == pytest.approx(top)
    # passing the canopy just outside radius + clearance: only the minimum height above the ground holds
    side = _CANOPY[2] + p.obstacle_clearance_m + 0.1
    pos, _ = _apply(p, (side, 0.0, 7.0), (side, 20.0, 7.0))
    assert pos[2] == pytest.approx(7.0)
    pos, _ = _apply(p, (side, 0.0, 1.0), (side, 20.0, 1.0))
    assert pos[2] == pytest.approx(p.min_height_m)


def test_a_thin_pole_between_two_samples_of_a_long_path_is_not_missed():
    env = SafetyEnvelope(SafetyParams(), _airspace())
    assert env.min_altitude(np.array([0.0, 0.05]), np.array([80.0, 0.05])) == pytest.approx(
        _POLE[3] + SafetyParams().obstacle_clearance_m)
    assert env.min_altitude(np.array([0.0, 5.0]), np.array([80.0, 5.0])) == pytest.approx(SafetyParams().min_height_m)


def test_clearance_zero_lifts_only_to_the_top_and_only_over_the_footprint():
    p = SafetyParams(obstacle_clearance_m=0.0)
    pos, _ = _apply(p, (0.0, 0.0, 9.5), (0.0, 20.0, 7.0))
    assert pos[2] == pytest.approx(_CANOPY[3])
    pos, _ = _apply(p, (_CANOPY[2] + 0.05, 0.0, 7.0), (_CANOPY[2] + 0.05, 20.0, 7.0))
    assert pos[2] == pytest.approx(7.0)


def test_avoid_selects_which_solids_the_floor_rule_knows():
    through_tree = ((0.0, 0.0, 7.0), (0.0, 20.0, 7.0))
    over_building = ((15.0, 25.0, 7.0), (35.0, 25.0, 7.0))
    roof = 10.0 + SafetyParams().min_height_m
    for avoid, tree_floor, building_floor in (("all", _CANOPY[3] + 1.5, roof), ("buildings", 7.0, roof),
                                              ("none", 7.0, 7.0)):
        p = replace(SafetyParams(), avoid=avoid)
        assert _apply(p, *through_tree)[0][2] == pytest.approx(tree_floor), avoid
        assert _apply(p, *over_building)[0][2] == pytest.approx(building_floor), avoid
    # "buildings" is the envelope of an airspace without discs, bit for bit
    no_discs = replace(_airspace(), discs=np.zeros((0, 4)))
    a = SafetyEnvelope(SafetyParams(), no_discs)
    b = SafetyEnvelope(replace(SafetyParams(), avoid="buildings"), _airspace())
    for here, sp in (through_tree, over_building, ((0.0, 0.0, 3.0), (40.0, -30.0, 4.0))):
        for _ in range(5):
            ra = a.apply(np.array(sp), np.zeros(3), np.array(here), np.zeros(3), _DT)
            rb = b.apply(np.array(sp), np.zeros(3), np.array(here), np.zeros(3), _DT)
            assert all(np.array_equal(x, y) for x, y in zip(ra, rb))


def test_disc_top_with_its_grid_gives_the_exhaustive_answer():
    # the lookup (discs in the grid cells the segment crosses) must not change a single answer
    rng = np.random.default_rng(7)
    discs = np.column_stack([rng.uniform(-200, 200, 400), rng.uniform(-200, 200, 400), rng.uniform(0.2, 4.0, 400),
                             rng.uniform(1.0, 12.0, 400)])
    # discs centred on grid lines and corners, met by segments along those lines
    g = Airspace.GRID_M
    discs[:40, :2] = rng.integers(-20, 20, (40, 2)) * g
    airspace = Airspace(np.array([-250.0, 250.0, -250.0, 250.0]), np.zeros((0, 4)), np.zeros(0), discs)

    def exhaustive(start, end, margin):
        # every disc, each dot product written out (x x' + y y'): numpy's matmul goes to a BLAS that may fuse the
        # multiply-add and so differ by an ulp at a disc's very edge
        seg, rel = end - start, discs[:, :2] - start
        n2 = seg[0] * seg[0] + seg[1] * seg[1]
        u = np.clip((rel[:, 0] * seg[0] + rel[:, 1] * seg[1]) / n2, 0.0, 1.0) if n2 > 0 else np.zeros(len(discs))
        gap = rel - u[:, None] * seg
        hit = gap[:, 0] * gap[:, 0] + gap[:, 1] * gap[:, 1] < (discs[:, 2] + margin) ** 2
        return float(discs[hit, 3].max()) if hit.any() else -math.inf

    answers = []
    for i in range(4000):
        start = rng.uniform(-210, 210, 2)
        length = 10.0 if i % 4 else 80.0  # long segments cross many cells
        end = start + rng.normal(0.0, length, 2) * (rng.random() < 0.95)  # some zero-length segments
        if i % 10 == 0:  # along a grid line, or axis-aligned
            start[0] = end[0] = float(rng.integers(-20, 20)) * g if i % 20 == 0 else start[0]
        margin = float(rng.choice([0.0, 1.5, 3.0]))
        answers.append(airspace.disc_top(start, end, margin))
        assert answers[-1] == exhaustive(start, end, margin), (start, end, margin)
    assert sum(np.isfinite(answers)) > 300  # the case is exercised: many segments meet a disc


def test_disc_top_at_a_discs_very_edge_and_over_a_huge_segment():
    # a segment whose squared gap to a disc equals its squared radius when each dot product rounds twice (a fused
    # multiply-add, as a BLAS matmul may use, calls it a hit): a miss, as the strict "<" says; a hair wider, a hit
    start, end = np.array([7.155158312263055, -18.211407715907658]), np.array([24.754421151345593, -10.78982910379197])
    edge = [9.62206749468001, -16.64669029929639, 0.4832179872776366, 5.0]
    for grow, top in ((0.0, -math.inf), (1e-12, 5.0)):
        discs = np.array([edge, [30.0, 30.0, 1.0, 2.0]]) + [0.0, 0.0, grow, 0.0]
        airspace = Airspace(np.array([-50.0, 50.0, -50.0, 50.0]), np.zeros((0, 4)), np.zeros(0), discs)
        assert airspace.disc_top(start, end, 0.0) == top
    # a segment 2e9 m long: the walk over the grid stops at its occupied cells (instantly)
    assert airspace.disc_top(np.array([-1e9, 30.0]), np.array([1e9, 30.5]), 0.5) == 2.0


def test_disc_top_of_a_segment_with_a_nan_end_meets_nothing():
    discs = np.array([[0.0, 0.0, 1.0, 5.0], [20.0, 0.0, 1.0, 7.0]])
    airspace = Airspace(np.array([-50.0, 50.0, -50.0, 50.0]), np.zeros((0, 4)), np.zeros(0), discs)
    assert airspace.disc_top(np.array([-5.0, 0.0]), np.array([25.0, 0.0]), 0.5) == 7.0
    for end in ([math.nan, 0.0], [math.inf, 0.0]):
        assert airspace.disc_top(np.array([-5.0, 0.0]), np.array(end), 0.5) == -math.inf  # the array formula's answer
    assert airspace.disc_top(np.array([math.inf, 0.0]), np.array([math.inf, 0.0]), 0.5) == -math.inf  # a point at inf
