"""``uavtrack report OUT``: rebuild a sweep's tables and report from the runs it kept (runs nothing)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "report"
LOADS_SCENES = True


def register(subparsers) -> None:
    report = subparsers.add_parser(NAME, help="rebuild a sweep's results.csv, paired.csv, survival.csv and report.md "
                                              "from OUT/runs/ (runs nothing)")
    report.add_argument("out", metavar="OUT", help="the sweep's output folder")
    report.add_argument("--sweep", help="sweep .toml (default: the definition OUT/summary.json recorded)")


def run(args: argparse.Namespace) -> int:
    from sim.experiments.report import rebuild

    path, found, planned = rebuild(Path(args.out), args.sweep)
    print(f"rebuilt results.csv, paired.csv, survival.csv and {path} from {found} of {planned} runs in "
          f"{Path(args.out) / 'runs'}")
    return 0
