"""``uavtrack view RUN_DIR``: open a finished run's rerun log in the native viewer, or serve it to a browser."""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path

from sim.cli import CLIError

NAME = "view"


def register(subparsers) -> None:
    view = subparsers.add_parser(NAME, help="open a finished run's rerun log in the viewer")
    view.add_argument("run_dir", help="run folder (or a .rrd file)")
    view.add_argument("--web", action="store_true", help="serve the web viewer instead of the native one (headless machines)")
    view.add_argument("--bind", metavar="ADDRESS", default=None,
                      help="with --web: the address to listen on (default 127.0.0.1; 0.0.0.0 for every interface)")


def _has_display() -> bool:
    """Whether a native window can open here (always assumed off Linux)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def run(args: argparse.Namespace) -> int:
    import subprocess

    from sim.web_viewer import DEFAULT_BIND, WebViewerError, view_command, viewer_url

    target = Path(args.run_dir)
    rrd = target if target.suffix == ".rrd" else target / "run.rrd"
    if not rrd.is_file():
        raise CLIError(f"{rrd}: no rerun log (runs write run.rrd unless --no-rrd was given)")
    if args.bind is not None and not args.web:
        raise CLIError("--bind only applies with --web")
    web_hint = f"serve it to a browser instead: uavtrack view {args.run_dir} --web"
    if not args.web and not _has_display():
        raise CLIError(f"no display for the native viewer ($DISPLAY and $WAYLAND_DISPLAY are unset); {web_hint}")
    try:
        cmd = view_command(rrd, args.bind or DEFAULT_BIND, args.web)
    except WebViewerError as exc:
        raise CLIError(str(exc)) from None
    if args.web:
        print(f"serving {rrd} at {viewer_url(args.bind or DEFAULT_BIND)} (Ctrl-C to stop)", flush=True)
        return subprocess.call(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    print(f"opening {rrd}", flush=True)
    with tempfile.TemporaryFile() as log:  # the viewer's own log stays out of the terminal unless it fails
        code = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
        if code != 0:
            log.seek(0)
            text = re.sub(r"\x1b\[[0-9;]*m", "", log.read().decode(errors="replace"))
            lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
            last = f": {lines[-1][-200:]}" if lines else ""
            raise CLIError(f"the native viewer exited with code {code}{last}; {web_hint}")
    return 0
