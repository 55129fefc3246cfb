"""What a closed-loop run records: each frame streamed to ``frames.csv``, the summary from running accumulators."""

from __future__ import annotations

import csv
import io
import math
import os
from array import array
from pathlib import Path

import numpy as np

from scenes.config import SceneConfig
from tracker.benchmark.metrics import PRECISION_THRESHOLD_PX, SUCCESS_THRESHOLDS, overlaps

from ..sensors.camera import Intrinsics
from .frame_row import FrameRow, csv_columns, csv_values

VISIBLE_MIN = 0.1  # frames whose visible fraction is below this are not scored for tracking


class RecordWriteError(OSError):
    """``frames.csv`` could not be written (a full disk, a file size limit); ``filename`` names it.

    The file keeps every complete row written before the failure, and the
    frame whose row failed is not counted in the summary either.
    """


class _RowFile:
    """An append-only CSV file written one whole row at a time, never left with a torn last line.

    Each row goes to the file in one unbuffered write, so a killed run keeps
    every finished row; when a write fails (ENOSPC, EFBIG) the file is cut
    back to the last complete row and :class:`RecordWriteError` names it.
    """

    def __init__(self, path: Path, header) -> None:
        self.path = path
        self._text = io.StringIO(newline="")
        self._writer = csv.writer(self._text)
        self._size = 0  # bytes of complete rows on disk
        try:
            self._fh = open(path, "wb", buffering=0)
        except OSError as exc:
            raise RecordWriteError(exc.errno, exc.strerror, str(path)) from None
        try:
            self.write(header)
        except RecordWriteError:
            self._fh.close()
            path.unlink(missing_ok=True)  # not even the header fits: leave no empty file
            raise

    def write(self, values) -> None:
        self._text.seek(0)
        self._text.truncate()
        self._writer.writerow(values)
        data = memoryview(self._text.getvalue().encode())
        try:
            done = 0
            while done < len(data):
                done += self._fh.write(data[done:])
        except OSError as exc:
            try:
                os.ftruncate(self._fh.fileno(), self._size)  # drop the partial row (and free its blocks)
            except OSError:
                pass
            raise RecordWriteError(exc.errno, exc.strerror, str(self.path)) from None
        self._size += len(data)

    def close(self) -> None:
        self._fh.close()


def _center_error(a: np.ndarray, b: np.ndarray) -> float:
    """OTB centre distance, px; inf when the tracker's box ``a`` is not finite or has w <= 0 or h <= 0 (a
    degenerate box is a failed frame, as in :func:`tracker.benchmark.metrics.center_errors`)."""
    if not (a[2] > 0 and a[3] > 0):
        return math.inf
    e = math.hypot(a[0] + (a[2] - 1) / 2 - b[0] - (b[2] - 1) / 2, a[1] + (a[3] - 1) / 2 - b[1] - (b[3] - 1) / 2)
    return e if math.isfinite(e) else math.inf


