"""Small-vector arithmetic on Python floats that is bit-identical to the numpy formulas it replaces.

A control step works on 2- and 3-vectors, where numpy's per-call overhead
(microseconds) dwarfs the arithmetic. These helpers do the same IEEE
operations in the same order as the numpy calls they stand for, so a
controller rewritten with them gives the same bits:

- elementwise ``+ - * /`` and comparisons are single roundings either way;
- a norm stays the square root of numpy's ``dot`` (what ``np.linalg.norm``
  computes for a vector: the BLAS dot's own summation order);
- a hypotenuse stays ``np.hypot`` (libm's; ``math.hypot`` may differ in the
  last bit);
- a cross product is ``np.cross``'s three products-minus-products;
- matrix products stay numpy's ``matmul``.
"""

from __future__ import annotations

import math

import numpy as np

hypot = np.hypot  # libm's hypot, as np.hypot on arrays computes it


def floats(v) -> list[float]:
    """A small vector's elements as Python floats (exact)."""
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a float vector: the square root of its numpy ``dot`` with itself."""
    return math.sqrt(v.dot(v))


def norm3(x: float, y: float, z: float) -> float:
    """``np.linalg.norm`` of the vector (x, y, z)."""
    v = np.array((x, y, z))
    return math.sqrt(v.dot(v))


def cross3(ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> tuple[float, float, float]:
    """a x b as ``np.cross`` computes it for 3-vectors (each component one product minus another)."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float: NaN passes, and a value equal to a bound is kept (so -0.0 stays -0.0 at 0.0)."""
    return lo if x < lo else hi if x > hi else x
