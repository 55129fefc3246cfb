"""The closed loop's rerun log: an observer of :class:`sim.loop.runner.ClosedLoop` (entity tree in :mod:`sim.rerun.paths`).

Timelines: ``sim_time`` (duration) and ``frame`` (sequence).

Cost: per-frame scalars, transforms and boxes are buffered and sent as one
columnar chunk per ``block_frames`` frames (one ``rr.log`` costs ~0.1 ms;
a frame has fifteen of them); the camera frame is encoded and logged by
:class:`sim.rerun.video.FrameEncoder` on its own thread. Nothing per frame
is kept once its block is sent, so memory stays flat and the log grows
linearly (``tests/sim/test_soak.py``).

Each flush to the sinks makes one chunk per entity logged since the last,
and chunks cost file and memory (:mod:`sim.rerun.sinks`). So the log is
flushed at a block boundary once at least a keyframe interval of wall time
has passed since the last flush (a slow run flushes every block, a fast one
every few). A log cut by SIGKILL thus loses at most one block or one
keyframe interval of wall time, whichever is longer: at most one keyframe
interval (2 s) of simulated time when the run is no faster than real time.

The camera frame is logged at ``image_scale`` of the camera's size (half by
default: the encoder's cost goes with its pixels), under a Pinhole of the
camera's intrinsics scaled to that size: the same rays, so the 3-D frustum
is unchanged. The boxes are scaled likewise into the logged image's pixels
(:func:`_boxes`); the plotted errors stay in camera pixels.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim.rerun import paths
from sim.rerun.blueprint import loop_blueprint
from sim.rerun.rrd_file import LogWriteError
from sim.rerun.sinks import RerunLogError, RerunSinks, open_recording
from sim.rerun.static_scene import log_static_geometry
from sim.rerun.video import FrameEncoder, VideoOptions, VideoOptionsError, logged_size, warn_fallback
from tracker.benchmark.metrics import center_errors, overlaps

IMAGE_PLANE_M = 4.0  # distance of the image plane in the 3-D view's frustum, m
UAV_HALF_SIZE_M = (0.3, 0.3, 0.06)  # the vehicle's box in the 3-D view, m
TRAIL_RADIUS_M = 0.08


@dataclass(frozen=True, kw_only=True)
class RerunLogOptions:
    """What the closed-loop log holds, and how densely."""

    video: VideoOptions = field(default_factory=VideoOptions)  # the camera frames' codec and encoder queue
    map_every: int = 3  # frames between tracker-map updates (10 Hz at 30 Hz: nobody reads them faster)
    trail_every: int = 10  # frames between trail points
    block_frames: int = 60  # frames of scalars, transforms and boxes sent as one columnar chunk (2 s at 30 Hz)
    image_scale: float = 0.5  # logged camera frame size / the camera's, (0, 1]: 0.5 logs 640x480 as 320x240; 1: full size

    def __post_init__(self) -> None:
        for name in ("map_every", "trail_every", "block_frames"):
            if getattr(self, name) < 1:
                raise RerunLogError(f"{name}: must be >= 1, got {getattr(self, name)}")
        if not (math.isfinite(self.image_scale) and 0 < self.image_scale <= 1):
            raise RerunLogError(f"image_scale: must be in (0, 1], got {self.image_scale}")


def _quat_xyzw(rot: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, float).reshape(-1))
    return q[[1, 2, 3, 0]]


class _Rows:
    """One entity's rows of fixed width waiting to be sent as one columnar chunk.

    ``build(values)`` turns the (n, width) float64 block into rerun component
    columns. Rows are kept in plain lists until :meth:`send`, which empties
    them: at most one block of rows is ever held.
    """

    __slots__ = ("path", "width", "build", "frames", "times", "values")

    def __init__(self, path: str, width: int, build) -> None:
        self.path, self.width, self.build = path, width, build
        self.frames: list[int] = []
        self.times: list[float] = []
        self.values: list[float] = []

    def add(self, k: int, t: float, *values: float) -> None:
        self.frames.append(k)
        self.times.append(t)
        self.values.extend(values)

    def send(self, rec) -> None:
        import rerun as rr

        if not self.frames:
            return
        block = np.asarray(self.values, float).reshape(len(self.frames), self.width)
        rec.send_columns(self.path, indexes=[rr.TimeColumn("frame", sequence=self.frames),
                                             rr.TimeColumn("sim_time", duration=self.times)],
                         columns=self.build(block))
        self.frames, self.times, self.values = [], [], []


def _scalars(block: np.ndarray):
    import rerun as rr

    return rr.Scalars.columns(scalars=block.reshape(-1)).partition([block.shape[1]] * block.shape[0])


def _transforms(block: np.ndarray):
    import rerun as rr

    return rr.Transform3D.columns(translation=block[:, :3], quaternion=block[:, 3:7])


def _boxes(block: np.ndarray, scale: tuple[float, float] = (1.0, 1.0)):
    """Rows of 1-based (x, y, w, h) in camera pixels, logged in the logged image's pixels (times ``scale`` (sx, sy)).

    A NaN row is an empty batch at that frame (the box disappears).
    """
    import rerun as rr

    ok = np.isfinite(block).all(axis=1)
    box = block[ok]
    s = np.asarray(scale, float)
    half = 0.5 * box[:, 2:4] * s
    return rr.Boxes2D.columns(centers=(box[:, :2] - 1.0) * s + half, half_sizes=half).partition(ok.astype(np.int32))


def _center_errors(block: np.ndarray):
    """Rows of (truth box, track box) -> the benchmark's centre error, px."""
    return _scalars(center_errors(block[:, 4:], block[:, :4])[:, None])


