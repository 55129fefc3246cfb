"""Loss and recovery judged on the numpy plant's camera held still: what counts as evidence of the target.

The plant stands still here (a camera on a mast): the judgement of measurements
(``FlightStack.observe``) does not depend on where the vehicle flies, and
without the rigid-body integration each case costs a few milliseconds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.flight_stack import FlightStack, FlightStackParams
from controllers.safety import Airspace

from .plant import Plant, measure, platform

FRAME_HZ = 30
CAR = 0.75  # the prior's car centre height, m
SIZE = 4.4  # the prior's car size, m


def _stack(evidence: bool = True, params: FlightStackParams | None = None) -> tuple[FlightStack, Plant]:
    pf = platform()
    stack = FlightStack(params or FlightStackParams(), pf, Airspace.open_field(200.0), "car",
                        confidence_is_evidence=evidence)
    return stack, Plant(pf, position=(-10.0, 0.0, 20.0), tilt_deg=45.0)


def _feed(stack: FlightStack, plant: Plant, t0: float, seconds: float, point, size_m: float = SIZE,
          confidence: float = 1.0, noise_px: float = 0.0, rng: np.random.Generator | None = None):
    """One measurement per frame of ``point(t)`` (3,) from the still camera; returns (events, verdicts)."""
    events, verdicts = [], []
    for k in range(int(round(seconds * FRAME_HZ))):
        plant.t = t0 + k / FRAME_HZ
        m = measure(stack.platform, plant, np.asarray(point(plant.t), float), size_m, confidence)
        if noise_px:
            m = dataclasses.replace(m, box=m.box + np.r_[rng.normal(0.0, noise_px, 2), 0.0, 0.0])
        ev = stack.observe(m)
        verdicts.append(stack.verdict)
        if ev is not None:
            events.append(ev)
    return events, verdicts


def car(t: float) -> np.ndarray:
    """The car drives along +x at 3 m/s."""
    return np.array([3.0 * t, 0.0, CAR])


def _lose(stack: FlightStack, plant: Plant) -> float:
    """Track the car for 3 s, then the box jumps 25 m aside: lost 0.5 s later. Returns the loss's frame time."""
    events, verdicts = _feed(stack, plant, 0.0, 3.0, car)
    assert not events and verdicts[-1] == "ok"
    events, _ = _feed(stack, plant, 3.0, 1.0, lambda t: np.array([9.0, 25.0, CAR]))
    assert [e.kind for e in events] == ["lost"]
    return events[0].frame_time


@pytest.mark.parametrize("evidence", [True, False])
def test_a_box_of_the_wrong_size_is_refused_and_the_right_one_recovers_after_the_required_time(evidence):
    stack, plant = _stack(evidence)
    _lose(stack, plant)
    # on the car where it drove, but 1.8 times its size at that range (plausible for a car, not for this one)
    events, verdicts = _feed(stack, plant, 4.0, 2.5, car, size_m=1.8 * SIZE)
    assert not events and set(verdicts) == {"size"}
    events, _ = _feed(stack, plant, 6.5, 3.0, car)
    assert [e.kind for e in events] == ["recovered"]
    lp = stack.params.loss
    assert lp.recover_after_found_only_s > lp.recover_after_s >= 1.0  # found-only trackers must show more
    needed = lp.recover_after_s if evidence else lp.recover_after_found_only_s
    # the run starts once the candidate is evidence: at once for a real score; for a found flag, once its
    # velocity tells it from the static background (about half a second at 3 m/s)
    after = events[0].frame_time - 6.5
    assert needed - 1 / FRAME_HZ <= after <= needed + (2.5 / FRAME_HZ if evidence else 1.0)
    assert stack.mode == "chase" and np.linalg.norm(stack.kf.velocity - [3.0, 0.0, 0.0]) < 0.8


def test_a_box_much_smaller_than_the_car_does_not_recover_even_if_it_was_tracked_so():
    stack, plant = _stack()
    small = 1.6  # m: above the tracking floor (0.8 x 1.5 m), below half the car's 4.4 m (a collapsed scale)
    events, verdicts = _feed(stack, plant, 0.0, 3.0, car, size_m=small)
    assert not events and verdicts[-1] == "ok"
    _feed(stack, plant, 3.0, 1.0, lambda t: np.array([9.0, 25.0, CAR]))
    assert stack.policy.lost
    events, verdicts = _feed(stack, plant, 4.0, 2.0, car, size_m=small)
    assert not events and set(verdicts) == {"size"}


