"""Camera jitter measured from the camera orientation at every physics step, in bounded memory."""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..sensors.degradation import small_rotation


class JitterMeter:
    """RMS camera jitter above ``cutoff_hz`` and its dominant frequency, streamed.

    Each sample's rotation relative to the previous one (camera frame) is
    accumulated into an angle path, which a 4th-order Butterworth high-pass
    filters with its state carried from segment to segment (no edge leakage,
    however long the run). The sum of squares of the filtered path gives the
    RMS; a Hann-windowed spectrum of each full segment, summed, names the
    dominant frequency. Memory is one segment.

    Parameters
    ----------
    dt : float
        Sample interval (the physics step), s.
    cutoff_hz : float
        Jitter is what lies above this frequency, Hz.
    segment : int
        Samples per segment (2048 at 1.2 kHz is 1.7 s).
    settle_s : float
        The filter's start-up transient, left out of the RMS, s.
    """

    def __init__(self, dt: float, cutoff_hz: float = 15.0, segment: int = 2048, settle_s: float = 0.25) -> None:
        self.dt, self.segment = dt, segment
        self._sos = signal.butter(4, cutoff_hz, btype="highpass", fs=1.0 / dt, output="sos")
        self._zi = None
        # rotations of the current segment, behind the last one of the previous segment (row 0)
        self._rots = np.empty((segment + 1, 3, 3))
        self._rots[0] = np.eye(3)
        self._started = False  # a previous rotation sits in row 0
        self._n = 0
        self._angle = np.zeros(3)
        self._steps = np.empty((segment + 1, 3))  # row 0: the running angle, then each sample's increment
        self._skip = int(round(settle_s / dt))
        self._seen = 0
        self._sq, self._count = 0.0, 0
        self._window = np.hanning(segment)[:, None]
        self._power = np.zeros(segment // 2 + 1)
        self._freqs = np.fft.rfftfreq(segment, dt)
        self._partial_hz: float | None = None

    def add(self, cam_rot: np.ndarray) -> None:
        """One camera-to-world rotation (3, 3)."""
        self.add_block(np.asarray(cam_rot, float)[None])

    def add_block(self, cam_rots: np.ndarray) -> None:
        """Consecutive camera-to-world rotations (n, 3, 3), oldest first (copied: the caller may reuse the array)."""
        done = 0
        while done < len(cam_rots):
            take = min(len(cam_rots) - done, self.segment - self._n)
            self._rots[1 + self._n:1 + self._n + take] = cam_rots[done:done + take]
            self._n += take
            done += take
            if self._n == self.segment:
                self._fold(self._path(self._n))
                self._n = 0

    def _path(self, n: int) -> np.ndarray:
        """The angle path (n, 3), deg, of the ``n`` buffered rotations; moves the last one to row 0.

        Each increment is the small rotation from one sample to the next in
        the camera frame (``prev.T @ cur``), summed in order onto the running
        angle (the first sample of a run adds nothing).
        """
        rots, steps = self._rots[:n + 1], self._steps[:n + 1]
        steps[0] = self._angle
        rel = np.matmul(rots[:-1].transpose(0, 2, 1), rots[1:])
        steps[1:] = np.degrees(small_rotation(rel))
        if not self._started:
            steps[1] = 0.0
            self._started = True
        path = np.cumsum(steps, axis=0)[1:]
        self._angle = path[-1].copy()
        self._rots[0] = rots[n]
        return path

    def _fold(self, path: np.ndarray) -> None:
        if self._zi is None:  # start the filter at rest on the first sample
            self._zi = signal.sosfilt_zi(self._sos)[:, :, None] * path[0][None, None, :]
        high, self._zi = signal.sosfilt(self._sos, path, axis=0, zi=self._zi)
        skip = max(self._skip - self._seen, 0)
        self._seen += len(path)
        self._sq += float(np.sum(high[skip:] ** 2))
        self._count += max(len(path) - skip, 0)
        if len(path) == self.segment:
            self._power += np.sum(np.abs(np.fft.rfft(high * self._window, axis=0)) ** 2, axis=1)
        else:
            spec = np.sum(np.abs(np.fft.rfft(high * np.hanning(len(path))[:, None], axis=0)) ** 2, axis=1)
            if not self._power.any() and spec.any():  # a run shorter than a segment names its own peak
                self._partial_hz = float(np.fft.rfftfreq(len(path), self.dt)[int(np.argmax(spec))])

    def result(self) -> tuple[float | None, float | None]:
        """(RMS jitter in deg, dominant frequency in Hz), or (None, None) with too few samples."""
        if self._n >= 64:
            self._fold(self._path(self._n))
            self._n = 0
        if self._count == 0:
            return None, None
        rms = float(np.sqrt(self._sq / self._count))
        hz = float(self._freqs[int(np.argmax(self._power))]) if self._power.any() else self._partial_hz
        return rms, hz
