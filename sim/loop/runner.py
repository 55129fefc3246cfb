"""The closed loop as plumbing: capture -> truth -> tracker -> latency queue -> flight stack -> actuators -> physics -> record."""

from __future__ import annotations

import json
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from controllers.chase import standoff_error
from controllers.flight_stack import FlightStack, Measurement, Platform, VehicleState
from scenes.config import SceneConfig
from tracker.errors import TrackerFailed
from tracker.specs import classify as classify_tracker

from ..sensors.camera import check_gl, intrinsics_of
from ..sensors.capture import Capture
from ..sensors.truth import GroundTruth, initial_box
from ..world import SimulationDiverged, VehicleStruck, World
from ..world.airspace import airspace_of_town
from ..world.strike import StrikeCheck
from .frame_interval import FlightTimes, FrameInterval
from .frame_row import FrameRow
from .jitter import JitterMeter
from .latency import LatencyQueue
from .onboard import OnboardTimeline
from .oracle import Oracle
from .record import RecordWriteError, RunRecord
from .seam import InlineTracker, SeamError, open_seam, tracker_failure
from .tracker_process import TrackerProcess, TrackerProcessConfig

_MUJOCO_TO_RDF = np.diag([1.0, -1.0, -1.0])  # MuJoCo camera axes (x right, y up, z back) -> FrameRow's (x right, y down, z fwd)


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """How to run a scene."""

    tracker: str = "cpcf"  # tracker spec (tracker.specs: built-in, entry point or module:attr), or "oracle"
    duration_s: float | None = None  # overrides the scene's duration, s
    cn_table: object = "auto"  # Color Names table for CPCF-family trackers
    tracker_process: bool = True  # track in a second process while the next frame renders (latency >= 1 frame)
    strike_check: bool = True  # a vehicle that enters a solid ends the run as a crash (off: solids are ghosts)
    # how a tracker process runs (time-outs of initialize and update); a user's tracker always has one
    tracker_config: TrackerProcessConfig = TrackerProcessConfig()


@dataclass
class _Exposure:
    """What was read at one frame's exposure instant, before the result of its tracking exists."""

    k: int
    t: float
    truth: object  # FrameTruth
    state: VehicleState
    telemetry: object  # controllers.flight_stack.Telemetry
    render_s: float
    truth_s: float
    brightness: float
    control_s: float = 0.0
    submitted: bool = False  # handed to the tracker (not when the onboard computer was busy: onboard timing)
    collected: bool = False
    result: object = None  # TrackResult, once collected
    track_s: float = 0.0


