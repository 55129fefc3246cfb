"""The highest obstacle under a straight path: the safety envelope's clearance query, on Python floats."""

from __future__ import annotations

import numpy as np


class PathFloor:
    """The highest roof under sample points of a straight horizontal path, as ``Airspace.floor`` gives it.

    :meth:`SafetyEnvelope.min_altitude <controllers.safety.SafetyEnvelope.min_altitude>`
    asks this twice every control step. The array formula (every sample
    point against every inflated footprint) costs tens of microseconds of
    numpy overhead for a dozen buildings; here the points are the same
    floating-point values, and only the footprints that overlap their
    bounding box are tested, with the same comparisons, so the result is
    bit-identical to ``airspace.floor(points, margin_m).max()``.

    Parameters
    ----------
    footprints : ndarray, shape (N, 4)
        Building footprints x_min, x_max, y_min, y_max, m.
    roofs : ndarray, shape (N,)
        Building heights, m (finite, >= 0).
    margin_m : float
        Margin around each footprint that counts as the building, m.
    samples : ndarray, shape (S,)
        Fractions along the path where it is sampled (0 = start, 1 = end).
    """

    def __init__(self, footprints: np.ndarray, roofs: np.ndarray, margin_m: float, samples: np.ndarray) -> None:
        f = np.asarray(footprints, float).reshape(-1, 4)
        # the inflated footprints as Airspace.floor computes them (the same subtraction and addition)
        self._boxes = list(zip((f[:, 0] - margin_m).tolist(), (f[:, 1] + margin_m).tolist(),
                               (f[:, 2] - margin_m).tolist(), (f[:, 3] + margin_m).tolist(),
                               np.asarray(roofs, float).tolist()))
        self._samples = np.asarray(samples, float).tolist()

    def highest(self, start_xy, end_xy) -> float:
        """Highest roof under the samples of the path from ``start_xy`` to ``end_xy`` (2,), m; 0 where none."""
        sx, sy = float(start_xy[0]), float(start_xy[1])
        dx, dy = float(end_xy[0]) - sx, float(end_xy[1]) - sy
        xs = [sx + t * dx for t in self._samples]
        ys = [sy + t * dy for t in self._samples]
        x_lo, x_hi, y_lo, y_hi = min(xs), max(xs), min(ys), max(ys)
        # the maximum of the array formula's (points, footprints) table of "roof if inside else 0": with roofs
        # >= 0, the highest roof of a footprint that holds a point, or 0
        best = 0.0
        for bx0, bx1, by0, by1, roof in self._boxes:
            if roof <= best or bx0 > x_hi or bx1 < x_lo or by0 > y_hi or by1 < y_lo:
                continue  # cannot raise the maximum, or no point can be inside
            for x, y in zip(xs, ys):
                if x >= bx0 and x <= bx1 and y >= by0 and y <= by1:
                    best = roof
                    break
        return best
