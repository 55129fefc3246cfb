"""Soak: 3000 frames at 160x120 through the rerun logger keep memory flat and the log linear.

The logger is fed by a driver that plays the closed loop's part without
rendering or tracking (3000 rendered CPCF frames take minutes on two shared
cores): a real World for the static scene, FrameRows moving along a path,
distinct noise images and tracker maps every frame. It runs in a fresh
interpreter (``tests/sim/soak_child.py``), so rerun loads when the logger
starts its recording, as in ``uavtrack run``, and the allocator setting
measured is the one the recording start makes. RSS is sampled every 100
frames (after a flush) after a 500-frame warm-up and its Theil-Sen slope
bounded; the bound is 1.5 MB per 1000 frames, which the old logger's growth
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

WARMUP = 500
# 1.5 kB a frame. Measured here: ~0.6 MB per 1000 frames; ~2.0-2.5 with rerun's allocator left at its
# default (MIMALLOC_PURGE_DELAY unset); issue 14 reported ~5 kB a frame with the old logger.
MAX_SLOPE_MB_PER_1000 = 1.5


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
    slope = 1000 * theil_sen_slope(soak.frames[keep], soak.rss[keep])
    assert slope <= MAX_SLOPE_MB_PER_1000, f"RSS grows {slope:.2f} MB per 1000 frames"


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
