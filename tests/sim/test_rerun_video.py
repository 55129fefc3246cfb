"""The camera frames in the rerun log: AV1 (default) and H.264 samples decode back, JPEG fallback, dropping, layering."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks.logging_cost import psnr
from sim.rerun import paths
from sim.rerun.loop_logger import RerunLogger, RerunLogOptions, RerunSinks
from sim.rerun.video import VideoOptions, shrink
from sim.rerun.video_reader import read_logged_frames

from .fake_loop import fake_loop, fake_row, small_scene_cfg

pytestmark = pytest.mark.rendering  # a World (its textures) for the static scene; the first test renders

NEVER_DROP = math.inf  # the fake driver outruns any encoder: let it wait, so that every frame is logged


def _frames_with_data(rrd: Path, entity: str) -> tuple[list[int], set[str]]:
    """Frame indices with a temporal row of ``entity``, and the component columns seen (static or not)."""
    import rerun.chunk as rrc

    frames, columns = [], set()
    for chunk in rrc.RrdReader(str(rrd)).store().stream():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        columns |= set(batch.schema.names)
        if not chunk.is_static:
            frames += batch.column("frame").to_pylist()
    return sorted(frames), columns


def _keyframes(rrd: Path, entity: str) -> list[int]:
    import rerun.chunk as rrc

    keys = []
    for chunk in rrc.RrdReader(str(rrd)).store().stream():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            keys += [k for k, key in zip(batch.column("frame").to_pylist(),
                                         batch.column("VideoStream:is_keyframe").to_pylist()) if key == [True]]
    return sorted(keys)


def _fake_run(tmp_path: Path, n: int, options: RerunLogOptions, frames=None) -> tuple[Path, RerunLogger]:
    """Log ``n`` frames at 160x120 through the fake loop (smooth moving gradients unless ``frames``)."""
    from tracker.result import TrackResult

    scene = small_scene_cfg()
    rrd = tmp_path / "fake.rrd"
    logger = RerunLogger(fake_loop(scene), RerunSinks(rrd_path=rrd), options)
    yy, xx = np.mgrid[0:120, 0:160]
    for k in range(n):
        if frames is None:
            img = np.stack([(xx + 2 * k) % 256, (yy + k) % 256, (xx + yy) % 256], axis=-1).astype(np.uint8)
        else:
            img = frames[k]
        logger.on_frame(fake_row(k, scene.rates.camera_hz, 160, 120), img, TrackResult(box=(1.0, 1.0, 8.0, 8.0)))
    logger.close()
    return rrd, logger


class _Keep:
    """Observer that keeps a copy of every frame the loop hands on."""

    def __init__(self) -> None:
        self.frames: dict[int, np.ndarray] = {}

    def on_frame(self, row, bgr, result) -> None:
        self.frames[row.k] = bgr.copy()

    def on_event(self, event) -> None:
        pass

    def close(self, error=None) -> None:
        pass


def test_default_av1_log_decodes_back_to_the_rendered_frames(tmp_path):
    """Rendered frames of a real run, logged as AV1, decoded with PyAV: every frame, its size, a PSNR floor, in order.

    The default log holds each frame at half the camera's size (640x480 -> 320x240); the decoded frames are
    compared with the rendered ones shrunk to that size with the log's own filter.
    """
    from scenes.loader import load_scene
    from sim.loop.observers import Tee
    from sim.loop.runner import ClosedLoop, RunOptions

    cfg = load_scene("chase_car")
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=1.5))
    keep = _Keep()
    rrd = tmp_path / "run.rrd"
    logger = RerunLogger(loop, RerunSinks(rrd_path=rrd), RerunLogOptions(video=VideoOptions(max_wait_frames=NEVER_DROP)))
    loop.observer = Tee(logger, keep)
    n = len(loop.run())
    assert logger.report()["image_codec"] == "av1" and logger.report()["image_size"] == [320, 240]
    keep.frames = {k: shrink(bgr, (320, 240)) for k, bgr in keep.frames.items()}
    decoded = read_logged_frames(rrd)
    assert sorted(decoded) == list(range(n)) == sorted(keep.frames)
    assert all(img.shape == (240, 320, 3) and img.dtype == np.uint8 for img in decoded.values())
    scores = [psnr(decoded[k], keep.frames[k]) for k in range(n)]
    # measured with the defaults (640x480 logged at 320x240, CRF 40, preset 12): median 31.3 dB, lowest 30.2 dB;
    # issue 25's floor for the log is a 30 dB median
    assert np.median(scores) > 30.0 and min(scores) > 29.0, (np.median(scores), min(scores))
    # each sample is its own frame: where the view changes between frames by more than the codec's error,
    # the decoded frame is nearer its own rendered frame than either neighbour
    moving = [k for k in range(1, n - 1)
              if max(psnr(keep.frames[k], keep.frames[k - 1]), psnr(keep.frames[k], keep.frames[k + 1])) < min(scores)]
    assert len(moving) >= n // 3, len(moving)
    for k in moving:
        assert scores[k] > max(psnr(decoded[k], keep.frames[k - 1]), psnr(decoded[k], keep.frames[k + 1])), k


@pytest.mark.parametrize("codec", ["av1", "h264"])
def test_video_stream_has_one_sample_per_frame_and_a_keyframe_every_interval(tmp_path, codec):
    n = 75
    rrd, logger = _fake_run(tmp_path, n, RerunLogOptions(video=VideoOptions(codec=codec, max_wait_frames=NEVER_DROP)))
    frames, columns = _frames_with_data(rrd, "/" + paths.IMAGE)
    assert "VideoStream:codec" in columns and "VideoStream:sample" in columns
    assert frames == list(range(n))  # one sample per frame, at its own frame time: low delay, no reordering
    assert _keyframes(rrd, "/" + paths.IMAGE) == [0, 60]  # keyframe_s = 2 at 30 Hz
    assert sorted(read_logged_frames(rrd)) == list(range(n))
    assert logger.report()["frames_logged"] == n and logger.report()["frames_dropped"] == 0


def test_an_encoder_that_cannot_open_falls_back_to_jpeg_with_one_warning(tmp_path, monkeypatch):
    import sim.rerun.video as video

    def missing(*_args, **_kwargs):
        raise ValueError("libsvtav1 not in this build")

    monkeypatch.setattr(video, "VideoEncoder", missing)
    with pytest.warns(UserWarning, match="image codec av1: the encoder cannot be opened.*JPEG") as caught:
        rrd, logger = _fake_run(tmp_path, 10, RerunLogOptions(video=VideoOptions(max_wait_frames=NEVER_DROP)))
    assert len(caught) == 1
    report = logger.report()
    assert report["image_codec"] == "jpeg" and report["requested_codec"] == "av1"
    assert "libsvtav1 not in this build" in report["codec_fallback"]
    frames, columns = _frames_with_data(rrd, "/" + paths.IMAGE)
    assert frames == list(range(10)) and "EncodedImage:blob" in columns and "VideoStream:codec" not in columns


def test_an_encoder_that_falls_behind_drops_frames_and_never_holds_the_loop_longer_than_a_frame(tmp_path, monkeypatch):
    import sim.rerun.video as video

    slow = video.VideoEncoder.encode

    def encode(self, bgr, pts):
        time.sleep(0.1)  # three frame intervals at 30 Hz
        return slow(self, bgr, pts)

    monkeypatch.setattr(video.VideoEncoder, "encode", encode)
    scene = small_scene_cfg()
    logger = RerunLogger(fake_loop(scene), RerunSinks(rrd_path=tmp_path / "slow.rrd"), RerunLogOptions())
    img = np.full((120, 160, 3), 90, np.uint8)
    n, longest = 60, 0.0
    from tracker.result import TrackResult

    for k in range(n):
        t0 = time.perf_counter()
        logger.on_frame(fake_row(k, scene.rates.camera_hz, 160, 120), img, TrackResult(box=(1.0, 1.0, 8.0, 8.0)))
        longest = max(longest, time.perf_counter() - t0)
    with pytest.warns(UserWarning, match=r"frames left out of the log \(the encoder fell behind\)"):
        logger.close()
    report = logger.report()
    assert report["frames_dropped"] > 0 and report["frames_logged"] + report["frames_dropped"] == n
    assert longest < 1.0 / scene.rates.camera_hz + 0.05, longest  # one frame interval, plus the frame's own work
    frames, _ = _frames_with_data(tmp_path / "slow.rrd", "/" + paths.IMAGE)
    assert len(frames) == report["frames_logged"]


def test_a_failing_encoder_thread_is_reported_to_the_loop(tmp_path, monkeypatch):
    import sim.rerun.video as video

    def broken(*_args, **_kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(video, "jpeg_bytes", broken)
    with pytest.raises(RuntimeError, match="encoder thread failed.*disk full"):
        _fake_run(tmp_path, 20, RerunLogOptions(video=VideoOptions(codec="jpeg", max_wait_frames=NEVER_DROP)))


def test_importing_the_adapter_loads_neither_rerun_nor_pyav_and_sets_no_environment():
    # the third-party modules first: OpenCV's import sets LD_LIBRARY_PATH, sim's sets MUJOCO_GL
    code = ("import os, sys, cv2, numpy, mujoco, sim; before = dict(os.environ)\n"
            "import sim.rerun, sim.rerun.paths, sim.rerun.blueprint, sim.rerun.static_scene, sim.rerun.video, "
            "sim.rerun.video_reader, sim.rerun.sinks, sim.rerun.rrd_file, sim.rerun.loop_logger, sim.rerun.bench_logger, "
            "sim.cli\n"
            "sim.cli.build_parser()\n"
            "changed = {k for k in set(before) | set(os.environ) if before.get(k) != os.environ.get(k)}\n"
            "loaded = [m for m in ('rerun', 'rerun_bindings', 'av') if m in sys.modules]\n"
            "assert not changed and not loaded, (changed, loaded)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_only_sim_rerun_calls_rr_log():
    root = Path(__file__).resolve().parents[2]
    offenders = []
    for package in ("sim", "tracker", "controllers", "scenes", "benchmarks"):
        for path in (root / package).rglob("*.py"):
            if path.is_relative_to(root / "sim" / "rerun"):
                continue
            text = path.read_text()
            if "rr.log(" in text or ".send_columns(" in text or "import rerun" in text:
                offenders.append(str(path.relative_to(root)))
    assert not offenders
