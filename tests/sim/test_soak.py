"""Soak: 3000 frames at 160x120 through the rerun logger keep memory flat and the log linear.

The logger is fed by a driver that plays the closed loop's part without
rendering or tracking (3000 rendered CPCF frames take minutes on two shared
cores): a real World for the static scene, FrameRows moving along a path,
distinct noise images and tracker maps every frame. RSS is sampled every
100 frames (after a flush) after a 500-frame warm-up and its Theil-Sen slope bounded; the
bound is 1.5 MB per 1000 frames, which the old logger's growth (issue 14:
~5 kB a frame with the log on) and rerun's default allocator setting (~2-2.5
MB per 1000 frames here) both exceed.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sim.rerun.loop_logger import RerunLogger, RerunSinks
import rerun.chunk as rrc  # noqa: E402,I001

from benchmarks.memory import rss_bytes, theil_sen_slope  # noqa: E402
from sim.loop.frame_row import FrameRow  # noqa: E402
from tracker.result import TrackResult  # noqa: E402

pytestmark = pytest.mark.rendering  # the World's textures; no frame is rendered

N_FRAMES = 3000
WARMUP = 500
EVERY = 100
# 1.5 kB a frame. Measured here: ~0.6 MB per 1000 frames; ~2.0-2.5 with rerun's allocator left at its
# default (MIMALLOC_PURGE_DELAY unset); issue 14 reported ~5 kB a frame with the old logger.
MAX_SLOPE_MB_PER_1000 = 1.5


def _loop(scene):
    """What RerunLogger reads from a ClosedLoop at construction, without the renderer."""
    import mujoco

    from sim.sensors.camera import intrinsics_of
    from sim.world import World

    world = World(scene)
    mujoco.mj_forward(world.model, world.data)
    return SimpleNamespace(world=world, K=intrinsics_of(scene), cfg=scene, options=SimpleNamespace(tracker="cpcf"),
                           tracker=SimpleNamespace(), truth=SimpleNamespace(points_body=np.array([[-2.2, -0.9, 0.0],
                                                                                                  [2.2, 0.9, 1.5]])))


def _row(k: int, fps: int, width: int, height: int) -> FrameRow:
    t = k / fps
    a = 0.05 * t
    target = np.array([30 * math.cos(a), 30 * math.sin(a), 0.0])
    uav = target + np.array([-8.0, 0.0, 12.0])
    box = np.array([width / 2 - 10 + 3 * math.sin(t), height / 2 - 6, 20.0, 12.0])
    nan3 = np.full(3, math.nan)
    return FrameRow(k=k, t=t, truth_box=box, visible=1.0, in_frame=True, target_pos=target,
                    target_vel=np.array([-1.5 * math.sin(a), 1.5 * math.cos(a), 0.0]), target_yaw=a + math.pi / 2,
                    tracked=True, track_box=box + 0.5, score=20.0, confidence=0.8, h_k=0.3, uav_pos=uav,
                    uav_vel=np.zeros(3), uav_rot=np.eye(3), cam_pos=uav, cam_rot=np.eye(3), gimbal=np.zeros(2),
                    gimbal_rates=np.full(2, 0.01), gimbal_errors=np.full(2, 0.002), target_est=target,
                    target_vel_est=np.zeros(3), setpoint_pos=nan3, mode="chase", lost=False, standoff_error_m=0.4, brightness=90.0,
                    render_s=0.004, truth_s=0.003, track_s=0.008, control_s=0.001)


@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    from scenes.loader import load_scene

    scene = load_scene("chase_car", {"camera.width": 160, "camera.height": 120, "environment.texture_px": 512})
    loop = _loop(scene)
    rrd = tmp_path_factory.mktemp("soak") / "soak.rrd"
    logger = RerunLogger(loop, RerunSinks(rrd_path=rrd))
    logger.flush()
    static_bytes = rrd.stat().st_size  # the static scene (World v2's merged meshes): written once, before any frame
    rng = np.random.default_rng(3)
    noise = rng.integers(60, 200, (120, 320, 3), dtype=np.uint8)
    maps = [rng.random((40, 40), dtype=np.float32) for _ in range(3)]
    fps = scene.rates.camera_hz
    frames, rss = [], []
    half_bytes = None
    for k in range(N_FRAMES):
        result = None if k == 0 else TrackResult(box=(1.0, 1.0, 20.0, 12.0), score=20.0, response=maps[0],
                                                 shifted_response=maps[1], consistency_map=maps[2], h_k=0.3)
        shift = k % 160  # a different image each frame (repeated JPEGs would shrink in the file's LZ4 chunks)
        logger.on_frame(_row(k, fps, 160, 120), noise[:, shift:shift + 160], result)
        if (k + 1) % EVERY == 0:
            # this driver outruns the file writer; measure what stays once the backlog is written
            logger.flush()
            frames.append(k + 1)
            rss.append(rss_bytes() / 1e6)
            if k + 1 == N_FRAMES // 2:
                half_bytes = rrd.stat().st_size
    logger.close()
    return SimpleNamespace(frames=np.array(frames), rss=np.array(rss), rrd=rrd, half_bytes=half_bytes,
                           static_bytes=static_bytes, trail_every=logger.opts.trail_every)


def test_rss_slope_is_bounded_after_warmup(soak):
    keep = soak.frames >= WARMUP
    slope = 1000 * theil_sen_slope(soak.frames[keep], soak.rss[keep])
    assert slope <= MAX_SLOPE_MB_PER_1000, f"RSS grows {slope:.2f} MB per 1000 frames"


def test_log_grows_linearly(soak):
    """Trails are new segments: the point count is linear in the run, and so is the file."""
    points = 0
    for chunk in rrc.RrdReader(str(soak.rrd)).store().stream():
        if chunk.entity_path == "/world/trails/uav" and not chunk.is_static:
            batch = chunk.to_record_batch()
            (name,) = [n for n in batch.schema.names if n.endswith("strips")]
            points += sum(len(strip) for row in batch.column(name).to_pylist() for strip in row)
    assert points == 2 * (len(range(0, N_FRAMES, soak.trail_every)) - 1)  # a whole-trail re-log is quadratic
    total = soak.rrd.stat().st_size
    first, second = soak.half_bytes - soak.static_bytes, total - soak.half_bytes
    assert 0.8 < second / first < 1.1, (soak.static_bytes, first, second)