def _versions() -> dict:
    import mujoco
    import scipy

    try:
        from importlib.metadata import version

        own = version("uavtrack")
    except Exception:  # not installed as a distribution
        own = "source"
    return {"uavtrack": own, "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "mujoco": mujoco.__version__, "opencv": cv2.__version__}


def platform_of(world: World, K) -> Platform:
    """The flight stack's view of the simulated vehicle, gimbal and camera."""
    return Platform(mass_kg=world.mass, inertia_kgm2=np.asarray(world.cfg.vehicle.inertia_kgm2, float),
                    rotor_xy=world.rotors.positions, yaw_moment=world.rotors.yaw_moment,
                    max_rotor_thrust_n=world.rotors.max_thrust, fx=K.fx, fy=K.fy, cx=K.cx, cy=K.cy, width=K.width,
                    height=K.height, pan_range=tuple(world.pan_range), tilt_range=tuple(world.tilt_range))


def frame_row(*, k: int, t: float, truth, state: VehicleState, telemetry, result, confidence: float, chase,
              brightness: float, render_s: float, truth_s: float, track_s: float, control_s: float,
              result_age_s: float = math.nan) -> FrameRow:
    """One frame's :class:`FrameRow` from what was read at its exposure instant and its tracker result.

    Parameters
    ----------
    truth : FrameTruth
    state : VehicleState
        At the exposure instant.
    telemetry : controllers.flight_stack.Telemetry
        The controller's state at the exposure instant.
    result : TrackResult or None
        The frame's tracker result (None: not tracked).
    confidence : float
        ``result``'s score on the common 0-1 scale (NaN when not tracked).
    chase : ChaseParams
        For the standoff error.
    result_age_s : float
        Age at the exposure of the newest result the flight stack holds, s
        (onboard timing ``compute``/``measured``; NaN otherwise and before the first).
    """
    res, tr, st, tel = result, truth, state, telemetry
    nan4 = np.full(4, math.nan)
    score = float(res.score) if res is not None else math.nan
    return FrameRow(
        k=k, t=t, truth_box=np.asarray(tr.box, float), visible=float(tr.visible_fraction),
        in_frame=bool(tr.in_frame), target_pos=np.asarray(tr.position, float),
        target_vel=np.asarray(tr.velocity, float), target_yaw=float(tr.yaw), tracked=res is not None,
        track_box=np.asarray(res.box, float) if res is not None else nan4, score=score, confidence=confidence,
        h_k=float(res.h_k) if res is not None and res.h_k is not None else math.nan,
        uav_pos=st.position, uav_vel=st.velocity, uav_rot=st.rotation, cam_pos=st.cam_pos,
        cam_rot=st.cam_rot @ _MUJOCO_TO_RDF,
        gimbal=np.asarray(st.gimbal, float), gimbal_rates=tel.gimbal_rates, gimbal_errors=tel.gimbal_errors,
        target_est=tel.target_est, target_vel_est=tel.target_vel_est, setpoint_pos=tel.setpoint_pos,
        mode=tel.mode, lost=tel.lost,
        standoff_error_m=standoff_error(chase, st.position, tr.position, tr.velocity, t),
        brightness=brightness, render_s=render_s, truth_s=truth_s, track_s=track_s, control_s=control_s,
        result_age_s=result_age_s)


class ClosedLoop:
    """One closed-loop run of a scene with a tracker.

    Parameters
    ----------
    cfg : SceneConfig
    options : RunOptions
    observer : object, optional
        Gets ``on_frame(row, image_bgr, result)`` per frame, ``on_event(event)``
        per track-state transition and ``close(error)`` at the end (the rerun
        adapter); it never changes the run.
    frames_csv : Path, optional
        Stream every frame's :class:`FrameRow` here as the run goes.
    """

    def __init__(self, cfg: SceneConfig, options: RunOptions = RunOptions(), observer=None,
                 frames_csv: Path | None = None) -> None:
        self.cfg, self.options, self.observer, self.frames_csv = cfg, options, observer, frames_csv
        r = cfg.rates
        # a bad spec fails here, first; a user's module is imported in its own process only
        self.source = source = classify_tracker(options.tracker, allow_oracle=True)
        self.scene_source = cfg.name  # what an error about the scene names (the CLI sets the scene file)
        pipelined = (options.tracker_process and source.kind != "oracle" and cfg.onboard.timing == "fixed"
                     and cfg.latency_control_steps >= r.control_hz // r.camera_hz)
        # A user's tracker never runs here: without pipelining its process is synchronous (the loop waits while it
        # tracks, so a worker filling a core never has two busy processes). A child warms up while the world builds.
        seam = None if source.kind == "oracle" else open_seam(
            options.tracker, (cfg.camera.height, cfg.camera.width, 3), pipelined=pipelined,
            config=options.tracker_config, cn_table=options.cn_table)
        try:
            self._build(cfg, options, seam, source)
        except BaseException:
            if seam is not None:
                seam.close()
            raise

    def _build(self, cfg: SceneConfig, options: RunOptions, seam: InlineTracker | TrackerProcess | None,
               source) -> None:
        self.world = w = World(cfg)
        w.record_camera = False  # the jitter meter and the capture read the camera at each physics step instead
        self.K = intrinsics_of(cfg)
        check_gl(w.model, self.K.width, self.K.height)
        self.capture = Capture(w, cfg, self.K)
        self.truth = GroundTruth(w.model, w.target_body, w.target_geoms, w.truth_camera_id, self.K,
                                 visibility=cfg.truth.visibility)
        # the ground truth reaches the oracle alone: no tracker seam takes it
        self.oracle = Oracle() if source.kind == "oracle" else None
        if seam is not None:
            seam.wait_ready()  # a tracker process that cannot build its tracker fails here, before the run
            self.tracking = seam
        else:
            self.tracking = self.oracle
        self.tracker = self.tracking  # name, deterministic, features and diagnostics, wherever it runs
        self.stack = FlightStack(cfg.flight, platform_of(w, self.K), airspace_of_town(w.town), cfg.target.kind,
                                 confidence_is_evidence=self.tracking.confidence_is_evidence)
        self.jitter = JitterMeter(w.dt) if w.vibration.active else None
        strike = StrikeCheck.of_world(w, ground=False) if options.strike_check else None  # the ground: World.step
        self.interval = FrameInterval(w, [self.capture], self.truth, self.jitter, strike)
        self.stop_requested = False  # set from a signal handler: the run ends cleanly at the next frame boundary
        self.record: RunRecord | None = None

    # ----------------------------------------------------------------- run
    def run(self, progress=None) -> RunRecord:
        """Run to the end, a divergence or a stop request; returns the record (``record.error`` names the cause)."""
        cfg, opt = self.cfg, self.options
        r = cfg.rates
        self._cpf = r.control_hz // r.camera_hz
        duration = opt.duration_s if opt.duration_s is not None else cfg.duration_s
        n_frames = int(round(duration * r.camera_hz))
        self._unfinished: list[_Exposure] = []  # frames captured whose rows are not recorded yet, oldest first
        tracker_deterministic = getattr(self.tracker, "deterministic", True)
        try:
            self._onboard = self._onboard_timeline()
        except TrackerFailed as exc:  # while its cost was calibrated (a "compute" timeline): ends before frame 0
            self._wall0 = time.perf_counter()  # the run's own wall time, as for a run that calibrated
            rec = self._open_record(n_frames, tracker_deterministic)
            rec.error = f"TrackerFailed: {exc} (calibrating its onboard cost)"
            self._close()
            return rec
        except BaseException:
            self._close()
            raise
        # with at least a frame of latency, frame k's result is collected only once frame k+1 is captured;
        # with onboard timing, each frame is tracked at once (the model says when its result lands)
        deferred = not self._onboard.active and cfg.latency_control_steps >= self._cpf
        self._queue, self._progress = LatencyQueue(), progress
        self._shown = np.empty_like(self.capture.bgr) if deferred and self.observer is not None else None
        self._wall0 = time.perf_counter()
        rec = self._open_record(n_frames, tracker_deterministic and self._onboard.reproducible)
        rec.onboard = self._onboard.describe() if self._onboard.active else None
        try:
            for k in range(n_frames):
                if self.stop_requested:
                    rec.error = "interrupted"
                    break
                current = self._expose(k)
                self._unfinished.append(current)
                if deferred and len(self._unfinished) == 2:  # frame k-1's result is needed only now
                    self._finish(self._unfinished.pop(0), self._shown)
                self._submit(current)
                if not deferred:
                    self._collect(current)
                self._fly(current)
                if not deferred:
                    self._finish(self._unfinished.pop(0), self.capture.bgr)
                elif self._shown is not None:
                    np.copyto(self._shown, self.capture.bgr)
        except VehicleStruck as exc:
            rec.error = f"VehicleStruck: {exc}"
            rec.strike = exc.strike.as_dict()
        except SimulationDiverged as exc:
            rec.error = f"SimulationDiverged: {exc}"
        except RecordWriteError as exc:  # a full disk ends the run; the rows written so far are kept
            rec.error = f"{exc.filename}: {exc.strerror or exc} (after {len(rec)} frames)"
            self._unfinished = []  # their rows cannot be written either
        except TrackerFailed as exc:  # the tracker's own failure ends the run and counts against it
            rec.error = f"TrackerFailed: {exc}"
            self._unfinished = []  # the failing frame and the one captured after it have no result: not flown
        except KeyboardInterrupt:
            rec.error = "interrupted"
        finally:
            self._close()
        return rec

    def _open_record(self, n_frames: int, deterministic: bool) -> RunRecord:
        """The run's record, its frames.csv header written; raises RecordWriteError (after closing) when it cannot be."""
        try:
            rec = self.record = RunRecord(self.cfg, self.options.tracker, deterministic, n_frames, self.K,
                                          self.frames_csv)
        except BaseException:
            self._close()
            raise
        rec.tracker_features = list(self.tracking.features)
        return rec

    def _onboard_timeline(self) -> OnboardTimeline:
        """The run's onboard timing model; a ``compute`` run without a ``cost_ms`` calibrates it here, first."""
        o = self.cfg.onboard
        if o.timing != "compute" or o.cost_ms > 0:
            return OnboardTimeline(self.cfg)
        from .calibration import calibrate_cost_ms

        cost = calibrate_cost_ms(self.cfg, self.options.tracker, cn_table=self.options.cn_table)
        return OnboardTimeline(self.cfg, cost_ms=cost, calibrated=True)

    def _expose(self, k: int) -> _Exposure:
        """Capture frame ``k`` and read everything at its exposure instant."""
        e = self.interval.expose(k)
        return _Exposure(k=k, t=e.t, truth=e.truth, state=e.state, telemetry=self.stack.telemetry(e.t),
                         render_s=e.render_s, truth_s=e.truth_s, brightness=float(e.images[0][::8, ::8].mean()))

    def _submit(self, ex: _Exposure) -> None:
        if not self._onboard.takes(ex.t):
            return  # the onboard computer is still busy with an earlier frame: this one is never tracked
        if self.oracle is not None:  # the oracle reads the truth every frame: it starts on no box of its own
            self.oracle.submit(ex.k, self.capture.bgr, ex.truth.box if ex.k == 0 else None, truth_box=ex.truth.box)
        else:
            init_box = initial_box(ex.truth, self.scene_source) if ex.k == 0 else None
            try:  # a synchronous tracker process answers here; a dead one is found here
                self.tracking.submit(ex.k, self.capture.bgr, init_box)
            except TrackerFailed as exc:
                raise tracker_failure(self.options.tracker, ex.k, exc, init=ex.k == 0, t=ex.t) from exc
        ex.submitted = True

    def _collect(self, ex: _Exposure) -> None:
        """Take frame ``ex.k``'s result from the tracker and queue it for its availability step."""
        ex.collected = True
        if not ex.submitted:
            return
        try:
            ex.result, ex.track_s = self.tracking.collect()
        except SeamError:  # the loop's own misuse of its seam: a fault of the testbed
            raise
        except Exception as exc:  # noqa: BLE001 - whatever the tracker's code did is the tracker's failure
            raise tracker_failure(self.options.tracker, ex.k, exc, init=ex.k == 0, t=ex.t) from exc
        dt_ctrl = 1.0 / self.cfg.rates.control_hz
        step = self._onboard.arrival_step(ex.k, ex.t, ex.track_s)
        self._queue.push(step, Measurement(frame_time=ex.t, available_time=step * dt_ctrl,
                                           box=np.asarray(ex.result.box, float), score=float(ex.result.score),
                                           confidence=float(ex.result.confidence), cam_pos=ex.state.cam_pos,
                                           cam_rot=ex.state.cam_rot))

    def _fly(self, ex: _Exposure) -> None:
        """The control steps and physics of frame ``ex.k``'s interval (:meth:`FrameInterval.fly`)."""
        times = FlightTimes()
        try:
            self.interval.fly(ex.k, self._control_step, times)
        finally:
            ex.control_s += times.control_s
            self.record.physics_seconds += times.physics_s

    def _control_step(self, step: int, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """Hand the flight stack the measurements due at control step ``step``, then step it."""
        for m in self._queue.due(step):
            event = self.stack.observe(m)
            if event is not None:
                self.record.add_event(event.as_dict())
                if self.observer is not None:
                    self.observer.on_event(event.as_dict())
        cmd = self.stack.step(state, self.interval.dt_ctrl)
        return cmd.motor_thrusts, cmd.gimbal_rates

    def _finish(self, ex: _Exposure, image: np.ndarray | None) -> None:
        """Complete frame ``ex.k``'s row with its tracker result and hand it to the record and the observer."""
        if not ex.collected:
            self._collect(ex)
        res = ex.result
        confidence = float(res.confidence) if res is not None else math.nan
        age = self._onboard.result_age(ex.k, ex.t) if self._onboard.active else math.nan
        row = frame_row(k=ex.k, t=ex.t, truth=ex.truth, state=ex.state, telemetry=ex.telemetry, result=res,
                        confidence=confidence, chase=self.cfg.chase, brightness=ex.brightness, render_s=ex.render_s,
                        truth_s=ex.truth_s, track_s=ex.track_s, control_s=ex.control_s, result_age_s=age)
        self.record.add(row)
        if self.observer is not None:
            self.observer.on_frame(row, image, res)
        if self._progress is not None:
            self._progress(self.record, time.perf_counter() - self._wall0)

    def _close(self) -> None:
        """Record the frame in flight, then close the record, the tracker, the renderers and the observer.

        Every part is closed even when one of them fails (a full disk must not
        leave the tracker process running); the first failure is raised after.
        """
        rec = self.record
        for ex in self._unfinished:  # the frame in flight when the run stopped (the last captured) still gets its row
            try:
                self._finish(ex, self.capture.bgr)
            except RecordWriteError as exc:
                rec.error = rec.error or f"{exc.filename}: {exc.strerror or exc} (after {len(rec)} frames)"
                break
            except Exception:  # noqa: BLE001 - never mask the error that stopped the run
                break
        self._unfinished = []
        if rec is not None:
            if self.jitter is not None:
                rec.jitter_rms_deg, rec.jitter_hz = self.jitter.result()
            rec.wall_seconds = time.perf_counter() - self._wall0
        failure: BaseException | None = None
        closers = [rec.close] if rec is not None else []
        closers += [self.tracking.close, self.capture.close, self.truth.close]
        if self.observer is not None:
            closers.append(lambda: self.observer.close(rec.error if rec is not None else "not started"))
        for close in closers:
            try:
                close()
            except BaseException as exc:  # noqa: BLE001 - close the rest first
                failure = failure or exc
        if failure is not None:
            raise failure


def write_summary(rec: RunRecord, out_dir: Path, overrides: dict | None = None, extra: dict | None = None) -> dict:
    """Write ``summary.json`` atomically (frames were streamed to ``frames.csv`` during the run); returns it.

    ``overrides`` (``--set`` key paths and values) are recorded under ``"overrides"``; ``extra`` holds further
    top-level sections (the CLI adds ``rerun_log``: what the log holds).

    Raises
    ------
    OSError
        The file system refused it; ``filename`` is ``summary.json``'s path and no partial file is left.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = rec.summary()
    summary.update(extra or {})
    summary["versions"] = _versions()
    summary["overrides"] = dict(overrides or {})
    path, tmp = out_dir / "summary.json", out_dir / "summary.json.tmp"
    try:
        tmp.write_text(json.dumps(summary, indent=1))
        os.replace(tmp, path)
    except OSError as exc:  # a full disk: name the file (a failed write() names none), leave no partial file
        tmp.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    return summary
