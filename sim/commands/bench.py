"""``uavtrack bench``: evaluate trackers on a UAV123-layout folder (OTB one-pass) and write their metrics."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from sim.cli import EXIT_BAD_INPUT, CLIError
from sim.commands.arguments import (CN_TABLE_HELP, add_image_codec_option, add_tracker_timeout_options, csv_list,
                                    tracker_config_of)
from sim.run_folder import writable_folder

NAME = "bench"
UAV123_ENV = "UAVTRACK_UAV123"


def register(subparsers) -> None:
    bench = subparsers.add_parser(NAME, help="evaluate trackers on a UAV123-layout folder (OTB one-pass)")
    bench.add_argument("--data", help=f"UAV123-layout folder (default ${UAV123_ENV})")
    bench.add_argument("--sequences", type=csv_list, default=None, help="comma-separated sequence names (default all)")
    bench.add_argument("--trackers", type=csv_list, default=["cpcf", "srdcf"],
                       help="comma-separated tracker specs: built-in names, plugin names or package.module:attr")
    bench.add_argument("--out", default="bench_out", help="output folder (default ./bench_out)")
    bench.add_argument("--cn-table", help=CN_TABLE_HELP)
    bench.add_argument("--quiet", action="store_true", help="no progress bars")
    add_tracker_timeout_options(bench)
    bench.add_argument("--rrd", help="also log frames, boxes, response maps and PSRM to this rerun file")
    add_image_codec_option(bench)


def open_tracker(source, cn_table, config=None):
    """A tracker for the benchmark: a built-in in this process, a user's in a process of its own.

    The annotations are in this process's memory; a user's tracker
    (:func:`tracker.specs.is_isolated`) sees only the frames and the first box
    (:class:`sim.loop.tracker_process.ProcessTracker`).
    """
    from sim.loop.tracker_process import ProcessTracker
    from tracker.specs import build, is_isolated

    if is_isolated(source):
        tracker = ProcessTracker(source.spec, config, cn_table=cn_table) if config else \
            ProcessTracker(source.spec, cn_table=cn_table)
        tracker.handshake  # noqa: B018 - builds it now: a tracker that cannot be built fails before any frame
        return tracker
    return build(source, cn_table=cn_table)


def run(args: argparse.Namespace) -> int:
    from sim.loop.tracker_process import check_spec
    from tracker.benchmark.dataset import load_dataset
    from tracker.benchmark.runner import run_benchmark

    data = args.data or os.environ.get(UAV123_ENV)
    if not data:
        raise CLIError(f"no data folder: pass --data DIR or set {UAV123_ENV}")
    for spec in args.trackers:
        check_spec(spec)  # an unknown name or a plugin that fails to import: one line, before any data is read
    sequences = load_dataset(data, args.sequences)
    out = Path(args.out)
    writable_folder(out, "--out folder")
    if args.rrd:
        writable_folder(Path(args.rrd).parent, "folder of --rrd")
    cn = args.cn_table if args.cn_table else "auto"
    observer = None
    if args.rrd:
        import sim  # noqa: F401
        from sim.rerun.bench_logger import BenchLogger
        from sim.rerun.sinks import RerunSinks
        from sim.rerun.video import VideoOptions

        observer = BenchLogger(RerunSinks(rrd_path=Path(args.rrd)), args.trackers, VideoOptions(codec=args.image_codec))
    metrics = run_benchmark(sequences, args.trackers, out, cn_table=cn, show_progress=not args.quiet,
                            title=Path(data).resolve().name, observer=observer,
                            open_tracker=lambda source, cn_table: open_tracker(source, cn_table, tracker_config_of(args)))
    print(f"\nmean over {len(sequences)} sequences (written to {out}):")
    for name, m in metrics.items():
        mean = m["mean"]
        print(f"  {name:>14s}  precision {mean['precision']:.3f}  auc {mean['auc']:.3f}  fps {mean['fps']:.1f}  "
              f"features {'+'.join(m['features'])}")
    failures = [f for m in metrics.values() for f in m.get("failures", [])]
    for f in failures:  # one line each; its sequence counts the frames from the failure on as failed
        print(f"uavtrack bench: error: {f['where']} failed: {f['reason']} (scored as failed frames from there; "
              f"metrics in {out / 'metrics.json'})", file=sys.stderr)
    return EXIT_BAD_INPUT if failures else 0
