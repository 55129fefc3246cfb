"""The tracker seam: a child-process tracker gives the in-process tracker's results, errors and clean-up."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from sim.loop.seam import InlineTracker
from sim.loop.tracker_process import SINGLE_THREAD_ENV, TrackerProcess, TrackerProcessConfig, pipeline_depth
from sim.loop.warm_up import warm_up_frames
from tests.conftest import shared_path
from tests.tracker.synthetic import moving_target_sequence
from tracker.errors import TrackerInputError, TrackerUnavailableError
from tracker.registry import create_tracker
from tracker.specs import build as build_tracker
from tracker.result import TrackResult

ROOT = Path(__file__).resolve().parents[2]
COLD = TrackerProcessConfig(warm_up=False)  # tests that never track skip the JIT warm-up
# clean-up checks read /proc and /dev/shm
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="inspects /proc and /dev/shm")


def _gone(pid: int) -> bool:
    """True when ``pid`` no longer runs (absent, or a zombie waiting for its reaper)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def _shm_exists(name: str) -> bool:
    return Path("/dev/shm", name).exists()


def _wait_until(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def _assert_same(a, b, k: int) -> None:
    """Every TrackResult field equal, bit for bit (NaN equal to NaN), arrays of the same dtype."""
    for f in dataclasses.fields(TrackResult):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), f"frame {k}: {f.name} in one mode only"
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), f"frame {k}: {f.name} differs"
        elif isinstance(x, float) and isinstance(y, float) and math.isnan(x):
            assert math.isnan(y), f"frame {k}: {f.name} {x} != {y}"
        else:
            assert x == y, f"frame {k}: {f.name} {x!r} != {y!r}"


def _run_both(frames, box, name, diagnostics_off_at=None, **kwargs):
    """Track ``frames`` in-process and pipelined in a child (frame k+1 submitted before k is collected)."""
    inline = InlineTracker.create(name, **kwargs)
    inline.diagnostics = True
    with TrackerProcess(name, frames[0].shape, **kwargs) as proc:
        proc.diagnostics = True
        expected, got = [], []
        for k, frame in enumerate(frames):
            if k == diagnostics_off_at:
                inline.diagnostics = proc.diagnostics = False
            init = tuple(box) if k == 0 else None
            inline.submit(k, frame, init)
            expected.append(inline.collect()[0])
            proc.submit(k, frame, init)
            if k >= 1:
                got.append(proc.collect()[0])
        got.append(proc.collect()[0])
        assert proc.pending == 0
        features = proc.features
    return expected, got, features, inline.features


def test_pipeline_depth_is_the_frame_whose_control_steps_first_need_the_result():
    assert pipeline_depth(0.0, 30, 120) == 0
    assert pipeline_depth(0.020, 30, 120) == 0  # needed at control step 3 of the same frame
    assert pipeline_depth(0.033, 30, 120) == 1  # one frame: the README's default latency
    assert pipeline_depth(1 / 30, 30, 120) == 1
    assert pipeline_depth(0.050, 30, 120) == 1
    assert pipeline_depth(2 / 30, 30, 120) == 2
    with pytest.raises(ValueError, match="latency"):
        pipeline_depth(-0.01, 30, 120)
    with pytest.raises(ValueError, match="multiple"):
        pipeline_depth(0.033, 30, 100)


def test_pipelined_child_gives_bit_identical_results_and_forwards_diagnostics():
    frames, boxes = moving_target_sequence(n_frames=14, frame_hw=(120, 160), target_hw=(24, 20), start_xy=(60, 40),
                                           velocity_xy=(2.0, 1.0), seed=3, gray=True)
    expected, got, features, inline_features = _run_both(frames, boxes[0], "cpcf", diagnostics_off_at=10,
                                                          cn_table=None)
    assert len(got) == len(expected) == len(frames)
    for k, (a, b) in enumerate(zip(expected, got)):
        _assert_same(a, b, k)
    # the maps are there when diagnostics are on, and the switch applies from the frame submitted after it
    assert all(r.consistency_map is not None for r in got[1:10])
    assert all(r.consistency_map is None for r in got[10:])
    assert all(r.response is not None for r in got[1:])
    assert features == inline_features == ["gray", "fhog"]
    # the target moved: identical results must not be identical by being constant
    assert got[-1].box[0] - got[1].box[0] > 10
    # the child filled in each result's confidence with the tracker's own PSRM ramp (NaN first-frame score: 0)
    assert got[0].confidence == 0.0
    assert [r.confidence for r in got[1:]] == [min(max((r.score - 2.0) / 8.0, 0.0), 1.0) for r in got[1:]]


