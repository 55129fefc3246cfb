"""The closed loop: oracle bounds, one instant per row, latency, determinism, divergence, streaming and the run command."""

import csv
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from controllers.chase import standoff_error
from scenes.loader import load_scene
from sim.loop.frame_row import CSV_COLUMNS
from sim.loop.runner import ClosedLoop, RunOptions, write_summary
from tracker.benchmark.metrics import SUCCESS_THRESHOLDS

from .child_progress import Child

pytestmark = pytest.mark.rendering

SUMMARY_KEYS = {
    "tracking": {"precision", "auc", "mean_center_error_px"},
    "closed_loop": {"in_frame_ratio", "center_offset_rms_px", "standoff_error_rms_m", "track_losses", "lost_seconds",
                    "time_to_first_loss_s"},
    "effort": {"gimbal_rate_rms_dps", "max_tilt_deg"},
    "runtime": {"sim_seconds", "wall_seconds", "realtime_factor", "tracker_fps", "render_fps"},
}


def _scene(**over):
    base = {"environment.texture_px": 1024}
    base.update(over)
    return load_scene("chase_car", base)


class _Rows:
    def __init__(self):
        self.rows, self.events, self.closed = [], [], None

    def on_frame(self, row, image, result):
        assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
        self.rows.append(row)

    def on_event(self, event):
        self.events.append(event)

    def close(self, error=None):
        self.closed = error


def test_oracle_keeps_target_centred_and_streams_every_frame(tmp_path):
    obs = _Rows()
    loop = ClosedLoop(_scene(), RunOptions(tracker="oracle", duration_s=8.0), observer=obs,
                      frames_csv=tmp_path / "frames.csv")
    rec = loop.run()
    s = write_summary(rec, tmp_path)
    assert rec.error is None and s["frames"] == 240 and len(obs.rows) == 240 and obs.closed is None
    assert s["closed_loop"]["in_frame_ratio"] == 1.0
    assert s["closed_loop"]["center_offset_rms_px"] < 15
    assert s["tracking"]["precision"] == 1.0 and s["closed_loop"]["track_losses"] == 0 and not obs.events
    # the box is this frame's own (a frame-late one is 0.16 px off here: the chase keeps the car still on screen)
    assert s["tracking"]["mean_center_error_px"] < 1e-6
    for section, keys in SUMMARY_KEYS.items():
        assert keys <= set(s[section])
    assert {"scene", "tracker", "seed", "deterministic", "versions"} <= set(s)
    with open(tmp_path / "frames.csv") as fh:
        lines = list(csv.reader(fh))
    assert tuple(lines[0]) == CSV_COLUMNS and len(lines) == 241 and all(len(r) == len(CSV_COLUMNS) for r in lines)
    assert [int(r[0]) for r in lines[1:]] == list(range(240))
    # the summary's standoff RMS is the RMS of the rows' errors, which are the controller's own metric
    errs = np.array([r.standoff_error_m for r in obs.rows])
    assert math.isclose(s["closed_loop"]["standoff_error_rms_m"], float(np.sqrt(np.mean(errs**2))), rel_tol=1e-9)


def test_an_exact_oracle_scores_the_top_auc_that_a_frame_late_box_misses():
    # Under rotor vibration the car jitters on screen from frame to frame. The oracle's box is the frame's own
    # projected truth, so its IoU is 1 on every scored frame and its AUC is the top of the success curve: every
    # threshold but the last (IoU > 1). Measured, 4 s at 320x240: a box one frame late scores 0.918 (centre
    # error 0.91 px), the exact one 20/21 = 0.952.
    cfg = load_scene("vibration", {"camera.width": 320, "camera.height": 240, "environment.texture_px": 512})
    rec = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=4.0)).run()
    tracking = rec.summary()["tracking"]
    assert rec.error is None
    top = (len(SUCCESS_THRESHOLDS) - 1) / len(SUCCESS_THRESHOLDS)
    assert tracking["auc"] >= top - 1e-9, tracking
    assert tracking["mean_center_error_px"] < 1e-6, tracking


def test_the_occlusion_scene_hides_the_car_when_flown():
    # issue 17: oracle-flown, >= 5 % of frames less than half visible and a stretch >= 0.5 s under 10 % visible
    # (the whole run on seeds 1-3: benchmarks/target_visibility.py; here the first 8 s of seed 1: 18 %, 1.0 s)
    from benchmarks.target_visibility import HIDDEN_STRETCH_TARGET_S, OCCLUDED_SHARE_TARGET, visibility_figures

    r = visibility_figures("occlusion", 160, 8.0, seed=1)
    assert r["error"] is None and r["frames"] == 240
    assert r["occluded"] >= OCCLUDED_SHARE_TARGET and r["hidden_stretch_s"] >= HIDDEN_STRETCH_TARGET_S, r
    assert r["in_frame"] == 1.0 and r["min_altitude"] > 4.0, r