class RunRecord:
    """Streams the frames of one run and keeps only what the summary needs.

    Each :class:`FrameRow` is written to ``frames_csv`` (when given) in one
    unbuffered write, so a killed run keeps every finished frame; the summary
    comes from running sums and a few per-frame floats (tracking and render
    times, box diagonals) that medians and percentiles need.

    Parameters
    ----------
    cfg : SceneConfig
    tracker : str
    deterministic : bool
        False when results depend on this machine (``onboard.timing = "measured"``, or a tracker that cannot be
        seeded).
    n_planned : int
    intrinsics : Intrinsics
    frames_csv : Path, optional
    """

    def __init__(self, cfg: SceneConfig, tracker: str, deterministic: bool, n_planned: int, intrinsics: Intrinsics,
                 frames_csv: Path | None = None) -> None:
        self.cfg, self.tracker, self.deterministic, self.n_planned = cfg, tracker, deterministic, n_planned
        self.tracker_features: list[str] = []  # the features the tracker ran on (gray + fHOG without a CN table)
        self.intrinsics = intrinsics
        # onboard timing "compute"/"measured": the timing model's description (sim.loop.onboard), set by the runner;
        # summary.json gets an "onboard" section and frames.csv a result_age_s column. None ("fixed"): neither.
        self._onboard_cols = cfg.onboard.timing != "fixed"
        self.onboard: dict | None = None
        self._tracked = 0
        self._ages = array("d")
        self.events: list[dict] = []
        self.error: str | None = None
        self.strike: dict | None = None  # what the vehicle struck (Strike.as_dict), when a strike ended the run
        self.wall_seconds = self.physics_seconds = 0.0
        self.jitter_rms_deg: float | None = None  # camera jitter above 15 Hz, deg RMS (vibration runs)
        self.jitter_hz: float | None = None  # its dominant frequency, Hz
        self.n = 0
        self.last: FrameRow | None = None
        self._scored = self._prec = self._ce_n = 0
        self._ce_sum = 0.0
        self._succ = np.zeros(len(SUCCESS_THRESHOLDS), np.int64)
        self._in_frame = self._lost = self._occluded = self._bright_n = 0
        self._offset_sq = self._standoff_sq = self._rate_sq = self._bright = 0.0
        self._offset_n = self._standoff_n = 0
        self._max_tilt = 0.0
        self._min_visible = math.inf
        self._hidden = 0  # frames with the target's box in the image but less than VISIBLE_MIN of it visible
        self._min_visible_in_view = math.inf
        self._bearing: float | None = None
        self._bearing_lo = self._bearing_hi = 0.0
        self._split = {"render": 0.0, "truth": 0.0, "track": 0.0, "control": 0.0}
        self._track_times, self._render_times, self._diag = array("d"), array("d"), array("d")
        self._csv: _RowFile | None = None
        if frames_csv is not None:
            frames_csv.parent.mkdir(parents=True, exist_ok=True)
            self._csv = _RowFile(frames_csv, csv_columns(self._onboard_cols))

    def __len__(self) -> int:
        return self.n

    @property
    def in_frame_ratio(self) -> float:
        return self._in_frame / self.n if self.n else math.nan

    def add(self, row: FrameRow) -> None:
        """Stream one frame to ``frames.csv``, then fold it into the summary.

        Raises
        ------
        RecordWriteError
            The row could not be written; the frame is not counted.
        """
        if self._csv is not None:
            self._csv.write(csv_values(row, self._onboard_cols))
        self.n += 1
        self.last = row
        truth, track = row.truth_box, row.track_box
        truth_ok = bool(np.all(np.isfinite(truth)) and truth[2] > 0 and truth[3] > 0)
        visible = row.visible if math.isfinite(row.visible) else 1.0
        if row.tracked and truth_ok and visible >= VISIBLE_MIN:
            self._scored += 1
            ce = _center_error(track, truth)
            self._prec += ce <= PRECISION_THRESHOLD_PX
            if math.isfinite(ce):
                self._ce_sum += ce
                self._ce_n += 1
            self._succ += overlaps(track[None], truth[None])[0] > SUCCESS_THRESHOLDS
        if row.in_frame:
            self._in_frame += 1
            K = self.intrinsics
            off = math.hypot(truth[0] - 1 + truth[2] / 2 - K.cx, truth[1] - 1 + truth[3] / 2 - K.cy)
            if math.isfinite(off):
                self._offset_sq += off * off
                self._offset_n += 1
        if math.isfinite(row.standoff_error_m):
            self._standoff_sq += row.standoff_error_m**2
            self._standoff_n += 1
        self._lost += bool(row.lost)
        self._rate_sq += float(np.sum(np.degrees(row.gimbal_rates) ** 2))
        self._max_tilt = max(self._max_tilt, math.degrees(math.acos(max(-1.0, min(1.0, float(row.uav_rot[2, 2]))))))
        if math.isfinite(row.visible):
            self._min_visible = min(self._min_visible, row.visible)
            if truth_ok:  # occlusion, not the target leaving the image
                self._min_visible_in_view = min(self._min_visible_in_view, row.visible)
                self._hidden += row.visible < VISIBLE_MIN
        self._occluded += visible < 0.5
        if math.isfinite(row.brightness):
            self._bright += row.brightness
            self._bright_n += 1
        rel = row.uav_pos[:2] - row.target_pos[:2]
        b = math.atan2(rel[1], rel[0])
        if self._bearing is None:
            self._bearing = b
        else:  # unwrapped bearing of the vehicle around the target
            self._bearing += math.remainder(b - self._bearing, 2 * math.pi)
        self._bearing_lo, self._bearing_hi = min(self._bearing_lo, self._bearing), max(self._bearing_hi, self._bearing)
        if self.n == 1:
            self._bearing_lo = self._bearing_hi = self._bearing
        if truth_ok:
            self._diag.append(math.hypot(truth[2], truth[3]))
        if row.tracked:
            self._tracked += 1
            self._track_times.append(row.track_s)
        if math.isfinite(row.result_age_s):
            self._ages.append(row.result_age_s)
        self._render_times.append(row.render_s)
        for key in self._split:
            self._split[key] += getattr(row, f"{key}_s")

    def add_event(self, event: dict) -> None:
        self.events.append(event)

    def close(self) -> None:
        """Close ``frames.csv`` (idempotent)."""
        if self._csv is not None:
            self._csv.close()
            self._csv = None

    def summary(self) -> dict:
        """The ``summary.json`` content (key names are read by downstream tools)."""
        return summarise(self)