class _ScoreOnly:
    """A user's tracker with a score in [0, 1] and neither ``confidence`` nor ``confidence_is_evidence``."""

    def initialize(self, frame, box):
        return TrackResult(box=tuple(float(v) for v in box), score=math.nan)

    def update(self, frame):
        return TrackResult(box=(1.0, 1.0, 4.0, 4.0), score=1.4)


def test_the_seams_attach_the_trackers_confidence_and_say_whether_it_is_evidence():
    seam = InlineTracker(_ScoreOnly())
    frame = np.zeros((48, 64, 3), np.uint8)
    seam.submit(0, frame, init_box=(1, 2, 3, 4))
    seam.submit(1, frame)
    assert [seam.collect()[0].confidence for _ in range(2)] == [0.0, 1.0]  # NaN is 0, 1.4 is clipped
    assert seam.confidence_is_evidence
    with TrackerProcess("mil", frame.shape, COLD) as proc:
        assert proc.confidence_is_evidence is False  # a found flag, from the child's handshake


@pytest.mark.shared_data
def test_child_matches_in_process_cpcf_on_uav123_frames_with_color_names(uav123_root, cn_table_path):
    import cv2

    from tracker.benchmark import load_dataset

    (seq,) = load_dataset(uav123_root, ["person12_1"])
    frames = [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in seq.frame_paths[:10]]
    expected, got, features, _ = _run_both(frames, seq.ground_truth[0], "cpcf", cn_table=str(cn_table_path))
    for k, (a, b) in enumerate(zip(expected, got)):
        _assert_same(a, b, k)
    assert features == ["gray", "fhog", "cn"]


def test_tracker_errors_come_back_as_the_same_type_and_message():
    frames, boxes = moving_target_sequence(n_frames=3, frame_hw=(120, 160), target_hw=(24, 20), start_xy=(60, 40),
                                           gray=True)
    direct = create_tracker("cpcf", cn_table=None)
    with pytest.raises(TrackerInputError) as before_init:
        direct.update(frames[0])
    with pytest.raises(TrackerInputError) as bad_box:
        direct.initialize(frames[0], (10, 10, 0, 5))
    with TrackerProcess("cpcf", frames[0].shape, COLD, cn_table=None) as proc:
        proc.submit(0, frames[0])  # update before initialize
        proc.submit(1, frames[0], init_box=(10, 10, 0, 5))
        with pytest.raises(TrackerInputError) as got_before_init:
            proc.collect()
        with pytest.raises(TrackerInputError) as got_bad_box:
            proc.collect()
        assert str(got_before_init.value) == str(before_init.value)
        assert str(got_bad_box.value) == str(bad_box.value)
        assert "update" in str(got_before_init.value.__cause__)  # the child's traceback rides along
        # a frame the ring cannot take is refused at its collect, with the tracker's own wording for a bad dtype
        proc.submit(2, frames[0].astype(np.float32))
        with pytest.raises(TrackerInputError) as bad_dtype:
            proc.collect()
        with pytest.raises(TrackerInputError) as direct_dtype:
            direct.initialize(frames[0].astype(np.float32), tuple(boxes[0]))
        assert str(bad_dtype.value) == str(direct_dtype.value)
        proc.submit(3, frames[0][:, :100])
        with pytest.raises(TrackerInputError, match=r"shape \(120, 100\).*set up for \(120, 160\)"):
            proc.collect()
        # the child survives a tracker error, as the in-process tracker does
        proc.submit(4, frames[0], init_box=tuple(boxes[0]))
        result, seconds = proc.collect()
        assert result.box == tuple(float(v) for v in boxes[0]) and seconds > 0


def test_inline_tracker_defers_errors_to_collect_like_the_process():
    frames, _ = moving_target_sequence(n_frames=1, frame_hw=(120, 160), gray=True)
    inline = InlineTracker.create("cpcf", cn_table=None)
    inline.submit(0, frames[0])  # must not raise here
    with pytest.raises(TrackerInputError, match="before initialize"):
        inline.collect()
    with pytest.raises(RuntimeError, match="no frame submitted"):
        inline.collect()


@linux_only
def test_the_child_runs_on_one_thread_and_the_parent_environment_is_left_alone(monkeypatch):
    for key in SINGLE_THREAD_ENV:
        monkeypatch.delenv(key, raising=False)
    frames, boxes = moving_target_sequence(n_frames=2, frame_hw=(120, 160), gray=True)
    with TrackerProcess("cpcf", frames[0].shape, COLD, cn_table=None) as proc:
        assert not any(key in os.environ for key in SINGLE_THREAD_ENV)
        proc.submit(0, frames[0], tuple(boxes[0]))
        proc.submit(1, frames[1])
        proc.collect()
        proc.collect()
        environ = dict(e.split("=", 1) for e in Path(f"/proc/{proc.pid}/environ").read_text().split("\0") if "=" in e)
        assert {k: environ.get(k) for k in SINGLE_THREAD_ENV} == SINGLE_THREAD_ENV
        status = Path(f"/proc/{proc.pid}/status").read_text()
        threads = int(next(line.split()[1] for line in status.splitlines() if line.startswith("Threads:")))
        assert threads <= 2  # the tracking thread and die_with_parent's watchdog; no BLAS/OpenCV/numba pools


