"""Sweep throughput: runs per minute with 1 and 2 local workers, tracking in-process against pipelined, in one run.

Usage: python benchmarks/sweep_scaling.py [--scene vibration] [--tracker cpcf] [--duration 10] [--runs 6]
                                          [--repeats 1] [--no-reuse] [--isolation-cost [--workers-isolated 2]]

Runs the same small sweep (one scene, seeds 1..--runs) four ways, each as a
fresh ``uavtrack sweep`` process into a fresh folder: 1 and 2 workers, each
with the tracker in the worker's own process (``--tracking inline``) and in a
second process per run (``--tracking process``, pipelined: the next frame
renders while this one is tracked). ``--repeats`` measurements each, in
alternating order so drift in the machine's load cancels. Prints each
configuration's runs per minute (runs over the command's wall time, so
imports, worker start-up and JIT compilation are paid as a user pays them),
the median per configuration, the in-process/pipelined ratio per worker
count, and the mean per-run split (render, truth, track, control, physics)
that ``summary.json`` records. The load average before and after says
whether the machine was idle; the figures mean little when it was not.

With one tracker, consecutive runs of a worker differ in seed, so the reuse
of static world builds between runs (which helps when several trackers fly
the same scene and seed) does not show here; ``--trackers`` with several
names measures it (``--no-reuse`` turns it off).

``--isolation-cost`` measures instead what a user's tracker pays for its
process of its own (docs/notes/plugins.md): the same sweep with
``--workers-isolated`` workers and ``--tracking inline``, once with each
tracker as a built-in (in the worker's process) and once with the same code
named as a plugin (``module:attr``: :data:`PLUGIN_TWINS`), which runs in a
synchronous tracker process (the worker waits while it tracks). It prints
both runs per minute and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from sim.experiments.machine import speed_context  # noqa: E402
from sim.experiments.pool import usable_cores  # noqa: E402
from sim.experiments.sweep import SPLIT_KEYS, check_trackers, load_sweep  # noqa: E402

CONFIGS = ((1, "inline"), (1, "process"), (2, "inline"), (2, "process"))
# a built-in and the same tracker named as a user's plugin would name it (module:attr), so it is isolated
PLUGIN_TWINS = {"cpcf": "tracker.cpcf:CPCFTracker"}


def _sweep_rpm(spec: Path, out: Path, workers: int, tracking: str, reuse: bool, env: dict) -> tuple[float, dict]:
    """Run one sweep as a fresh ``uavtrack sweep`` process; its runs per minute and summary."""
    cmd = [sys.executable, "-m", "sim.cli", "sweep", str(spec), "--out", str(out), "--workers", str(workers),
           "--tracking", tracking, "--quiet"] + ([] if reuse else ["--no-reuse-builds"])
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({res.returncode}): {res.stderr[-2000:]}")
    summary = json.loads((out / "summary.json").read_text())
    return 60.0 * summary["runs_ok"] / wall, summary


def isolation_cost(args, trackers: list[str], env: dict) -> int:
    """Runs per minute of the built-ins in-process against their plugin twins in tracker processes."""
    unknown = [t for t in trackers if t not in PLUGIN_TWINS]
    if unknown:
        raise SystemExit(f"--isolation-cost: no plugin twin for {', '.join(unknown)} (known: {', '.join(PLUGIN_TWINS)})")
    rpm: dict[str, list[float]] = {"built-in": [], "plugin": []}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for kind in (("built-in", "plugin") if rep % 2 == 0 else ("plugin", "built-in")):
                names = trackers if kind == "built-in" else [PLUGIN_TWINS[t] for t in trackers]
                spec = Path(tmp) / f"{kind}.toml"
                spec.write_text(f'name = "isolation"\nbase_scene = "{args.scene}"\ntrackers = {json.dumps(names)}\n'
                                f"seeds = {list(range(1, args.runs + 1))}\nduration_s = {args.duration}\n")
                value, summary = _sweep_rpm(spec, Path(tmp) / f"{kind}-{rep}", args.workers_isolated, "inline",
                                            not args.no_reuse, env)
                assert summary["runs_ok"] == len(load_sweep(spec).runs()), summary
                rpm[kind].append(value)
                print(f"{args.workers_isolated} worker(s), inline, {kind:8s}: {value:5.2f} runs/min", flush=True)
    med = {k: statistics.median(v) for k, v in rpm.items()}
    load1 = os.getloadavg()
    print(f"\nload average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    print(f"built-in in-process {med['built-in']:.2f} runs/min, plugin isolated {med['plugin']:.2f} runs/min: "
          f"isolation costs {100 * (1 - med['plugin'] / med['built-in']):.0f} % of the throughput")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="vibration", help="base scene (default vibration, the study's)")
    parser.add_argument("--trackers", default="cpcf", help="comma-separated trackers (default cpcf)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument("--runs", type=int, default=6, help="seeds, i.e. runs per tracker per measurement")
    parser.add_argument("--repeats", type=int, default=1, help="measurements per configuration")
    parser.add_argument("--no-reuse", action="store_true", help="build every world from scratch")
    parser.add_argument("--isolation-cost", action="store_true",
                        help="compare each built-in in-process with the same tracker as an isolated plugin")
    parser.add_argument("--workers-isolated", type=int, default=2, help="workers of --isolation-cost (default 2)")
    args = parser.parse_args()
    print(speed_context(), flush=True)  # before the work: the idle load and the FFT reference
    trackers = [t.strip() for t in args.trackers.split(",") if t.strip()]
    load0 = os.getloadavg()
    print(f"{usable_cores()} usable cores; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; "
          f"{args.scene}, {', '.join(trackers)}, {args.runs} seeds of {args.duration:g} s, "
          f"world reuse {'off' if args.no_reuse else 'on'}")
    rpm: dict[tuple, list[float]] = {c: [] for c in CONFIGS}
    splits: dict[tuple, list[dict]] = {c: [] for c in CONFIGS}
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO)] + [p for p in [os.environ.get("PYTHONPATH")] if p])}
    if args.isolation_cost:
        return isolation_cost(args, trackers, env)
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "scaling.toml"
        spec.write_text(f'name = "scaling"\nbase_scene = "{args.scene}"\ntrackers = {json.dumps(trackers)}\n'
                        f"seeds = {list(range(1, args.runs + 1))}\nduration_s = {args.duration}\n")
        sweep = load_sweep(spec)
        check_trackers(sweep.trackers)
        for rep in range(args.repeats):
            for workers, tracking in (CONFIGS if rep % 2 == 0 else CONFIGS[::-1]):
                out = Path(tmp) / f"w{workers}-{tracking}-{rep}"
                runs_per_min, summary = _sweep_rpm(spec, out, workers, tracking, not args.no_reuse, env)
                session = summary["sessions"][-1]
                assert session["tracking"] == tracking and summary["runs_ok"] == len(sweep.runs()), summary
                assert session["reuse_builds"] is (not args.no_reuse)
                n = summary["runs_ok"]
                wall = 60.0 * n / runs_per_min
                rpm[(workers, tracking)].append(runs_per_min)
                splits[(workers, tracking)].append(summary["per_run"])
                print(f"{workers} worker(s), {tracking:7s}: {n} runs in {wall:6.1f} s wall = "
                      f"{rpm[(workers, tracking)][-1]:5.2f} runs/min", flush=True)
    load1 = os.getloadavg()
    med = {c: statistics.median(v) for c, v in rpm.items()}
    print(f"\nload average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    print("| workers | tracking | runs/min (median) | per run: wall s | render | truth | track | control | physics |")
    print("|---|---|---|---|---|---|---|---|---|")
    for c in CONFIGS:
        per = {k: statistics.mean(s[f"{k}_s"] for s in splits[c]) for k in SPLIT_KEYS}
        wall = statistics.mean(s["wall_s"] for s in splits[c])
        print(f"| {c[0]} | {c[1]} | {med[c]:.2f} | {wall:.1f} | " + " | ".join(f"{per[k]:.1f}" for k in SPLIT_KEYS)
              + " |")
    for workers in (1, 2):
        ratio = med[(workers, "inline")] / med[(workers, "process")]
        print(f"{workers} worker(s): in-process / pipelined = {ratio:.2f}x")
    print(f"2 workers in-process / 1 worker pipelined = {med[(2, 'inline')] / med[(1, 'process')]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
