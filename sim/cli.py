"""The ``uavtrack`` command line."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import signal
import sys
import tempfile
import time
import warnings
from pathlib import Path

EXIT_BAD_INPUT = 2
UAV123_ENV = "UAVTRACK_UAV123"


class CLIError(Exception):
    """A user error the CLI reports in one line."""


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line, ``uavtrack <command>: error: ...``, exit 2 (subcommands inherit the class)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


MAX_SHEET_TILES = 64  # render --contact-sheet: 16 rows of 4 tiles
# --frames: an hour at the fastest camera rate a scene may have (scenes.loader: duration_s and camera_hz);
# each command then checks it against the scene's own frame count
MAX_FRAMES = 3600 * 1000


def _frame_count(value: str) -> int:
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


def _check_frames(frames: int | None, cfg, what: str = "--frames") -> None:
    """Refuse more frames than the scene has (its duration times its camera rate)."""
    total = int(round(cfg.duration_s * cfg.rates.camera_hz))
    if frames is not None and frames > total:
        raise CLIError(f"{what} {frames} is more than the scene's {total} frames ({cfg.duration_s:g} s at "
                       f"{cfg.rates.camera_hz} Hz)")


def _csv(value: str) -> list[str]:
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


def _cmd_bench(args: argparse.Namespace) -> int:
    from tracker.benchmark.dataset import load_dataset
    from tracker.benchmark.runner import run_benchmark
    from tracker.specs import resolve

    data = args.data or os.environ.get(UAV123_ENV)
    if not data:
        raise CLIError(f"no data folder: pass --data DIR or set {UAV123_ENV}")
    for spec in args.trackers:
        resolve(spec)  # an unknown name or a plugin that fails to import: one line, before any data is read
    sequences = load_dataset(data, args.sequences)
    out = Path(args.out)
    _writable_folder(out, "--out folder")
    if args.rrd:
        _writable_folder(Path(args.rrd).parent, "folder of --rrd")
    cn = args.cn_table if args.cn_table else "auto"
    observer = None
    if args.rrd:
        import sim  # noqa: F401
        from sim.rerun.bench_logger import BenchLogger
        from sim.rerun.sinks import RerunSinks
        from sim.rerun.video import VideoOptions

        observer = BenchLogger(RerunSinks(rrd_path=Path(args.rrd)), args.trackers, VideoOptions(codec=args.image_codec))
    metrics = run_benchmark(sequences, args.trackers, out, cn_table=cn, show_progress=not args.quiet,
                            title=Path(data).resolve().name, observer=observer)
    print(f"\nmean over {len(sequences)} sequences (written to {out}):")
    for name, m in metrics.items():
        mean = m["mean"]
        print(f"  {name:>14s}  precision {mean['precision']:.3f}  auc {mean['auc']:.3f}  fps {mean['fps']:.1f}  "
              f"features {'+'.join(m['features'])}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sim.experiments.pool import StopSignals
    from sim.experiments.report import write_report
    from sim.experiments.sweep import check_trackers, load_sweep, run_sweep

    if args.workers < 1:
        raise CLIError(f"--workers must be >= 1, got {args.workers}")
    sweep = load_sweep(args.sweep)
    if args.seeds is not None:
        if args.seeds < 1:
            raise CLIError(f"--seeds must be >= 1, got {args.seeds}")
        sweep = sweep.with_seeds(args.seeds)
    out = Path(args.out) if args.out else Path("sweeps") / safe_path_name(sweep.name)
    check_trackers(sweep.trackers)  # before anything is written: a tracker that cannot be built refuses the sweep
    _writable_folder(out, "sweep folder")
    total = len(sweep.runs())
    with StopSignals() as stop:
        with tqdm(total=total, desc=f"sweep {sweep.name}", unit="run", disable=args.quiet) as bar:
            def progress(done, failed, remaining):
                bar.n = done + failed
                bar.set_postfix(done=done, failed=failed, remaining=remaining)
                bar.refresh()
            records = run_sweep(sweep, out, workers=args.workers, ray_address=args.ray, progress=progress,
                                retry_failed=args.retry_failed, tracking=args.tracking, stop=stop, check=False,
                                reuse_builds=not args.no_reuse_builds)
        report = write_report(sweep, records, out) if records else None
    failed = sum(1 for r in records if r.get("outcome") == "error")
    crashed = sum(1 for r in records if r.get("outcome") == "crashed")
    if stop.requested:
        print(f"uavtrack sweep: stopped by {stop.name}: {len(records)} of {total} runs done are kept in "
              f"{out / 'runs'}; results.csv, summary.json" + (" and report.md" if report else "")
              + " are written for them (run the same command again to go on)", file=sys.stderr)
        return stop.exit_code
    print(f"{len(records)} runs ({crashed} crashed, {failed} failed) -> {out / 'results.csv'}; report: {report}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from sim.experiments.report import rebuild

    path, found, planned = rebuild(Path(args.out), args.sweep)
    print(f"rebuilt results.csv, paired.csv, survival.csv and {path} from {found} of {planned} runs in "
          f"{Path(args.out) / 'runs'}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from scenes.loader import load_scene
    from scenes.overrides import parse_assignments
    from sim.experiments.export import ExportError, export_sequence
    from sim.loop.record import VISIBLE_MIN
    from tracker.specs import resolve

    resolve(args.tracker, allow_oracle=True)
    cfg = load_scene(args.scene, parse_assignments(args.set))
    _check_frames(args.frames, cfg)
    _writable_folder(Path(args.out), "--out folder")
    with StopSignals() as stop:  # a signal ends the run at a frame boundary; the frames so far are annotated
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


def _has_display() -> bool:
    """Whether a native window can open here (always assumed off Linux)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _cmd_view(args: argparse.Namespace) -> int:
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