@linux_only
def test_a_construction_error_is_raised_in_the_parent_and_leaves_nothing_behind():
    with pytest.raises(TrackerUnavailableError) as direct:
        build_tracker("no_such_tracker")
    proc = TrackerProcess("no_such_tracker", (48, 64, 3), COLD)
    names, pid = proc.shm_names, proc.pid
    with pytest.raises(TrackerUnavailableError) as got:
        proc.submit(0, np.zeros((48, 64, 3), np.uint8), init_box=(1, 1, 8, 8))
    assert str(got.value) == str(direct.value)
    assert _wait_until(lambda: _gone(pid), 5.0)
    assert not any(_shm_exists(n) for n in names)
    with pytest.raises(RuntimeError, match="unusable"):
        proc.collect()


@linux_only
def test_a_killed_child_is_a_runtime_error_naming_the_tracker_not_a_hang():
    frames, boxes = moving_target_sequence(n_frames=2, frame_hw=(120, 160), gray=True)
    proc = TrackerProcess("srdcf", frames[0].shape, COLD, cn_table=None)
    proc.wait_ready()
    names = proc.shm_names
    proc.submit(0, frames[0], tuple(boxes[0]))
    proc.collect()
    os.kill(proc.pid, signal.SIGKILL)
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match=r"tracker process for 'srdcf' \(pid \d+\) died \(killed by SIGKILL\)"):
        proc.submit(1, frames[1])
        proc.collect()
    assert time.monotonic() - t0 < COLD.update_timeout_s  # detected from the process sentinel, not the timeout
    assert not any(_shm_exists(n) for n in names)
    with pytest.raises(RuntimeError, match="unusable"):
        proc.submit(2, frames[1])


@linux_only
def test_a_silent_child_times_out_and_close_still_ends_it():
    frames, boxes = moving_target_sequence(n_frames=2, frame_hw=(120, 160), gray=True)
    proc = TrackerProcess("cpcf", frames[0].shape, COLD, cn_table=None)
    proc.wait_ready()
    pid, names = proc.pid, proc.shm_names
    os.kill(pid, signal.SIGSTOP)  # alive but never answers
    try:
        proc.submit(0, frames[0], tuple(boxes[0]))
        with pytest.raises(RuntimeError, match=r"'cpcf'.*no answer within 0.5 s while tracking frame 0"):
            proc.collect(timeout_s=0.5)
    finally:
        proc.close()
    assert _gone(pid)
    assert not any(_shm_exists(n) for n in names)


@linux_only
def test_close_ends_the_child_and_unlinks_the_ring_even_on_an_exception():
    with pytest.raises(ValueError, match="boom"):
        with TrackerProcess("cpcf", (48, 64, 3), COLD, cn_table=None) as proc:
            proc.wait_ready()
            pid, names = proc.pid, proc.shm_names
            assert len(names) == COLD.slots and all(_shm_exists(n) for n in names)
            raise ValueError("boom")
    assert _gone(pid)
    assert not any(_shm_exists(n) for n in names)
    proc.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        proc.submit(0, np.zeros((48, 64, 3), np.uint8))


def test_the_ring_refuses_more_frames_in_flight_than_it_has_slots():
    frames, boxes = moving_target_sequence(n_frames=3, frame_hw=(120, 160), gray=True)
    with TrackerProcess("cpcf", frames[0].shape, COLD, cn_table=None) as proc:
        proc.submit(0, frames[0], tuple(boxes[0]))
        proc.submit(1, frames[1])
        with pytest.raises(RuntimeError, match="2 frames in flight"):
            proc.submit(2, frames[2])
        proc.collect()
        proc.submit(2, frames[2])  # a slot is free again
        assert proc.pending == 2


