"""Where CPCF's time goes, per sequence and stage, one thread.

Usage: python benchmarks/tracker_profile.py [--data DIR] [--tracker cpcf] [--sequences a,b]

Wraps the tracker's internal calls with timers (exclusive time: a stage's
own time minus that of the stages it calls), runs every sequence once after
a warm-up, and prints ms per frame for each stage and its share of the
update time, in thread CPU time by default (``--clock wall`` for wall
time). The wrappers add a few microseconds per call, so the stage times sum
to slightly more than an unwrapped run; fps comes from
``benchmarks/tracker_speed.py``.

Stages: ``trans.crop+resize`` (translation sample: crop, border, resize),
``trans.features`` (gray + fHOG + CN of the translation sample),
``trans.fft`` (window and rfft2), ``detect.response`` (filter x sample,
irfft2), ``peak`` (Newton sub-cell peak), ``psrm+M`` (shifted map and
PSRM), ``solver`` (filter training), ``scale.crop+resize``,
``scale.fhog``, ``scale.fft+filter`` (the 33-scale filter's own work),
``colour`` (frame to working layout: a no-op for BGR frames since the
features read BGR directly), ``other`` (the rest of ``update``).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tracker import cpcf, samples, scale, solver  # noqa: E402
from tracker.benchmark import load_dataset  # noqa: E402
from tracker.benchmark.runner import run_tracker  # noqa: E402
from tracker.features import FeatureExtractor  # noqa: E402
from tracker.specs import build as build_tracker  # noqa: E402


class StageClock:
    """Exclusive time per named stage, for nested wrapped calls.

    ``clock`` is ``time.thread_time`` (CPU time: robust to waiting for a core
    on a loaded machine) or ``time.perf_counter`` (wall time).
    """

    def __init__(self, clock=time.thread_time) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._stack: list[list] = []  # [stage, child seconds]
        self.clock = clock

    def wrap(self, stage: str, fn):
        clock = self.clock

        def timed(*args, **kwargs):
            self._stack.append([stage, 0.0])
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = clock() - t0
                _, children = self._stack.pop()
                self.seconds[stage] += dt - children
                if self._stack:
                    self._stack[-1][1] += dt
        return timed


def instrument(clock: StageClock) -> None:
    """Replace the tracker's internal call sites by timed wrappers (process-wide)."""
    samples.extract_patch = clock.wrap("trans.crop+resize", samples.extract_patch)
    scale.crop_resize_batch = clock.wrap("scale.crop+resize", scale.crop_resize_batch)
    scale.fhog_batch = clock.wrap("scale.fhog", scale.fhog_batch)
    FeatureExtractor.compute = clock.wrap("trans.features", FeatureExtractor.compute)
    T = cpcf.CPCFTracker
    T._sample_spectrum = clock.wrap("trans.fft", T._sample_spectrum)
    T._to_working = clock.wrap("colour", T._to_working)
    T._detect_response = clock.wrap("detect.response", T._detect_response)
    T.update = clock.wrap("other", T.update)
    cpcf.subcell_peak = clock.wrap("peak", cpcf.subcell_peak)
    cpcf.shifted_response = clock.wrap("psrm+M", cpcf.shifted_response)
    cpcf.psrm = clock.wrap("psrm+M", cpcf.psrm)
    for cls in (solver.ReferenceSolver, solver.PaperSolver):
        cls.solve = clock.wrap("solver", cls.solve)
    for meth in ("detect", "update_model"):
        setattr(scale.ScaleFilter, meth, clock.wrap("scale.fft+filter", getattr(scale.ScaleFilter, meth)))


STAGES = ("trans.crop+resize", "trans.features", "trans.fft", "detect.response", "peak", "psrm+M", "solver",
          "scale.crop+resize", "scale.fhog", "scale.fft+filter", "colour", "other")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("UAVTRACK_UAV123"))
    parser.add_argument("--tracker", default="cpcf")
    parser.add_argument("--sequences", default=None, help="comma-separated (default: all)")
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                        help="thread CPU time (default; robust to a loaded machine) or wall time")
    args = parser.parse_args()
    if not args.data:
        print("tracker_profile: pass --data or set UAVTRACK_UAV123", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    sequences = load_dataset(args.data, args.sequences.split(",") if args.sequences else None)
    clock = StageClock(time.thread_time if args.clock == "cpu" else time.perf_counter)
    instrument(clock)
    table: dict[str, dict[str, float]] = {}
    totals: dict[str, float] = {}
    for seq in sequences:
        frames = seq.load_frames()
        run_tracker(build_tracker(args.tracker), frames[:3], seq.ground_truth[0])  # warm-up (numba cache)
        clock.seconds.clear()
        tracker = build_tracker(args.tracker)
        tracker.initialize(frames[0], seq.ground_truth[0])
        clock.seconds.clear()  # updates only
        t0 = clock.clock()
        for frame in frames[1:]:
            tracker.update(frame)
        elapsed = clock.clock() - t0
        n = len(frames) - 1
        table[seq.name] = {k: 1e3 * clock.seconds.get(k, 0.0) / n for k in STAGES}
        totals[seq.name] = 1e3 * elapsed / n
        print(f"{seq.name}: {n} updates, {totals[seq.name]:.2f} ms/frame wrapped; sample {tracker.sample_side} px "
              f"from {tracker.sample_side * tracker._scale0:.0f} px source, scale model "
              f"{tracker._scale_filter.model_hw[0]}x{tracker._scale_filter.model_hw[1]} px", flush=True)

    names = [s.name for s in sequences]
    print(f"\nms per frame ({args.tracker}, one thread, {args.clock} time; load average {os.getloadavg()[0]:.1f})")
    print(f"{'stage':>20s}" + "".join(f"{n:>12s}" for n in names) + f"{'share':>8s}")
    grand = sum(totals.values())
    for k in STAGES:
        share = sum(table[n][k] for n in names) / grand
        print(f"{k:>20s}" + "".join(f"{table[n][k]:12.3f}" for n in names) + f"{100 * share:7.1f}%")
    print(f"{'total':>20s}" + "".join(f"{totals[n]:12.3f}" for n in names))
    print(f"{'fps (wrapped)':>20s}" + "".join(f"{1e3 / totals[n]:12.1f}" for n in names)
          + f"   median {np.median([1e3 / totals[n] for n in names]):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
