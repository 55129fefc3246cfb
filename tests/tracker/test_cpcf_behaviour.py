"""CPCF on synthetic sequences: bad inputs and the hard-but-valid cases."""

import numpy as np
import pytest

from tracker import TrackerInputError, create_tracker
from tracker.errors import TrackerUnavailableError

from .synthetic import centre_errors, moving_target_sequence

FAMILY = ["cpcf", "cpcf_paper", "srdcf"]


def _track(name, frames, box, **kw):
    tracker = create_tracker(name, cn_table=kw.pop("cn_table", None))
    out = [tracker.initialize(frames[0], box)]
    out += [tracker.update(f) for f in frames[1:]]
    return tracker, out


@pytest.mark.parametrize("name", FAMILY)
def test_follows_moving_target(name):
    frames, gt = moving_target_sequence()
    _, results = _track(name, frames, gt[0])
    boxes = np.array([r.box for r in results])
    assert centre_errors(boxes, gt).max() < 4.0


def test_result_fields():
    frames, gt = moving_target_sequence(n_frames=3)
    _, results = _track("cpcf", frames, gt[0])
    first, second = results[0], results[1]
    assert first.response is None and np.isnan(first.score)
    assert second.response.ndim == 2 and second.response.shape == second.shifted_response.shape
    assert 0.6 <= second.h_k <= 1.2 and np.isfinite(second.score)
    with pytest.raises(Exception):
        second.score = 1.0  # frozen


def test_target_drifting_out_of_frame_keeps_tracking():
    frames, gt = moving_target_sequence(n_frames=40, start_xy=(240.0, 100.0), velocity_xy=(1.5, 0.0))
    _, results = _track("cpcf", frames, gt[0])
    boxes = np.array([r.box for r in results])
    assert np.all(np.isfinite(boxes))
    inside = gt[:, 0] + gt[:, 2] - 1 <= 320  # fully visible frames
    assert centre_errors(boxes[inside], gt[inside]).max() < 4.0
    # half out of view at the end: still on the visible part
    assert abs(boxes[-1, 1] - gt[-1, 1]) < 4.0 and boxes[-1, 0] > 280


def test_box_clipped_at_border():
    frames, gt = moving_target_sequence(start_xy=(-8.0, 60.0), velocity_xy=(2.0, 0.5))
    _, results = _track("cpcf", frames, gt[0])
    boxes = np.array([r.box for r in results])
    assert centre_errors(boxes[10:], gt[10:]).max() < 5.0


def test_tiny_target():
    frames, gt = moving_target_sequence(target_hw=(6, 6), velocity_xy=(1.0, 0.5))
    _, results = _track("cpcf", frames, gt[0])
    boxes = np.array([r.box for r in results])
    assert centre_errors(boxes, gt).max() < 3.0
    assert np.all(boxes[:, 2:] > 2) and np.all(boxes[:, 2:] < 20)


def test_target_larger_than_half_the_frame():
    frames, gt = moving_target_sequence(target_hw=(150, 200), start_xy=(40.0, 30.0), velocity_xy=(1.0, 0.5))
    _, results = _track("cpcf", frames, gt[0])
    boxes = np.array([r.box for r in results])
    assert centre_errors(boxes, gt).max() < 8.0


@pytest.mark.parametrize("layout", ["2d", "3ch"])
def test_grayscale_sequences_drop_color_names(layout, cn_table_path):
    frames, gt = moving_target_sequence(gray=True)
    if layout == "3ch":
        frames = [np.repeat(f[:, :, None], 3, axis=2) for f in frames]
    tracker, results = _track("cpcf", frames, gt[0], cn_table=cn_table_path)
    assert tracker.features == ["gray", "fhog"]
    assert centre_errors(np.array([r.box for r in results]), gt).max() < 4.0


def test_missing_cn_table_warns_and_records_features(monkeypatch, tmp_path):
    import tracker.cpcf as cpcf_mod

    monkeypatch.delenv("UAVTRACK_CN_TABLE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(cpcf_mod, "_CN_MISSING_WARNED", False)
    frames, gt = moving_target_sequence(n_frames=5)
    with pytest.warns(RuntimeWarning, match="gray \\+ fHOG"):
        tracker = create_tracker("cpcf", cn_table="auto")
    tracker.initialize(frames[0], gt[0])
    assert tracker.features == ["gray", "fhog"]


@pytest.mark.parametrize("box,match", [
    ((np.nan, 10, 20, 20), "non-finite"),
    ((10, 10, 0, 20), "positive"),
    ((10, 10, 20, -3), "positive"),
    ((400, 10, 20, 20), "outside"),
    ((-50, -50, 20, 20), "outside"),
    ((1, 2, 3), "4 numbers"),
])
def test_bad_init_box(box, match):
    frames, _ = moving_target_sequence(n_frames=1)
    with pytest.raises(TrackerInputError, match=match):
        create_tracker("cpcf", cn_table=None).initialize(frames[0], box)


def test_bad_frames():
    frames, gt = moving_target_sequence(n_frames=2)
    tracker = create_tracker("cpcf", cn_table=None)
    with pytest.raises(TrackerInputError, match="float"):
        tracker.initialize(frames[0].astype(np.float32), gt[0])
    with pytest.raises(TrackerInputError, match="empty"):
        tracker.initialize(np.zeros((0, 0, 3), np.uint8), gt[0])
    with pytest.raises(TrackerInputError, match="before initialize"):
        tracker.update(frames[0])
    tracker.initialize(frames[0], gt[0])
    with pytest.raises(TrackerInputError, match="shape changed"):
        tracker.update(frames[1][:200])
    with pytest.raises(TrackerInputError, match="shape changed"):
        tracker.update(frames[1][:, :, 0])
    with pytest.raises(TrackerInputError, match="dtype"):
        tracker.update(frames[1].astype(np.uint16))
    assert np.all(np.isfinite(tracker.update(frames[1]).box))  # still usable afterwards


def test_deterministic():
    frames, gt = moving_target_sequence()
    a = [r.box for r in _track("cpcf", frames, gt[0])[1]]
    b = [r.box for r in _track("cpcf", frames, gt[0])[1]]
    assert a == b


def test_unknown_tracker_name():
    with pytest.raises(TrackerUnavailableError, match="unknown tracker"):
        create_tracker("nope")