def test_child_warnings_are_reissued_in_the_parent(tmp_path, monkeypatch):
    # nothing configured or cached, and no download on this closed network: the child warns while it builds
    monkeypatch.delenv("UAVTRACK_CN_TABLE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    frames, boxes = moving_target_sequence(n_frames=1, frame_hw=(120, 160))
    with pytest.warns(Warning, match="Color Names table"):
        with TrackerProcess("cpcf", frames[0].shape, COLD, cn_table="auto") as proc:
            proc.wait_ready()
            assert proc.features == ["gray", "fhog"]


@pytest.mark.filterwarnings("ignore:Color Names table unavailable")
@pytest.mark.parametrize("shape", [(120, 160, 3), (120, 160)])
def test_the_warm_up_sequence_exercises_tracking(shape):
    """The warm-up must reach ``update`` (where most JIT code runs), not fail or lose a static target."""
    frames, box = warm_up_frames(shape)
    assert [f.shape for f in frames] == [shape] * 3 and frames[0].dtype == np.uint8
    assert not any(f.flags.writeable for f in frames)  # as the seams hand frames: the read-only kernels compile
    tracker = create_tracker("cpcf", cn_table=None)
    tracker.initialize(frames[0], box)
    moved = [tracker.update(f).box for f in frames[1:]]
    # the square moves (+2, +1) px per frame
    assert moved[-1][0] - box[0] == pytest.approx(4, abs=1) and moved[-1][1] - box[1] == pytest.approx(2, abs=1)


_PARENT = textwrap.dedent("""
    import json, os, signal, sys, time
    from sim.loop.tracker_process import TrackerProcess, TrackerProcessConfig
    proc = TrackerProcess("cpcf", (48, 64, 3), TrackerProcessConfig(warm_up=False), cn_table=None)
    proc.wait_ready()
    print(json.dumps({"pid": proc.pid, "shm": proc.shm_names}), flush=True)
    if sys.argv[1] == "raise":
        raise SystemExit("leaving without close()")
    if sys.argv[1] == "sigkill_stopped_child":
        os.kill(proc.pid, signal.SIGSTOP)  # cannot notice a closed pipe: only PDEATHSIG can end it
    time.sleep(120)
""")


@linux_only
@pytest.mark.parametrize("how", ["sigkill", "sigkill_stopped_child", "raise"])
def test_nothing_survives_the_parent(how):
    """A SIGKILLed parent takes its child along (PDEATHSIG, even a stopped child) and its ring goes with the
    resource tracker; a parent that exits without close() cleans up at exit."""
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, how], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        line = parent.stdout.readline()
        assert line, f"parent failed: {parent.stderr.read()}"
        info = json.loads(line)
        assert not _gone(info["pid"]) and all(_shm_exists(n) for n in info["shm"])
        if how.startswith("sigkill"):
            parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
    finally:
        if parent.poll() is None:
            parent.kill()
        parent.wait()
        parent.stdout.close()
        parent.stderr.close()
    assert _wait_until(lambda: _gone(info["pid"]), 5.0), "tracker child outlived its parent"
    assert _wait_until(lambda: not any(_shm_exists(n) for n in info["shm"]), 5.0), "shared memory outlived its owner"


class _WritesIntoItsFrame:
    """A tracker that blanks the frame it is handed (as one that draws on it would)."""

    def initialize(self, frame, box):
        frame[:] = 0
        return TrackResult(box=np.asarray(box, float), score=1.0)

    update = lambda self, frame: self.initialize(frame, (1, 1, 4, 4))  # noqa: E731


def test_an_in_process_tracker_gets_a_read_only_frame_and_the_buffer_is_kept():
    frame = np.full((24, 32, 3), 77, np.uint8)
    seam = InlineTracker(_WritesIntoItsFrame(), spec="writer")
    seam.submit(0, frame, (2, 2, 8, 8))
    with pytest.raises(ValueError, match="read-only"):
        seam.collect()  # its own error, so the loop counts it as the tracker's failure
    assert frame.flags.writeable and np.all(frame == 77)  # the buffer the log and the next frame share


def test_a_child_process_tracker_gets_a_read_only_frame():
    frame = np.full((24, 32, 3), 77, np.uint8)
    with TrackerProcess("tests.sim.hostile_trackers:WritesIntoItsFrame", frame.shape, COLD) as proc:
        proc.submit(0, frame, (2, 2, 8, 8))
        proc.collect(timeout_s=30)  # initialize only reads
        proc.submit(1, frame)
        with pytest.raises(ValueError, match="read-only"):
            proc.collect(timeout_s=30)  # its own error, raised here as in-process
    assert np.all(frame == 77)


@pytest.mark.parametrize("name", ["cpcf", "srdcf", "kcf", "fdsst", "staple", "bacf", "strcf", "nanotrack", "mil"])
def test_built_in_trackers_track_from_read_only_frames(name):
    if name == "nanotrack":
        shared_path("UAVTRACK_NANOTRACK")  # its weights: skip without them, fail under CI
    frames, boxes = moving_target_sequence(n_frames=6)
    seam = InlineTracker(create_tracker(name, cn_table=None), spec=name)
    for k, frame in enumerate(frames):
        seam.submit(k, frame, boxes[0] if k == 0 else None)
        result, _ = seam.collect()
        assert np.all(np.isfinite(result.box))
