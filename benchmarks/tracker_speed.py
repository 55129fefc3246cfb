"""Tracker speed on UAV123-layout data: every available tracker, one run, one thread.

Usage: python benchmarks/tracker_speed.py [--data DIR] [--trackers a,b] [--repeats N] [--peer NAME] [--startup]

Frames are decoded before timing. Each tracker is warmed up on the first
frames of each sequence before it is timed (numba loads its cached machine
code, OpenCV loads its networks), so no compile or load counts in fps. The
trackers take turns within each sequence and repeat, and each keeps its
fastest pass, so a burst of load on this shared machine hurts them alike.
fps = frames / tracker seconds over a whole sequence (the init frame counts),
by the wall clock and, as a second table, by thread CPU time.
The summary reports the load average: on a busy machine every fps sinks,
and only the ratios measured in the same run compare.

Prints per-sequence fps, each tracker's median over sequences and over
frames, the ratios against ``--peer`` (default ``mil``, always installed) and
against ``csrt_opencv`` when the contrib build is installed, measured in the same run,
the MATLAB original's reported fps (another machine), and each peer's ratio to
``cpcf`` beside the seed paper's (its Table I). NanoTrack runs when
its weights are found (``$UAVTRACK_NANOTRACK`` or the user cache).
``--startup`` also times a fresh process to its first CPCF update, twice:
with an empty numba cache (everything compiles) and with the cache the first
one filled.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from sim.experiments.machine import speed_context  # noqa: E402
from tracker.benchmark import load_dataset  # noqa: E402
from tracker.errors import TrackerError  # noqa: E402
from tracker.nanotrack import find_weights  # noqa: E402
from tracker.registry import available_trackers  # noqa: E402
from tracker.specs import build as build_tracker  # noqa: E402

DEFAULT_TRACKERS = ("cpcf", "cpcf_paper", "srdcf", "kcf", "fdsst", "staple", "nanotrack", "mil", "csrt_opencv",
                    "kcf_opencv")
WARMUP_FRAMES = 4
# The seed paper's Table I: fps of the hand-crafted trackers on one CPU (its machine), by our registry name.
PAPER_FPS = {"kcf": 651.0, "fdsst": 168.0, "staple": 65.4, "bacf": 56.0, "cpcf": 43.0, "strcf": 28.5,
             "srdcf": 14.0, "csrt_opencv": 12.1}

_STARTUP_SNIPPET = """
import time; t0 = time.perf_counter()
import sys; sys.path.insert(0, {root!r})
import cv2
from tracker import create_tracker
from tracker.benchmark import load_dataset
seq = load_dataset({data!r})[0]
frames = [cv2.imread(str(p)) for p in seq.frame_paths[:2]]
t1 = time.perf_counter()
tr = create_tracker("cpcf"); tr.initialize(frames[0], seq.ground_truth[0]); tr.update(frames[1])
t2 = time.perf_counter()
print(f"{{t2 - t0:.2f}} {{t2 - t1:.2f}}")
"""


def startup_seconds(data: str, numba_cache: str) -> tuple[float, float, float]:
    """A fresh interpreter's seconds to its first CPCF update.

    ``numba_cache`` is the NUMBA_CACHE_DIR it uses: empty, numba compiles everything; filled by an
    earlier call, it loads the machine code.

    Returns
    -------
    (wall, cpu, tracker_wall) : float
        Wall seconds from process start to the first update, the process's CPU seconds (user + system,
        robust to waiting for a core), and the wall seconds of building, initialising and updating.
    """
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, "-c", _STARTUP_SNIPPET.format(root=str(ROOT), data=data)],
                         capture_output=True, text=True, check=True, env=env).stdout.split()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return float(out[0]), cpu, float(out[1])


@dataclass(frozen=True)
class TimedRun:
    """Per-frame tracker seconds of one pass, in wall time and in this thread's CPU time."""

    wall: np.ndarray  # (N,) s, init frame first
    cpu: np.ndarray  # (N,) s

    @property
    def fps(self) -> float:
        return float(self.wall.size / self.wall.sum())

    @property
    def cpu_fps(self) -> float:
        return float(self.cpu.size / self.cpu.sum())


