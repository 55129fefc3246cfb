"""The appearance check behind found/lost trackers: it drops when the box leaves the target, not with the light."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from controllers.track_loss import LossParams
from tracker import create_tracker
from tracker.appearance import AppearanceConfidence, AppearanceParams
from tracker.benchmark.metrics import overlaps
from tracker.confidence import confidence_is_evidence, confidence_of
from tracker.errors import TrackerInputError
from tracker.opencv_peers import OpenCVTracker

LOSS = LossParams()
FRAME_HW = (240, 320)
CAR_HW = (24, 40)  # a car seen from above, px


def _scene(rng: np.random.Generator) -> np.ndarray:
    """A road (grey asphalt with lane marks) between grass verges, textured: (H, W, 3) uint8 BGR."""
    h, w = FRAME_HW
    img = np.empty((h, w, 3), np.float32)
    img[:] = (60, 110, 70)  # grass
    img[60:180] = (95, 95, 100)  # asphalt
    for x0 in range(0, w, 24):
        img[118:122, x0:x0 + 12] = (210, 210, 210)  # dashed lane mark
    noise = cv2.GaussianBlur(rng.normal(0.0, 18.0, (h, w)).astype(np.float32), (0, 0), 1.5)
    return np.clip(img + noise[..., None], 0, 255).astype(np.uint8)


def _car() -> np.ndarray:
    """A blue car with a dark windscreen, rear window and a pale roof stripe: (24, 40, 3) uint8 BGR."""
    h, w = CAR_HW
    car = np.empty((h, w, 3), np.uint8)
    car[:] = (190, 80, 40)  # BGR: blue paint
    car[3:h - 3, 9:14] = (40, 30, 30)  # windscreen
    car[3:h - 3, 28:32] = (40, 30, 30)  # rear window
    car[10:14, 14:28] = (220, 190, 170)  # roof stripe
    return car


def _sequence(n: int = 40, velocity=(2.0, 0.5), seed: int = 3):
    """Frames and 1-based truth boxes of the car driving along the road."""
    rng = np.random.default_rng(seed)
    bg, car = _scene(rng), _car()
    h, w = CAR_HW
    frames, boxes = [], []
    for k in range(n):
        x0, y0 = int(round(60 + velocity[0] * k)), int(round(100 + velocity[1] * k))
        img = bg.copy()
        img[y0:y0 + h, x0:x0 + w] = car
        frames.append(img)
        boxes.append((x0 + 1.0, y0 + 1.0, float(w), float(h)))
    return frames, np.asarray(boxes)


class Scripted:
    """A stand-in for a cv2 tracker: replays (ok, 0-based rect) answers."""

    def __init__(self, answers) -> None:
        self.answers = list(answers)

    def init(self, image, rect) -> None:
        pass

    def update(self, image):
        return self.answers.pop(0)


def _wrapped(boxes, found=None, params=AppearanceParams()) -> AppearanceConfidence:
    """A found/lost tracker that says ``found`` (default: always) with the 1-based ``boxes``, wrapped."""
    found = [True] * len(boxes) if found is None else found
    answers = [(ok, tuple(float(v) for v in (b[0] - 1, b[1] - 1, b[2], b[3]))) for ok, b in zip(found, boxes)]
    return AppearanceConfidence(OpenCVTracker("scripted", factory=lambda: Scripted(answers)), params)


def _fly(tracker, frames, init_box):
    tracker.initialize(frames[0], tuple(init_box))
    results = [tracker.update(f) for f in frames[1:]]
    return results, np.array([confidence_of(tracker, r.score) for r in results])


@pytest.mark.parametrize("light", [1.0, 0.15])
def test_on_the_target_the_confidence_stays_high(light):
    frames, truth = _sequence()
    frames = [cv2.convertScaleAbs(f, alpha=light) for f in frames]
    results, conf = _fly(_wrapped(truth[1:]), frames, truth[0])
    assert conf.min() >= LOSS.recover_confidence  # strong enough to count as recovery evidence too
    assert all(r.box == tuple(b) for r, b in zip(results, truth[1:]))  # the inner tracker's boxes, unchanged


@pytest.mark.parametrize("light", [1.0, 0.15])  # day, and a night scene as dark as night_low_light (car V ~30)
def test_a_box_sliding_off_the_target_loses_confidence_within_a_few_frames_while_the_inner_tracker_says_found(light):
    frames, truth = _sequence(n=50)
    frames = [cv2.convertScaleAbs(f, alpha=light) for f in frames]
    boxes = truth[1:].copy()
    # from frame 10 the box slides off sideways onto the road and grass, 4 px a frame, while the car drives on
    slide = np.clip(np.arange(1, len(frames)) - 10, 0, None) * 4.0
    boxes[:, 1] -= slide
    tracker = _wrapped(boxes)
    inner_update, inner_conf = tracker.inner.update, []

    def recording_update(frame):
        result = inner_update(frame)
        inner_conf.append(confidence_of(tracker.inner, result.score))
        return result

    tracker.inner.update = recording_update
    _, conf = _fly(tracker, frames, truth[0])
    iou = overlaps(boxes, truth[1:])
    assert inner_conf == [1.0] * len(boxes)  # the inner tracker says found throughout
    assert conf[:9].min() >= LOSS.recover_confidence  # before the slide
    off = int(np.argmax(iou < 0.1))  # the first frame with the box off the target
    assert off > 10 and iou[off:].max() < 0.1
    assert conf[off + 3:].max() < LOSS.min_confidence  # weak within 3 frames of leaving, and it stays weak
    drop = int(np.argmax(conf < LOSS.min_confidence))
    assert iou[drop] < 0.3  # not while the box still overlaps the car well


@pytest.mark.parametrize("gain", [0.8, 1.2])
def test_a_brightness_change_keeps_the_confidence_above_the_loss_threshold(gain):
    frames, truth = _sequence()
    lit = [frames[0]] + [cv2.convertScaleAbs(f, alpha=gain) for f in frames[1:]]  # +-20 % from the first frame on
    _, conf = _fly(_wrapped(truth[1:]), lit, truth[0])
    assert conf.min() >= LOSS.min_confidence


def test_the_check_is_deterministic_and_passes_the_inner_trackers_attributes_through():
    frames, truth = _sequence()
    boxes = truth[1:] + np.array([3.0, -2.0, 0.0, 0.0]) * np.arange(len(truth) - 1)[:, None] / 5
    scores = [[r.score for r in _fly(_wrapped(boxes), frames, truth[0])[0]] for _ in range(2)]
    assert scores[0] == scores[1]
    tracker = _wrapped(boxes)
    assert tracker.name == "scripted" and tracker.deterministic is True
    assert tracker.features == tracker.inner.features + ["appearance-confidence"]
    assert not confidence_is_evidence(tracker)


def test_a_lost_flag_scores_zero_whatever_the_box_holds():
    frames, truth = _sequence(n=6)
    tracker = _wrapped(truth[1:], found=[True, False, True, False, True])
    results, conf = _fly(tracker, frames, truth[0])
    assert [c >= LOSS.recover_confidence for c in conf] == [True, False, True, False, True]
    assert results[1].score == 0.0 and results[1].box == tuple(truth[1])  # OpenCV's lost: the last box kept


def test_a_box_outside_the_image_or_without_a_size_scores_zero():
    frames, truth = _sequence(n=4)
    far = [truth[1], (400.0, 300.0, 40.0, 24.0), truth[3]]
    _, conf = _fly(_wrapped(far), frames, truth[0])
    assert conf[0] >= LOSS.recover_confidence and conf[1] == 0.0
    tracker = _wrapped([truth[1]])
    tracker.initialize(frames[0], tuple(truth[0]))
    assert tracker.model.similarity(frames[1], (np.nan, 1.0, 5.0, 5.0)) == 0.0
    assert tracker.model.similarity(frames[1], (10.0, 10.0, 0.0, 5.0)) == 0.0


def test_the_ramp_and_the_ranges_are_checked():
    tracker = _wrapped([])
    p = tracker.params
    assert tracker.confidence(p.confidence_floor) == 0.0 and tracker.confidence(p.confidence_full) == 1.0
    assert tracker.confidence(float("nan")) == 0.0
    for bad in ({"confidence_floor": 0.7, "confidence_full": 0.6}, {"ring_scale": 1.0}, {"grid": 4},
                {"colour_weight": 1.5}):
        with pytest.raises(TrackerInputError, match="AppearanceParams: out of range"):
            AppearanceParams(**bad)


def test_mil_is_built_with_the_appearance_check():
    mil = create_tracker("mil")
    assert isinstance(mil, AppearanceConfidence) and isinstance(mil.inner, OpenCVTracker)
    assert mil.name == "mil" and mil.deterministic is False and not confidence_is_evidence(mil)
    assert mil.features[0].startswith("opencv-")