def test_no_recovery_onto_a_box_that_tracking_would_refuse_at_once():
    # first fix 6 m (a car seen from its side, truth boxes up to 5.3 m on orbit_viewpoint): a 2.5 m candidate passes
    # the prior's floor (2.2 m) but not half the first fix (3 m): recovering onto it would be lost again 0.5 s later
    stack, plant = _stack()
    events, _ = _feed(stack, plant, 0.0, 3.0, car, size_m=6.0)
    assert not events
    _feed(stack, plant, 3.0, 1.0, lambda t: np.array([9.0, 25.0, CAR]), size_m=6.0)
    assert stack.policy.lost
    events, verdicts = _feed(stack, plant, 4.0, 2.0, car, size_m=2.5)
    assert not events and set(verdicts) == {"size"}
    events, _ = _feed(stack, plant, 6.0, 2.0, car, size_m=5.0)  # the car's own size recovers
    assert [e.kind for e in events] == ["recovered"]


def test_a_confident_box_moving_against_the_predicted_motion_is_no_recovery():
    stack, plant = _stack()
    _lose(stack, plant)
    # from where the car would be, something driving back the other way at 10 m/s, confidently tracked
    events, verdicts = _feed(stack, plant, 5.0, 1.5, lambda t: np.array([15.0 - 10.0 * (t - 5.0), 0.0, CAR]))
    assert not events and "motion" in verdicts  # longer than the 1 s a recovery needs
    assert verdicts[-FRAME_HZ // 2:] == ["motion"] * (FRAME_HZ // 2)  # and it stays refused


def test_a_found_only_tracker_stuck_on_the_static_background_does_not_recover():
    stack, plant = _stack(evidence=False)
    _lose(stack, plant)
    # a found/lost tracker's box parked on the ground where the car was 1.5 s after the loss: it says found
    events, verdicts = _feed(stack, plant, 5.0, 4.0, lambda t: np.array([15.0, 0.0, CAR]))
    assert not events and verdicts[-2 * FRAME_HZ:] == ["static"] * (2 * FRAME_HZ)


def test_a_box_centred_off_the_image_is_no_measurement():
    stack, plant = _stack()
    m = measure(stack.platform, plant, car(0.0), SIZE, 1.0)
    assert stack.hypothesis(m)[2] == "ok"
    w = stack.platform.width
    off = dataclasses.replace(m, box=np.array([w - 10.0, m.box[1], 40.0, m.box[3]]))  # centre 10 px past the edge
    assert stack.hypothesis(off)[2] == "implausible: outside the image"


def test_a_box_too_small_for_the_car_is_no_measurement():
    stack, plant = _stack()
    prior = stack.params.prior.car
    lo = prior.min_size_m * stack.params.loss.size_ratio_min  # 1.2 m: a tracker's scale collapsed onto a part
    assert stack.hypothesis(measure(stack.platform, plant, car(0.0), 1.1 * lo, 1.0))[2] == "ok"
    assert stack.hypothesis(measure(stack.platform, plant, car(0.0), 0.9 * lo, 1.0))[2] == "implausible: box size"


@pytest.mark.parametrize("fraction, lost", [(0.6, False), (0.4, True)])
def test_a_box_shrunk_onto_a_part_of_the_car_is_lost(fraction, lost):
    # orbit_viewpoint, srdcf, seed 3: the box stayed centred on the car while its scale fell to a third of the
    # first fix's; the floor is half of it (above the prior's 1.2 m here: first fix 4.4 m)
    stack, plant = _stack()
    assert stack.params.loss.min_extent_of_first == 0.5
    events, verdicts = _feed(stack, plant, 0.0, 3.0, car)
    assert not events and verdicts[-1] == "ok"
    events, verdicts = _feed(stack, plant, 3.0, 1.0, car, size_m=fraction * SIZE)
    if lost:
        assert [(e.kind, e.reason) for e in events] == [("lost", "size")]
        assert events[0].frame_time == pytest.approx(3.0 + stack.params.loss.lost_after_s, abs=1.5 / FRAME_HZ)
    else:
        assert not events and set(verdicts) == {"ok"}


@pytest.mark.parametrize("evidence", [True, False])
def test_a_found_only_target_that_stops_is_lost_and_a_scored_one_is_not(evidence):
    stack, plant = _stack(evidence)
    fast = lambda t: np.array([6.0 * t, 0.0, CAR])  # noqa: E731 - seen moving at 6 m/s
    events, _ = _feed(stack, plant, 0.0, 3.0, fast)
    assert not events
    # the box stays where the car was at 3 s: the car stopped, or a found/lost tracker stuck to the road
    events, verdicts = _feed(stack, plant, 3.0, 2.5, lambda t: fast(3.0))
    if evidence:
        assert not events and "static" not in verdicts
    else:
        assert [(e.kind, e.reason) for e in events] == [("lost", "static")] and events[0].frame_time < 3.0 + 2.0


def test_a_weak_confidence_never_starts_a_recovery():
    stack, plant = _stack()
    _lose(stack, plant)
    events, verdicts = _feed(stack, plant, 5.0, 2.0, car, confidence=stack.params.loss.recover_confidence - 0.1)
    assert not events and set(verdicts) == {"weak"}


def _fast_motion_route():
    """Position of the ``fast_motion`` car at time t, from the scene file through the simulator's own route code."""
    from scenes.loader import load_scene
    from sim.world.routes import _LANE_KNOT_M, split_polyline
    from sim.world.trajectory import PathTrajectory, catmull_rom_segments, s_from_time_profile

    cfg = load_scene("fast_motion")
    tr = cfg.target.trajectory
    pts = np.array([(w[0], w[1], tr.altitude_m) for w in tr.waypoints], float)
    knots, _ = split_polyline(pts, tr.closed, _LANE_KNOT_M)
    curve, _ = catmull_rom_segments(knots, tr.closed)
    path = PathTrajectory(curve, tr.closed, s_from_time_profile(tr.speed_profile, cfg.duration_s))
    return lambda t: path.state(t).position + np.array([0.0, 0.0, CAR]), path


def _overhead(stack: FlightStack) -> Plant:
    """The still camera 60 m above the middle of fast_motion's block, looking straight down."""
    return Plant(stack.platform, position=(0.0, 0.0, 60.0), tilt_deg=90.0)


def test_fast_motion_corners_at_14_mps_are_plausible_and_the_same_swerve_from_a_slow_car_is_not():
    route, path = _fast_motion_route()
    ts = np.arange(6.0, 11.0, 0.01)
    v = np.array([path.state(t).velocity for t in ts])
    assert np.linalg.norm(v[25:] - v[:-25], axis=1).max() > 13.0  # the route: 13.5 m/s of velocity change in 0.25 s
    stack, _ = _stack()
    plant = _overhead(stack)
    rng = np.random.default_rng(3)
    events, verdicts = _feed(stack, plant, 0.0, 20.0, route, noise_px=0.3, rng=rng)  # 14 m/s corners at 7-10 s
    assert not events and verdicts[1:] == ["ok"] * (len(verdicts) - 1)
    # the old single bound (8 m/s^2 whatever the speed) refuses those corners
    prior = stack.params.prior
    flat = dataclasses.replace(prior, car=dataclasses.replace(prior.car, min_turn_radius_m=1e3))
    old, _ = _stack(params=dataclasses.replace(FlightStackParams(), prior=flat))
    _, verdicts = _feed(old, _overhead(old), 0.0, 20.0, route, noise_px=0.3, rng=np.random.default_rng(3))
    assert "implausible: acceleration" in verdicts
    # the same velocity change, the box suddenly sliding sideways at 14 m/s, from a car at 3 m/s: no car at that
    # speed turns like that, so the jump is refused within half a second
    stack, plant = _stack()
    _feed(stack, plant, 0.0, 3.0, car)
    _, verdicts = _feed(stack, plant, 3.0, 1.0, lambda t: car(t) + [0.0, 14.0 * (t - 3.0), 0.0])
    assert "implausible: acceleration" in verdicts[:FRAME_HZ // 2]


def test_the_velocity_change_limits_grow_with_speed_and_cover_the_route():
    car_prior = FlightStackParams().prior.car
    a = car_prior.max_accel_mps2
    # 2 m/s over 0.25 s: the heading turns at most v / r_min * 0.25 = 1/6 rad
    psi = 2.0 / car_prior.min_turn_radius_m * 0.25
    along, across = car_prior.velocity_change_limits(2.0, 0.25)
    assert along == pytest.approx(2.0, rel=1e-9)  # speeding up by a * 0.25, or braking to a stop
    assert across == pytest.approx((2.0 + a * 0.25) * np.sin(psi), rel=1e-9)
    # 14 m/s: fast_motion's 13.5 m/s swerve in 0.25 s fits, the same from 2 m/s does not
    assert car_prior.velocity_change_limits(14.0, 0.25)[1] > 13.5 > 10 * across
    assert car_prior.velocity_change_limits(0.0, 1.0) == (a, pytest.approx(0.0, abs=1e-5))  # standing: only start off
    assert car_prior.velocity_change_limits(14.0, 10.0) == (pytest.approx(14.0 + 20.0), 20.0)  # a U-turn at most
