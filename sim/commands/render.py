"""``uavtrack render SCENE``: a scene's frames (with the ground-truth box unless --clean), or one contact sheet."""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.cli import CLIError
from sim.commands.arguments import add_set_option, check_frames, frame_count
from sim.run_folder import writable_folder

NAME = "render"
LOADS_SCENES = True
MAX_SHEET_TILES = 64  # --contact-sheet: 16 rows of 4 tiles


def register(subparsers) -> None:
    render = subparsers.add_parser(NAME, help="render a scene's frames (with the ground-truth box unless --clean)")
    render.add_argument("scene", help="scene name or path to a .toml file")
    render.add_argument("--frames", type=frame_count, default=None,
                        help="number of frames (default 30; 8 on a contact sheet); at most the scene's")
    render.add_argument("--out", default="render_out", help="output folder")
    render.add_argument("--clean", action="store_true", help="frames without the truth overlay")
    render.add_argument("--contact-sheet", metavar="PNG",
                        help="instead of frames, one PNG of --frames clean, time-stamped frames spread across the run")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    add_set_option(render)


def run(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from scenes.loader import load_scene
    from scenes.overrides import parse_assignments
    from sim.experiments.render import contact_sheet, render_sequence

    if args.contact_sheet and Path(args.contact_sheet).suffix.lower() != ".png":
        raise CLIError(f"--contact-sheet {args.contact_sheet}: the sheet is written as a .png file")
    if args.contact_sheet and args.frames is not None and args.frames > MAX_SHEET_TILES:
        raise CLIError(f"--frames {args.frames}: a contact sheet holds at most {MAX_SHEET_TILES} frames")
    cfg = load_scene(args.scene, parse_assignments(args.set))
    check_frames(args.frames, cfg)
    total = int(round(cfg.duration_s * cfg.rates.camera_hz))
    frames = args.frames if args.frames is not None else min(8 if args.contact_sheet else 30, total)
    if args.contact_sheet:
        writable_folder(Path(args.contact_sheet).resolve().parent, "--contact-sheet folder")
    else:
        out = Path(args.out)
        writable_folder(out, "--out folder")
    with tqdm(total=frames, desc=f"render {cfg.name}", unit="fr", disable=args.quiet) as bar:
        if args.contact_sheet:
            contact_sheet(cfg, frames, Path(args.contact_sheet), progress=bar.update)
            print(f"wrote a contact sheet of {frames} frames across {cfg.duration_s:g} s to {args.contact_sheet}")
            return 0
        rows = render_sequence(cfg, frames, out, progress=bar.update, clean=args.clean)
    (out / "truth.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {len(rows)} frames{'' if args.clean else ' with the ground-truth box'} to {out}")
    return 0
