"""Closed-loop figures of a scene: tracking and control quality, real-time factor and where the wall time goes.

Usage: python benchmarks/closed_loop.py [--scene chase_car] [--trackers cpcf,oracle] [--duration 60]
                                        [--modes serial,pipelined,pipelined+log] [--repeats 1]

Runs the scene at its resolution and rates (640x480 @ 30 Hz for chase_car),
once per tracker and mode, and prints the summary's closed-loop figures
(in-frame ratio, precision, AUC, centre offset RMS, standoff RMS, losses) and
the split of wall time between rendering, ground truth, tracking, control and
physics (medians per frame). Modes: ``serial`` tracks in this process,
``pipelined`` in a second process while the next frame renders (the default
of ``uavtrack run``), ``pipelined+log`` also writes the rerun log. The last
table gives each mode's median real-time factor and its ratio to ``serial``
in the same run (timings on a shared machine are noisy: compare within a run).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401
from scenes.loader import load_scene  # noqa: E402
from sim.loop.observers import Observer, Tee  # noqa: E402
from sim.loop.runner import ClosedLoop, RunOptions  # noqa: E402

STAGES = ("render", "truth", "track", "control")


class _Times(Observer):
    """Observer keeping each frame's stage times (a benchmark may keep a few floats per frame)."""

    def __init__(self) -> None:
        self.times = {k: [] for k in STAGES}

    def on_frame(self, row, image, result) -> None:
        for k in STAGES:
            self.times[k].append(getattr(row, f"{k}_s"))


def _run(cfg, tracker: str, duration: float, mode: str, tmp: Path):
    options = RunOptions(tracker=tracker, duration_s=duration, tracker_process=mode != "serial")
    loop = ClosedLoop(cfg, options)
    obs, logger = _Times(), None
    if mode.endswith("+log"):
        from sim.rerun.loop_logger import RerunLogger, RerunSinks

        logger = RerunLogger(loop, RerunSinks(rrd_path=tmp / f"{tracker}-{mode}.rrd"))
    loop.observer = Tee(obs, logger)
    return loop.run(), obs


def _f(v, spec):
    return "n/a" if v is None else format(v, spec)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="chase_car")
    parser.add_argument("--trackers", default="cpcf,oracle")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--modes", default="serial,pipelined,pipelined+log")
    parser.add_argument("--repeats", type=int, default=1, help="runs per tracker and mode, interleaved")
    args = parser.parse_args()
    modes = args.modes.split(",")
    unknown = set(modes) - {"serial", "pipelined", "pipelined+log"}
    if unknown:
        parser.error(f"unknown modes {sorted(unknown)}")
    cfg = load_scene(args.scene)
    print(f"{cfg.name}: {cfg.camera.width}x{cfg.camera.height} @ {cfg.rates.camera_hz} Hz, physics "
          f"{cfg.rates.physics_hz} Hz, control {cfg.rates.control_hz} Hz, latency {cfg.latency_frames:g} frame(s), "
          f"{args.duration:g} s simulated")
    rtf: dict[tuple[str, str], list[float]] = {}
    tmp = Path(tempfile.mkdtemp(prefix="closed-loop-"))
    for rep in range(args.repeats):
        for tracker in args.trackers.split(","):
            for mode in modes:
                if tracker == "oracle" and mode != "serial" and "serial" in modes:
                    continue  # the oracle does no work worth a process: it always runs in-process
                rec, obs = _run(cfg, tracker, args.duration, mode, tmp)
                s = rec.summary()
                tr, cl, rt = s["tracking"], s["closed_loop"], s["runtime"]
                rtf.setdefault((tracker, mode), []).append(rt["realtime_factor"])
                print(f"\n{tracker} [{mode}] (repeat {rep + 1}): {s['frames']} frames"
                      f"{'  error: ' + rec.error if rec.error else ''}")
                print(f"  in-frame {_f(cl['in_frame_ratio'], '.3f')}  precision {_f(tr['precision'], '.3f')}  "
                      f"auc {_f(tr['auc'], '.3f')}  centre offset rms {_f(cl['center_offset_rms_px'], '.1f')} px  "
                      f"standoff rms {_f(cl['standoff_error_rms_m'], '.2f')} m  losses {cl['track_losses']} "
                      f"({cl['lost_seconds']:.1f} s lost)")
                split = rt["split_seconds"]
                total = rt["wall_seconds"]
                print(f"  real-time factor {_f(rt['realtime_factor'], '.2f')} (wall {total:.1f} s)")
                for key in STAGES:
                    print(f"    {key:8s} {split[key]:6.1f} s {100 * split[key] / total:5.1f} %  "
                          f"median {1e3 * np.median(obs.times[key]):5.1f} ms/frame")
                n = max(s["frames"], 1)
                print(f"    {'physics':8s} {split['physics']:6.1f} s {100 * split['physics'] / total:5.1f} %  "
                      f"mean {1e3 * split['physics'] / n:5.1f} ms/frame")
                if mode.endswith("+log"):
                    size = (tmp / f"{tracker}-{mode}.rrd").stat().st_size
                    print(f"  rerun log {size / 1e6:.1f} MB ({size / 1e3 / n:.1f} kB/frame)")
    print("\nmedian real-time factor (ratio to serial in this run)")
    for (tracker, mode), values in rtf.items():
        med = float(np.median(values))
        base = rtf.get((tracker, "serial"))
        ratio = f"  x{med / float(np.median(base)):.2f}" if base and mode != "serial" else ""
        print(f"  {tracker:10s} {mode:14s} {med:5.2f}{ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