def _cmd_assets_fetch(args: argparse.Namespace) -> int:
    if args.asset == "nanotrack":
        from tracker.nanotrack import NANOTRACK_URL, fetch_weights

        path = fetch_weights(args.dest, url=args.url or NANOTRACK_URL)
        print(f"NanoTrack weights verified and stored in {path}")
        return 0
    from tracker.color_names import CN_TABLE_URL, fetch_cn_table

    path = fetch_cn_table(args.dest, url=args.url or CN_TABLE_URL)
    print(f"Color Names table verified and stored at {path}")
    return 0


def _cmd_scenes(args: argparse.Namespace) -> int:
    from scenes.loader import SceneError, list_scene_names, load_scene

    for name in list_scene_names():
        try:
            cfg = load_scene(name)
            print(f"{name:16s} {cfg.target.kind:7s} {cfg.duration_s:5.0f} s  {cfg.description}")
        except SceneError as exc:
            print(f"{name:16s} INVALID: {exc}")
    return 0


def _cmd_scenes_show(args: argparse.Namespace) -> int:
    from scenes.overrides import parse_assignments
    from sim.commands.scenes_show import show_scene

    print(show_scene(args.scene, parse_assignments(args.set)), end="")
    return 0


def _cmd_trackers(args: argparse.Namespace) -> int:
    from sim.commands.trackers import list_trackers, print_trackers

    print_trackers(list_trackers())
    return 0


def _cmd_check_tracker(args: argparse.Namespace) -> int:
    from sim.commands.check_tracker import check_tracker, report

    source, checks = check_tracker(args.spec, spawn=not args.no_spawn, cn_table=args.cn_table or "auto")
    print(report(source, checks))
    return 1 if any(c.status == "FAIL" for c in checks) else 0


def _cmd_render(args: argparse.Namespace) -> int:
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
    _check_frames(args.frames, cfg)
    total = int(round(cfg.duration_s * cfg.rates.camera_hz))
    frames = args.frames if args.frames is not None else min(8 if args.contact_sheet else 30, total)
    if args.contact_sheet:
        _writable_folder(Path(args.contact_sheet).resolve().parent, "--contact-sheet folder")
    else:
        out = Path(args.out)
        _writable_folder(out, "--out folder")
    with tqdm(total=frames, desc=f"render {cfg.name}", unit="fr", disable=args.quiet) as bar:
        if args.contact_sheet:
            contact_sheet(cfg, frames, Path(args.contact_sheet), progress=bar.update)
            print(f"wrote a contact sheet of {frames} frames across {cfg.duration_s:g} s to {args.contact_sheet}")
            return 0
        rows = render_sequence(cfg, frames, out, progress=bar.update, clean=args.clean)
    (out / "truth.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {len(rows)} frames{'' if args.clean else ' with the ground-truth box'} to {out}")
    return 0