def test_rows_hold_the_exposure_instant_and_results_arrive_after_the_latency():
    cfg = _scene(latency_frames=3.0)  # 100 ms: three frames late
    obs = _Rows()
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=3.0), observer=obs)
    at_exposure, delivered, step_times = [], [], []
    sync = loop.world.sync_kinematics

    def sync_and_note():  # called once per frame, just before the capture
        sync()
        at_exposure.append((loop.world.uav_position(), loop.world.gimbal_angles()))

    loop.world.sync_kinematics = sync_and_note
    observe, step = loop.stack.observe, loop.stack.step
    loop.stack.observe = lambda m: (delivered.append((m.frame_time, m.available_time, step_times[-1] if step_times
                                                       else None)), observe(m))[1]

    def step_and_note(state, dt):
        step_times.append(state.t)
        return step(state, dt)

    loop.stack.step = step_and_note
    rec = loop.run()
    assert rec.error is None and len(obs.rows) == 90
    for row, (pos, gimbal) in zip(obs.rows, at_exposure):
        assert row.t == row.k / 30
        np.testing.assert_array_equal(row.uav_pos, pos)  # vehicle read at capture, not after the control steps
        np.testing.assert_array_equal(row.gimbal, gimbal)
        st = loop.world.target_state(row.t)
        np.testing.assert_array_equal(row.target_pos, st.position)
        assert row.standoff_error_m == standoff_error(cfg.chase, row.uav_pos, row.target_pos, row.target_vel, row.t)
    assert len(delivered) == 90 - 3  # the last three results were still in flight when the run ended
    for frame_t, avail_t, previous_step in delivered:
        assert math.isclose(avail_t - frame_t, 0.1, abs_tol=1e-9)
        # delivered just before the control step at the availability time (the previous step ran 1/120 s earlier)
        assert previous_step is None or math.isclose(avail_t - previous_step, 1 / 120, abs_tol=1e-9)
    assert obs.rows[-1].mode == "chase" and rec.summary()["closed_loop"]["in_frame_ratio"] == 1.0


def test_same_scene_seed_tracker_identical(cn_table_path, tmp_path):
    def run(name):
        loop = ClosedLoop(_scene(), RunOptions(tracker="cpcf", duration_s=2.0, cn_table=str(cn_table_path)),
                          frames_csv=tmp_path / f"{name}.csv")
        s = loop.run().summary()
        return s["tracking"], s["closed_loop"], s["effort"]

    assert run("a") == run("b")
    a, b = (tmp_path / "a.csv").read_text(), (tmp_path / "b.csv").read_text()
    cols = CSV_COLUMNS.index("render_ms")  # wall-clock columns differ; everything simulated must not
    strip = lambda text: [line.split(",")[:cols] for line in text.splitlines()]  # noqa: E731
    assert strip(a) == strip(b)


def test_divergence_stops_and_keeps_frames(tmp_path):
    loop = ClosedLoop(_scene(), RunOptions(tracker="oracle", duration_s=6.0), frames_csv=tmp_path / "frames.csv")
    loop.stack.mixer.mix = lambda thrust, torque: np.zeros(4)  # motors off: it falls
    rec = loop.run()
    assert rec.error.startswith("SimulationDiverged: crash into the ground at t=")
    assert 30 < len(rec) < 180
    s = write_summary(rec, tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["error"] == rec.error and s["frames"] == len(rec)
    assert (tmp_path / "frames.csv").read_text().count("\n") == len(rec) + 1


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "sim.cli", *args], capture_output=True, text=True, timeout=600, **kw)


def test_run_command_writes_summary(tmp_path):
    res = _cli("run", "chase_car", "--tracker", "oracle", "--duration", "2", "--out", str(tmp_path), "--quiet",
               "--no-rrd")
    assert res.returncode == 0, res.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["scene"] == "chase_car" and s["tracker"] == "oracle" and s["deterministic"] is True
    assert (tmp_path / "frames.csv").read_text().count("\n") == 61
    assert "in-frame" in res.stdout and "real time" in res.stdout


