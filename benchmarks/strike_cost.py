"""Cost of the strike check in the closed loop: a run with it against the same run without it, in one process.

Usage: python benchmarks/strike_cost.py [--scene chase_car] [--seconds 10] [--repeats 3] [--small]

Flies ``--scene`` with the oracle tracker for ``--seconds``, alternately with
``RunOptions(strike_check=True)`` and ``strike_check=False`` (so drift in the
machine's load hits both), ``--repeats`` times each, and prints the medians
of each run's loop time (wall and CPU of this thread, ``time.thread_time``)
and of the strike check's own CPU time (every ``StrikeCheck.check_flight``
call timed), with the check's share of the loop and the ratio of the two
loop times. Target: the check costs at most 5 % of the loop's time. The
runs must agree bit for bit (a strike-free flight is the same flight), which
the last line states. ``--small`` flies a 160x120 camera with 256 px textures
(the render out of the way: the check's share at its largest).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import sim  # noqa: E402,F401
from scenes.loader import load_scene  # noqa: E402
from sim.loop.runner import ClosedLoop, RunOptions  # noqa: E402

_TIMING_FIELDS = {"render_s", "truth_s", "track_s", "control_s"}
_SMALL = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}


class _Digest:
    """Hashes every recorded figure but the wall times, so runs with and without the check can be compared."""

    def __init__(self) -> None:
        self.h = hashlib.sha256()

    def on_frame(self, row, image, result) -> None:
        for f in dataclasses.fields(row):
            if f.name not in _TIMING_FIELDS:
                v = getattr(row, f.name)
                self.h.update(v.encode() if isinstance(v, str) else np.asarray(v).tobytes())

    def on_event(self, event) -> None:
        self.h.update(repr(sorted(event.items())).encode())

    def close(self, error) -> None:
        self.h.update(repr(error).encode())


def _fly(cfg, seconds: float, check: bool) -> dict:
    """One run; its loop wall and CPU time, the check's CPU time (s), its calls and a digest."""
    digest = _Digest()
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=seconds, strike_check=check), observer=digest)
    spent, calls = [0.0], [0]
    if loop.interval.strike is not None:
        inner = loop.interval.strike.check_flight

        def timed(world, t):
            c0 = time.thread_time()
            try:
                return inner(world, t)
            finally:
                spent[0] += time.thread_time() - c0
                calls[0] += 1

        loop.interval.strike.check_flight = timed
    w0, c0 = time.perf_counter(), time.thread_time()
    rec = loop.run()
    wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
    if rec.error is not None:
        raise SystemExit(f"the run ended early: {rec.error}")
    return {"wall": wall, "cpu": cpu, "check": spent[0], "calls": calls[0], "digest": digest.h.hexdigest()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="chase_car")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--small", action="store_true", help="160x120 camera, 256 px textures")
    args = parser.parse_args()
    cfg = load_scene(args.scene, _SMALL if args.small else None)
    load0 = os.getloadavg()
    _fly(cfg, min(args.seconds, 1.0), True)  # warm-up: imports, compiled kernels, GL
    runs: dict[bool, list[dict]] = {True: [], False: []}
    for _ in range(args.repeats):
        for check in (True, False):
            runs[check].append(_fly(cfg, args.seconds, check))
    load1 = os.getloadavg()
    med = {c: {k: statistics.median(r[k] for r in runs[c]) for k in ("wall", "cpu", "check", "calls")}
           for c in runs}
    on, off = med[True], med[False]
    cam = f"{cfg.camera.width}x{cfg.camera.height}"
    print(f"{args.scene} ({cam}), {args.seconds:g} s with the oracle, {args.repeats} repeats each, medians; load average "
          f"{load0[0]:.1f} before, {load1[0]:.1f} after")
    print(f"{'':24s} {'loop wall s':>12s} {'loop CPU s':>11s} {'check CPU s':>12s} {'checks':>7s}")
    print(f"{'strike check on':24s} {on['wall']:12.3f} {on['cpu']:11.3f} {on['check']:12.4f} {on['calls']:7.0f}")
    print(f"{'strike check off':24s} {off['wall']:12.3f} {off['cpu']:11.3f} {'-':>12s} {'-':>7s}")
    print(f"check's share of the loop's CPU time: {100 * on['check'] / on['cpu']:.2f} % "
          f"({1e6 * on['check'] / max(on['calls'], 1):.1f} us a check); on/off loop time: wall "
          f"{on['wall'] / off['wall']:.3f}, CPU {on['cpu'] / off['cpu']:.3f} (target: at most 5 %)")
    same = len({r["digest"] for c in runs for r in runs[c]}) == 1
    print(f"runs with and without the check bit-identical: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