# What a run writes into its folder (the default rerun log included); --overwrite removes exactly these.
RUN_FILES = ("summary.json", "frames.csv", "run.rrd", "summary.json.tmp", "frames.csv.tmp")
MAX_ONBOARD_SPEED = 100.0  # --onboard-speed: slower than this, the tracker would hardly ever update


def safe_path_name(name: str) -> str:
    """``name`` reduced to one harmless path component: runs of other than letters, digits, ``_ . -`` become ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._-") or "scene"


def default_run_dir(root: Path, scene_name: str, tracker: str, seed: int) -> Path:
    """``root/<scene>-<tracker>-<seed>-<timestamp>``, from a sanitised scene name; never an existing folder."""
    base = f"{safe_path_name(scene_name)}-{safe_path_name(tracker)}-{seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, n = root / base, 2
    while out.exists():  # two runs started in the same second
        out, n = root / f"{base}-{n}", n + 1
    return out


def _writable_folder(folder: Path, what: str) -> bool:
    """Create ``folder`` if needed and prove it takes files; returns whether it was created here."""
    if folder.exists() and not folder.is_dir():
        raise CLIError(f"{folder}: {what} must be a folder, but a file of that name exists")
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CLIError(f"{folder}: cannot create the {what} ({exc.strerror or exc})") from None
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".uavtrack-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CLIError(f"{folder}: {what} is not writable ({exc.strerror or exc})") from None
    return created


def claim_default_run_dir(root: Path, scene_name: str, tracker: str, seed: int) -> Path:
    """Create :func:`default_run_dir`'s folder exclusively (two runs started in the same second get two)."""
    _writable_folder(root, "runs folder")
    while True:
        out = default_run_dir(root, scene_name, tracker, seed)
        try:
            out.mkdir()
            return out
        except FileExistsError:  # another run took that name between the check and the mkdir
            continue
        except OSError as exc:
            raise CLIError(f"{out}: cannot create the run folder ({exc.strerror or exc})") from None


def prepare_run_folder(out: Path, rrd: Path | None, overwrite: bool):
    """Check the output location before anything is simulated and take the folder for this run.

    Refuses a path that is a file, cannot be created or written, that
    another run is writing into, or that holds a previous run (unless
    ``overwrite``, which then removes the previous run's files and nothing
    else).

    Returns
    -------
    created : bool
        Whether ``out`` was created here.
    lock : sim.run_folder.RunFolderLock
        Held until released: a second run into ``out`` is refused meanwhile.
    """
    from sim.run_folder import RunFolderBusy, RunFolderLock

    if rrd is not None and rrd.exists() and not rrd.is_file():
        raise CLIError(f"{rrd}: --rrd exists and is not a file")
    if out.exists() and not out.is_dir():
        raise CLIError(f"{out}: run folder must be a folder, but a file of that name exists")
    if rrd is not None and rrd.parent != out:
        _writable_folder(rrd.parent, "folder of --rrd")
    created = _writable_folder(out, "run folder")
    try:
        lock = RunFolderLock(out)
    except RunFolderBusy as exc:
        raise CLIError(str(exc)) from None
    except OSError as exc:
        raise CLIError(f"{out}: cannot lock the run folder ({exc.strerror or exc})") from None
    try:  # checked under the lock: a run that started a moment ago has written at least frames.csv by now
        previous = [out / f for f in RUN_FILES if (out / f).exists()]
        if rrd is not None and rrd.exists() and rrd not in previous:
            previous.append(rrd)
        if previous and not overwrite:
            raise CLIError(f"{out}: holds a previous run ({', '.join(p.name for p in previous)}); "
                           "pass --overwrite to replace it or choose another --out")
        for path in previous:
            try:
                path.unlink()
            except OSError as exc:
                raise CLIError(f"{path}: cannot remove the previous run's file ({exc.strerror or exc})") from None
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()
        lock.release()
        raise
    return created, lock


class StopSignals:
    """SIGINT and SIGTERM end a run at the next frame boundary, so the summary and the log agree.

    Armed before the loop is built: a signal that arrives while the world is
    being built is remembered and copied onto the loop by :meth:`attach`. A
    second signal interrupts at once. The exit code is 128 + the signal number
    (130 for Ctrl-C, 143 for SIGTERM).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._loop = None
        self._previous = {}

    def __enter__(self) -> "StopSignals":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        self.disarm()

    def disarm(self) -> None:
        """Put the previous handlers back (Ctrl-C raises KeyboardInterrupt again)."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        if self._loop is not None:
            self._loop.stop_requested = True

    def attach(self, loop) -> None:
        self._loop = loop
        if self.signum is not None:
            loop.stop_requested = True

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum if self.signum is not None else signal.SIGINT)