@pytest.mark.parametrize("args,match", [
    (["--tracker", "bogus"], "unknown tracker"),
    (["--duration", "-1"], "--duration must be positive"),
    (["no_such_scene"], "scene not found"),
])
def test_run_bad_arguments(args, match, tmp_path):
    res = _cli("run", *args, "--out", str(tmp_path), "--quiet")
    assert res.returncode == 2 and match in res.stderr and "Traceback" not in res.stderr
    assert res.stderr.strip().count("\n") == 0


def test_sigkilled_run_keeps_every_finished_frame(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "chase_car", "--tracker", "oracle", "--duration",
                             "60", "--out", str(tmp_path), "--quiet", "--no-rrd"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    frames = tmp_path / "frames.csv"
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and (not frames.exists() or frames.read_text().count("\n") < 31):
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    with open(frames) as fh:
        lines = list(csv.reader(fh))
    assert len(lines) >= 31 and all(len(r) == len(CSV_COLUMNS) for r in lines)
    assert [int(r[0]) for r in lines[1:]] == list(range(len(lines) - 1))


def test_sigterm_mid_run_keeps_partial_results(tmp_path):
    child = Child("run", "chase_car", "--tracker", "oracle", "--duration", "60", "--out", str(tmp_path), "--no-rrd")
    seen = child.wait_for_frames(30)
    child.proc.send_signal(signal.SIGTERM)
    code, _, err = child.finish()
    assert code == 143, err
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["error"] == "interrupted" and seen <= s["frames"] < s["frames_planned"]


_TIMING_COLUMNS = {"render_ms", "truth_ms", "track_ms", "control_ms"}


def _untimed_csv(path) -> list[list[str]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, name in enumerate(rows[0]) if name not in _TIMING_COLUMNS]
    return [[r[i] for i in keep] for r in rows]


def test_pipelined_and_serial_runs_are_bit_identical(tmp_path):
    """Tracking in a second process while the next frame renders changes nothing but the wall time."""
    cfg = load_scene("chase_car", {"camera.width": 320, "camera.height": 240})
    assert cfg.latency_control_steps >= cfg.rates.control_hz // cfg.rates.camera_hz  # one frame: may pipeline
    summaries, csvs = {}, {}
    for pipelined in (False, True):
        loop = ClosedLoop(cfg, RunOptions(tracker="cpcf", duration_s=2.0, tracker_process=pipelined),
                          frames_csv=tmp_path / f"frames-{pipelined}.csv")
        assert (type(loop.tracking).__name__ == "TrackerProcess") == pipelined
        summary = loop.run().summary()
        assert summary["frames"] == 60
        summary.pop("runtime")
        summaries[pipelined] = json.dumps(summary, sort_keys=True)
        csvs[pipelined] = _untimed_csv(tmp_path / f"frames-{pipelined}.csv")
    assert summaries[True] == summaries[False]
    assert csvs[True] == csvs[False]
    assert len(csvs[True]) == 61


def test_movers_updated_once_per_frame_give_the_same_run_as_every_control_step():
    """The runner moves the target, traffic and walkers only before each exposure: their geoms are visual, so
    moving them at every control step (as it once did) must change neither the flight nor a pixel."""
    import hashlib

    cfg = load_scene("chase_car", {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256})
    assert cfg.environment.shadows == "baked"

    class Digest(_Rows):
        def __init__(self):
            super().__init__()
            self.images = hashlib.sha256()

        def on_frame(self, row, image, result):
            super().on_frame(row, image, result)
            self.images.update(image.tobytes())

    untimed = lambda row: [np.asarray(getattr(row, k)).tobytes() for k in row.__dataclass_fields__  # noqa: E731
                           if k not in ("render_s", "truth_s", "track_s", "control_s")]
    runs = []
    for every_step in (False, True):
        obs = Digest()
        loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=1.0), observer=obs)
        assert not np.any(loop.world.model.geom_contype) and loop.world._walkers  # nothing collides; people walk
        if every_step:
            world, step, moves = loop.world, loop.world.step, []

            def step_after_moving(n, **kw):
                moves.append(len(moves) + 1)
                world.update_kinematics(moves[-1] * (1.0 / cfg.rates.control_hz))
                return step(n, **kw)

            world.step = step_after_moving
        rec = loop.run()
        assert rec.error is None and rec.n == 30
        runs.append(([untimed(r) for r in obs.rows], obs.images.hexdigest(), loop.world.data.qpos.tobytes()))
    assert len(moves) == 30 * cfg.rates.control_hz // cfg.rates.camera_hz
    assert runs[0] == runs[1]
