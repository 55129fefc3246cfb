"""The soak run of ``tests/sim/test_soak.py``, in a fresh interpreter: ``python -m tests.sim.soak_child OUT_DIR``.

A fresh process, so that rerun loads only when the logger starts its
recording, as in ``uavtrack run``: the allocator setting measured is the one
the recording start makes, not one a test made earlier in pytest's process.
Writes ``OUT_DIR/soak.rrd`` and ``OUT_DIR/soak.json`` (frames, RSS in MB,
file sizes, whether the allocator setting took).
"""

from __future__ import annotations

import ctypes

import json
import sys
from pathlib import Path

import numpy as np

N_FRAMES = 3000
EVERY = 100


def release_free_heap() -> None:
    """Hand glibc's free heap pages back (``malloc_trim``) so RSS counts live memory.

    Building the World frees tens of MB that stay resident; without this, a
    leak first refills those pages and hides (measured: 1.5 kB a frame did
    not move the slope at all, 5 kB a frame read 1.5 MB per 1000 frames).
    """
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


def main(out_dir: Path) -> int:
    import sim  # noqa: F401  (MUJOCO_GL)
    from benchmarks.memory import rss_bytes
    from sim.rerun.loop_logger import RerunLogger, RerunLogOptions, RerunSinks, VideoOptions
    from sim.rerun.sinks import configure_allocator
    from tests.sim.fake_loop import fake_loop, fake_row, small_scene_cfg
    from tracker.result import TrackResult

    assert "rerun" not in sys.modules, "rerun loaded before the recording started"
    scene = small_scene_cfg()
    rrd = out_dir / "soak.rrd"
    # the driver outruns any encoder: let it wait, so that every frame is in the log
    logger = RerunLogger(fake_loop(scene), RerunSinks(rrd_path=rrd),
                         RerunLogOptions(video=VideoOptions(max_wait_frames=float("inf"))))
    logger.flush()
    static_bytes = rrd.stat().st_size  # the static scene: written once, before any frame
    rng = np.random.default_rng(3)
    noise = rng.integers(60, 200, (120, 320, 3), dtype=np.uint8)
    maps = [rng.random((40, 40), dtype=np.float32) for _ in range(3)]
    fps = scene.rates.camera_hz
    frames, rss = [], []
    half_bytes = None
    for k in range(N_FRAMES):
        result = None if k == 0 else TrackResult(box=(1.0, 1.0, 20.0, 12.0), score=20.0, response=maps[0],
                                                 shifted_response=maps[1], consistency_map=maps[2], h_k=0.3)
        shift = k % 160  # a different image each frame
        logger.on_frame(fake_row(k, fps, 160, 120), noise[:, shift:shift + 160], result)
        if (k + 1) % EVERY == 0:
            logger.flush()  # measure what stays once the backlog is written
            frames.append(k + 1)
            release_free_heap()
            rss.append(rss_bytes() / 1e6)
            if k + 1 == N_FRAMES // 2:
                half_bytes = rrd.stat().st_size
    logger.flush()
    end_bytes = rrd.stat().st_size  # before the footer (a manifest of every chunk) that close() appends
    logger.close()
    (out_dir / "soak.json").write_text(json.dumps({
        "frames": frames, "rss_mb": rss, "static_bytes": static_bytes, "half_bytes": half_bytes,
        "end_bytes": end_bytes, "trail_every": logger.opts.trail_every,
        "allocator_set": configure_allocator(), "report": logger.report()}))
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