def _check_run_arguments(args: argparse.Namespace) -> None:
    from scenes.loader import MAX_DURATION_S
    from sim.seeds import MAX_SEED
    from tracker.specs import resolve

    resolve(args.tracker, allow_oracle=True)  # one line naming the spec and the reason, before anything is built
    if args.seed is not None and not 0 <= args.seed <= MAX_SEED:
        raise CLIError(f"--seed must be an integer in [0, 2**63-1], got {args.seed}")
    if args.duration is not None and not (math.isfinite(args.duration) and 0 < args.duration <= MAX_DURATION_S):
        raise CLIError(f"--duration must be positive, at most {MAX_DURATION_S:g} s, got {args.duration}")
    if args.onboard_speed is not None:
        if not args.realtime:
            raise CLIError("--onboard-speed only applies with --realtime")
        if not (math.isfinite(args.onboard_speed) and 0 < args.onboard_speed <= MAX_ONBOARD_SPEED):
            raise CLIError(f"--onboard-speed must be in (0, {MAX_ONBOARD_SPEED:g}] (times slower than this machine), "
                           f"got {args.onboard_speed}")
    if args.rrd and args.no_rrd:
        raise CLIError("--rrd and --no-rrd contradict each other")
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


def _cmd_run(args: argparse.Namespace) -> int:
    from scenes.loader import load_scene, resolve_scene_path
    from scenes.overrides import parse_assignments

    _check_run_arguments(args)
    with StopSignals() as stop:
        overrides = parse_assignments(args.set)
        if args.seed is not None:
            overrides["seed"] = args.seed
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

    options = RunOptions(tracker=args.tracker, duration_s=args.duration, realtime=args.realtime,
                         onboard_speed=args.onboard_speed if args.onboard_speed is not None else 1.0,
                         cn_table=args.cn_table or "auto")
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
    from tracker.errors import TrackerInputError

    source = scene_file(scene_path)  # the file's path and digest, read before the flight (summary.json's scene_file)
    logger = None
    if rrd is not None or args.spawn or connect:
        from sim.rerun.loop_logger import RerunLogger, RerunLogOptions, RerunSinks, VideoOptions

        logger = loop.observer = RerunLogger(loop, RerunSinks(rrd_path=rrd, spawn=args.spawn, connect_url=connect),
                                             RerunLogOptions(video=VideoOptions(codec=args.image_codec)))
    duration = args.duration if args.duration is not None else cfg.duration_s
    n_frames = int(round(duration * cfg.rates.camera_hz))
    done = 0
    with tqdm(total=n_frames, desc=f"{cfg.name} {args.tracker}", unit="fr", disable=args.quiet) as bar:
        def progress(rec, wall):
            nonlocal done
            done = len(rec)
            bar.update(1)
            if len(rec) % 15 == 0:
                bar.set_postfix(rtf=f"{len(rec) / cfg.rates.camera_hz / max(wall, 1e-9):.2f}",
                                in_frame=f"{rec.in_frame_ratio:.3f}")
        try:
            record = loop.run(progress=progress)
        except TrackerInputError as exc:
            frame = getattr(exc, "frame", done)
            hint = " (the tracker starts from the projected ground truth: is the target in view at t = 0?)" \
                if frame == 0 else ""
            raise CLIError(f"{scene_path}: frame {frame} (t = {frame / cfg.rates.camera_hz:.3f} s): "
                           f"tracker {args.tracker}: {exc}{hint}") from None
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


CODEC_HELP = ("how the rerun log stores the camera frames: av1 (default; small, opens in both rerun viewers), "
              "h264 (as small; the native viewer needs ffmpeg) or jpeg (5x larger; no decoder needed)")


