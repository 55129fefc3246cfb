"""BACF and STRCF as trackers: translation, scale, determinism, confidence (registry: test_cf_peers.py)."""

import numpy as np
import pytest

from tracker import create_tracker
from tracker.confidence import confidence_of

from .synthetic import centre_errors, growing_target_sequence, moving_target_sequence, run_sequence, shifted_pair

PEERS = ["bacf", "strcf"]


def _track(name, frames, box):
    tracker = create_tracker(name, cn_table=None)
    return tracker, run_sequence(tracker, frames, box)


@pytest.mark.parametrize("name", PEERS)
@pytest.mark.parametrize("shift", [(3.0, -2.0), (-5.0, 4.0)])
def test_translated_patch_is_found(name, shift):
    frames, gt = shifted_pair(shift)
    _, results = _track(name, frames, gt[0])
    assert centre_errors(np.array([results[1].box]), gt[1:])[0] <= 1.0


@pytest.mark.parametrize("name", PEERS)
def test_follows_moving_target(name):
    frames, gt = moving_target_sequence()
    _, results = _track(name, frames, gt[0])
    assert centre_errors(np.array([r.box for r in results]), gt).max() < 4.0


@pytest.mark.parametrize("name", PEERS)
def test_scale_is_followed(name):
    frames, gt = growing_target_sequence(growth=0.15)
    _, results = _track(name, frames, gt[0])
    grown = np.sqrt(results[-1].box[2] * results[-1].box[3] / (gt[0, 2] * gt[0, 3]))
    assert grown > 1.05  # the truth grew 15 %: each frame may move one step of 1 %
    assert results[-1].scale == pytest.approx(grown)


@pytest.mark.parametrize("name", PEERS)
def test_result_fields_and_determinism(name):
    frames, gt = moving_target_sequence(n_frames=8)
    _, a = _track(name, frames, gt[0])
    _, b = _track(name, frames, gt[0])
    assert [r.box for r in a] == [r.box for r in b] and [r.score for r in a[1:]] == [r.score for r in b[1:]]
    assert np.isnan(a[0].score) and a[0].box == pytest.approx(tuple(gt[0]))
    assert a[1].response.ndim == 2 and a[1].response.dtype == np.float32 and np.isfinite(a[1].score)


@pytest.mark.parametrize("name", PEERS)
def test_confidence_in_unit_range_and_lower_on_a_blank_frame(name):
    frames, gt = moving_target_sequence(n_frames=6)
    tracker, results = _track(name, frames, gt[0])
    on_target = [confidence_of(tracker, r.score) for r in results[1:]]
    blank = tracker.update(np.full_like(frames[0], 128))
    off = confidence_of(tracker, blank.score)
    assert all(0.0 <= c <= 1.0 for c in on_target + [off])
    assert min(on_target) > off
    assert 0.0 <= tracker.confidence(float("nan")) <= 1.0 and tracker.confidence(1e9) == 1.0


@pytest.mark.parametrize("name", PEERS)
def test_gray_frames(name):
    frames, gt = moving_target_sequence(gray=True)
    tracker, results = _track(name, frames, gt[0])
    assert "cn" not in tracker.features
    assert centre_errors(np.array([r.box for r in results]), gt).max() < 4.0

