"""What a tracker's confidence score reads on target, drifting, and with the target gone.

Usage: python benchmarks/tracker_scores.py [--data DIR] [--trackers nanotrack,cpcf]

On the UAV123-layout sequences, each update's ``TrackResult.score`` is
classed by the box's agreement with the ground truth: on target (IoU >= 0.5),
drifting (centre error > 20 px) and lost (IoU < 0.1). "Target absent" starts
the tracker on a sequence's first frame and then feeds it the frames of
another sequence (resized to the same size), so the target is nowhere in
view. Prints the 5th / 50th / 95th percentiles of each class, the numbers a
track-loss policy needs to map a score onto its confidence scale.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tracker.benchmark import load_dataset, overlaps  # noqa: E402
from tracker.benchmark.runner import run_tracker  # noqa: E402
from tracker.specs import build as build_tracker  # noqa: E402

ABSENT_FRAMES = 60


def _centre_error(boxes: np.ndarray, gt: np.ndarray) -> np.ndarray:
    return np.hypot(*((boxes[:, :2] + (boxes[:, 2:] - 1) / 2) - (gt[:, :2] + (gt[:, 2:] - 1) / 2)).T)


def _row(label: str, values: list[float]) -> str:
    v = np.asarray([x for x in values if np.isfinite(x)])
    if v.size == 0:
        return f"  {label:>22s}: no frames"
    p5, p50, p95 = np.percentile(v, [5, 50, 95])
    return f"  {label:>22s}: n={v.size:5d}  p5 {p5:8.3f}  median {p50:8.3f}  p95 {p95:8.3f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("UAVTRACK_UAV123"))
    parser.add_argument("--trackers", default="nanotrack,cpcf")
    args = parser.parse_args()
    if not args.data:
        print("tracker_scores: pass --data or set UAVTRACK_UAV123", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    sequences = load_dataset(args.data)
    frames = {s.name: s.load_frames() for s in sequences}
    for name in args.trackers.split(","):
        on, drift, lost, absent = [], [], [], []
        for i, seq in enumerate(sequences):
            run = run_tracker(build_tracker(name), frames[seq.name], seq.ground_truth[0])
            gt = seq.ground_truth[1:]
            scores, boxes = run.scores[1:], run.boxes[1:]
            valid = np.all(np.isfinite(gt), axis=1)
            iou = overlaps(boxes, gt)
            err = _centre_error(boxes, gt)
            on += list(scores[valid & (iou >= 0.5)])
            drift += list(scores[valid & (err > 20)])
            lost += list(scores[valid & (iou < 0.1)])
            # Target absent: start here, then watch another sequence's scene.
            other = frames[sequences[(i + 1) % len(sequences)].name]
            tracker = build_tracker(name)
            first = frames[seq.name][0]
            tracker.initialize(first, seq.ground_truth[0])
            size = (first.shape[1], first.shape[0])
            absent += [tracker.update(cv2.resize(f, size)).score for f in other[1:ABSENT_FRAMES + 1]]
        print(f"{name}: TrackResult.score on the {len(sequences)} sequences")
        print(_row("on target (IoU>=0.5)", on))
        print(_row("drifting (err>20px)", drift))
        print(_row("lost (IoU<0.1)", lost))
        print(_row("target absent", absent))
    return 0


if __name__ == "__main__":
    sys.exit(main())
