"""One recorded frame: everything at the frame's exposure instant."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class FrameRow:
    """The state of one camera frame, all taken at its exposure time ``t``.

    The runner builds one per frame and hands it to the record (streamed to
    ``frames.csv``, folded into the summary's accumulators) and to the observer
    (the rerun adapter). Arrays are float64 and NaN where unknown.
    """

    k: int  # frame index, 0-based
    t: float  # exposure time, s (sim time)
    truth_box: np.ndarray  # (4,) projected ground-truth box, 1-based x, y, w, h, px
    visible: float  # visible fraction of the target, 0-1
    in_frame: bool  # true target centre inside the image
    target_pos: np.ndarray  # (3,) true target position, m (world)
    target_vel: np.ndarray  # (3,) true target velocity, m/s (world)
    target_yaw: float  # true target heading, rad
    tracked: bool  # the tracker produced a result for this frame
    track_box: np.ndarray  # (4,) tracker box for this frame, 1-based x, y, w, h, px (NaN if not tracked)
    score: float  # tracker's own score (PSRM for the CPCF family), NaN if not tracked
    confidence: float  # score mapped onto the loop's common confidence scale, NaN if not tracked
    h_k: float  # CPCF consistency weight, NaN when the tracker has none
    uav_pos: np.ndarray  # (3,) vehicle position, m (world)
    uav_vel: np.ndarray  # (3,) vehicle velocity, m/s (world)
    uav_rot: np.ndarray  # (3, 3) vehicle body-to-world rotation
    cam_pos: np.ndarray  # (3,) camera position, m (world)
    cam_rot: np.ndarray  # (3, 3) camera-to-world rotation (camera x right, y down, z forward)
    gimbal: np.ndarray  # (2,) pan, tilt joint angles, rad
    gimbal_rates: np.ndarray  # (2,) commanded pan, tilt rates, rad/s
    gimbal_errors: np.ndarray  # (2,) horizontal, vertical aim errors, rad
    target_est: np.ndarray  # (3,) flight stack's target position estimate, m (NaN before the first fix)
    target_vel_est: np.ndarray  # (3,) its velocity estimate, m/s
    setpoint_pos: np.ndarray  # (3,) position set-point, m
    mode: str  # flight-stack mode: "acquire", "chase", "search", ...
    lost: bool  # track declared lost
    standoff_error_m: float  # distance from the ideal chase position (true target state), m
    brightness: float  # mean intensity of the frame the tracker saw, 0-255
    render_s: float  # wall time to capture the frame, s
    truth_s: float  # wall time of the ground truth, s
    track_s: float  # wall time of the tracker update, s
    control_s: float  # wall time of the frame's control steps, s
    # age at the exposure of the newest tracker result the flight stack holds, s (onboard timing "compute" or
    # "measured" only; NaN before the first result)
    result_age_s: float = math.nan


def rotation_to_quat(rot: np.ndarray) -> np.ndarray:
    """(w, x, y, z) unit quaternion of a rotation matrix (3, 3)."""
    m = rot
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    return np.asarray(q)


_XYZ, _BOX = ("x", "y", "z"), ("x", "y", "w", "h")
_QUAT = ("qw", "qx", "qy", "qz")
# frames.csv: (FrameRow field, column names); rotations are written as quaternions, times in ms
CSV_LAYOUT: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("k", ("frame",)), ("t", ("t",)),
    ("truth_box", tuple(f"truth_{c}" for c in _BOX)), ("visible", ("visible",)), ("in_frame", ("in_frame",)),
    ("target_pos", tuple(f"target_{c}" for c in _XYZ)), ("target_vel", tuple(f"target_v{c}" for c in _XYZ)),
    ("target_yaw", ("target_yaw",)), ("tracked", ("tracked",)),
    ("track_box", tuple(f"track_{c}" for c in _BOX)), ("score", ("score",)), ("confidence", ("confidence",)),
    ("h_k", ("h_k",)),
    ("uav_pos", tuple(f"uav_{c}" for c in _XYZ)), ("uav_vel", tuple(f"uav_v{c}" for c in _XYZ)),
    ("uav_rot", tuple(f"uav_{c}" for c in _QUAT)),
    ("cam_pos", tuple(f"cam_{c}" for c in _XYZ)), ("cam_rot", tuple(f"cam_{c}" for c in _QUAT)),
    ("gimbal", ("pan", "tilt")), ("gimbal_rates", ("pan_rate", "tilt_rate")), ("gimbal_errors", ("err_h", "err_v")),
    ("target_est", tuple(f"est_{c}" for c in _XYZ)), ("target_vel_est", tuple(f"est_v{c}" for c in _XYZ)),
    ("setpoint_pos", tuple(f"sp_{c}" for c in _XYZ)), ("mode", ("mode",)), ("lost", ("lost",)),
    ("standoff_error_m", ("standoff_error_m",)), ("brightness", ("brightness",)),
    ("render_s", ("render_ms",)), ("truth_s", ("truth_ms",)), ("track_s", ("track_ms",)), ("control_s", ("control_ms",)),
)
CSV_COLUMNS: tuple[str, ...] = tuple(c for _, cols in CSV_LAYOUT for c in cols)
# appended when the tracker's computing time is modelled (onboard timing "compute" or "measured"): runs with
# "fixed" timing keep the columns above, byte for byte
ONBOARD_LAYOUT: tuple[tuple[str, tuple[str, ...]], ...] = (("result_age_s", ("result_age_s",)),)
ONBOARD_COLUMNS: tuple[str, ...] = CSV_COLUMNS + tuple(c for _, cols in ONBOARD_LAYOUT for c in cols)
_SECONDS = ("result_age_s", "standoff_error_m")  # written as they are (the other *_s fields are wall times, in ms)


def csv_columns(onboard: bool = False) -> tuple[str, ...]:
    """The ``frames.csv`` header (``onboard``: the run models the tracker's computing time)."""
    return ONBOARD_COLUMNS if onboard else CSV_COLUMNS


def _layout(onboard: bool):
    return CSV_LAYOUT + ONBOARD_LAYOUT if onboard else CSV_LAYOUT


def csv_values(row: FrameRow, onboard: bool = False) -> list:
    """The values of one ``frames.csv`` line, in :func:`csv_columns` order."""
    out: list = []
    for name, cols in _layout(onboard):
        v = getattr(row, name)
        if name.endswith("_rot"):
            out.extend(f"{x:.6f}" for x in rotation_to_quat(v))
        elif name.endswith("_s") and name not in _SECONDS:
            out.append(f"{1e3 * v:.3f}")
        elif isinstance(v, np.ndarray):
            out.extend(f"{x:.6g}" for x in v)
        elif isinstance(v, bool):
            out.append(int(v))
        elif isinstance(v, float):
            out.append(f"{v:.6g}" if name != "t" else f"{v:.6f}")
        else:
            out.append(v)
    return out


def row_values(row: FrameRow, onboard: bool = False) -> dict[str, float | int | bool | str]:
    """One frame's figures as plain Python values under the ``frames.csv`` column names.

    The same numbers as :func:`csv_values`, unrounded: rotations as
    quaternions, wall times in ms, booleans as ``bool``.
    """
    out: dict[str, float | int | bool | str] = {}
    for name, cols in _layout(onboard):
        v = getattr(row, name)
        if name.endswith("_rot"):
            out.update(zip(cols, (float(x) for x in rotation_to_quat(v))))
        elif name.endswith("_s") and name not in _SECONDS:
            out[cols[0]] = 1e3 * float(v)
        elif isinstance(v, np.ndarray):
            out.update(zip(cols, (float(x) for x in v)))
        elif isinstance(v, (bool, np.bool_)):
            out[cols[0]] = bool(v)
        elif isinstance(v, (float, np.floating)):
            out[cols[0]] = float(v)
        else:
            out[cols[0]] = v
    return out
