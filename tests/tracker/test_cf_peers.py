"""What the built-in correlation-filter peers promise: registry and params (all five), and (kcf, fdsst, staple)
determinism, confidence, gray frames and the scale followed (bacf, strcf: test_peer_filters.py)."""

import numpy as np
import pytest

from tracker import create_tracker
from tracker.errors import TrackerInputError, TrackerUnavailableError
from tracker.params import CPCFParams
from tracker.registry import CF_PEERS, available_trackers, unavailable_reason
from tracker.specs import resolve

from .synthetic import centre_errors, growing_target_sequence, moving_target_sequence, run_sequence

# name -> (a field and a valid non-default value, a field and an invalid value)
CHANGES = {
    "kcf": (("padding", 2.0), ("interp_factor", 0.0)),
    "fdsst": (("padding", 1.5), ("num_compressed_dim", 40)),
    "staple": (("merge_factor", 0.5), ("n_bins", 30)),
    "bacf": (("scale_step", 1.02), ("learning_rate", 0.0)),
    "strcf": (("temporal_weight", 10.0), ("temporal_weight", -1.0)),
}
DSST_FAMILY = ["fdsst", "kcf", "staple"]  # the rest of this file's tests


def test_every_peer_is_tested_and_builds_here():
    assert set(CF_PEERS) == set(CHANGES)
    assert set(CF_PEERS) <= set(available_trackers())
    assert all(unavailable_reason(name) is None for name in CF_PEERS)


@pytest.mark.parametrize("name", sorted(CHANGES))
def test_registry_builds_it_with_its_own_params(name):
    cls = CF_PEERS[name]
    assert resolve(name).kind == "built-in"
    tracker = create_tracker(name, cn_table=None)
    assert isinstance(tracker, cls) and tracker.name == name and tracker.params == cls.params_class()
    (field, value), (bad_field, bad_value) = CHANGES[name]
    assert getattr(create_tracker(name, params=cls.params_class(**{field: value}), cn_table=None).params, field) == value
    with pytest.raises(TrackerUnavailableError, match=cls.params_class.__name__):
        create_tracker(name, params=CPCFParams(), cn_table=None)
    with pytest.raises(TrackerInputError, match=bad_field):
        cls.params_class(**{bad_field: bad_value})


@pytest.mark.parametrize("name", DSST_FAMILY)
def test_deterministic(name):
    frames, gt = growing_target_sequence(n_frames=10, growth=0.2)
    runs = [[r.box for r in run_sequence(create_tracker(name), frames, gt[0])] for _ in range(2)]
    assert runs[0] == runs[1]


@pytest.mark.parametrize("name", DSST_FAMILY)
def test_confidence_in_unit_range_and_lower_on_a_blank_frame(name):
    frames, gt = moving_target_sequence(n_frames=10)
    tracker = create_tracker(name)
    results = run_sequence(tracker, frames, gt[0])
    assert np.isnan(results[0].score) and results[0].response is None
    on_target = tracker.confidence(results[-1].score)
    blank = tracker.update(np.full_like(frames[0], 128))
    assert 0.0 <= tracker.confidence(blank.score) < on_target <= 1.0
    assert results[-1].response.ndim == 2 and results[-1].response.dtype == np.float32
    for s in (float("nan"), -5.0, 0.0, 1e9, float("inf")):
        assert 0.0 <= tracker.confidence(s) <= 1.0


@pytest.mark.parametrize("name", DSST_FAMILY)
def test_gray_frames(name):
    # whole-cell steps: KCF's integer-cell peak then finds them exactly too
    frames, gt = moving_target_sequence(n_frames=20, velocity_xy=(4.0, 4.0), gray=True)
    boxes = np.array([r.box for r in run_sequence(create_tracker(name), frames, gt[0])])
    assert centre_errors(boxes, gt).max() < 1.5


@pytest.mark.parametrize("name", ["fdsst", "staple"])
def test_growing_target_is_reported_larger(name):
    frames, gt = growing_target_sequence(n_frames=25, growth=0.2)
    results = run_sequence(create_tracker(name), frames, gt[0])
    last = results[-1]
    assert last.box[2] / gt[0, 2] > 1.12 and last.box[3] / gt[0, 3] > 1.12
    np.testing.assert_allclose(last.box[2:], gt[-1, 2:], rtol=0.05)
    assert last.scale == pytest.approx(last.box[2] / gt[0, 2])
    assert centre_errors(np.array([r.box for r in results]), gt).max() < 1.5


@pytest.mark.parametrize("name", ["fdsst", "staple"])
@pytest.mark.parametrize("velocity", [(2.0, 1.0), (-3.0, 2.0)])
def test_translated_patch_is_found_to_the_pixel(name, velocity):
    # pixel-resolution peaks (KCF's whole-cell peak: test_kcf.py)
    frames, gt = moving_target_sequence(start_xy=(150.0, 90.0), velocity_xy=velocity)
    results = run_sequence(create_tracker(name), frames, gt[0])
    assert centre_errors(np.array([r.box for r in results]), gt).max() < 1.5


@pytest.mark.parametrize("name", DSST_FAMILY)
def test_target_drifting_out_of_frame_keeps_finite_boxes(name):
    frames, gt = moving_target_sequence(n_frames=40, start_xy=(240.0, 100.0), velocity_xy=(2.0, 0.0))
    boxes = np.array([r.box for r in run_sequence(create_tracker(name), frames, gt[0])])
    assert np.all(np.isfinite(boxes))
    inside = gt[:, 0] + gt[:, 2] - 1 <= 320  # fully visible frames
    assert centre_errors(boxes[inside], gt[inside]).max() < 4.0
