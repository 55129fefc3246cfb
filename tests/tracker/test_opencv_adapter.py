"""The OpenCV adapter's box conventions, judged with a stub in place of a cv2 tracker."""

import numpy as np
import pytest

from tracker import create_tracker
from tracker.errors import TrackerInputError, TrackerUnavailableError
from tracker.opencv_peers import CONTRIB_PACKAGE, FOUND_SCORE, OpenCVTracker, opencv_available


class StubTracker:
    """Records what the adapter hands OpenCV and replays scripted (ok, rect) answers."""

    def __init__(self, answers):
        self.answers = list(answers)
        self.init_args = None
        self.update_shapes = []

    def init(self, image, rect):
        self.init_args = (image.shape, image.dtype, rect)

    def update(self, image):
        self.update_shapes.append(image.shape)
        return self.answers.pop(0)


def _adapter(answers):
    stub = StubTracker(answers)
    return OpenCVTracker("stub", factory=lambda: stub), stub


def test_init_box_goes_to_opencv_zero_based_and_rounded():
    adapter, stub = _adapter([])
    frame = np.zeros((60, 80, 3), np.uint8)
    result = adapter.initialize(frame, (11.4, 21.6, 9.5, 7.2))
    assert stub.init_args == ((60, 80, 3), np.uint8, (10, 21, 10, 7))
    assert result.box == (11.4, 21.6, 9.5, 7.2)  # the caller's box, unrounded


def test_found_boxes_come_back_one_based_with_the_found_score():
    adapter, _ = _adapter([(True, (4, 5, 12, 8)), (True, (6.0, 5.0, 12.0, 9.0))])
    adapter.initialize(np.zeros((60, 80, 3), np.uint8), (5, 6, 12, 8))
    first = adapter.update(np.zeros((60, 80, 3), np.uint8))
    second = adapter.update(np.zeros((60, 80, 3), np.uint8))
    assert first.box == (5.0, 6.0, 12.0, 8.0) and first.score == FOUND_SCORE
    assert second.box == (7.0, 6.0, 12.0, 9.0)


def test_a_loss_keeps_the_last_box_with_score_zero():
    adapter, _ = _adapter([(True, (9, 9, 10, 10)), (False, (0, 0, 0, 0))])
    adapter.initialize(np.zeros((60, 80, 3), np.uint8), (5, 6, 12, 8))
    adapter.update(np.zeros((60, 80, 3), np.uint8))
    lost = adapter.update(np.zeros((60, 80, 3), np.uint8))
    assert lost.box == (10.0, 10.0, 10.0, 10.0) and lost.score == 0.0


def test_gray_frames_reach_opencv_as_bgr():
    adapter, stub = _adapter([(True, (1, 1, 5, 5))])
    adapter.initialize(np.zeros((40, 50), np.uint8), (3, 3, 5, 5))
    adapter.update(np.zeros((40, 50), np.uint8))
    assert stub.init_args[0] == (40, 50, 3) and stub.update_shapes == [(40, 50, 3)]


def test_bad_frames_and_boxes_are_refused_before_opencv():
    adapter, stub = _adapter([])
    with pytest.raises(TrackerInputError, match="positive width"):
        adapter.initialize(np.zeros((40, 50, 3), np.uint8), (3, 3, 0, 5))
    with pytest.raises(TrackerInputError, match="dtype"):
        adapter.initialize(np.zeros((40, 50, 3), np.float32), (3, 3, 5, 5))
    assert stub.init_args is None


@pytest.mark.parametrize("name", ["csrt_opencv", "kcf_opencv"])
def test_contrib_trackers_build_or_name_the_package(name):
    if opencv_available(name):
        tracker = create_tracker(name)
        assert isinstance(tracker, OpenCVTracker) and tracker.deterministic
    else:
        with pytest.raises(TrackerUnavailableError, match=f"pip install {CONTRIB_PACKAGE}"):
            create_tracker(name)


def test_unseedable_peer_is_flagged():
    assert create_tracker("mil").deterministic is False
    assert create_tracker("cpcf", cn_table=None).deterministic is True
