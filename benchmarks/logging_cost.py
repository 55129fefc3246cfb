"""Size, picture quality and cost of the rerun log for a closed-loop run, against a run without it.

Usage: python benchmarks/logging_cost.py [--scene chase_car] [--tracker cpcf] [--duration 60]
                                         [--size 640x480] [--codecs av1,jpeg,h264] [--repeats 3]
                                         [--log-scale 0.5] [--psnr-every 30] [--video av1_crf=47,max_wait_frames=0]

In one process: a short warm-up run per codec (numba compilation, GL and
encoder start-up), then per repeat a run with no observer (as ``--no-rrd``)
and one per image codec writing a .rrd, in alternating order. Prints per
codec the .rrd size (MB, MB per simulated minute, kB per frame), the frames
the encoder dropped, the PSNR of the logged frames against the rendered ones
at the logged size (decoded back from the .rrd at every ``--psnr-every``-th
frame; the rendered frame shrunk to the logged size with the log's own
filter, :func:`sim.rerun.video.shrink`), and the cost of logging, as medians
over the repeats:

- real-time factor (simulated s / wall s) with and without the log, their
  ratio ``rtf_log / rtf_none`` (issue 25's bound: >= 0.90) and the cost
  ``1 - rtf_log / rtf_none``;
- CPU share: ``(cpu_log - cpu_none) / cpu_log`` of this process (all its
  threads: the loop, the encoder thread, rerun's batcher and writers; the
  tracker process is not counted), steadier than wall time on a shared
  machine;
- the loop thread's wall and CPU time inside ``on_frame`` and the encoder
  thread's CPU time (SVT-AV1's own threads not included), per frame.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sim.experiments.machine import speed_context  # noqa: E402
import sim  # noqa: E402,F401
from scenes.loader import load_scene  # noqa: E402
from sim.loop.runner import ClosedLoop, RunOptions  # noqa: E402
from sim.rerun.loop_logger import RerunLogger, RerunLogOptions, RerunSinks, VideoOptions  # noqa: E402
from sim.rerun.video import IMAGE_CODECS, shrink  # noqa: E402
from sim.rerun.video_reader import read_logged_frames  # noqa: E402

MB = 1e6


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """Peak signal-to-noise ratio of two uint8 images of one shape, dB (inf when equal)."""
    mse = float(np.mean((a.astype(np.float32) - b.astype(np.float32)) ** 2))
    return math.inf if mse == 0 else 10.0 * math.log10(255.0**2 / mse)


class _Timed:
    """Forwards to a RerunLogger, sums the loop thread's time inside ``on_frame``, keeps every n-th rendered frame.

    The kept frames are shrunk to the logged size, as the log shrinks them
    (outside the timed part).

    The wall time includes waiting for a free frame buffer when the encoder
    thread lags (on a loaded machine); the CPU time does not.
    """

    def __init__(self, inner: RerunLogger, keep_every: int) -> None:
        self.inner, self.on_frame_s, self.on_frame_cpu_s = inner, 0.0, 0.0
        self.keep_every, self.kept = keep_every, {}

    def on_frame(self, row, bgr, result) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        self.inner.on_frame(row, bgr, result)
        self.on_frame_s += time.perf_counter() - t0
        self.on_frame_cpu_s += time.thread_time() - c0
        if row.k % self.keep_every == 0:
            self.kept[row.k] = shrink(bgr, self.inner.image_size)

    def on_event(self, event) -> None:
        self.inner.on_event(event)

    def close(self, error=None) -> None:
        self.inner.close(error)


def _run(cfg, tracker: str, duration: float, codec: str | None, tmp: Path, keep_every: int, video: dict,
         log_options: dict) -> dict:
    loop = ClosedLoop(cfg, RunOptions(tracker=tracker, duration_s=duration))
    timed = None
    if codec is not None:
        rrd = tmp / f"{codec}.rrd"
        logger = RerunLogger(loop, RerunSinks(rrd_path=rrd), RerunLogOptions(video=VideoOptions(codec=codec, **video),
                                                                                **log_options))
        timed = loop.observer = _Timed(logger, keep_every)
    c0, t0 = time.process_time(), time.perf_counter()
    rec = loop.run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"frames": len(rec), "wall": wall, "cpu": cpu, "rtf": len(rec) / cfg.rates.camera_hz / wall}
    if timed is not None:
        report = timed.inner.report()
        decoded = read_logged_frames(rrd, wanted=timed.kept)
        scores = [psnr(decoded[k], timed.kept[k]) for k in timed.kept if k in decoded]
        out.update(size=os.path.getsize(rrd), on_frame=timed.on_frame_s, on_frame_cpu=timed.on_frame_cpu_s,
                   encoder_cpu=timed.inner.encoder_cpu_s, dropped=report["frames_dropped"],
                   codec=report["image_codec"], psnr=statistics.median(scores) if scores else math.nan,
                   psnr_min=min(scores) if scores else math.nan, image_size=timed.inner.image_size)
        os.remove(rrd)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="chase_car")
    parser.add_argument("--tracker", default="cpcf")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    parser.add_argument("--size", default=None, help="camera WxH (default: the scene's)")
    parser.add_argument("--codecs", default="av1", help=f"comma-separated: {', '.join(IMAGE_CODECS)}")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--log-scale", type=float, default=None,
                        help="logged frame size / camera size, (0, 1] (default: RerunLogOptions'; 1: full size)")
    parser.add_argument("--psnr-every", type=int, default=30, help="frames between PSNR samples")
    parser.add_argument("--video", default="", help="VideoOptions fields, e.g. av1_crf=47,encoder_nice=0")
    args = parser.parse_args()
    print(speed_context(), flush=True)  # before the work: the idle load and the FFT reference
    video = {}
    for item in filter(None, args.video.split(",")):
        key, value = item.split("=", 1)
        video[key] = type(getattr(VideoOptions(), key))(value)
    overrides = {}
    if args.size:
        w, h = (int(v) for v in args.size.lower().split("x"))
        overrides = {"camera.width": w, "camera.height": h}
    cfg = load_scene(args.scene, overrides)
    log_options = {} if args.log_scale is None else {"image_scale": args.log_scale}
    codecs = [c for c in args.codecs.split(",") if c]
    unknown = [c for c in codecs if c not in IMAGE_CODECS]
    if unknown:
        parser.error(f"--codecs: unknown {', '.join(unknown)}")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for codec in codecs:
            # warm-up: numba, GL, encoder start-up
            _run(cfg, args.tracker, 1.0, codec, tmp, args.psnr_every, video, log_options)
        runs: dict[str | None, list[dict]] = {None: [], **{c: [] for c in codecs}}
        for r in range(args.repeats):
            order = [None, *codecs] if r % 2 == 0 else [*codecs, None]
            for codec in order:
                runs[codec].append(_run(cfg, args.tracker, args.duration, codec, tmp, args.psnr_every, video,
                                        log_options))
    base = runs[None]
    n = base[0]["frames"]
    minutes = n / cfg.rates.camera_hz / 60.0
    med = statistics.median
    print(f"{cfg.name} {args.tracker}: {n} frames at {cfg.camera.width}x{cfg.camera.height} @ {cfg.rates.camera_hz} Hz, "
          f"{args.repeats} repeat(s), medians; load average {' '.join(f'{v:.1f}' for v in os.getloadavg())} (1, 5, "
          f"15 min); video {VideoOptions(**video)}; image_scale {RerunLogOptions(**log_options).image_scale}")
    print(f"no log     wall {med(r['wall'] for r in base):6.1f} s  cpu {med(r['cpu'] for r in base):6.1f} s  "
          f"rtf {med(r['rtf'] for r in base):.3f}")
    for codec in codecs:
        rs = runs[codec]
        size = med(r["size"] for r in rs)
        rtf_ratio = med(r["rtf"] / b["rtf"] for r, b in zip(rs, base))  # paired: each log run with its no-log run
        rtf_cost = 1.0 - rtf_ratio
        cpu_share = med((r["cpu"] - b["cpu"]) / r["cpu"] for r, b in zip(rs, base))
        used = {r["codec"] for r in rs}
        print(f"{codec:5s} log  wall {med(r['wall'] for r in rs):6.1f} s  cpu {med(r['cpu'] for r in rs):6.1f} s  "
              f"rtf {med(r['rtf'] for r in rs):.3f}  rrd {size / MB:.2f} MB = {size / MB / minutes:.2f} MB/min = "
              f"{size / n / 1e3:.2f} kB/frame{'' if used == {codec} else f'  (logged as {used})'}")
        lw, lh = rs[0]["image_size"]
        print(f"           logged at {lw}x{lh}; rtf_log / rtf_none {rtf_ratio:.3f} (median of {len(rs)} paired runs, "
              f"each {', '.join(format(r['rtf'] / b['rtf'], '.3f') for r, b in zip(rs, base))})")
        print(f"           PSNR vs rendered at {lw}x{lh} {med(r['psnr'] for r in rs):.2f} dB (lowest sample "
              f"{min(r['psnr_min'] for r in rs):.2f}); frames dropped {max(r['dropped'] for r in rs)}")
        print(f"           logging cost: {100 * rtf_cost:.1f} % of the real-time factor, {100 * cpu_share:.1f} % of CPU; "
              f"loop thread in on_frame {1e3 * med(r['on_frame'] for r in rs) / n:.2f} ms/frame "
              f"({1e3 * med(r['on_frame_cpu'] for r in rs) / n:.2f} ms CPU), "
              f"encoder thread {1e3 * med(r['encoder_cpu'] for r in rs) / n:.2f} ms CPU/frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
