"""``uavtrack sweep``: run a parameter sweep and write results.csv and report.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.cli import CLIError
from sim.commands.arguments import add_tracker_timeout_options, tracker_config_of
from sim.run_folder import safe_path_name, writable_folder

NAME = "sweep"
LOADS_SCENES = True


def register(subparsers) -> None:
    sweep = subparsers.add_parser(NAME, help="run a parameter sweep and write results.csv and report.md")
    sweep.add_argument("sweep", help="sweep .toml (or a name in scenes/sweeps/)")
    sweep.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    sweep.add_argument("--ray", metavar="ADDRESS", help="run as Ray tasks: 'local' starts a cluster here")
    sweep.add_argument("--seeds", type=int, metavar="N", help="use seeds 1..N instead of the file's (runs done are reused)")
    sweep.add_argument("--out", help="output folder (default sweeps/<name>)")
    sweep.add_argument("--retry-failed", action="store_true", help="run again the runs that failed before")
    sweep.add_argument("--tracking", choices=("auto", "inline", "process"), default="auto",
                       help="track in each worker (inline) or in a second process per run (process); auto: a second "
                            "process only while two per worker fit in the cores (results are identical)")
    sweep.add_argument("--no-reuse-builds", action="store_true",
                       help="build every run's world from scratch instead of reusing a worker's last build of the "
                            "same scene and seed (slower; results are identical)")
    add_tracker_timeout_options(sweep)
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sim.experiments.report import write_report
    from sim.experiments.sweep import check_trackers, load_sweep, run_sweep
    from sim.signals import StopSignals

    if args.workers < 1:
        raise CLIError(f"--workers must be >= 1, got {args.workers}")
    sweep = load_sweep(args.sweep)
    if args.seeds is not None:
        if args.seeds < 1:
            raise CLIError(f"--seeds must be >= 1, got {args.seeds}")
        sweep = sweep.with_seeds(args.seeds)
    out = Path(args.out) if args.out else Path("sweeps") / safe_path_name(sweep.name)
    check_trackers(sweep.trackers)  # before anything is written: a tracker that cannot be built refuses the sweep
    writable_folder(out, "sweep folder")
    total = len(sweep.runs())
    with StopSignals(second_interrupts=False) as stop:  # a second signal must not cut the final writes short
        with tqdm(total=total, desc=f"sweep {sweep.name}", unit="run", disable=args.quiet) as bar:
            def progress(done, failed, remaining):
                bar.n = done + failed
                bar.set_postfix(done=done, failed=failed, remaining=remaining)
                bar.refresh()
            records = run_sweep(sweep, out, workers=args.workers, ray_address=args.ray, progress=progress,
                                retry_failed=args.retry_failed, tracking=args.tracking, stop=stop, check=False,
                                reuse_builds=not args.no_reuse_builds, tracker_config=tracker_config_of(args))
        report = write_report(sweep, records, out) if records else None
    failed = sum(1 for r in records if r.get("outcome") == "error")
    crashed = sum(1 for r in records if r.get("outcome") == "crashed")
    tracker_failed = sum(1 for r in records if r.get("outcome") == "tracker_failed")
    if stop.requested:
        print(f"uavtrack sweep: stopped by {stop.name}: {len(records)} of {total} runs done are kept in "
              f"{out / 'runs'}; results.csv, summary.json" + (" and report.md" if report else "")
              + " are written for them (run the same command again to go on)", file=sys.stderr)
        return stop.exit_code
    print(f"{len(records)} runs ({crashed} crashed, {tracker_failed} ended by their tracker's failure, {failed} "
          f"failed) -> {out / 'results.csv'}; report: {report}")
    return 0
