"""The measurement judge on its own: plausibility, gate, dynamics, the stop check and recovery evidence.

A still camera on a mast (the numpy plant, never stepped) watches a car 28 m
away; each case feeds the judge the measurements of one story and reads its
verdicts and its filters.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from controllers.flight_stack import FlightStackParams
from controllers.measurement_judge import MeasurementJudge, unit_confidence
from controllers.safety import Airspace, SafetyEnvelope

from .plant import Plant, measure, platform

FRAME_HZ = 30
CAR = 0.75  # the prior's car centre height, m
SIZE = 4.4  # the prior's car size, m
PARAMS = FlightStackParams()


def _judge(evidence: bool = True) -> tuple[MeasurementJudge, Plant]:
    pf = platform()
    envelope = SafetyEnvelope(PARAMS.safety, Airspace.open_field(200.0))
    judge = MeasurementJudge(PARAMS.estimator, PARAMS.loss, pf, envelope, PARAMS.prior.of("car"),
                             confidence_is_evidence=evidence)
    return judge, Plant(pf, position=(-10.0, 0.0, 20.0), tilt_deg=45.0)


def car(t: float) -> np.ndarray:
    """The car drives along +x at 3 m/s."""
    return np.array([3.0 * t, 0.0, CAR])


def _at(judge: MeasurementJudge, plant: Plant, t: float, point, size_m: float = SIZE, confidence: float = 1.0):
    plant.t = t
    return measure(judge.platform, plant, np.asarray(point, float), size_m, confidence)


def _track(judge: MeasurementJudge, plant: Plant, seconds: float, point=car) -> list[str]:
    """Judge one measurement per frame of ``point(t)`` from t = 0 as the stack does while tracking."""
    verdicts = []
    for k in range(int(round(seconds * FRAME_HZ))):
        m = _at(judge, plant, k / FRAME_HZ, point(k / FRAME_HZ))
        judge_fn = judge.tracked if judge.initialised else judge.first_fix
        verdicts.append(judge_fn(m, 1.0).verdict)
    return verdicts


def test_confidence_is_clipped_to_the_unit_interval_and_nan_is_none():
    assert unit_confidence(math.nan) == 0.0
    assert unit_confidence(-0.5) == 0.0 and unit_confidence(7.0) == 1.0 and unit_confidence(0.3) == 0.3


def test_a_weak_first_measurement_does_not_start_the_filter_and_a_confident_one_does():
    judge, plant = _judge()
    weak = _at(judge, plant, 0.0, car(0.0), confidence=0.5 * PARAMS.loss.min_confidence)
    assert judge.first_fix(weak, weak.confidence).verdict == "weak" and not judge.initialised
    nobox = dataclasses.replace(weak, box=np.full(4, math.nan))
    assert judge.first_fix(nobox, 1.0).verdict == "implausible: no box" and not judge.initialised
    assert judge.first_fix(_at(judge, plant, 0.0, car(0.0)), 1.0).verdict == "ok" and judge.initialised
    assert np.linalg.norm(judge.kf.position - car(0.0)) < 1e-6  # the noiseless box's ray meets the car's centre
    pos, vel = judge.estimate_at(0.5)
    assert np.allclose(pos, car(0.0)) and np.array_equal(vel, np.zeros(3))  # the first fix starts at rest


def test_a_box_too_far_from_the_prediction_is_refused_by_the_gate_and_not_fused():
    judge, plant = _judge()
    assert set(_track(judge, plant, 2.0)) == {"ok"}
    t_prev = plant.t
    t = t_prev + 1 / FRAME_HZ
    expected = copy.deepcopy(judge.kf)
    expected.predict(t - t_prev)  # what the filter holds when the measurement is refused
    jumped = _at(judge, plant, t, car(t) + [0.0, 6.0, 0.0])  # 6 m aside: plausible, but not this car
    assert judge.tracked(jumped, 1.0).verdict == "gate"
    assert judge.nis > PARAMS.loss.gate_chi2
    assert np.array_equal(judge.kf.x, expected.x) and np.array_equal(judge.kf.P, expected.P)


def test_an_implausible_box_while_tracking_keeps_its_reason_and_has_no_innovation():
    judge, plant = _judge()
    _track(judge, plant, 1.0)
    m = _at(judge, plant, 1.0, car(1.0))
    outside = dataclasses.replace(m, box=np.array([judge.platform.width + 5.0, m.box[1], 20.0, 20.0]))
    assert judge.tracked(outside, 1.0).verdict == "implausible: outside the image" and math.isnan(judge.nis)
    tiny = _at(judge, plant, 1.0 + 1 / FRAME_HZ, car(1.0 + 1 / FRAME_HZ), size_m=0.5)  # a part of the car
    assert judge.tracked(tiny, 1.0).verdict == "implausible: box size"


def test_a_swerve_faster_than_a_car_can_turn_is_refused_and_the_update_undone():
    judge, plant = _judge()
    # 3 m/s along x, then 10 m/s sideways at once: each step is inside the gate, the velocity change is not physical
    swerve = lambda t: np.array([3.0 * t, 0.0 if t < 2.0 else 10.0 * (t - 2.0), CAR])  # noqa: E731
    assert set(_track(judge, plant, 2.0, swerve)) == {"ok"}
    refused = None
    for k in range(2 * FRAME_HZ, 3 * FRAME_HZ):
        t_prev, t = plant.t, k / FRAME_HZ
        expected = copy.deepcopy(judge.kf)
        expected.predict(t - t_prev)
        verdict = judge.tracked(_at(judge, plant, t, swerve(t)), 1.0).verdict
        if verdict != "ok":
            refused = (k, verdict)
            break
    assert refused is not None and refused[1] == "implausible: acceleration", refused
    assert np.array_equal(judge.kf.x, expected.x) and np.array_equal(judge.kf.P, expected.P)


@pytest.mark.parametrize("evidence", [True, False])
def test_a_target_seen_moving_that_stops_is_static_only_for_found_only_trackers(evidence):
    judge, plant = _judge(evidence)
    stops = lambda t: np.array([6.0 * min(t, 3.0), 0.0, CAR])  # noqa: E731 - 6 m/s, parked from t = 3 s
    verdicts = _track(judge, plant, 6.0, stops)
    assert set(verdicts[:3 * FRAME_HZ]) == {"ok"}
    assert ("static" in verdicts) is (not evidence)


def _lost_after_tracking(evidence: bool = True) -> tuple[MeasurementJudge, Plant]:
    judge, plant = _judge(evidence)
    _track(judge, plant, 3.0)
    judge.lost(plant.t)
    return judge, plant


def test_recovery_evidence_is_confident_within_reach_and_of_the_targets_size():
    judge, plant = _lost_after_tracking()
    t = plant.t + 0.5
    lp = PARAMS.loss
    weak = _at(judge, plant, t, car(t), confidence=0.9 * lp.recover_confidence)
    assert judge.while_lost(weak, weak.confidence).verdict == "weak"
    # the car can be at most recover_gate_m + top speed x 0.5 s from the estimate at the loss
    reach = lp.recover_gate_m + judge.target.max_speed_mps * 0.5
    far = _at(judge, plant, t, car(plant.t - 0.5) + [0.0, reach + 1.0, 0.0])
    assert judge.while_lost(far, 1.0).verdict == "gate"
    big = _at(judge, plant, t, car(t), size_m=1.8 * SIZE)  # plausible for a car, not for the one tracked
    assert judge.while_lost(big, 1.0).verdict == "size"
    assert not judge.candidate.initialised  # every refusal above forgets the candidate track
    nobox = dataclasses.replace(big, box=np.full(4, math.nan))
    assert judge.while_lost(nobox, 1.0).verdict == "implausible: no box"


def test_a_recovery_candidate_starts_once_then_joins_and_becomes_the_estimate():
    judge, plant = _lost_after_tracking()
    t0 = plant.t + 0.5
    judged = [judge.while_lost(_at(judge, plant, t0 + k / FRAME_HZ, car(t0 + k / FRAME_HZ)), 1.0)
              for k in range(FRAME_HZ)]
    assert all(j.verdict == "ok" for j in judged)
    assert [j.new_candidate for j in judged] == [True] + [False] * (FRAME_HZ - 1)  # one consistent track
    x, P = judge.candidate.x.copy(), judge.candidate.P.copy()
    judge.recovered()
    assert np.array_equal(judge.kf.x, x) and np.array_equal(judge.kf.P, P) and not judge.candidate.initialised
    assert np.linalg.norm(judge.kf.velocity - [3.0, 0.0, 0.0]) < 0.8
    # a gap longer than candidate_gap_s starts a new candidate
    judge.lost(plant.t)
    t = plant.t + 0.1
    assert judge.while_lost(_at(judge, plant, t, car(t)), 1.0).new_candidate
    t += PARAMS.loss.candidate_gap_s + 0.1
    assert judge.while_lost(_at(judge, plant, t, car(t)), 1.0).new_candidate


def test_a_candidate_driving_against_the_predicted_motion_is_refused():
    judge, plant = _lost_after_tracking()
    back = lambda t: np.array([15.0 - 10.0 * (t - 5.0), 0.0, CAR])  # noqa: E731 - 10 m/s the other way
    verdicts = [judge.while_lost(_at(judge, plant, 5.0 + k / FRAME_HZ, back(5.0 + k / FRAME_HZ)), 1.0).verdict
                for k in range(FRAME_HZ)]
    assert verdicts[-FRAME_HZ // 2:] == ["motion"] * (FRAME_HZ // 2)


def test_a_found_only_candidate_that_does_not_move_is_static():
    judge, plant = _lost_after_tracking(evidence=False)
    parked = np.array([15.0, 0.0, CAR])  # where the car was 2 s after the loss; a found/lost box stuck there
    verdicts = [judge.while_lost(_at(judge, plant, 5.0 + k / FRAME_HZ, parked), 1.0).verdict for k in range(FRAME_HZ)]
    assert verdicts[-FRAME_HZ // 2:] == ["static"] * (FRAME_HZ // 2)
