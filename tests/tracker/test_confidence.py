"""A tracker's score on the flight stack's 0-1 confidence scale: the fallback, the clipping and the built-in mappings."""

import math

import pytest

from sim.loop.oracle import Oracle
from tracker.confidence import confidence_is_evidence, confidence_of, ramp
from tracker.cpcf import CPCFTracker
from tracker.errors import TrackerInputError
from tracker.nanotrack import NANOTRACK_ENV, NanoTracker
from tracker.opencv_peers import FOUND_SCORE, OpenCVTracker
from tracker.params import CPCFParams


class ScoreOnly:
    """A user's tracker that defines neither ``confidence`` nor ``confidence_is_evidence``."""


class OwnMapping:
    """A user's tracker whose own mapping strays outside [0, 1] and returns NaN."""

    confidence_is_evidence = False

    def confidence(self, score: float) -> float:
        return math.nan if score < 0 else 2.0 * score - 0.5


def test_without_a_mapping_the_score_is_the_confidence_clipped_and_nan_is_zero():
    t = ScoreOnly()
    assert confidence_of(t, 0.37) == 0.37
    assert confidence_of(t, 1.7) == 1.0 and confidence_of(t, -3.0) == 0.0
    assert confidence_of(t, math.nan) == 0.0 and confidence_of(t, math.inf) == 1.0
    assert confidence_is_evidence(t)  # a score is taken to mean something unless the tracker says otherwise


def test_a_trackers_own_mapping_is_used_then_clipped_and_nan_guarded():
    t = OwnMapping()
    assert confidence_of(t, 0.5) == 0.5
    assert confidence_of(t, 0.9) == 1.0 and confidence_of(t, 0.1) == 0.0  # 1.3 and -0.3 from the mapping
    assert confidence_of(t, -1.0) == 0.0  # the mapping's NaN
    assert not confidence_is_evidence(t)


def test_ramp_maps_floor_to_zero_and_full_to_one_and_refuses_an_empty_range():
    assert ramp(6.0, 2.0, 10.0) == 0.5 and ramp(1.0, 2.0, 10.0) == 0.0 and ramp(30.0, 2.0, 10.0) == 1.0
    assert ramp(math.nan, 2.0, 10.0) == 0.0
    with pytest.raises(ValueError, match="floor < full"):
        ramp(5.0, 4.0, 4.0)


def test_cpcf_maps_its_psrm_and_its_ramp_is_a_checked_parameter():
    cpcf = CPCFTracker(CPCFParams(confidence_psrm_floor=3.0, confidence_psrm_full=11.0), cn_table=None)
    assert confidence_of(cpcf, 7.0) == 0.5 and confidence_of(cpcf, 30.0) == 1.0 and confidence_of(cpcf, math.nan) == 0.0
    assert confidence_of(CPCFTracker(cn_table=None), 6.0) == 0.5  # defaults: PSRM 2 -> 0, 10 -> 1
    assert confidence_is_evidence(cpcf)
    for floor, full in ((4.0, 4.0), (10.0, 2.0)):
        with pytest.raises(TrackerInputError, match="confidence_psrm_floor"):
            CPCFParams(confidence_psrm_floor=floor, confidence_psrm_full=full)


def test_found_flag_trackers_say_one_or_zero_and_that_it_is_no_evidence():
    mil_like = OpenCVTracker("stub", factory=lambda: None)
    assert confidence_of(mil_like, FOUND_SCORE) == 1.0 and confidence_of(mil_like, 0.0) == 0.0
    assert not confidence_is_evidence(mil_like)
    oracle = Oracle()
    assert confidence_of(oracle, 50.0) == 1.0 and confidence_of(oracle, 0.0) == 0.0
    assert confidence_is_evidence(oracle)  # its found flag is the truth
    oracle.submit(0, None, truth_box=(10.0, 10.0, 5.0, 5.0))
    oracle.submit(1, None, truth_box=(float("nan"),) * 4)
    assert oracle.collect()[0].confidence == 1.0 and oracle.collect()[0].confidence == 0.0


def test_nanotrack_ramps_its_siamese_score(nanotrack_dir, monkeypatch):
    monkeypatch.setenv(NANOTRACK_ENV, str(nanotrack_dir))
    nt = NanoTracker()
    assert confidence_of(nt, 0.945) == pytest.approx(0.5) and confidence_of(nt, 0.89) == 0.0
    assert confidence_of(nt, 0.995) == 1.0 and confidence_is_evidence(nt)
    with pytest.raises(TrackerInputError, match="confidence_floor"):
        NanoTracker(confidence_floor=0.99, confidence_full=0.9)
