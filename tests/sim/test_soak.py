"""Soak: 3000 frames at 160x120 through the rerun logger keep memory flat and the log linear.

The logger is fed by a driver that plays the closed loop's part without
rendering or tracking (3000 rendered CPCF frames take minutes on two shared
cores): a real World for the static scene, FrameRows moving along a path,
distinct noise images and tracker maps every frame. It runs in a fresh
interpreter (``tests/sim/soak_child.py``), so rerun loads when the logger
starts its recording, as in ``uavtrack run``, and the allocator setting
measured is the one the recording start makes. RSS is sampled every 100
frames (after a flush) after a 1000-frame warm-up and its Theil-Sen slope
bounded; with glibc's free heap handed back before each sample and the largest single step taken out, the bound is 1.0 MB per 1000 frames, which the old logger's growth
(issue 14: ~5 kB a frame with the log on) and rerun's default allocator
setting (~2-2.5 MB per 1000 frames here) both exceed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks.memory import theil_sen_slope
from tests.sim.soak_child import N_FRAMES

pytestmark = pytest.mark.rendering  # the World's textures; no frame is rendered

# The AV1 path settles over its first ~1000 frames (measured here, 3 runs each: the slope from frame 500 reads
# 0.82-0.89 MB per 1000 frames, from 1000 0.63-0.65, from 1500 0.43-0.57, and a 6000-frame run from 500 0.60-0.70;
# the encoder alone is flat, 0.0): a growth that slows is buffers filling, not a leak, so the window starts at 1000.
WARMUP = 1000
# 1 kB a frame. Measured in issue 17 (JPEG frames then, window from frame 500): steady growth 0.40-0.53 MB per
# 1000 frames, with about one run in three also jumping once by 1.4-2.1 MB at a random frame (an allocator
# segment); with the largest single step taken out every run read 0.40-0.62, and a leak keeps its slope (it grows
# in every interval): an injected 1.0, 1.5 and 5 kB a frame read 1.51, 2.12 and 5.74. With AV1 frames and the
# window from frame 1000 the runs read 0.63-0.65, so a 1 kB a frame leak still reads about 1.6.
MAX_SLOPE_MB_PER_1000 = 1.0


def slope_without_largest_step(frames: np.ndarray, rss_mb: np.ndarray) -> float:
    """Theil-Sen slope of ``rss_mb`` over ``frames`` with its largest single increment replaced by the median one.

    Parameters
    ----------
    frames : ndarray, shape (N,)
        Frame counts at the samples.
    rss_mb : ndarray, shape (N,)
        Resident set size at each, MB.

    Returns
    -------
    float
        MB per frame.
    """
    steps = np.diff(np.asarray(rss_mb, float))
    steps[np.argmax(steps)] = np.median(steps)
    return theil_sen_slope(frames, np.concatenate([[0.0], np.cumsum(steps)]))



@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    out = tmp_path_factory.mktemp("soak")
    res = subprocess.run([sys.executable, "-m", "tests.sim.soak_child", str(out)], capture_output=True, text=True,
                         timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    data = json.loads((out / "soak.json").read_text())
    return SimpleNamespace(frames=np.array(data["frames"]), rss=np.array(data["rss_mb"]), rrd=out / "soak.rrd",
                           **{k: data[k] for k in ("static_bytes", "half_bytes", "end_bytes", "trail_every",
                                                   "allocator_set", "report")})


def test_the_recording_start_sets_the_allocator(soak):
    assert soak.allocator_set
    assert soak.report["frames_logged"] == N_FRAMES and soak.report["frames_dropped"] == 0


def test_rss_slope_is_bounded_after_warmup(soak):
    keep = soak.frames >= WARMUP
    slope = 1000 * slope_without_largest_step(soak.frames[keep], soak.rss[keep])
    assert slope <= MAX_SLOPE_MB_PER_1000, f"RSS grows {slope:.2f} MB per 1000 frames"


def test_one_allocator_step_is_discounted_but_a_steady_leak_is_not():
    frames = np.arange(500, 3001, 100)
    steady = 0.0005 * frames  # 0.5 MB per 1000 frames
    jump = steady + 2.1 * (frames >= 1800)
    leak = 0.0015 * frames + 0.05 * np.sin(frames)  # 1.5 MB per 1000 frames, with sampling noise
    assert 1000 * theil_sen_slope(frames, jump) > 1.0  # what failed about one run in three
    assert 1000 * slope_without_largest_step(frames, jump) == pytest.approx(0.5, abs=0.01)
    assert 1000 * slope_without_largest_step(frames, leak) == pytest.approx(1.5, abs=0.1)


def test_log_grows_linearly(soak):
    """Trails are new segments: the point count is linear in the run, and so is the file."""
    import rerun.chunk as rrc

    points = 0
    for chunk in rrc.RrdReader(str(soak.rrd)).store().stream():
        if chunk.entity_path == "/world/trails/uav" and not chunk.is_static:
            batch = chunk.to_record_batch()
            (name,) = [n for n in batch.schema.names if n.endswith("strips")]
            points += sum(len(strip) for row in batch.column(name).to_pylist() for strip in row)
    assert points == 2 * (len(range(0, N_FRAMES, soak.trail_every)) - 1)  # a whole-trail re-log is quadratic
    first, second = soak.half_bytes - soak.static_bytes, soak.end_bytes - soak.half_bytes
    assert 0.8 < second / first < 1.1, (soak.static_bytes, first, second)
