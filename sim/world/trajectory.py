"""Kinematic target trajectories: splines with speed profiles and road-network random walks."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_SAMPLE_M = 0.05  # spline sampling step, m
_TIME_STEP_S = 0.01  # speed integration step, s


def catmull_rom(points: np.ndarray, closed: bool, step_m: float = _SAMPLE_M) -> np.ndarray:
    """Dense centripetal Catmull-Rom curve through ``points`` (N, D); returns (M, D)."""
    return catmull_rom_segments(points, closed, step_m)[0]


def catmull_rom_segments(points: np.ndarray, closed: bool, step_m: float = _SAMPLE_M) -> tuple[np.ndarray, np.ndarray]:
    """:func:`catmull_rom` plus, per sample, the segment it lies on.

    Returns
    -------
    curve : ndarray, shape (M, D)
    segment : ndarray of int, shape (M,)
        ``i`` for samples between ``points[i]`` and ``points[i + 1]`` (the
        closing segment of a closed curve is ``N - 1``); the final sample
        belongs to the last segment.
    """
    pts = np.asarray(points, np.float64)
    if closed:
        ext = np.vstack([pts[-1], pts, pts[0], pts[1]])
    else:
        ext = np.vstack([2 * pts[0] - pts[1], pts, 2 * pts[-1] - pts[-2]])
    out, segment = [], []
    for i in range(len(ext) - 3):
        p0, p1, p2, p3 = ext[i:i + 4]
        t0 = 0.0
        t1 = t0 + max(np.linalg.norm(p1 - p0), 1e-6) ** 0.5
        t2 = t1 + max(np.linalg.norm(p2 - p1), 1e-6) ** 0.5
        t3 = t2 + max(np.linalg.norm(p3 - p2), 1e-6) ** 0.5
        n = max(int(np.linalg.norm(p2 - p1) / step_m), 2)
        t = np.linspace(t1, t2, n, endpoint=False)[:, None]
        a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
        a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
        a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
        b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
        b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
        out.append((t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2)
        segment.append(np.full(n, i, np.int64))
    out.append(pts[:1] if closed else pts[-1:])
    segment.append(np.array([len(segment) - 1], np.int64))
    return np.vstack(out), np.concatenate(segment)


@dataclass(frozen=True)
class TargetState:
    """Kinematic state of a target at one instant (world frame, SI units)."""

    position: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) m/s
    yaw: float  # heading, rad
    speed: float  # m/s


class PathTrajectory:
    """Motion along a dense polyline with a precomputed arc length s(t).

    Parameters
    ----------
    curve : ndarray, shape (M, 3)
        Dense path, m.
    closed : bool
        Wrap around at the end instead of stopping.
    s_of_t : ndarray, shape (K,)
        Arc length at times ``k * _TIME_STEP_S``, m.
    """

    def __init__(self, curve: np.ndarray, closed: bool, s_of_t: np.ndarray) -> None:
        seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
        self.curve = curve
        self._curve = curve
        self._s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self._s[-1])
        self.closed = closed
        self._s_of_t = s_of_t
        tangent = np.gradient(curve, axis=0)
        self._yaw = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        self._dir = tangent / np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)

    @property
    def driven_length(self) -> float:
        """Arc length the target covers within its time profile (at most the path's length), m."""
        return min(float(self._s_of_t[-1]), self.length)

    def _arc(self, t: float) -> tuple[float, float]:
        k = t / _TIME_STEP_S
        i = min(max(math.floor(k), 0), len(self._s_of_t) - 2)  # scalar clips: np.clip costs microseconds
        f = min(max(k - i, 0.0), 1.0) if k < len(self._s_of_t) - 1 else 1.0
        s = (1 - f) * self._s_of_t[i] + f * self._s_of_t[i + 1]
        v = (self._s_of_t[i + 1] - self._s_of_t[i]) / _TIME_STEP_S
        return float(s), float(v)

    def state(self, t: float) -> TargetState:
        """State at time ``t`` seconds."""
        s, v = self._arc(t)
        if self.closed:
            s = s % self.length
        elif s >= self.length:
            s, v = self.length, 0.0
        i = min(max(int(np.searchsorted(self._s, s, side="right")) - 1, 0), len(self._s) - 2)
        f = (s - self._s[i]) / max(self._s[i + 1] - self._s[i], 1e-12)
        pos = (1 - f) * self._curve[i] + f * self._curve[i + 1]
        yaw = float((1 - f) * self._yaw[i] + f * self._yaw[i + 1])
        return TargetState(position=pos, velocity=v * self._dir[i], yaw=yaw, speed=v)


def s_from_time_profile(knots: tuple[tuple[float, float], ...], duration_s: float) -> np.ndarray:
    """Arc length sampled every 10 ms for a piecewise-linear speed-vs-time profile."""
    t = np.arange(0.0, duration_s + 1.0, _TIME_STEP_S)
    kt = np.array([k[0] for k in knots], float)
    kv = np.array([k[1] for k in knots], float)
    v = np.interp(t, kt, kv)
    return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * _TIME_STEP_S)])