def _scale_ratio(diag) -> float | None:
    """Largest over smallest target box diagonal seen (95th/5th percentiles), or None."""
    diag = np.asarray(diag, float)
    if diag.size < 2:
        return None
    lo, hi = np.percentile(diag, [5, 95])
    return float(hi / lo) if lo > 0 else None


def _none_if_nan(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def summarise(rec: RunRecord) -> dict:
    """The ``summary.json`` content of a record."""
    cfg, n = rec.cfg, rec.n
    if rec._scored:
        tracking = {"precision": rec._prec / rec._scored, "auc": float(np.mean(rec._succ / rec._scored)),
                    "mean_center_error_px": rec._ce_sum / rec._ce_n if rec._ce_n else math.inf}
    else:
        tracking = {"precision": None, "auc": None, "mean_center_error_px": None}
    tracking["scored_frames"] = rec._scored  # frames the scores above are over (a sweep rescales crashed runs)
    dt = 1.0 / cfg.rates.camera_hz
    losses = [e for e in rec.events if e["kind"] == "lost"]
    sim_s = n * dt
    render_med = float(np.median(rec._render_times)) if len(rec._render_times) else 0.0
    track_med = float(np.median(rec._track_times)) if len(rec._track_times) else 0.0
    split = {**rec._split, "physics": rec.physics_seconds}
    summary = {
        "scene": cfg.name,
        "tracker": rec.tracker,
        "seed": cfg.seed,
        "deterministic": rec.deterministic,
        "tracker_features": list(rec.tracker_features),
        "versions": {},
        "tracking": tracking,
        "closed_loop": {
            "in_frame_ratio": rec._in_frame / n if n else None,
            "center_offset_rms_px": math.sqrt(rec._offset_sq / rec._offset_n) if rec._offset_n else None,
            "standoff_error_rms_m": math.sqrt(rec._standoff_sq / rec._standoff_n) if rec._standoff_n else None,
            "track_losses": len(losses),
            "recoveries": sum(e["kind"] == "recovered" for e in rec.events),
            "lost_seconds": rec._lost * dt,
            "time_to_first_loss_s": losses[0]["t"] if losses else None,
        },
        "effort": {
            "gimbal_rate_rms_dps": math.sqrt(rec._rate_sq / n) if n else None,
            "max_tilt_deg": rec._max_tilt if n else None,
        },
        "runtime": {
            "sim_seconds": sim_s,
            "wall_seconds": rec.wall_seconds,
            "realtime_factor": sim_s / rec.wall_seconds if rec.wall_seconds > 0 else None,
            "tracker_fps": 1.0 / track_med if track_med > 0 else None,
            "render_fps": 1.0 / render_med if render_med > 0 else None,
            "physics_seconds": rec.physics_seconds,
            "split_seconds": split,
        },
        "disturbances": {
            "camera_jitter_rms_deg": rec.jitter_rms_deg,
            "jitter_dominant_hz": rec.jitter_hz,
            "min_visible_fraction": rec._min_visible if math.isfinite(rec._min_visible) else None,
            "occluded_fraction": rec._occluded / n if n else None,
            # frames in view but under the scoring threshold: the target hidden by something, not out of the image
            "hidden_fraction": rec._hidden / n if n else None,
            "min_visible_in_view": rec._min_visible_in_view if math.isfinite(rec._min_visible_in_view) else None,
            "scale_ratio": _scale_ratio(rec._diag),
            "mean_brightness": rec._bright / rec._bright_n if rec._bright_n else None,
            "orbit_angle_deg": math.degrees(rec._bearing_hi - rec._bearing_lo) if n else None,
        },
        "frames": n,
        "frames_planned": rec.n_planned,
        "events": rec.events,
        "error": rec.error,
    }
    if rec.strike is not None:  # only then: the summaries of runs that struck nothing keep their keys
        summary["strike"] = dict(rec.strike)
    for section in ("tracking", "closed_loop", "effort", "runtime", "disturbances"):
        summary[section] = {k: _none_if_nan(v) for k, v in summary[section].items()}
    if rec.onboard is not None:  # "fixed" timing adds no key: summaries of earlier runs compare equal
        summary["onboard"] = {**rec.onboard, "frames_tracked": rec._tracked, "frames_skipped": n - rec._tracked,
                              "median_result_age_s": float(np.median(rec._ages)) if len(rec._ages) else None}
    return summary
