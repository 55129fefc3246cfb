"""FlightStack against a pure-numpy rigid-body plant: hover, step, chase, loss and recovery, latency, the envelope."""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np
import pytest

from controllers.chase import ChaseParams, ideal_position, standoff_error
from controllers.flight_stack import FlightStack, FlightStackParams, Measurement
from controllers.safety import Airspace, SafetyParams
from controllers.track_loss import LossParams

from .plant import Plant, measure, pixel_offset, platform

CTRL_HZ, FRAME_HZ = 120, 30
CAR = 0.75  # the prior's car centre height, m


def _params(**sections) -> FlightStackParams:
    return dataclasses.replace(FlightStackParams(), **sections)


def _fly(stack: FlightStack, plant: Plant, seconds: float, target=None, latency_frames: int = 0, box_fn=None,
         conf_fn=None, size_m: float = 4.4):
    """Run the loop: a measurement per frame of ``target(t)`` (3,) delivered ``latency_frames`` later.

    ``box_fn(t, measurement)`` may replace the box (a tracker gone wrong); ``conf_fn(t)`` gives the confidence
    (default 1). Returns the events and per-frame (t, position, target, mode, lost).
    """
    pf = stack.platform
    cpf = CTRL_HZ // FRAME_HZ
    queue: deque[tuple[int, Measurement]] = deque()
    events, log = [], []
    n_steps = int(round(seconds * CTRL_HZ))
    step0 = int(round(plant.t * CTRL_HZ))
    for i in range(n_steps):
        step = step0 + i
        t = step / CTRL_HZ
        if target is not None and step % cpf == 0:
            p = np.asarray(target(t), float)
            conf = 1.0 if conf_fn is None else conf_fn(t)
            m = measure(pf, plant, p, size_m, conf, latency_s=latency_frames / FRAME_HZ)
            if box_fn is not None:
                m = dataclasses.replace(m, box=box_fn(t, m))
            queue.append((step + latency_frames * cpf, m))
            log.append((t, plant.pos.copy(), p, stack.mode, stack.policy.lost))
        while queue and queue[0][0] <= step:
            ev = stack.observe(queue.popleft()[1])
            if ev is not None:
                events.append(ev)
        cmd = stack.step(plant.state(), 1.0 / CTRL_HZ)
        plant.apply(cmd.motor_thrusts, cmd.gimbal_rates)
        plant.advance(1.0 / CTRL_HZ)
    return events, log


def _stack(params: FlightStackParams | None = None, airspace: Airspace | None = None, evidence: bool = True):
    pf = platform()
    return FlightStack(params or FlightStackParams(), pf, airspace or Airspace.open_field(200.0), "car",
                       confidence_is_evidence=evidence), pf


def test_hover_holds_the_start_position_without_measurements():
    stack, pf = _stack()
    plant = Plant(pf, position=(3.0, -2.0, 12.0))
    _fly(stack, plant, 4.0)
    assert stack.mode == "acquire"
    assert np.linalg.norm(plant.pos - [3.0, -2.0, 12.0]) < 0.05
    assert abs(math.degrees(math.acos(plant.R[2, 2]))) < 0.5


def test_step_to_the_standoff_of_a_standing_target():
    stack, pf = _stack(_params(chase=ChaseParams(standoff_distance_m=14.0, standoff_height_m=12.0)))
    plant = Plant(pf, position=(-8.0, 0.0, 12.0))  # 8 m from the target: 6 m short of the standoff
    target = np.array([0.0, 0.0, CAR])
    _, log = _fly(stack, plant, 8.0, target=lambda t: target)
    want = ideal_position(stack.params.chase, np.zeros(3), np.array([-1.0, 0.0]), 0.0)
    assert np.linalg.norm(plant.pos - want) < 0.3
    overshoot = max(-p[0] for _, p, *_ in log) - 14.0
    assert overshoot < 1.0  # at most 1 m past the set-point on a 6 m step
    assert pixel_offset(pf, plant, target) < 10


def test_chase_of_a_moving_point_keeps_it_centred_at_the_standoff():
    chase = ChaseParams(standoff_distance_m=14.0, standoff_height_m=12.0)
    stack, pf = _stack(_params(chase=chase))
    plant = Plant(pf, position=(-14.0, 0.0, 12.0))
    target = lambda t: np.array([5.0 * t, 0.0, CAR])  # noqa: E731 - 5 m/s along +x
    _, log = _fly(stack, plant, 16.0, target=target)
    late = [(p, tg) for t, p, tg, *_ in log if t > 10]
    err = [standoff_error(chase, p, tg - [0, 0, CAR], np.array([5.0, 0, 0]), 0.0) for p, tg in late]
    assert max(err) < 1.5
    assert pixel_offset(pf, plant, target(plant.t)) < 25
    assert stack.mode == "chase" and not stack.events


