"""A full disk under the rerun log ends the run with one line naming the .rrd, exit 2, and what was written kept.

The disk is made full without root: ``RLIMIT_FSIZE`` in a child process
(writes past it fail with EFBIG, as they would with ENOSPC), or a stand-in
for ``shutil.disk_usage`` for the free-space guard.
"""

from __future__ import annotations

import errno
import json
import resource
import subprocess
import sys
from collections import namedtuple

import numpy as np
import pytest

from .fake_loop import fake_loop, fake_row, small_scene_cfg

_Usage = namedtuple("_Usage", "total used free")


def test_a_failed_write_is_kept_named_and_the_pipe_still_drains(tmp_path):
    """RrdFile alone: past the file-size limit the writes fail, the error names the file, the writer never blocks."""
    rrd = tmp_path / "x.rrd"
    code = ("import errno, os, resource, sys\n"
            "from pathlib import Path\n"
            "from sim.rerun.rrd_file import LogWriteError, RrdFile\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, resource.RLIM_INFINITY))\n"
            "f = RrdFile(Path(sys.argv[1]), min_free_bytes=0)\n"
            "w = os.open(f.sink_path, os.O_WRONLY)  # as rerun's FileSink opens it\n"
            "for _ in range(60):\n"
            "    os.write(w, b'x' * 65536)  # 3.9 MB: this blocks for ever unless the pipe is drained\n"
            "os.close(w)\n"
            "f.sync(10)\n"
            "assert f.error is not None and f.error.errno == errno.EFBIG and f.error.filename == sys.argv[1]\n"
            "assert os.path.getsize(sys.argv[1]) == 100_000\n"
            "for step in (f.check, f.close):\n"
            "    try:\n"
            "        step()\n"
            "        raise SystemExit(step.__name__ + ' did not raise')\n"
            "    except LogWriteError as exc:\n"
            "        assert exc.filename == sys.argv[1]\n"
            "print('ok')\n")
    res = subprocess.run([sys.executable, "-c", code, str(rrd)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


@pytest.mark.rendering
def test_a_run_whose_log_fills_its_disk_ends_with_one_line_and_exit_2(tmp_path):
    """``uavtrack run`` with a file-size limit 30 kB past a 0.1 s log: the static scene fits, the frames soon do not.

    The limit is measured, not fixed: on a busy CPU the encoder drops video
    frames, so a 10 s log can be far smaller than on an idle one. The frames'
    boxes, scalars and poses alone (a few hundred bytes a frame) pass 30 kB.
    """
    def run(out, duration, preexec_fn=None):
        return subprocess.run([sys.executable, "-m", "sim.cli", "run", "chase_car", "--tracker", "oracle",
                               "--duration", duration, "--out", str(out), "--quiet"], capture_output=True, text=True,
                              timeout=600, preexec_fn=preexec_fn)

    short = run(tmp_path / "short", "0.1")
    assert short.returncode == 0, short.stderr
    limit = (tmp_path / "short" / "run.rrd").stat().st_size + 30_000

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))

    out = tmp_path / "run"
    res = run(out, "10", limited)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stderr
    assert len(lines) == 1 and str(out / "run.rrd") in lines[0] and "File too large" in lines[0], res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert 0 < summary["frames"] < 300 and "run.rrd: File too large" in summary["error"]
    assert summary["rerun_log"]["error"] is not None
    rows = np.genfromtxt(out / "frames.csv", delimiter=",", names=True)
    assert len(rows) == summary["frames"]  # every frame flown is kept
    assert (out / "run.rrd").stat().st_size == limit  # everything up to the limit was written


def test_the_log_refuses_to_start_on_a_nearly_full_disk(tmp_path, monkeypatch):
    import sim.rerun.rrd_file as rrd_file
    from sim.rerun.loop_logger import RerunLogger, RerunSinks

    monkeypatch.setattr(rrd_file.shutil, "disk_usage", lambda path: _Usage(10**9, 10**9 - 10**6, 10**6))
    rrd = tmp_path / "run.rrd"
    with pytest.raises(rrd_file.LogWriteError, match="1.0 MB left on its file system") as caught:
        RerunLogger(fake_loop(small_scene_cfg()), RerunSinks(rrd_path=rrd))
    assert caught.value.filename == str(rrd) and caught.value.errno == errno.ENOSPC
    assert not rrd.exists()  # nothing half-made is left behind


def test_a_disk_filling_up_mid_run_ends_the_log_whole(tmp_path, monkeypatch):
    """The free-space guard stops the log at a block boundary and closes it with its footer: the file reads back."""
    import rerun_bindings

    import sim.rerun.rrd_file as rrd_file
    from sim.rerun.loop_logger import RerunLogger, RerunLogOptions, RerunSinks, VideoOptions
    from sim.rerun.video_reader import read_logged_frames
    from tracker.result import TrackResult

    free = {"bytes": 10**9}
    monkeypatch.setattr(rrd_file.shutil, "disk_usage", lambda path: _Usage(10**10, 10**10 - free["bytes"], free["bytes"]))
    scene = small_scene_cfg()
    rrd = tmp_path / "run.rrd"
    logger = RerunLogger(fake_loop(scene), RerunSinks(rrd_path=rrd),
                         RerunLogOptions(video=VideoOptions(max_wait_frames=float("inf"))))
    img = np.full((120, 160, 3), 90, np.uint8)
    with pytest.raises(rrd_file.LogWriteError, match="the log ends at frame 119") as caught:
        for k in range(300):
            if k == 100:
                free["bytes"] = 2 * 10**6
            logger.on_frame(fake_row(k, scene.rates.camera_hz, 160, 120), img, TrackResult(box=(1.0, 1.0, 8.0, 8.0)))
    assert caught.value.filename == str(rrd) and k == 119
    logger.close()  # the error was raised once; closing finishes the file
    assert rerun_bindings.check_for_rrd_footer(str(rrd))
    assert sorted(read_logged_frames(rrd)) == list(range(120))
    assert "the log ends at frame 119" in logger.report()["error"]