def build_parser() -> argparse.ArgumentParser:
    from sim.rerun.video import IMAGE_CODECS

    parser = _OneLineParser(prog="uavtrack", description="UAV closed-loop visual tracking testbed")
    sub = parser.add_subparsers(dest="command", required=True)

    bench = sub.add_parser("bench", help="evaluate trackers on a UAV123-layout folder (OTB one-pass)")
    bench.add_argument("--data", help=f"UAV123-layout folder (default ${UAV123_ENV})")
    bench.add_argument("--sequences", type=_csv, default=None, help="comma-separated sequence names (default all)")
    bench.add_argument("--trackers", type=_csv, default=["cpcf", "srdcf"],
                       help="comma-separated tracker specs: built-in names, plugin names or package.module:attr")
    bench.add_argument("--out", default="bench_out", help="output folder (default ./bench_out)")
    bench.add_argument("--cn-table", help="Color Names .npy (default $UAVTRACK_CN_TABLE or the user cache)")
    bench.add_argument("--quiet", action="store_true", help="no progress bars")
    bench.add_argument("--rrd", help="also log frames, boxes, response maps and PSRM to this rerun file")
    bench.add_argument("--image-codec", choices=IMAGE_CODECS, default="av1", help=CODEC_HELP)
    bench.set_defaults(func=_cmd_bench)

    run = sub.add_parser("run", help="fly a scene in closed loop with a tracker")
    run.add_argument("scene", nargs="?", default="chase_car", help="scene name or .toml path (default chase_car)")
    run.add_argument("--tracker", default="cpcf",
                     help="tracker: built-in name, installed plugin name or package.module:attr "
                          "(uavtrack trackers lists them), or 'oracle' for ground-truth boxes")
    run.add_argument("--seed", type=int, default=None, help="override the scene seed")
    run.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                     help="override a scene value, as a TOML literal (repeatable): camera.width=320, "
                          "'flight.chase.mode=\"orbit\"'")
    run.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scene's)")
    run.add_argument("--out", default=None, help="run folder (default runs/<scene>-<tracker>-<seed>-<time>/)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace a previous run in --out (its summary, frames and log are removed first)")
    run.add_argument("--realtime", action="store_true",
                     help="delay results by measured compute time and skip frames while busy (non-deterministic)")
    run.add_argument("--onboard-speed", type=float, default=None,
                     help="with --realtime: how many times slower the onboard computer is than this one (default 1)")
    run.add_argument("--no-rrd", action="store_true", help="do not write a rerun log")
    run.add_argument("--rrd", help="rerun log path (default RUN_DIR/run.rrd)")
    run.add_argument("--spawn", action="store_true", help="open a rerun viewer and stream to it")
    run.add_argument("--connect", metavar="URL", help="stream to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    run.add_argument("--serve-web", action="store_true",
                     help="serve the rerun web viewer (on 127.0.0.1 unless --bind) and print its URL")
    run.add_argument("--bind", metavar="ADDRESS", default=None,
                     help="with --serve-web: the address to listen on (default 127.0.0.1; 0.0.0.0 for every interface)")
    run.add_argument("--image-codec", choices=IMAGE_CODECS, default="av1", help=CODEC_HELP)
    run.add_argument("--cn-table", help="Color Names .npy (default $UAVTRACK_CN_TABLE or the user cache)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_cmd_run)

    scenes = sub.add_parser("scenes", help="list the shipped scenes (scenes show NAME: one scene as TOML)")
    scenes.set_defaults(func=_cmd_scenes)
    scenes_sub = scenes.add_subparsers(dest="scenes_command")
    show = scenes_sub.add_parser("show", help="print a scene fully resolved as TOML, every default included")
    show.add_argument("scene", help="scene name or path to a .toml file")
    show.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                     help="override a scene value, as a TOML literal (repeatable): camera.width=320, "
                          "'flight.chase.mode=\"orbit\"'")
    show.set_defaults(func=_cmd_scenes_show)

    trackers = sub.add_parser("trackers", help="list built-in and installed trackers and whether they build here")
    trackers.set_defaults(func=_cmd_trackers)

    check = sub.add_parser("check-tracker", help="try a tracker as the loop uses it and report each check")
    check.add_argument("spec", help="built-in name, installed plugin name or package.module:attr")
    check.add_argument("--no-spawn", action="store_true", help="skip building it in a spawned process")
    check.add_argument("--cn-table", help="Color Names .npy for CPCF-family trackers")
    check.set_defaults(func=_cmd_check_tracker)

    render = sub.add_parser("render", help="render a scene's frames (with the ground-truth box unless --clean)")
    render.add_argument("scene", help="scene name or path to a .toml file")
    render.add_argument("--frames", type=_frame_count, default=None,
                        help="number of frames (default 30; 8 on a contact sheet); at most the scene's")
    render.add_argument("--out", default="render_out", help="output folder")
    render.add_argument("--clean", action="store_true", help="frames without the truth overlay")
    render.add_argument("--contact-sheet", metavar="PNG",
                        help="instead of frames, one PNG of --frames clean, time-stamped frames spread across the run")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    render.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                     help="override a scene value, as a TOML literal (repeatable): camera.width=320, "
                          "'flight.chase.mode=\"orbit\"'")
    render.set_defaults(func=_cmd_render)

    sweep = sub.add_parser("sweep", help="run a parameter sweep and write results.csv and report.md")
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
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_cmd_sweep)

    report = sub.add_parser("report", help="rebuild a sweep's results.csv, paired.csv, survival.csv and report.md "
                                           "from OUT/runs/ (runs nothing)")
    report.add_argument("out", metavar="OUT", help="the sweep's output folder")
    report.add_argument("--sweep", help="sweep .toml (default: the definition OUT/summary.json recorded)")
    report.set_defaults(func=_cmd_report)

    export = sub.add_parser("export", help="write a scene's run as a UAV123-layout sequence")
    export.add_argument("scene")
    export.add_argument("--out", required=True, help="dataset folder (data_seq/, anno/, sequences.json)")
    export.add_argument("--frames", type=_frame_count, default=None,
                        help="number of frames (default: the whole scene); at most the scene's")
    export.add_argument("--tracker", default="oracle",
                        help="what steers the camera while recording: oracle (default) or any tracker spec")
    export.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                     help="override a scene value, as a TOML literal (repeatable): camera.width=320, "
                          "'flight.chase.mode=\"orbit\"'")
    export.set_defaults(func=_cmd_export)

    view = sub.add_parser("view", help="open a finished run's rerun log in the viewer")
    view.add_argument("run_dir", help="run folder (or a .rrd file)")
    view.add_argument("--web", action="store_true", help="serve the web viewer instead of the native one (headless machines)")
    view.add_argument("--bind", metavar="ADDRESS", default=None,
                      help="with --web: the address to listen on (default 127.0.0.1; 0.0.0.0 for every interface)")
    view.set_defaults(func=_cmd_view)

    assets = sub.add_parser("assets", help="manage downloaded data assets")
    assets_sub = assets.add_subparsers(dest="assets_command", required=True)
    fetch = assets_sub.add_parser("fetch", help="download and verify the Color Names table (cn) or the NanoTrack weights")
    fetch.add_argument("asset", nargs="?", choices=("cn", "nanotrack"), default="cn",
                       help="cn: the CNnorm table (default); nanotrack: the two NanoTrack v2 ONNX files")
    fetch.add_argument("--dest", help="destination: .npy file for cn, folder for nanotrack (default: the user cache)")
    fetch.add_argument("--url", help="alternative source: CNnorm.mat for cn, base URL of the two files for nanotrack")
    fetch.set_defaults(func=_cmd_assets_fetch)
    return parser


def main(argv: list[str] | None = None) -> int:
    from tracker.errors import TrackerError

    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # named after the command they were given to, like every other usage error
            parser.prog = f"{parser.prog} {args.command}"
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:  # a usage error (one line, code 2) or --help (code 0)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    errors: tuple[type[BaseException], ...] = (CLIError, TrackerError)
    if args.command in ("scenes", "render", "run", "sweep", "export", "report"):
        import sim  # noqa: F401  (MUJOCO_GL default before mujoco loads)
        from scenes.loader import SceneError
        from sim.sensors.camera import RenderError
        from sim.world import SimulationDiverged

        errors = errors + (SceneError, RenderError, SimulationDiverged)
    warnings.simplefilter("default")
    # One line per warning ("uavtrack run: warning: ..."), without the source line Python appends.
    warnings.formatwarning = lambda message, category, *_: f"uavtrack {args.command}: warning: {message}\n"
    try:
        return args.func(args)
    except errors as exc:
        print(f"uavtrack {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # the file system refused: name the path instead of a traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"uavtrack {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"uavtrack {args.command}: interrupted; results written so far are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