def _overlaps(block: np.ndarray):
    """Rows of (truth box, track box) -> the benchmark's IoU."""
    return _scalars(overlaps(block[:, 4:], block[:, :4])[:, None])


def _describe(error: BaseException | None) -> str | None:
    """One line for the summary: ``path: reason`` for a write error."""
    if isinstance(error, LogWriteError):
        return f"{error.filename}: {error.strerror}"
    return None if error is None else str(error)


class RerunLogger:
    """Observer of :class:`sim.loop.runner.ClosedLoop` that logs every frame to rerun.

    Parameters
    ----------
    loop : ClosedLoop
        The run to observe; read once here (world, intrinsics, scene, tracker
        name and object, ground truth), never changed.
    sinks : RerunSinks
    options : RerunLogOptions

    Raises
    ------
    RerunLogError
        No sink, or an option out of range.
    OSError
        The .rrd cannot be created; :class:`LogWriteError` (an ``OSError``
        naming the .rrd) from here, :meth:`on_frame` or :meth:`close` when
        its disk is full or a write fails. The log then ends with what was
        written.
    """

    def __init__(self, loop, sinks: RerunSinks, options: RerunLogOptions = RerunLogOptions()) -> None:
        cfg = loop.cfg
        self.opts = options
        self.K = loop.K
        self._fps = cfg.rates.camera_hz
        self._sinks = sinks
        self._tracker_name = loop.options.tracker
        # the frame as logged: its size, and the intrinsics of that size (the same rays as the camera's)
        self.image_size = logged_size(self.K.width, self.K.height, options.image_scale)
        self.image_K = self.K.scaled(*self.image_size)
        box_scale = (self.image_size[0] / self.K.width, self.image_size[1] / self.K.height)
        boxes = functools.partial(_boxes, scale=box_scale)
        uav_start = loop.world.uav_position()
        # the tracker's computing time is modelled: frames it skipped show no box, and the result age is plotted
        self._onboard = onboard = cfg.onboard.timing != "fixed"
        self._recording = open_recording("uavtrack", sinks,
                                         lambda: loop_blueprint(uav_start=uav_start, result_age=onboard),
                                         recording_id=f"{cfg.name}-{loop.options.tracker}-{cfg.seed}")
        self.rec = self._recording.rec
        self._failure: BaseException | None = None  # the error on_frame raised, not raised again by close
        if hasattr(loop.tracker, "diagnostics"):
            loop.tracker.diagnostics = True
        self._log_static(loop)
        self._rows = {name: _Rows(path, width, build) for name, path, width, build in (
            ("uav", paths.UAV, 7, _transforms),
            ("camera", paths.CAMERA, 7, _transforms),
            ("target", paths.TARGET, 7, _transforms),
            ("truth", paths.TRUTH_BOX, 4, boxes),
            ("track", paths.TRACK_BOX, 4, boxes),
            ("center_error", paths.CENTER_ERROR, 8, _center_errors),
            ("iou", paths.IOU, 8, _overlaps),
            ("psrm", paths.PSRM, 1, _scalars),
            ("h_k", paths.H_K, 1, _scalars),
            ("gimbal_error", paths.GIMBAL_ERROR, 2, _scalars),
            ("gimbal_rate", paths.GIMBAL_RATE, 2, _scalars),
            ("standoff", paths.STANDOFF, 1, _scalars),
            ("speed", paths.SPEED, 2, _scalars),
            ("runtime", paths.RUNTIME, 3, _scalars),
            ("result_age", paths.RESULT_AGE, 1, _scalars))}
        self._block_start = 0
        self._last_map_k = -(10**9)
        self._trail_prev: tuple[np.ndarray, np.ndarray] | None = None
        self._frames_seen = 0
        self._last_flush = time.monotonic()
        self._encoder = FrameEncoder(self.rec, paths.IMAGE, (self.image_size[1], self.image_size[0], 3), self._fps,
                                     options.video)
        self.fallback = self._encoder.fallback
        warn_fallback(self.fallback)
        self._closed = False

    # ----------------------------------------------------------------- static
    def _log_static(self, loop) -> None:
        import rerun as rr

        rec, w, K = self.rec, loop.world, self.image_K
        rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log_static_geometry(rec, w.model, w.data, skip_root=w.uav_body)
        # FrameRow.cam_rot has x right, y down, z forward: rerun's default RDF camera. The Pinhole is the logged
        # frame's: the camera's intrinsics scaled to its size, so the image fills it and the boxes land on it.
        rec.log(paths.CAMERA, rr.Pinhole(focal_length=[K.fx, K.fy], principal_point=[K.cx, K.cy], width=K.width,
                                         height=K.height, camera_xyz=rr.ViewCoordinates.RDF,
                                         image_plane_distance=IMAGE_PLANE_M), static=True)
        rec.log(paths.UAV_BODY, rr.Boxes3D(half_sizes=[UAV_HALF_SIZE_M], colors=[paths.UAV_COLOR]), static=True)
        pts = loop.truth.points_body
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        color = tuple(int(255 * c) for c in loop.cfg.target.color)
        rec.log(paths.TARGET_BOX, rr.Boxes3D(centers=[(lo + hi) / 2], half_sizes=[(hi - lo) / 2], colors=[color]),
                static=True)
        # per-frame rows carry only geometry; colours and labels never change
        rec.log(paths.TRUTH_BOX, rr.Boxes2D.from_fields(colors=[paths.TRUTH_COLOR], labels=["truth"]), static=True)
        rec.log(paths.TRACK_BOX, rr.Boxes2D.from_fields(colors=[paths.TRACK_COLOR], labels=[self._tracker_name]),
                static=True)
        for path, trail_color in zip(paths.TRAILS, (paths.UAV_COLOR, paths.TARGET_TRAIL_COLOR)):
            rec.log(path, rr.LineStrips3D.from_fields(colors=[trail_color], radii=[TRAIL_RADIUS_M]), static=True)
        for path, (names, colors) in paths.SERIES.items():
            if path != paths.RESULT_AGE or self._onboard:
                rec.log(path, rr.SeriesLines(names=names, colors=colors), static=True)

    # -------------------------------------------------------------- per frame
    def on_event(self, event: dict) -> None:
        """Log a track event (keys ``t``, ``kind``, ``score``) to the ``events`` text log."""
        import rerun as rr

        t = float(event["t"])
        self.rec.set_time("frame", sequence=int(round(t * self._fps)))
        self.rec.set_time("sim_time", duration=t)
        level = "WARN" if event["kind"] == "lost" else "INFO"
        self.rec.log(paths.EVENTS, rr.TextLog(f"t={t:.2f} s: track {event['kind']} (score {event['score']:.1f})",
                                              level=level))

    def on_frame(self, row, bgr: np.ndarray, result) -> None:
        """Log one frame.

        Parameters
        ----------
        row : sim.loop.frame_row.FrameRow
            The frame's state at its exposure instant.
        bgr : ndarray, shape (H, W, 3), uint8
            The frame as the tracker saw it; copied, so the caller may reuse it.
        result : TrackResult or None
            The tracker's output for this frame, None when it did not run.

        Raises
        ------
        LogWriteError
            The .rrd's disk is full or a write failed (checked once a block).
        RuntimeError
            The encoder thread failed.
        """
        if self._failure is not None:
            return  # the log ended (its error was raised once); the run's last frames go unlogged
        if self._encoder.error is not None:
            self._failure = RuntimeError(f"rerun encoder thread failed: {self._encoder.error!r}")
            raise self._failure from self._encoder.error
        k, t = row.k, row.t
        self._frames_seen += 1
        self._encoder.submit_image(k, t, bgr)
        r = self._rows
        uav_rot = row.uav_rot
        r["uav"].add(k, t, *row.uav_pos, *_quat_xyzw(uav_rot))
        r["camera"].add(k, t, *(uav_rot.T @ (row.cam_pos - row.uav_pos)), *_quat_xyzw(uav_rot.T @ row.cam_rot))
        half = 0.5 * row.target_yaw
        r["target"].add(k, t, *row.target_pos, 0.0, 0.0, math.sin(half), math.cos(half))
        r["truth"].add(k, t, *row.truth_box)
        if result is not None or row.lost or self._onboard:  # the box is drawn on tracked frames only
            r["track"].add(k, t, *(row.track_box if result is not None and not row.lost else (math.nan,) * 4))
        if result is not None:
            if math.isfinite(row.score):
                r["psrm"].add(k, t, row.score)
            if math.isfinite(row.h_k):
                r["h_k"].add(k, t, row.h_k)
            maps = [(paths.loop_map(name), m) for attr, name, _ in paths.TRACKER_MAPS
                    if (m := getattr(result, attr, None)) is not None]
            if maps and k - self._last_map_k >= self.opts.map_every:
                self._last_map_k = k
                self._encoder.submit_maps(k, t, maps)
        truth, track = row.truth_box, row.track_box
        if np.isfinite(truth).all() and np.isfinite(track).all():
            r["center_error"].add(k, t, *truth, *track)
            r["iou"].add(k, t, *truth, *track)
        r["gimbal_error"].add(k, t, math.degrees(row.gimbal_errors[0]), math.degrees(row.gimbal_errors[1]))
        r["gimbal_rate"].add(k, t, math.degrees(row.gimbal_rates[0]), math.degrees(row.gimbal_rates[1]))
        r["standoff"].add(k, t, row.standoff_error_m)
        est = row.target_vel_est
        r["speed"].add(k, t, math.hypot(row.target_vel[0], row.target_vel[1]), math.hypot(est[0], est[1]))
        r["runtime"].add(k, t, 1e3 * row.render_s, 1e3 * row.track_s, 1e3 * row.control_s)
        if self._onboard and math.isfinite(row.result_age_s):
            r["result_age"].add(k, t, row.result_age_s)
        if k % self.opts.trail_every == 0:
            self._trail_segment(k, t, row.uav_pos, row.target_pos)
        if k + 1 - self._block_start >= self.opts.block_frames:
            self._send_block(k + 1)
            try:
                self._recording.check()
            except LogWriteError as exc:
                self._failure = LogWriteError(exc.errno, f"{exc.strerror}; the log ends at frame {k}", exc.filename)
                raise self._failure from None
            now = time.monotonic()
            if now - self._last_flush >= self.opts.video.keyframe_s:
                self._last_flush = now
                self.rec.flush(timeout_sec=0.0)  # start writing out; see the module docstring

    @property
    def encoder_cpu_s(self) -> float:
        """CPU time of the encoder thread, s (after :meth:`close`)."""
        return self._encoder.cpu_s

    def report(self) -> dict:
        """What the log holds, for the run's summary: path, codec (and why it fell back), the logged frame size
        ``[w, h]`` px, frames logged and dropped.

        ``waits_for_encoder``: the loop waited for the encoder rather than drop
        a frame (``max_wait_frames`` infinite), so none was dropped.
        """
        enc = self._encoder
        path = self._sinks.rrd_path
        return {"path": str(path) if path is not None else None, "image_codec": enc.codec,
                "image_size": list(self.image_size),
                "requested_codec": self.opts.video.codec, "codec_fallback": self.fallback,
                "frames": self._frames_seen, "frames_logged": enc.frames_logged, "frames_dropped": enc.frames_dropped,
                "maps_dropped": enc.maps_dropped,
                "waits_for_encoder": not math.isfinite(self.opts.video.max_wait_frames),
                "bytes": self._recording.file.bytes_written if self._recording.file is not None else None,
                "error": _describe(self._failure)}

    def _trail_segment(self, k: int, t: float, uav_pos: np.ndarray, target_pos: np.ndarray) -> None:
        """Log the segment from the previous trail point to this one; the viewer accumulates them."""
        import rerun as rr

        cur = (np.array(uav_pos, float), np.array(target_pos, float))
        if self._trail_prev is not None:
            self.rec.set_time("frame", sequence=k)
            self.rec.set_time("sim_time", duration=t)
            for path, prev, now in zip(paths.TRAILS, self._trail_prev, cur):
                self.rec.log(path, rr.LineStrips3D.from_fields(strips=[np.stack([prev, now])]))
        self._trail_prev = cur

    def _send_block(self, next_start: int) -> None:
        for rows in self._rows.values():
            rows.send(self.rec)
        self._block_start = next_start

    def flush(self) -> None:
        """Log everything queued so far and write it to the sinks (blocks; :class:`LogWriteError` on failure)."""
        self._encoder.drain()
        self._recording.flush()

    def close(self, error: str | None = None) -> None:
        """Finish the encoder, send the last block, log a divergence/interrupt event if any, close every sink.

        Raises
        ------
        LogWriteError
            The .rrd could not be written whole (unless :meth:`on_frame`
            already raised it).
        RuntimeError
            The encoder thread failed (likewise).
        """
        import rerun as rr

        if self._closed:
            return
        self._closed = True
        self._encoder.finish()
        self._send_block(self._block_start)
        if error:
            self.rec.log(paths.EVENTS, rr.TextLog(error, level="ERROR"))
        try:
            self._recording.close()
        except LogWriteError as exc:
            if self._failure is None:
                self._failure = exc
                raise
            return
        if self._encoder.error is not None and self._failure is None:
            self._failure = RuntimeError(f"rerun encoder thread failed: {self._encoder.error!r}")
            raise self._failure from self._encoder.error
        if self._encoder.frames_dropped:
            warnings.warn(f"rerun log: {self._encoder.frames_dropped} of {self._frames_seen} frames left out of the "
                          "log (the encoder fell behind)", stacklevel=2)


__all__ = ["RerunLogError", "RerunLogOptions", "RerunLogger", "RerunSinks", "VideoOptions", "VideoOptionsError",
           "LogWriteError"]
