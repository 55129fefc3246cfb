"""Argument types and options that several ``uavtrack`` subcommands share."""

from __future__ import annotations

import argparse
import math

from sim.cli import CLIError

# --frames: an hour at the fastest camera rate a scene may have (scenes.loader: duration_s and camera_hz);
# each command then checks it against the scene's own frame count
MAX_FRAMES = 3600 * 1000
CN_TABLE_HELP = "Color Names .npy (default $UAVTRACK_CN_TABLE or the user cache)"
CODEC_HELP = ("how the rerun log stores the camera frames: av1 (default; small, opens in both rerun viewers), "
              "h264 (as small; the native viewer needs ffmpeg) or jpeg (5x larger; no decoder needed)")


def frame_count(value: str) -> int:
    """A frame count for ``--frames``: a whole number in [1, MAX_FRAMES] (``1e3`` is read as 1000)."""
    try:
        number = int(value)
    except ValueError:
        try:
            as_float = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number of frames, got {value!r}") from None
        if not (math.isfinite(as_float) and as_float.is_integer()):
            raise argparse.ArgumentTypeError(f"expected a whole number of frames, got {value!r}") from None
        number = int(as_float)
    if not 1 <= number <= MAX_FRAMES:
        raise argparse.ArgumentTypeError(f"must be in [1, {MAX_FRAMES}] frames, got {value}")
    return number


def check_frames(frames: int | None, cfg, what: str = "--frames") -> None:
    """Refuse more frames than the scene has (its duration times its camera rate)."""
    total = int(round(cfg.duration_s * cfg.rates.camera_hz))
    if frames is not None and frames > total:
        raise CLIError(f"{what} {frames} is more than the scene's {total} frames ({cfg.duration_s:g} s at "
                       f"{cfg.rates.camera_hz} Hz)")


def csv_list(value: str) -> list[str]:
    """A comma-separated list of names, blanks dropped; at least one."""
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """``--set KEY.PATH=VALUE`` (repeatable): scene overrides, read by :func:`scenes.overrides.parse_assignments`."""
    parser.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                        help="override a scene value, as a TOML literal (repeatable): camera.width=320, "
                             "'flight.chase.mode=\"orbit\"'")


def add_image_codec_option(parser: argparse.ArgumentParser) -> None:
    """``--image-codec``: how a rerun log stores the camera frames."""
    from sim.rerun.video import IMAGE_CODECS

    parser.add_argument("--image-codec", choices=IMAGE_CODECS, default="av1", help=CODEC_HELP)


def _seconds(value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {value}")
    return number


def add_tracker_timeout_options(parser: argparse.ArgumentParser) -> None:
    """``--init-timeout`` and ``--update-timeout``: how long a tracker process may take per call."""
    from sim.loop.tracker_process import TrackerProcessConfig

    default = TrackerProcessConfig()
    parser.add_argument("--init-timeout", type=_seconds, default=default.init_timeout_s, metavar="S",
                        help=f"seconds a tracker process may take to initialize (default {default.init_timeout_s:g}); "
                             "longer ends the run as tracker_failed")
    parser.add_argument("--update-timeout", type=_seconds, default=default.update_timeout_s, metavar="S",
                        help=f"seconds a tracker process may take per update (default {default.update_timeout_s:g})")


def tracker_config_of(args: argparse.Namespace):
    """The :class:`sim.loop.tracker_process.TrackerProcessConfig` that ``--init-timeout``/``--update-timeout`` ask for."""
    from sim.loop.tracker_process import TrackerProcessConfig

    return TrackerProcessConfig(init_timeout_s=args.init_timeout, update_timeout_s=args.update_timeout)