def test_loss_is_declared_on_a_wandering_box_then_search_then_recovery():
    loss = LossParams(lost_after_s=0.5, recover_after_s=0.5)
    stack, pf = _stack(_params(loss=loss))
    plant = Plant(pf, position=(-14.0, 0.0, 12.0))
    target = lambda t: np.array([2.0 * t, 0.0, CAR])  # noqa: E731
    _fly(stack, plant, 5.0, target=target)
    assert stack.mode == "chase"
    z_before = plant.pos[2]
    # the tracker jumps to the background 40 m to the side and stays there (a found/lost tracker would still say
    # found); the recovery gate, widened at the car's top speed, reaches it only after 1.8 s
    wrong = np.array([10.0, 40.0, CAR])
    events, _ = _fly(stack, plant, 2.0, target=lambda t: wrong)
    assert [e.kind for e in events] == ["lost"]
    assert 5.0 + loss.lost_after_s <= events[0].time <= 5.0 + loss.lost_after_s + 0.1
    assert stack.mode == "search" and stack.policy.lost
    # search: hold, climb by the margin, and swing the gimbal around the last bearing
    pans = []
    for _ in range(16):
        _fly(stack, plant, 0.25)
        pans.append(plant.pan)
    assert plant.pos[2] == pytest.approx(z_before + stack.params.search.climb_m, abs=0.6)
    assert max(pans) - min(pans) > math.radians(40)
    # the box comes back onto the car with a confident score: recovered after recover_after_s of consistent frames
    events, _ = _fly(stack, plant, 3.0, target=target)
    assert [e.kind for e in events] == ["recovered"]
    assert events[0].frame_time - 11.0 == pytest.approx(loss.recover_after_s, abs=1.5 / FRAME_HZ)
    assert stack.mode == "chase" and np.linalg.norm(stack.kf.velocity - [2.0, 0, 0]) < 1.0


def test_weak_confidence_is_a_loss_and_the_confidence_is_clipped_with_nan_as_zero():
    stack, pf = _stack()
    plant = Plant(pf, position=(-14.0, 0.0, 12.0))
    target = lambda t: np.array([0.0, 0.0, CAR])  # noqa: E731
    events, _ = _fly(stack, plant, 2.0, target=target, conf_fn=lambda t: 7.5)  # out of range: clipped to 1
    assert not events and stack.confidence == 1.0
    events, _ = _fly(stack, plant, 1.0, target=target, conf_fn=lambda t: math.nan)  # no confidence: 0, weak
    assert [e.kind for e in events] == ["lost"] and events[0].reason == "weak" and stack.confidence == 0.0


def test_latency_decisions_at_availability_and_extrapolated_estimate():
    stack, pf = _stack()
    plant = Plant(pf, position=(-14.0, 0.0, 12.0))
    target = lambda t: np.array([4.0 * t, 0.0, CAR])  # noqa: E731
    _fly(stack, plant, 8.0, target=target, latency_frames=3)  # 100 ms late
    est, vel = stack.estimate_at(plant.t)
    # the estimate is extrapolated to now, not left where the last (100 ms old) frame saw the target
    assert np.linalg.norm(est - target(plant.t)) < 0.3 and abs(vel[0] - 4.0) < 0.3
    assert pixel_offset(pf, plant, target(plant.t)) < 25
    wrong = np.array([40.0, 30.0, CAR])
    t_wrong = plant.t
    events, _ = _fly(stack, plant, 1.5, target=lambda t: wrong, latency_frames=3)
    ev = events[0]
    assert ev.kind == "lost" and ev.time == pytest.approx(ev.frame_time + 0.1)
    assert ev.frame_time - t_wrong == pytest.approx(stack.params.loss.lost_after_s, abs=1.5 / FRAME_HZ)


