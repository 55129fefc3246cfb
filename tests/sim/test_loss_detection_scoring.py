"""How benchmarks/loss_detection.py scores a run: real losses, declared-after, false alarms and false recoveries."""

import math

import numpy as np
import pytest

from benchmarks.loss_detection import off_stretches, score_run

HZ = 30


def _series(seconds: float, off: list[tuple[float, float]]):
    """Frame times and IoUs: 0.8 everywhere except 0.0 inside each (start, end) window, s."""
    t = np.arange(int(seconds * HZ)) / HZ
    frame_iou = np.full(len(t), 0.8)
    for a, b in off:
        frame_iou[(t >= a - 1e-9) & (t < b - 1e-9)] = 0.0
    return t, frame_iou


def test_only_stretches_of_two_seconds_count_and_nan_is_off_target():
    t, frame_iou = _series(10.0, [(1.0, 2.5), (4.0, 6.5)])  # 1.5 s and 2.5 s off the target
    frame_iou[t >= 8.0] = math.nan  # no result: off the target too (from 8 s to the end, 2 s less a frame)
    stretches = off_stretches(t, frame_iou)
    assert [(round(t[a], 3), round(t[b], 3)) for a, b in stretches] == [(4.0, 6.467)]
    assert len(off_stretches(np.append(t, 10.0), np.append(frame_iou, math.nan))) == 2  # now 2 s long


def test_declared_after_false_alarms_and_false_recoveries():
    t, frame_iou = _series(15.0, [(2.0, 5.0), (9.0, 12.0)])
    frame_iou[np.isclose(t, 7.0)] = 0.05  # the box briefly off the target at 7 s
    lost = np.zeros(len(t), bool)
    for a, b in ((2.8, 7.0), (7.5, 8.0), (10.2, 11.0)):
        lost[(t >= a - 1e-9) & (t < b - 1e-9)] = True
    events = [{"kind": "lost", "t": 2.8 + 1 / HZ, "frame_t": 2.8, "reason": "gate"},  # 0.83 s into the stretch
              {"kind": "recovered", "t": 7.0 + 1 / HZ, "frame_t": 7.0, "reason": "ok"},  # IoU 0.05: false
              {"kind": "lost", "t": 7.5 + 1 / HZ, "frame_t": 7.5, "reason": "weak"},  # IoU 0.8: a false alarm
              {"kind": "recovered", "t": 8.0 + 1 / HZ, "frame_t": 8.0, "reason": "ok"},  # IoU 0.8: on target
              {"kind": "lost", "t": 10.2 + 1 / HZ, "frame_t": 10.2, "reason": "gate"},  # 1.23 s into the stretch
              {"kind": "recovered", "t": 11.0 + 1 / HZ, "frame_t": 11.0, "reason": "ok"}]  # IoU 0: false
    s = score_run(t, frame_iou, lost, events)
    assert [r["declared_after"] for r in s["real_losses"]] == [
        pytest.approx(0.8 + 1 / HZ), pytest.approx(1.2 + 1 / HZ)]
    assert [(a["t"], a["reason"]) for a in s["false_alarms"]] == [(7.5 + 1 / HZ, "weak")]
    assert [r["t"] for r in s["false_recoveries"]] == [7.0 + 1 / HZ, 11.0 + 1 / HZ]
    assert s["losses"] == 3 and s["recoveries"] == 3 and s["recoveries_on_target"] == 1
    # a stretch never declared is "never"; one that starts while the track is already lost counts as at once
    s = score_run(t, frame_iou, np.zeros(len(t), bool), [])
    assert [r["declared_after"] for r in s["real_losses"]] == [math.inf, math.inf]
    s = score_run(t, frame_iou, t >= 1.0, [{"kind": "lost", "t": 1.0, "frame_t": 1.0, "reason": "weak"}])
    assert [r["declared_after"] for r in s["real_losses"]] == [0.0, 0.0]
