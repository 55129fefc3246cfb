"""Resident memory while a closed-loop run goes, with and without the rerun log.

Usage: python benchmarks/memory.py [--scene chase_car] [--tracker cpcf] [--frames 18000]
                                   [--size 640x480] [--every 100] [--warmup 600] [--modes rrd,no-rrd]

Each mode runs in its own child process (a clean heap each), samples the
resident set size every ``--every`` frames from an observer, and reports:
the RSS after the warm-up, the growth from there to the end, the growth
per 1000 frames (a Theil-Sen slope over the samples after the warm-up, so
one allocator step does not decide it), and that slope projected over
18 000 frames (10 simulated minutes at 30 Hz). The target is <= 50 MB over
18 000 frames for both modes. The rrd mode also prints the log's size and
its bytes per simulated minute, over the whole run and over its last
minute (equal when the log grows linearly).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sim.loop.observers import Observer, Tee  # noqa: E402  (loads neither MuJoCo nor rerun)

TARGET_MB_PER_18K = 50.0
_PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes() -> int:
    """This process's resident set size, bytes (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * _PAGE


def theil_sen_slope(x: np.ndarray, y: np.ndarray) -> float:
    """Median of the pairwise slopes (y_j - y_i) / (x_j - x_i), i < j: robust to a few outlying samples."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    i, j = np.triu_indices(len(x), k=1)
    dx = x[j] - x[i]
    ok = dx != 0
    if not ok.any():
        raise ValueError("theil_sen_slope: needs two samples at different x")
    return float(np.median((y[j] - y[i])[ok] / dx[ok]))


class RssProbe(Observer):
    """Observer that samples RSS (and the log's size) every ``every`` frames.

    ``frames``, ``rss`` and ``rrd_bytes`` are preallocated for ``n_frames``
    so the probe itself does not grow during the run.
    """

    def __init__(self, n_frames: int, every: int, rrd_path: Path | None = None) -> None:
        self.every, self.rrd_path = every, rrd_path
        n = n_frames // every + 2
        self.frames = np.full(n, -1, np.int64)
        self.rss = np.zeros(n, np.int64)
        self.rrd_bytes = np.zeros(n, np.int64)
        self.n = 0

    def on_frame(self, row, bgr, result) -> None:
        if row.k % self.every == 0 and self.n < len(self.frames):
            self.frames[self.n] = row.k
            self.rss[self.n] = rss_bytes()
            if self.rrd_path is not None and self.rrd_path.exists():
                self.rrd_bytes[self.n] = self.rrd_path.stat().st_size
            self.n += 1

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.frames[:self.n], self.rss[:self.n], self.rrd_bytes[:self.n]


def run_probed(cfg, tracker: str, n_frames: int, every: int, rrd_path: Path | None, cn_table="auto") -> dict:
    """Run ``cfg`` for ``n_frames`` frames under an :class:`RssProbe`; returns the samples and the run's size."""
    from sim.loop.runner import ClosedLoop, RunOptions

    loop = ClosedLoop(cfg, RunOptions(tracker=tracker, duration_s=n_frames / cfg.rates.camera_hz, cn_table=cn_table))
    logger = None
    if rrd_path is not None:
        from sim.rerun.loop_logger import RerunLogger, RerunSinks

        logger = RerunLogger(loop, RerunSinks(rrd_path=rrd_path))
    probe = RssProbe(n_frames, every, rrd_path)
    loop.observer = Tee(logger, probe)  # the logger first: the probe samples after the frame is logged
    t0 = time.perf_counter()
    rec = loop.run()
    wall = time.perf_counter() - t0
    frames, rss, rrd = probe.samples()
    out = {"frames": frames.tolist(), "rss": rss.tolist(), "rrd_bytes": rrd.tolist(), "wall_s": wall,
           "n_frames": len(rec), "error": rec.error, "rss_end": rss_bytes()}
    if rrd_path is not None:
        out["rrd_final"] = rrd_path.stat().st_size
    return out


def growth(result: dict, warmup: int) -> dict:
    """RSS after the warm-up, growth to the end, and the robust slope per 1000 frames, MB."""
    f, r = np.asarray(result["frames"]), np.asarray(result["rss"]) / 1e6
    keep = f >= warmup
    if keep.sum() < 3:
        raise ValueError(f"memory: fewer than 3 samples after a {warmup}-frame warm-up; run more frames")
    f, r = f[keep], r[keep]
    slope = 1000.0 * theil_sen_slope(f, r)
    return {"rss_start_mb": float(r[0]), "rss_end_mb": float(r[-1]), "growth_mb": float(r[-1] - r[0]),
            "slope_mb_per_1000": slope, "projected_18k_mb": 18.0 * slope}


def _child(args) -> int:
    import sim  # noqa: F401  (sets MUJOCO_GL)
    from scenes.loader import load_scene

    w, h = (int(v) for v in args.size.split("x"))
    cfg = load_scene(args.scene, {"camera.width": w, "camera.height": h})
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "run.rrd" if args.child == "rrd" else None
        out = run_probed(cfg, args.tracker, args.frames, args.every, rrd)
    out["fps"] = cfg.rates.camera_hz
    json.dump(out, sys.stdout)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="chase_car")
    parser.add_argument("--tracker", default="cpcf")
    parser.add_argument("--frames", type=int, default=18000)
    parser.add_argument("--size", default="640x480", help="camera WxH")
    parser.add_argument("--every", type=int, default=100, help="frames between RSS samples")
    parser.add_argument("--warmup", type=int, default=600, help="frames before the growth is measured")
    parser.add_argument("--modes", default="rrd,no-rrd")
    parser.add_argument("--child", choices=["rrd", "no-rrd"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return _child(args)
    print(f"{args.scene} {args.tracker} at {args.size}: {args.frames} frames, RSS every {args.every}, "
          f"growth after frame {args.warmup}")
    print(f"{'mode':7s} {'RSS@warm MB':>11s} {'end MB':>7s} {'growth MB':>9s} {'MB/1000 fr':>10s} "
          f"{'18k proj MB':>11s} {'wall s':>7s}  target <= {TARGET_MB_PER_18K:.0f} MB / 18k")
    failed = False
    for mode in args.modes.split(","):
        cmd = [sys.executable, __file__, "--child", mode, "--scene", args.scene, "--tracker", args.tracker,
               "--frames", str(args.frames), "--size", args.size, "--every", str(args.every)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            print(f"{mode}: child failed\n{res.stderr[-2000:]}", file=sys.stderr)
            return 1
        out = json.loads(res.stdout)
        g = growth(out, args.warmup)
        ok = g["projected_18k_mb"] <= TARGET_MB_PER_18K
        failed |= not ok
        print(f"{mode:7s} {g['rss_start_mb']:11.1f} {g['rss_end_mb']:7.1f} {g['growth_mb']:9.1f} "
              f"{g['slope_mb_per_1000']:10.2f} {g['projected_18k_mb']:11.1f} {out['wall_s']:7.0f}  "
              f"{'ok' if ok else 'OVER'}")
        if mode == "rrd":
            minutes = out["n_frames"] / out["fps"] / 60.0
            f, b = np.asarray(out["frames"]), np.asarray(out["rrd_bytes"])
            last = f >= f[-1] - 60 * out["fps"]
            tail_min = (f[-1] - f[last][0]) / out["fps"] / 60.0
            tail_rate = (b[-1] - b[last][0]) / tail_min / 1e6 if tail_min > 0 else float("nan")
            print(f"        rrd {out['rrd_final'] / 1e6:.1f} MB for {minutes:.1f} simulated min: "
                  f"{out['rrd_final'] / 1e6 / minutes:.1f} MB/min overall, {tail_rate:.1f} MB/min over the last minute")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
