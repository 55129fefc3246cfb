"""``uavtrack export SCENE --out DIR``: write a scene's run as a UAV123-layout sequence."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.cli import EXIT_BAD_INPUT, CLIError
from sim.commands.arguments import add_set_option, check_frames, frame_count
from sim.run_folder import writable_folder

NAME = "export"
LOADS_SCENES = True


def register(subparsers) -> None:
    export = subparsers.add_parser(NAME, help="write a scene's run as a UAV123-layout sequence")
    export.add_argument("scene")
    export.add_argument("--out", required=True, help="dataset folder (data_seq/, anno/, sequences.json)")
    export.add_argument("--frames", type=frame_count, default=None,
                        help="number of frames (default: the whole scene); at most the scene's")
    export.add_argument("--tracker", default="oracle",
                        help="what steers the camera while recording: oracle (default) or any tracker spec")
    add_set_option(export)


def run(args: argparse.Namespace) -> int:
    from scenes.loader import load_scene
    from scenes.overrides import parse_assignments
    from sim.experiments.export import ExportError, export_sequence
    from sim.loop.record import VISIBLE_MIN
    from sim.signals import StopSignals
    from sim.loop.tracker_process import check_spec

    check_spec(args.tracker, allow_oracle=True)  # a user's module is imported in a process of its own only
    cfg = load_scene(args.scene, parse_assignments(args.set))
    check_frames(args.frames, cfg)
    writable_folder(Path(args.out), "--out folder")
    # a signal ends the run at a frame boundary; the frames so far are annotated
    with StopSignals(second_interrupts=True) as stop:
        try:
            res = export_sequence(cfg, Path(args.out), frames=args.frames, tracker=args.tracker, stop=stop)
        except ExportError as exc:
            raise CLIError(str(exc)) from None
    if not res.complete:
        why = "interrupted" if res.error == "interrupted" else f"stopped: {res.error}"
        print(f"uavtrack export: error: {why}; partial sequence {res.name!r}: {res.frames} of {res.planned} frames "
              f"(frames and annotations agree) in {res.root}", file=sys.stderr)
        return stop.exit_code if res.error == "interrupted" else EXIT_BAD_INPUT
    print(f"wrote a UAV123-layout sequence to {res.root} ({res.frames} frames, {res.hidden} hidden under "
          f"{VISIBLE_MIN:.0%} visible annotated NaN)")
    if stop.signum is not None:
        print(f"uavtrack export: signal {stop.signum} after the last frame; the sequence is complete", file=sys.stderr)
        return stop.exit_code
    return 0
