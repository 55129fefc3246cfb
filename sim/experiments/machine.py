"""How this machine computes floating point: a fingerprint that says when a bit-identical replay can be expected.

Runs are bit-identical for the same scene, seed and tracker *on one kind of
machine*. Across machines the libraries may take other code paths for the same
call (numpy's and OpenCV's SIMD dispatch, numba compiling for the host CPU),
and the closed loop amplifies a last-bit difference into other numbers. The
fingerprint hashes the results of fixed computations through those paths; two
machines with the same fingerprint compute the same bits there.

``python -m sim.experiments.machine OUT`` writes ``OUT/platform.json`` for a
study folder whose runs were made on this machine (a sweep writes it itself).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import platform as _platform
import sys
from pathlib import Path

import numpy as np

FILE = "platform.json"


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def _numpy_part() -> str:
    out = []
    for dtype in (np.float64, np.float32):
        x = np.linspace(-20.0, 20.0, 4099, dtype=dtype)
        out += [np.exp(x), np.log1p(np.abs(x)), np.sin(x), np.cos(x), np.tanh(x), np.arctan2(x, x[::-1]),
                np.sqrt(np.abs(x)), np.array([x.sum(), (x * x[::-1]).sum()], dtype)]
    m = np.linspace(0.0, 1.0, 64 * 64).reshape(64, 64)
    out += [m @ m.T, np.fft.fft2(m)]
    return _digest(*out)


def _opencv_part() -> str:
    import cv2

    rng = np.random.default_rng(20201025)
    img = rng.integers(0, 256, (97, 131, 3), dtype=np.uint8)
    f = rng.standard_normal((64, 64)).astype(np.float32)
    return _digest(cv2.resize(img, (67, 45), interpolation=cv2.INTER_AREA),
                   cv2.resize(img, (211, 157), interpolation=cv2.INTER_LINEAR),
                   cv2.GaussianBlur(f, (7, 7), 1.3), cv2.dft(f, flags=cv2.DFT_COMPLEX_OUTPUT),
                   cv2.cvtColor(img, cv2.COLOR_BGR2HSV), cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))


def _accumulate(x: np.ndarray) -> np.ndarray:
    """The shapes of the trackers' numba kernels: exp, sqrt and multiply-add accumulations."""
    acc = np.empty_like(x)
    s = 0.0
    for i in range(x.size):
        s = s * 0.999 + np.exp(-x[i] * x[i]) * np.sqrt(abs(x[i]) + 1.0)
        acc[i] = s
    return acc


def _numba_part() -> str:
    from numba import njit

    kernel = njit(cache=True)(_accumulate)  # compiled for this CPU, cached on disk like the trackers' kernels
    return _digest(kernel(np.linspace(-4.0, 4.0, 2049)))


def fingerprint() -> dict:
    """This machine's floating-point fingerprint and what it runs on (measured once per process).

    Returns
    -------
    dict
        ``numeric``: one hash per library path (``numpy``, ``opencv``,
        ``numba``); machines with equal ``numeric`` compute the same bits
        there. ``machine``: CPU architecture, Python and library versions,
        for the reader (not compared). A copy the caller may change.
    """
    return copy.deepcopy(_measure())


@functools.cache
def _measure() -> dict:
    import cv2
    import numba

    try:
        import mujoco
        mujoco_version = mujoco.__version__
    except ImportError:
        mujoco_version = None
    return {"numeric": {"numpy": _numpy_part(), "opencv": _opencv_part(), "numba": _numba_part()},
            "machine": {"arch": _platform.machine(), "cpu": _cpu_model(), "python": _platform.python_version(),
                        "numpy": np.__version__, "opencv": cv2.__version__, "numba": numba.__version__,
                        "mujoco": mujoco_version}}


FFT_SHAPE = (42, 50, 50)  # CPCF's sample on a 200 px search region: 42 feature channels of 50 x 50 cells


def fft_reference_ms(repeats: int = 300) -> float:
    """This machine's FFT time: the median wall time of one single-threaded ``scipy.fft.rfft2`` of a
    :data:`FFT_SHAPE` float32 array (the transform CPCF runs three times a frame), ms.

    Speed figures quote it so that a reader can scale them to another machine.
    """
    import time

    from scipy import fft as sfft

    x = np.random.default_rng(0).standard_normal(FFT_SHAPE).astype(np.float32)
    sfft.rfft2(x, workers=1)
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        sfft.rfft2(x, workers=1)
        times[i] = time.perf_counter() - t0
    return float(1e3 * np.median(times))


def speed_context() -> str:
    """One line for a speed benchmark's output: the load average and the machine's FFT time."""
    import os

    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    return (f"load average {load}; FFT reference (rfft2 {'x'.join(map(str, FFT_SHAPE))} float32, one thread) "
            f"{fft_reference_ms():.3f} ms; {_cpu_model() or _platform.machine()}")


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return _platform.processor() or None


def read(out: str | Path) -> dict | None:
    """The fingerprint recorded in a study folder, or None when it has none (or an unreadable one)."""
    try:
        data = json.loads((Path(out) / FILE).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and isinstance(data.get("numeric"), dict) else None


def record(out: str | Path) -> tuple[dict, dict | None]:
    """Write this machine's fingerprint to ``out/platform.json`` unless one is there.

    Returns
    -------
    (current, recorded)
        This machine's fingerprint, and the one found already (None when
        this call wrote it). A caller compares their ``numeric`` parts.
    """
    current = fingerprint()
    recorded = read(out)
    if recorded is None:
        path = Path(out) / FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(current, indent=1, sort_keys=True) + "\n")
    return current, recorded


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m sim.experiments.machine OUT", file=sys.stderr)
        return 2
    current, recorded = record(argv[0])
    if recorded is not None and recorded["numeric"] != current["numeric"]:
        print(f"{Path(argv[0]) / FILE}: recorded on a machine that computes differently from this one; kept",
              file=sys.stderr)
        return 1
    print(json.dumps(current, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