def s_from_curvature(curve: np.ndarray, cruise: float, turn: float, accel: float, duration_s: float) -> np.ndarray:
    """Arc length every 10 ms for a vehicle that slows to ``turn`` m/s in bends.

    The speed limit along the path drops where the heading changes fast, and
    the speed follows it with at most ``accel`` m/s^2.
    """
    seg = np.linalg.norm(np.diff(curve[:, :2], axis=0), axis=1)
    s_curve = np.concatenate([[0.0], np.cumsum(seg)])
    tangent = np.gradient(curve[:, :2], axis=0)
    yaw = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    window = max(int(6.0 / _SAMPLE_M), 1)
    dyaw = np.abs(np.convolve(np.gradient(yaw), np.ones(2 * window + 1), mode="same"))
    limit = np.where(dyaw > 0.3, turn, cruise)
    steps = int((duration_s + 1.0) / _TIME_STEP_S)
    s = np.empty(steps + 1)
    s[0], v = 0.0, 0.0
    for k in range(steps):
        lim = float(np.interp(s[k] + 4.0, s_curve, limit))  # look 4 m ahead to brake in time
        v = min(lim, v + accel * _TIME_STEP_S) if v < lim else max(lim, v - accel * _TIME_STEP_S)
        s[k + 1] = min(s[k] + v * _TIME_STEP_S, s_curve[-1])
    return s


def offset_right(points: np.ndarray, offset: float) -> np.ndarray:
    """Shift a polyline (N, 2) to the right of its travel direction by ``offset`` m (miter joins)."""
    pts = np.asarray(points, float)
    d = np.diff(pts, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    normals = np.stack([d[:, 1], -d[:, 0]], axis=1)
    out = np.empty_like(pts)
    out[0] = pts[0] + offset * normals[0]
    out[-1] = pts[-1] + offset * normals[-1]
    for i in range(1, len(pts) - 1):
        n = normals[i - 1] + normals[i]
        n /= max(np.linalg.norm(n), 1e-9)
        cos_half = max(float(n @ normals[i]), 0.3)
        out[i] = pts[i] + offset / cos_half * n
    return out


def round_corners(points: np.ndarray, radius: float, right_radius: float | None = None) -> np.ndarray:
    """Insert points before and after each interior corner so a spline turns smoothly.

    Left turns are rounded with ``radius``, right turns with
    ``right_radius`` (default the same): in the right-hand lane a right turn
    hugs the inner kerb, so it must be tighter to stay on the asphalt.
    """
    pts = [points[0]]
    for i in range(1, len(points) - 1):
        a, b, c = points[i - 1], points[i], points[i + 1]
        da = (a - b) / max(np.linalg.norm(a - b), 1e-9)
        dc = (c - b) / max(np.linalg.norm(c - b), 1e-9)
        if abs(float(da @ dc)) > 0.99:  # straight through
            pts.append(b)
            continue
        v1, v2 = b - a, c - b
        right_turn = v1[0] * v2[1] - v1[1] * v2[0] < 0
        wanted = right_radius if (right_turn and right_radius is not None) else radius
        r = min(wanted, 0.45 * np.linalg.norm(a - b), 0.45 * np.linalg.norm(c - b))
        pts.extend([b + da * r, b + dc * r])
    pts.append(points[-1])
    return np.asarray(pts)