def test_envelope_min_height_over_ground_and_buildings_and_the_geofence():
    safety = SafetyParams(min_height_m=5.0, building_margin_m=2.0, geofence_margin_m=5.0)
    # one 20 m building between the start and the target, a 60 m square town
    airspace = Airspace(bounds=np.array([-60.0, 60.0, -60.0, 60.0]), footprints=np.array([[5.0, 15.0, -5.0, 5.0]]),
                        roofs=np.array([20.0]))
    chase = ChaseParams(standoff_distance_m=3.0, standoff_height_m=1.5)  # asks to fly far too low
    stack, pf = _stack(_params(safety=safety, chase=chase), airspace)
    plant = Plant(pf, position=(-10.0, 0.0, 12.0), tilt_deg=10.0)
    target = lambda t: np.array([min(-4.0 + 3.0 * t, 30.0), 0.0, CAR])  # noqa: E731 - drives under the building
    over_building = []
    for _ in range(60):
        _fly(stack, plant, 0.25, target=target)
        if 3.0 <= plant.pos[0] <= 17.0:
            over_building.append(plant.pos[2])
    assert plant.min_z > 5.0 - 0.3
    assert over_building and min(over_building) > 20.0 + 5.0 - 0.8
    # target estimates stop target_margin_m (2 m) inside the town's 60 m edge: a box on the ground 3 m inside that
    # limit is plausible, the same frame with its box on the ground 4 m beyond it is not
    limit = 60.0 - stack.params.safety.target_margin_m
    edge_view = Plant(pf, position=(40.0, 0.0, 12.0), tilt_deg=30.0)  # a camera looking at the town's +x edge
    inside = measure(pf, edge_view, np.array([limit - 3.0, 0.0, CAR]), 4.4, 1.0)
    beyond = measure(pf, edge_view, np.array([limit + 4.0, 0.0, CAR]), 4.4, 1.0)
    moved = dataclasses.replace(inside, box=beyond.box)
    assert not np.allclose(moved.box, inside.box)
    assert stack.hypothesis(inside)[2] == "ok"
    assert stack.hypothesis(moved)[2] == "implausible: outside the world"
    # the set-point never leaves the fence
    stack.observe(measure(pf, plant, np.array([80.0, 0.0, CAR]), 4.4, 1.0))
    assert stack.verdict.startswith("implausible")
    for _ in range(40):
        _fly(stack, plant, 0.25, target=lambda t: np.array([54.0, 0.0, CAR]))
    assert plant.pos[0] <= 55.0 + 0.5 and stack.telemetry(plant.t).setpoint_pos[0] <= 55.0


def test_envelope_holds_altitude_when_a_garbage_estimate_asks_for_full_speed():
    stack, pf = _stack()
    plant = Plant(pf, position=(-14.0, 0.0, 12.0))
    _fly(stack, plant, 3.0, target=lambda t: np.array([0.0, 0.0, CAR]))
    # a tracker that flings the box about the image while saying "found": every frame somewhere else
    rng = np.random.default_rng(0)
    box = lambda t, m: np.array([rng.uniform(1, 300), rng.uniform(1, 220), 40.0, 40.0])  # noqa: E731
    _fly(stack, plant, 8.0, target=lambda t: np.zeros(3), box_fn=box)
    assert plant.min_z > 11.0  # never sank towards the ground
    assert np.linalg.norm(plant.vel[:2]) <= stack.params.safety.max_speed_mps + 0.5


def test_params_are_frozen_and_map_the_scene_table():
    p = FlightStackParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.loss = LossParams()  # type: ignore[misc]
    from scenes.loader import load_scene

    cfg = load_scene("chase_car", {"flight.loss.min_confidence": 0.4, "flight.chase.standoff_height_m": 9.0})
    assert cfg.flight.loss.min_confidence == 0.4 and cfg.chase.standoff_height_m == 9.0


@pytest.mark.parametrize("override,match", [
    ({"flight.loss.min_conf": 0.4}, r"flight\.loss\.min_conf: unknown key"),
    ({"flight.loss.min_confidence": 1.5}, r"flight\.loss\.min_confidence: 1\.5 must be in \[0, 1\]"),
    ({"flight.prior.car.size_m": "big"}, r"flight\.prior\.car\.size_m: expected a finite number"),
    ({"chase": {"standoff_height_m": 9.0}}, r"chase: unknown key"),  # the chase lives in [flight.chase]
    ({"latency_frames": 0.3}, r"latency_frames: 0\.3 frames is 1\.2 control steps"),
    # the confidence ramps are the trackers' own parameters now (tracker/confidence.py)
    ({"flight.confidence.psrm_floor": 2.0}, r"flight\.confidence: unknown key"),
    ({"flight.loss.recover_size_ratio": 0.5}, r"flight\.loss\.recover_size_ratio: 0\.5 must be in \[1, 100\]"),
    ({"flight.prior.car": {"size_m": 4.4, "min_size_m": 1.5, "centre_height_m": 0.75, "max_speed_mps": 20.0,
                           "max_accel_mps2": 8.0, "min_turn_radius_m": 0.0, "max_lateral_accel_mps2": 70.0}},
     r"flight\.prior\.car\.min_turn_radius_m: 0(\.0)? must be in \(0, 1000\] m"),
])
def test_flight_table_errors_name_the_key(override, match):
    from scenes.loader import SceneError, load_scene

    with pytest.raises(SceneError, match=match):
        load_scene("chase_car", override)


def test_default_latency_is_exactly_one_frame():
    from scenes.loader import load_scene

    cfg = load_scene("chase_car")
    assert cfg.latency_frames == 1.0 and cfg.latency_control_steps == cfg.rates.control_hz // cfg.rates.camera_hz