def timed_run(tracker, frames: list[np.ndarray], box) -> TimedRun:
    """Track ``frames``; time each tracker call by the wall clock and by thread CPU time.

    CPU time leaves out the time this process waits for a core, so on a
    loaded machine it reads closer to what an idle one gives (cache sharing
    still slows it).
    """
    wall, cpu = np.empty(len(frames)), np.empty(len(frames))
    for i, frame in enumerate(frames):
        t0, c0 = time.perf_counter(), time.thread_time()
        tracker.initialize(frame, box) if i == 0 else tracker.update(frame)
        wall[i], cpu[i] = time.perf_counter() - t0, time.thread_time() - c0
    return TimedRun(wall=wall, cpu=cpu)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.environ.get("UAVTRACK_UAV123"))
    parser.add_argument("--trackers", default=None, help=f"comma-separated tracker specs (default: those of {','.join(DEFAULT_TRACKERS)} available)")
    parser.add_argument("--repeats", type=int, default=2, help="passes per tracker and sequence; the fastest is kept")
    parser.add_argument("--peer", default="mil", help="tracker the ratios are taken against (default mil)")
    parser.add_argument("--startup", action="store_true", help="also time a fresh process to its first CPCF update")
    args = parser.parse_args()
    print(speed_context(), flush=True)  # before the work: the idle load and the FFT reference
    if not args.data:
        print("tracker_speed: pass --data or set UAVTRACK_UAV123", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    available = set(available_trackers())
    names = args.trackers.split(",") if args.trackers else [n for n in DEFAULT_TRACKERS if n in available]
    skipped = [n for n in DEFAULT_TRACKERS if n not in available and not args.trackers]
    if "nanotrack" in names and find_weights() is None:
        names.remove("nanotrack")
        skipped.append("nanotrack (no weights: set UAVTRACK_NANOTRACK or run 'uavtrack assets fetch nanotrack')")
    try:
        for name in names:
            build_tracker(name)  # fail here, in one line, rather than mid-run
    except TrackerError as exc:
        print(f"tracker_speed: {exc}", file=sys.stderr)
        return 2
    sequences = load_dataset(args.data)
    frames = {s.name: s.load_frames() for s in sequences}
    load0 = os.getloadavg()[0]
    print(f"{len(sequences)} sequences, {sum(map(len, frames.values()))} frames preloaded; cv2 {cv2.__version__}, "
          f"1 thread, best of {args.repeats}; load average {load0:.1f} on {os.cpu_count()} cores")
    if skipped:
        print("not run: " + "; ".join(skipped))

    per_seq: dict[str, dict[str, float]] = {n: {} for n in names}
    per_seq_cpu: dict[str, dict[str, float]] = {n: {} for n in names}
    per_frame: dict[str, list[np.ndarray]] = {n: [] for n in names}
    for seq in sequences:
        fr, box = frames[seq.name], seq.ground_truth[0]
        for name in names:
            timed_run(build_tracker(name), fr[:WARMUP_FRAMES], box)
        best: dict[str, TimedRun] = {}
        for _ in range(args.repeats):
            for name in names:
                run = timed_run(build_tracker(name), fr, box)
                if name not in best or run.fps > best[name].fps:
                    best[name] = run
                per_seq_cpu[name][seq.name] = max(per_seq_cpu[name].get(seq.name, 0.0), run.cpu_fps)
        for name in names:
            per_seq[name][seq.name] = best[name].fps
            per_frame[name].append(best[name].wall[1:])
        print(f"  {seq.name}: " + ", ".join(f"{n} {per_seq[n][seq.name]:.0f}" for n in names), flush=True)

    print(f"\nfps per sequence (load average {load0:.1f} at start, {os.getloadavg()[0]:.1f} at end)")
    header = f"{'tracker':>15s}" + "".join(f"{s.name:>12s}" for s in sequences) + f"{'median/seq':>12s}{'median/frame':>14s}"
    print(header)
    medians = {}
    for name in names:
        med_seq = float(np.median(list(per_seq[name].values())))
        med_frame = float(1.0 / np.median(np.concatenate(per_frame[name])))
        medians[name] = med_seq
        print(f"{name:>15s}" + "".join(f"{per_seq[name][s.name]:12.1f}" for s in sequences)
              + f"{med_seq:12.1f}{med_frame:14.1f}")

    print(f"\nfps by thread CPU time (leaves out waiting for a core; best of {args.repeats})")
    print(f"{'tracker':>15s}" + "".join(f"{s.name:>12s}" for s in sequences) + f"{'median/seq':>12s}")
    for name in names:
        print(f"{name:>15s}" + "".join(f"{per_seq_cpu[name][s.name]:12.1f}" for s in sequences)
              + f"{float(np.median(list(per_seq_cpu[name].values()))):12.1f}")

    ref_summary = Path(args.data) / "reference_cpcf_matlab" / "summary.json"
    matlab = None
    if ref_summary.exists():
        ref = json.loads(ref_summary.read_text())
        matlab = float(np.median([ref[s.name]["fps_reported"] for s in sequences if s.name in ref]))
        print(f"{'matlab (report)':>15s}" + "".join(f"{ref.get(s.name, {}).get('fps_reported', float('nan')):12.1f}"
                                                   for s in sequences) + f"{matlab:12.1f}")
    print()
    peers = [p for p in (args.peer, "csrt_opencv") if p in medians]
    for peer in dict.fromkeys(peers):
        print(f"ratio of medians over sequences to {peer} (same run): "
              + ", ".join(f"{n} {medians[n] / medians[peer]:.2f}x" for n in names if n != peer))
    paper = [n for n in names if n in PAPER_FPS and n != "cpcf"]
    if "cpcf" in medians and paper:
        print("ratio to cpcf, ours (same run) / the seed paper's Table I: "
              + ", ".join(f"{n} {medians[n] / medians['cpcf']:.2f}x / {PAPER_FPS[n] / PAPER_FPS['cpcf']:.2f}x"
                          for n in sorted(paper, key=PAPER_FPS.get, reverse=True)))
    if "cpcf" in medians and "nanotrack" in medians:
        print(f"cpcf / nanotrack (same run): {medians['cpcf'] / medians['nanotrack']:.2f}x")
    if matlab:
        print("ratio to the MATLAB original's reported median (other machine): "
              + ", ".join(f"{n} {medians[n] / matlab:.2f}x" for n in names if n.startswith(("cpcf", "srdcf"))))
    if args.startup:
        with tempfile.TemporaryDirectory() as cache:
            for label in ("empty numba cache", "warm numba cache"):
                total, cpu, tracker_s = startup_seconds(args.data, cache)
                print(f"startup, {label}: {total:.2f} s from process start to the first CPCF update, "
                      f"{cpu:.2f} s of CPU time ({tracker_s:.2f} s wall of it building, initialising and "
                      f"updating the tracker)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
