"""``uavtrack run [SCENE]``: fly a scene in closed loop with a tracker, into a run folder of its own."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from pathlib import Path

from sim.cli import EXIT_BAD_INPUT, CLIError
from sim.commands.arguments import (CN_TABLE_HELP, add_image_codec_option, add_set_option,
                                    add_tracker_timeout_options, tracker_config_of)
from sim.run_folder import claim_default_run_dir, prepare_run_folder
from sim.signals import StopSignals

NAME = "run"
LOADS_SCENES = True
MAX_ONBOARD_SPEED = 100.0  # --onboard-speed (onboard.speed_factor's range): slower, the tracker hardly ever updates


def register(subparsers) -> None:
    run = subparsers.add_parser(NAME, help="fly a scene in closed loop with a tracker")
    run.add_argument("scene", nargs="?", default="chase_car", help="scene name or .toml path (default chase_car)")
    run.add_argument("--tracker", default="cpcf",
                     help="tracker: built-in name, installed plugin name or package.module:attr "
                          "(uavtrack trackers lists them), or 'oracle' for ground-truth boxes")
    run.add_argument("--seed", type=int, default=None, help="override the scene seed")
    add_set_option(run)
    run.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scene's)")
    run.add_argument("--out", default=None, help="run folder (default runs/<scene>-<tracker>-<seed>-<time>/)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace a previous run in --out (its summary, frames and log are removed first)")
    run.add_argument("--realtime", action="store_true",
                     help="short for --set onboard.timing=measured: delay results by the measured compute time and "
                          "skip frames while busy (not reproducible; onboard.timing=compute is, from a cost)")
    run.add_argument("--onboard-speed", type=float, default=None,
                     help="with --realtime: short for --set onboard.speed_factor=F, how many times slower the onboard "
                          "computer is than this one (default 1)")
    run.add_argument("--no-rrd", action="store_true", help="do not write a rerun log")
    run.add_argument("--rrd", help="rerun log path (default RUN_DIR/run.rrd)")
    run.add_argument("--spawn", action="store_true", help="open a rerun viewer and stream to it")
    run.add_argument("--connect", metavar="URL", help="stream to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    run.add_argument("--serve-web", action="store_true",
                     help="serve the rerun web viewer (on 127.0.0.1 unless --bind) and print its URL")
    run.add_argument("--bind", metavar="ADDRESS", default=None,
                     help="with --serve-web: the address to listen on (default 127.0.0.1; 0.0.0.0 for every interface)")
    add_image_codec_option(run)
    run.add_argument("--log-every-frame", action="store_true",
                     help="the rerun log waits for its encoder instead of leaving out (and counting) the frames it "
                          "is behind on; the run may then slow down")
    run.add_argument("--log-scale", type=float, default=None, metavar="S",
                     help="the rerun log's camera frames at S times the camera's size, in (0, 1] (default 0.5: "
                          "320x240 for a 640x480 camera, at the camera's rate); 1 logs the full size")
    run.add_argument("--cn-table", help=CN_TABLE_HELP)
    add_tracker_timeout_options(run)
    run.add_argument("--quiet", action="store_true", help="no progress bar")


def _check_run_arguments(args: argparse.Namespace) -> None:
    from scenes.loader import MAX_DURATION_S
    from sim.seeds import MAX_SEED
    from sim.loop.tracker_process import check_spec

    check_spec(args.tracker, allow_oracle=True)  # one line naming the spec and the reason, before anything is built
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise CLIError(f"--seed must be an integer in [0, 2**63-1], got {args.seed}")
    if args.duration is not None and not (math.isfinite(args.duration) and 0 < args.duration <= MAX_DURATION_S):
        raise CLIError(f"--duration must be positive, at most {MAX_DURATION_S:g} s, got {args.duration}")
    if args.onboard_speed is not None:
        if not args.realtime:
            raise CLIError("--onboard-speed only applies with --realtime (otherwise: --set onboard.speed_factor=F)")
        if not (math.isfinite(args.onboard_speed) and 0 < args.onboard_speed <= MAX_ONBOARD_SPEED):
            raise CLIError(f"--onboard-speed must be in (0, {MAX_ONBOARD_SPEED:g}] (times slower than this machine), "
                           f"got {args.onboard_speed}")
    if args.rrd and args.no_rrd:
        raise CLIError("--rrd and --no-rrd contradict each other")
    if args.log_every_frame and args.no_rrd and not (args.spawn or args.connect or args.serve_web):
        raise CLIError("--log-every-frame only applies with a rerun log (--no-rrd writes none)")
    if args.log_scale is not None:
        if not (math.isfinite(args.log_scale) and 0 < args.log_scale <= 1):
            raise CLIError(f"--log-scale must be in (0, 1] (1: the camera's full size), got {args.log_scale}")
        if args.no_rrd and not (args.spawn or args.connect or args.serve_web):
            raise CLIError("--log-scale only applies with a rerun log (--no-rrd writes none)")
    if args.bind is not None:
        from sim.web_viewer import WebViewerError, check_bind

        if not args.serve_web:
            raise CLIError("--bind only applies with --serve-web")
        try:
            check_bind(args.bind)
        except WebViewerError as exc:
            raise CLIError(str(exc)) from None
    if args.serve_web and args.connect:
        raise CLIError("--serve-web and --connect contradict each other (--serve-web streams to its own server)")


def run(args: argparse.Namespace) -> int:
    from scenes.loader import load_scene, resolve_scene_path
    from scenes.overrides import parse_assignments

    _check_run_arguments(args)
    with StopSignals(second_interrupts=True) as stop:  # a second signal interrupts at once
        overrides = parse_assignments(args.set)
        if args.seed is not None:
            overrides["seed"] = args.seed
        if args.realtime:  # the older flags name the measured onboard timing
            overrides["onboard.timing"] = "measured"
            if args.onboard_speed is not None:
                overrides["onboard.speed_factor"] = args.onboard_speed
        cfg = load_scene(args.scene, overrides)
        _check_run_length(args, cfg)
        claimed = args.out is None
        out = Path(args.out) if args.out else claim_default_run_dir(Path("runs"), cfg.name, args.tracker, cfg.seed)
        rrd = None if args.no_rrd else Path(args.rrd) if args.rrd else out / "run.rrd"
        try:
            created, lock = prepare_run_folder(out, rrd, args.overwrite)
        except BaseException:
            if claimed and not any(out.iterdir()):
                out.rmdir()
            raise
        with lock:
            try:
                return _fly(args, cfg, out, rrd, stop, resolve_scene_path(args.scene))
            except BaseException:
                if (created or claimed) and out.is_dir() and not any(out.iterdir()):
                    out.rmdir()  # nothing was written: leave no empty run folder behind
                raise


def _check_run_length(args: argparse.Namespace, cfg) -> None:
    """Refuse a ``--duration`` (or a scene) shorter than one camera frame: it would simulate nothing."""
    duration = args.duration if args.duration is not None else cfg.duration_s
    hz = cfg.rates.camera_hz
    if int(round(duration * hz)) < 1:
        raise CLIError(f"--duration {duration:g} s is shorter than one frame ({1 / hz:.4g} s at camera_hz {hz}); "
                       "nothing would be simulated")


def _fly(args: argparse.Namespace, cfg, out: Path, rrd: Path | None, stop: StopSignals, scene_path: Path) -> int:
    """Build the loop, run it and write the summary into the prepared folder ``out``; returns the exit code."""
    from sim.loop.runner import ClosedLoop, RunOptions

    options = RunOptions(tracker=args.tracker, duration_s=args.duration, cn_table=args.cn_table or "auto",
                         tracker_config=tracker_config_of(args))
    with contextlib.ExitStack() as serving:
        connect = args.connect
        if args.serve_web:  # the rerun executable serves it, bound to --bind (the SDK's server takes no address)
            from sim.web_viewer import DEFAULT_BIND, WebViewerError, WebViewerServer

            try:
                server = serving.enter_context(WebViewerServer(args.bind or DEFAULT_BIND))
            except WebViewerError as exc:
                raise CLIError(str(exc)) from None
            connect = server.grpc_url
            print(f"web viewer: {server.url}", flush=True)
        try:
            # the loop appends each finished frame to frames.csv: a killed run keeps them
            loop = ClosedLoop(cfg, options, frames_csv=out / "frames.csv")
            loop.scene_source = str(scene_path)  # a scene that starts with no target in view names its file
        except KeyboardInterrupt:
            print("uavtrack run: interrupted while building the scene; nothing was simulated", file=sys.stderr)
            return stop.exit_code
        stop.attach(loop)  # a signal that came during construction stops the run before its first frame
        return _fly_observed(args, cfg, out, loop, rrd, connect, stop, scene_path)


def _fly_observed(args, cfg, out: Path, loop, rrd: Path | None, connect: str | None, stop: StopSignals,
                  scene_path: Path) -> int:
    """Attach the rerun log (if any), run the loop and report; returns the exit code."""
    from tqdm import tqdm

    from scenes.loader import scene_file
    from sim.loop.runner import write_summary
    from sim.rerun.rrd_file import LogWriteError

    source = scene_file(scene_path)  # the file's path and digest, read before the flight (summary.json's scene_file)
    logger = None
    if rrd is not None or args.spawn or connect:
        from sim.rerun.loop_logger import RerunLogger, RerunLogOptions, RerunSinks, VideoOptions

        never_drop = {"max_wait_frames": math.inf} if args.log_every_frame else {}  # else the default drop policy
        scale = {"image_scale": args.log_scale} if args.log_scale is not None else {}  # else the default size
        logger = loop.observer = RerunLogger(loop, RerunSinks(rrd_path=rrd, spawn=args.spawn, connect_url=connect),
                                             RerunLogOptions(video=VideoOptions(codec=args.image_codec, **never_drop),
                                                             **scale))
    duration = args.duration if args.duration is not None else cfg.duration_s
    n_frames = int(round(duration * cfg.rates.camera_hz))
    with tqdm(total=n_frames, desc=f"{cfg.name} {args.tracker}", unit="fr", disable=args.quiet) as bar:
        def progress(rec, wall):
            bar.update(1)
            if len(rec) % 15 == 0:
                bar.set_postfix(rtf=f"{len(rec) / cfg.rates.camera_hz / max(wall, 1e-9):.2f}",
                                in_frame=f"{rec.in_frame_ratio:.3f}")
        try:  # a tracker's failure ends the run as record.error (TrackerFailed: ...), with its summary
            record = loop.run(progress=progress)
        except LogWriteError as exc:  # the log's disk is full: the run ends there, with its summary
            record = loop.record
            record.error = f"{exc.filename}: {exc.strerror}"
    from scenes.overrides import parse_assignments

    try:
        summary = write_summary(record, out, overrides=parse_assignments(args.set),
                                extra={"scene_file": source,
                                       **({"rerun_log": logger.report()} if logger is not None else {})})
    except OSError as exc:  # a full disk: say what is kept
        stopped = f"; the run had stopped: {record.error}" if record.error else ""
        raise CLIError(f"{exc.filename}: {exc.strerror or exc}: no summary written; the {len(record)} frames "
                       f"recorded are kept in {out / 'frames.csv'}{stopped}") from None
    tr, cl, rt = summary["tracking"], summary["closed_loop"], summary["runtime"]

    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    print(f"\n{cfg.name} with {args.tracker}, seed {cfg.seed}: {len(record)}/{n_frames} frames -> {out}")
    print(f"  tracking     precision {fmt(tr['precision'], '.3f')}  auc {fmt(tr['auc'], '.3f')}  "
          f"centre error {fmt(tr['mean_center_error_px'], '.1f')} px")
    print(f"  closed loop  in-frame {fmt(cl['in_frame_ratio'], '.3f')}  centre offset rms {fmt(cl['center_offset_rms_px'], '.1f')} px  "
          f"standoff rms {fmt(cl['standoff_error_rms_m'], '.2f')} m  losses {cl['track_losses']} ({cl['lost_seconds']:.1f} s)")
    print(f"  runtime      {rt['sim_seconds']:.1f} s simulated in {rt['wall_seconds']:.1f} s "
          f"(x{fmt(rt['realtime_factor'], '.2f')} real time), tracker {fmt(rt['tracker_fps'], '.0f')} fps, "
          f"render {fmt(rt['render_fps'], '.0f')} fps{'' if summary['deterministic'] else '  [non-deterministic run]'}")
    ob = summary.get("onboard")
    if ob is not None:
        cost = "measured" if ob["cost_ms"] is None else f"{ob['cost_ms']:.3f} ms"
        age = fmt(ob["median_result_age_s"], ".3f")
        replay = f" (calibrated; replay with --set onboard.cost_ms={ob['cost_ms']!r})" if ob["calibrated"] else ""
        print(f"  onboard      {ob['timing']}: cost {cost} x{ob['speed_factor']:g}{replay}"
              f", tracked {ob['frames_tracked']}/{ob['frames_tracked'] + ob['frames_skipped']} frames, "
              f"median result age {age} s")
    if record.error:
        print(f"uavtrack run: error: {record.error} (partial results written to {out})", file=sys.stderr)
        return stop.exit_code if record.error == "interrupted" else EXIT_BAD_INPUT
    if stop.signum is not None:  # it came after the last frame: the run is complete, but say it was stopped
        print(f"uavtrack run: signal {stop.signum} after the last frame; the run is complete", file=sys.stderr)
        return stop.exit_code
    if args.serve_web:
        stop.disarm()
        print("run finished; still serving the web viewer - press Ctrl-C to stop", flush=True)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
    return 0
