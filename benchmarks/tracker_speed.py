"""Tracker speed on UAV123-layout data: every available tracker, one run, one thread.

Usage: python benchmarks/tracker_speed.py [--data DIR] [--trackers a,b] [--repeats N]

Frames are decoded before timing. Prints per-sequence fps, each tracker's
median fps over sequences and over frames, and ratios against csrt (when the
installed cv2 has it) and against the MATLAB original's reported fps.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tracker.benchmark import load_dataset  # noqa: E402
from tracker.benchmark.runner import run_tracker  # noqa: E402
from tracker.registry import available_trackers, create_tracker  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("UAVTRACK_UAV123"))
    parser.add_argument("--trackers", default=None, help="comma-separated (default: all available)")
    parser.add_argument("--repeats", type=int, default=1, help="passes per tracker; the fastest is kept")
    args = parser.parse_args()
    if not args.data:
        print("tracker_speed: pass --data or set UAVTRACK_UAV123", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    names = args.trackers.split(",") if args.trackers else available_trackers()
    sequences = load_dataset(args.data)
    frames = {s.name: s.load_frames() for s in sequences}
    print(f"{len(sequences)} sequences, {sum(map(len, frames.values()))} frames preloaded; cv2 {cv2.__version__}, 1 thread")

    per_seq: dict[str, dict[str, float]] = {}
    per_frame: dict[str, np.ndarray] = {}
    for name in names:
        per_seq[name], times = {}, []
        for seq in sequences:
            best = None
            for _ in range(args.repeats):
                run = run_tracker(create_tracker(name), frames[seq.name], seq.ground_truth[0])
                if best is None or run.fps > best.fps:
                    best = run
            per_seq[name][seq.name] = best.fps
            times.append(best.frame_seconds[1:])  # updates only; init is a one-off
        per_frame[name] = np.concatenate(times)

    header = f"{'tracker':>15s}" + "".join(f"{s.name:>12s}" for s in sequences) + f"{'median/seq':>12s}{'median/frame':>14s}"
    print(header)
    medians = {}
    for name in names:
        med_seq = float(np.median(list(per_seq[name].values())))
        med_frame = float(1.0 / np.median(per_frame[name]))
        medians[name] = med_seq
        print(f"{name:>15s}" + "".join(f"{per_seq[name][s.name]:12.1f}" for s in sequences)
              + f"{med_seq:12.1f}{med_frame:14.1f}")

    ref_summary = Path(args.data) / "reference_cpcf_matlab" / "summary.json"
    if ref_summary.exists():
        ref = json.loads(ref_summary.read_text())
        matlab = float(np.median([ref[s.name]["fps_reported"] for s in sequences if s.name in ref]))
        print(f"{'matlab (report)':>15s}" + "".join(f"{ref.get(s.name, {}).get('fps_reported', float('nan')):12.1f}"
                                                   for s in sequences) + f"{matlab:12.1f}")
        for name in names:
            if name.startswith("cpcf"):
                print(f"ratio {name}/matlab-reported (other machine): {medians[name] / matlab:.2f}x")
    if "csrt" in medians:
        for name in names:
            print(f"ratio {name}/csrt (same run): {medians[name] / medians['csrt']:.2f}x")
    else:
        print("csrt not available in this cv2 (needs opencv-contrib-python-headless); no csrt ratio")
        if "mil" in medians:
            for name in names:
                print(f"ratio {name}/mil (same run): {medians[name] / medians['mil']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
