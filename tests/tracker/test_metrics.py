import warnings

import numpy as np

from tracker.benchmark.metrics import center_errors, overlaps, score_sequence


def test_perfect_boxes_score_one():
    gt = np.array([[10, 10, 20, 30], [12, 11, 20, 30]], float)
    s = score_sequence(gt, gt)
    assert s.precision == 1.0 and s.auc == 20 / 21 and s.frames == 2  # IoU=1 is not > 1


def test_center_error_and_iou_by_hand():
    box = np.array([[1, 1, 10, 10]], float)
    gt = np.array([[6, 1, 10, 10]], float)
    assert center_errors(box, gt)[0] == 5.0
    assert np.isclose(overlaps(box, gt)[0], 50 / 150)


def test_iou_is_zero_for_missing_disjoint_and_degenerate_boxes_and_never_warns():
    gt = np.array([10.0, 10.0, 20.0, 20.0])
    boxes = np.array([
        [20.0, 15.0, 20.0, 20.0],  # overlapping: 10 x 15 of 400 + 400 - 150
        [40.0, 40.0, 5.0, 5.0],  # disjoint
        [30.0, 10.0, 5.0, 5.0],  # touching the right edge: an empty intersection
        [np.nan] * 4,  # no result
        [np.nan, 10.0, 20.0, 20.0],  # one side unknown
        [np.inf, 10.0, 20.0, 20.0],
        [10.0, 10.0, np.inf, 20.0],
        [10.0, 10.0, -np.inf, 20.0],
        [10.0, 10.0, 0.0, 0.0],  # no size: the union is the ground truth, the intersection empty
    ])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        iou = overlaps(boxes, np.tile(gt, (len(boxes), 1)))
    assert iou[0] == 150 / 650 and np.array_equal(iou[1:], np.zeros(len(boxes) - 1))
    # a union below zero (two boxes of negative size) is no overlap: +0, as for any other empty one
    neg = overlaps(np.array([[8.6, 16.0, -1.1, 26.1]]), np.array([[32.1, -3.9, 11.8, -4.7]]))
    assert neg[0] == 0.0 and not np.signbit(neg[0])
    # the same numbers whichever pixel convention both boxes share
    assert overlaps(boxes[:1] - [1, 1, 0, 0], gt[None] - [1, 1, 0, 0])[0] == iou[0]


def test_precision_threshold_is_inclusive_20px():
    gt = np.zeros((2, 4)) + [0, 0, 10, 10]
    boxes = gt + [[20, 0, 0, 0], [20.5, 0, 0, 0]]
    assert score_sequence(boxes, gt).precision == 0.5


def test_nan_and_zero_size_ground_truth_excluded():
    gt = np.array([[0, 0, 10, 10], [np.nan] * 4, [0, 0, 0, 10], [0, 0, 10, 10]], float)
    boxes = np.array([[0, 0, 10, 10], [100, 100, 5, 5], [100, 100, 5, 5], [200, 200, 10, 10]], float)
    s = score_sequence(boxes, gt)
    assert s.frames == 2 and s.precision == 0.5


def test_first_frame_counts():
    gt = np.array([[0, 0, 10, 10], [0, 0, 10, 10]], float)
    boxes = np.array([[0, 0, 10, 10], [500, 500, 10, 10]], float)
    assert score_sequence(boxes, gt).precision == 0.5


def test_nan_prediction_is_a_miss():
    gt = np.array([[0, 0, 10, 10]], float)
    s = score_sequence(np.full((1, 4), np.nan), gt)
    assert s.precision == 0.0 and s.auc == 0.0


def test_a_degenerate_or_non_finite_box_is_a_failed_frame_in_every_metric():
    """A box of no or negative size earns nothing (issue 27): its centre would otherwise count for precision."""
    gt = np.tile([10.0, 10.0, 20.0, 20.0], (5, 1))
    # the ground truth's own centre written as boxes of no area: negative, zero, inf and NaN sizes
    boxes = np.array([[30.0, 30.0, -20.0, -20.0], [20.0, 10.0, 0.0, 20.0], [10.0, 20.0, 20.0, 0.0],
                      [10.0, 10.0, 20.0, np.inf], [10.0, 10.0, np.nan, 20.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        err, iou, s = center_errors(boxes, gt), overlaps(boxes, gt), score_sequence(boxes, gt)
    assert np.all(np.isinf(err)) and np.array_equal(iou, np.zeros(5))
    assert s.precision == 0.0 and s.auc == 0.0 and s.frames == 5
