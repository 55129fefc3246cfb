"""Agreement with the authors' MATLAB CPCF, and accuracy of each CPCF variant.

Usage: python benchmarks/fidelity.py [--data DIR] [--trackers a,b]

Needs ``reference_cpcf_matlab/`` in the data folder. Prints, per sequence,
the mean IoU of each tracker's boxes to MATLAB's, frame-2 PSRM against the
stored one, and OTB precision/AUC against the ground truth. Any tracker spec
(built-in, plugin or module:attr) works (``--trackers cpcf,nanotrack`` for
the accuracy table); the IoU and PSRM columns only mean something for the
CPCF family.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tracker.benchmark import load_dataset, overlaps, read_boxes, score_sequence  # noqa: E402
from tracker.benchmark.runner import run_tracker  # noqa: E402
from tracker.specs import build as build_tracker  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("UAVTRACK_UAV123"))
    parser.add_argument("--trackers", default="cpcf_reference,cpcf_paper,srdcf")
    args = parser.parse_args()
    if not args.data:
        print("fidelity: pass --data or set UAVTRACK_UAV123", file=sys.stderr)
        return 2
    ref_dir = Path(args.data) / "reference_cpcf_matlab"
    sequences = load_dataset(args.data)
    names = args.trackers.split(",")
    rows = {n: [] for n in names + ["matlab"]}
    print(f"{'tracker':>15s} {'sequence':>12s} {'IoU->MATLAB':>12s} {'PSRM#2 ours/MATLAB':>20s} {'prec':>6s} {'auc':>6s}")
    for seq in sequences:
        frames = seq.load_frames()
        ref = read_boxes(ref_dir / f"{seq.name}.txt")
        ref_psrm = np.loadtxt(ref_dir / f"{seq.name}_psrm.txt")
        s = score_sequence(ref, seq.ground_truth)
        rows["matlab"].append((1.0, s.precision, s.auc))
        for name in names:
            run = run_tracker(build_tracker(name), frames, seq.ground_truth[0])
            iou = float(overlaps(run.boxes, ref).mean())
            sc = score_sequence(run.boxes, seq.ground_truth)
            rows[name].append((iou, sc.precision, sc.auc))
            print(f"{name:>15s} {seq.name:>12s} {iou:12.3f} {run.scores[1]:10.3f}/{ref_psrm[1]:<9.3f} "
                  f"{sc.precision:6.3f} {sc.auc:6.3f}", flush=True)
    print("\nmeans over sequences:")
    for name, vals in rows.items():
        v = np.asarray(vals)
        print(f"{name:>15s}  IoU->MATLAB {v[:, 0].mean():.3f} (min {v[:, 0].min():.3f})  "
              f"precision {v[:, 1].mean():.3f}  auc {v[:, 2].mean():.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
