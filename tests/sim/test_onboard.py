"""Onboard timing: the tracker's computing time decides which frames it sees and when its results land.

The timeline model alone, then closed-loop runs and the env on tiny cameras:
a 100 ms tracker at 30 Hz tracks every third frame and its results land
100 ms late; ``fixed`` timing writes what it always did; a calibrated run
replays bit for bit from its recorded cost; the CLI's ``--realtime`` is the
measured timing.
"""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenes.loader import load_scene
from sim.loop.frame_row import CSV_COLUMNS
from sim.loop.onboard import OnboardTimeline
from sim.loop.runner import ClosedLoop, RunOptions, write_summary

REPO = Path(__file__).resolve().parents[2]
TINY = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}
WALL = ("render_ms", "truth_ms", "track_ms", "control_ms")  # wall-clock columns: they differ from run to run


def _scene(**over):
    return load_scene("chase_car", {**TINY, **over})


def _timeline(**onboard) -> OnboardTimeline:
    return OnboardTimeline(_scene(**{f"onboard.{k}": v for k, v in onboard.items()}))


def _pattern(tl: OnboardTimeline, n: int, track_s=lambda k: 0.0):
    """(frames taken, their arrival delays in control steps) over ``n`` frames at the scene's camera rate."""
    taken, delays = [], []
    for k in range(n):
        t = k / 30
        if tl.takes(t):
            taken.append(k)
            delays.append(tl.arrival_step(k, t, track_s(k)) - k * tl.ctrl_per_frame)
    return taken, delays


# ---------------------------------------------------------------- the model alone


def test_a_100_ms_tracker_at_30_hz_takes_one_frame_in_three_and_lands_100_ms_late():
    taken, delays = _pattern(_timeline(timing="compute", cost_ms=100.0), 90)
    assert taken == list(range(0, 90, 3))  # frame 3 is exposed exactly as the tracker frees up: it is taken
    assert set(delays) == {12}  # 12 control steps at 120 Hz = 100 ms


def test_the_busy_time_is_cost_times_speed_factor_and_transport_only_delays_the_result():
    taken, delays = _pattern(_timeline(timing="compute", cost_ms=27.5, speed_factor=4.0, transport_ms=20.0), 60)
    assert taken == list(range(0, 60, 4))  # busy 110 ms: frames 1-3 are exposed meanwhile
    assert set(delays) == {16}  # 130 ms rounded up to the next control step (8.33 ms): 16 steps = 133 ms
    fast = _timeline(timing="compute", cost_ms=1.0)
    taken, delays = _pattern(fast, 10)
    assert taken == list(range(10)) and set(delays) == {1}  # 1 ms lands on the next control step


def test_measured_timing_uses_each_frames_wall_time_and_is_not_reproducible():
    tl = _timeline(timing="measured", speed_factor=2.0, cost_ms=999.0)  # the cost is not used
    taken, delays = _pattern(tl, 12, track_s=lambda k: 0.030 if k == 0 else 0.010)
    assert taken == [0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]  # 60 ms on frame 0 (skips frame 1), then 20 ms
    assert delays == [8] + [3] * 10 and not tl.reproducible
    assert tl.describe()["cost_ms"] is None


def test_fixed_timing_takes_every_frame_with_the_scene_latency():
    tl = OnboardTimeline(_scene(latency_frames=2.0))
    taken, delays = _pattern(tl, 10)
    assert not tl.active and taken == list(range(10)) and set(delays) == {8}


def test_the_result_age_is_that_of_the_newest_result_arrived_by_the_exposure():
    tl = _timeline(timing="compute", cost_ms=100.0)
    ages = []
    for k in range(10):
        t = k / 30
        if tl.takes(t):
            tl.arrival_step(k, t, 0.0)
        ages.append(tl.result_age(k, t))
    assert all(math.isnan(a) for a in ages[:3])  # frame 0's result lands at frame 3's exposure
    assert ages[3:] == pytest.approx([0.1, 0.1 + 1 / 30, 0.1 + 2 / 30] * 2 + [0.1], abs=1e-12)


# ---------------------------------------------------------------- closed-loop runs


def _run(tmp_path, name, cfg, tracker="oracle", duration=1.0, spy=None):
    out = tmp_path / name
    loop = ClosedLoop(cfg, RunOptions(tracker=tracker, duration_s=duration), frames_csv=out / "frames.csv")
    if spy is not None:
        real = loop.stack.observe

        def observe(m):
            spy.append(m)
            return real(m)

        loop.stack.observe = observe
    rec = loop.run()
    assert rec.error is None
    summary = write_summary(rec, out)
    with open(out / "frames.csv") as fh:
        rows = list(csv.reader(fh))
    return summary, rows


def _simulated(rows):
    """frames.csv without its wall-clock columns."""
    keep = [i for i, c in enumerate(rows[0]) if c not in WALL]
    return [[r[i] for i in keep] for r in rows]


def _keys(d: dict, prefix=""):
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        if isinstance(v, dict) and k not in ("versions", "overrides"):
            out |= _keys(v, prefix + k + ".")
    return out


@pytest.mark.rendering
def test_a_100_ms_tracker_in_the_loop_tracks_every_third_frame_and_its_results_land_100_ms_late(tmp_path):
    got = []
    summary, rows = _run(tmp_path, "c", _scene(**{"onboard.timing": "compute", "onboard.cost_ms": 100.0}), spy=got)
    head = rows[0]
    assert tuple(head) == CSV_COLUMNS + ("result_age_s",)
    col = {c: i for i, c in enumerate(head)}
    tracked = [int(r[col["tracked"]]) for r in rows[1:]]
    assert tracked == [int(k % 3 == 0) for k in range(30)]
    assert all(r[col["track_x"]] == "nan" for r in rows[1:] if r[col["tracked"]] == "0")
    assert [m.frame_time for m in got] == pytest.approx([k / 30 for k in range(0, 27, 3)], abs=1e-12)  # frame 27's
    # result would land at t = 1.0 s, after the last frame
    assert [m.available_time - m.frame_time for m in got] == pytest.approx([0.1] * len(got), abs=1e-12)
    ages = [float(r[col["result_age_s"]]) for r in rows[1:]]
    assert all(math.isnan(a) for a in ages[:3]) and ages[3:6] == pytest.approx([0.1, 0.1 + 1 / 30, 0.1 + 2 / 30],
                                                                             abs=1e-6)
    ob = summary["onboard"]
    assert ob == {"timing": "compute", "cost_ms": 100.0, "calibrated": False, "speed_factor": 1.0,
                  "transport_ms": 0.0, "reproducible": True, "frames_tracked": 10, "frames_skipped": 20,
                  "median_result_age_s": pytest.approx(0.1 + 1 / 30, abs=1e-9)}
    assert summary["deterministic"] is True
    assert summary["tracking"]["scored_frames"] <= 10  # only the frames the tracker saw are scored


@pytest.mark.rendering
def test_fixed_timing_writes_the_same_frames_and_summary_as_a_scene_without_the_section(tmp_path):
    # pipelined in a tracker process (the default path), a real tracker, one frame of latency
    absent, rows_absent = _run(tmp_path, "absent", _scene(), tracker="srdcf")
    fixed, rows_fixed = _run(tmp_path, "fixed", _scene(**{"onboard.timing": "fixed", "onboard.speed_factor": 8.0,
                                                            "onboard.cost_ms": 50.0}), tracker="srdcf")
    assert tuple(rows_absent[0]) == tuple(rows_fixed[0]) == CSV_COLUMNS  # no result_age_s column
    assert CSV_COLUMNS[-1] == "control_ms" and "result_age_s" not in CSV_COLUMNS
    assert _simulated(rows_absent) == _simulated(rows_fixed) and len(rows_fixed) == 31
    assert "onboard" not in fixed and _keys(absent) == _keys(fixed)
    for section in ("tracking", "closed_loop", "effort", "disturbances"):
        assert absent[section] == fixed[section]
    assert [int(r[CSV_COLUMNS.index("tracked")]) for r in rows_fixed[1:]] == [1] * 30


@pytest.mark.rendering
def test_a_calibrated_run_replays_bit_for_bit_from_its_recorded_cost(tmp_path):
    # srdcf costs a few ms a frame here: 40 times slower, it skips frames
    over = {"onboard.timing": "compute", "onboard.speed_factor": 40.0, "onboard.calibration_frames": 5,
            "onboard.calibration_warmup": 1}
    first, rows_first = _run(tmp_path, "calibrated", _scene(**over), tracker="srdcf")
    ob = first["onboard"]
    assert ob["calibrated"] is True and 0 < ob["cost_ms"] < 1000 and ob["reproducible"] is True
    assert ob["frames_tracked"] + ob["frames_skipped"] == 30
    again, rows_again = _run(tmp_path, "replay", _scene(**over, **{"onboard.cost_ms": ob["cost_ms"]}), tracker="srdcf")
    assert again["onboard"] == {**ob, "calibrated": False}
    assert _simulated(rows_again) == _simulated(rows_first)
    # the replay flies exactly the frames the model picks for that cost
    col = rows_first[0].index("tracked")
    taken, _ = _pattern(OnboardTimeline(_scene(**over), cost_ms=ob["cost_ms"]), 30)
    assert [k for k, r in enumerate(rows_again[1:]) if r[col] == "1"] == taken and len(taken) < 30


@pytest.mark.rendering
def test_the_rerun_log_of_a_compute_run_draws_the_box_on_tracked_frames_only_and_plots_the_result_age(tmp_path):
    from sim.rerun import paths
    from sim.rerun.loop_logger import RerunLogger, RerunSinks

    from .test_rerun_log import read_column, read_rrd

    cfg = _scene(**{"onboard.timing": "compute", "onboard.cost_ms": 100.0})
    loop = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=0.5))
    rrd = tmp_path / "run.rrd"
    loop.observer = RerunLogger(loop, RerunSinks(rrd_path=rrd))
    assert loop.run().error is None
    frames, statics, _ = read_rrd(rrd)
    track = f"/{paths.TRACK_BOX}"
    assert frames[track] == list(range(15))  # every frame logs the box: an empty one where the tracker skipped
    sizes = read_column(rrd, track, "half_sizes")
    drawn = [k for k, v in sorted(sizes.items()) if v and np.all(np.isfinite(np.asarray(v[0], float)))]
    assert drawn == [0, 3, 6, 9, 12]
    assert paths.RESULT_AGE.startswith("plots/") and frames[f"/{paths.RESULT_AGE}"] == list(range(3, 15))
    ages = read_column(rrd, f"/{paths.RESULT_AGE}", "scalars")
    assert ages[3][0] == pytest.approx(0.1, abs=1e-9) and f"/{paths.RESULT_AGE}" in statics


# ---------------------------------------------------------------- the env


@pytest.mark.rendering
def test_the_env_sees_only_the_frames_the_tracker_took_and_the_newest_result_arrived():
    from sim.envs import ActiveTrackingEnv

    env = ActiveTrackingEnv("chase_car", {**TINY, "onboard.timing": "compute", "onboard.cost_ms": 100.0},
                            obs_size=(32, 24), tracker="oracle")
    try:
        obs, info = env.reset(seed=3)
        tracked, ages, boxes = [info["tracked"]], [info["result_age_s"]], [obs["track"].copy()]
        for _ in range(9):
            obs, _, _, _, info = env.step(np.zeros(6, np.float32))
            tracked.append(info["tracked"])
            ages.append(info["result_age_s"])
            boxes.append(obs["track"].copy())
    finally:
        env.close()
    assert tracked == [k % 3 == 0 for k in range(10)]
    assert ages[:3] == [None, None, None] and ages[3] == pytest.approx(0.1, abs=1e-9)
    assert all(not b.any() for b in boxes[:3]) and all(b.any() for b in boxes[3:])  # nothing before 100 ms
    assert np.array_equal(boxes[3], boxes[4]) and np.array_equal(boxes[4], boxes[5])  # frame 0's, held
    assert env.onboard_cost_ms == 100.0


# ---------------------------------------------------------------- the CLI


@pytest.mark.rendering
def test_realtime_on_the_command_line_is_the_measured_timing(tmp_path):
    out = tmp_path / "rt"
    res = subprocess.run([sys.executable, "-m", "sim.cli", "run", "chase_car", "--tracker", "oracle", "--duration",
                          "0.5", "--set", "camera.width=160", "--set", "camera.height=120", "--set",
                          "environment.texture_px=256", "--realtime", "--onboard-speed", "2", "--no-rrd", "--quiet",
                          "--out", str(out)], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["deterministic"] is False
    assert {k: s["onboard"][k] for k in ("timing", "speed_factor", "reproducible", "cost_ms")} == {
        "timing": "measured", "speed_factor": 2.0, "reproducible": False, "cost_ms": None}
    assert "onboard      measured" in res.stdout
    with open(out / "frames.csv") as fh:
        assert next(csv.reader(fh))[-1] == "result_age_s"


# ---------------------------------------------------------------- sweeps


ONBOARD_SWEEP = """
name = "onb"
base_scene = "chase_car"
trackers = ["oracle", "srdcf"]
seeds = [1, 2]
duration_s = 0.5
[grid]
"camera.width" = [160]
"camera.height" = [120]
"onboard.timing" = ["compute"]
"onboard.speed_factor" = [1.0, 4.0]
"""


@pytest.fixture
def fake_sweep(monkeypatch):
    """The sweep's calibrations and runs, recorded instead of flown."""
    import sim.experiments.sweep as sweep_module
    import sim.loop.calibration as calibration

    calls = {"calibrate": [], "execute": []}

    def calibrate(cfg, tracker, cn_table="auto"):
        calls["calibrate"].append((tracker, cfg.seed, cfg.onboard.speed_factor))
        return {"oracle": 0.25, "srdcf": 7.5}[tracker]

    def execute(spec, tracker_process=True, reuse_builds=True, onboard_costs=None):
        from sim.experiments import stats

        calls["execute"].append((spec, dict(onboard_costs or {})))
        rec = {"run_id": spec.run_id, "base_scene": spec.base_scene, "params": dict(spec.params),
               "tracker": spec.tracker, "seed": spec.seed, "duration_s": spec.duration_s, "ok": True, "error": None,
               "summary": {"frames": 15, "frames_planned": 15,
                           "tracking": {"auc": 0.5, "precision": 0.5, "scored_frames": 15},
                           "closed_loop": {"in_frame_ratio": 1.0, "time_to_first_loss_s": None, "track_losses": 0},
                           "disturbances": {"hidden_fraction": 0.0, "min_visible_in_view": 1.0},
                           "runtime": {"sim_seconds": 0.5}},
               "timing": {"wall_seconds": 1.0}}
        rec["outcome"] = stats.outcome(rec)
        return rec

    monkeypatch.setattr(calibration, "calibrate_cost_ms", calibrate)
    monkeypatch.setattr(sweep_module, "execute", execute)
    return calls


def test_a_sweep_calibrates_each_tracker_once_and_a_resumed_one_reuses_its_costs(tmp_path, fake_sweep):
    from sim.experiments.report import write_report
    from sim.experiments.sweep import load_sweep, load_records, run_sweep

    p = tmp_path / "onb.toml"
    p.write_text(ONBOARD_SWEEP)
    sw = load_sweep(p)
    out = tmp_path / "out"
    run_sweep(sw, out, check=False)
    # once per tracker, on the first cell (speed factor 1) and the first seed, before any run
    assert fake_sweep["calibrate"] == [("oracle", 1, 1.0), ("srdcf", 1, 1.0)]
    costs = {"oracle": 0.25, "srdcf": 7.5}
    assert len(fake_sweep["execute"]) == 8 and all(c == costs for _, c in fake_sweep["execute"])
    assert all("onboard.cost_ms" not in dict(spec.params) for spec, _ in fake_sweep["execute"])  # not in the run id
    stored = json.loads((out / "calibration.json").read_text())
    assert stored["cost_ms"] == costs and stored["seed"] == 1 and stored["scene"] == "chase_car"
    assert stored["params"]["onboard.speed_factor"] == 1.0
    assert json.loads((out / "summary.json").read_text())["onboard_calibration"] == stored
    # resumed: a lost run is flown again with the stored costs, nothing is calibrated again
    (out / "runs" / f"{sw.runs()[5].run_id}.json").unlink()
    fake_sweep["calibrate"].clear()
    fake_sweep["execute"].clear()
    run_sweep(sw, out, check=False)
    assert fake_sweep["calibrate"] == [] and [(s.run_id, c) for s, c in fake_sweep["execute"]] == [
        (sw.runs()[5].run_id, costs)]
    # extended by a seed: the same cost model
    run_sweep(sw.with_seeds(3), out, check=False)
    assert fake_sweep["calibrate"] == [] and all(c == costs for _, c in fake_sweep["execute"])
    assert json.loads((out / "calibration.json").read_text()) == stored
    records, _ = load_records(sw, out)
    report = write_report(sw, records, out).read_text()
    assert "**Onboard cost**" in report and "`srdcf` 7.500 ms (133 fps)" in report and "`oracle` 0.250 ms" in report


def test_a_sweep_without_compute_timing_calibrates_nothing_and_writes_no_calibration(tmp_path, fake_sweep):
    from sim.experiments.sweep import load_sweep, run_sweep

    p = tmp_path / "fixed.toml"
    p.write_text(ONBOARD_SWEEP.replace('"onboard.timing" = ["compute"]', '"onboard.timing" = ["fixed"]'))
    out = tmp_path / "out"
    run_sweep(load_sweep(p), out, check=False)
    assert fake_sweep["calibrate"] == [] and all(c == {} for _, c in fake_sweep["execute"])
    assert not (out / "calibration.json").exists()
    assert "onboard_calibration" not in json.loads((out / "summary.json").read_text())


@pytest.mark.rendering
def test_a_sweep_run_flies_the_cost_it_is_given_outside_its_run_id(tmp_path):
    from sim.experiments.sweep import execute, load_sweep

    p = tmp_path / "onb.toml"
    p.write_text(ONBOARD_SWEEP)
    spec = load_sweep(p).runs()[0]
    rec = execute(spec, tracker_process=False, onboard_costs={spec.tracker: 100.0})
    assert rec["outcome"] == "completed", rec.get("error")
    ob = rec["summary"]["onboard"]
    assert (ob["cost_ms"], ob["calibrated"], ob["frames_tracked"]) == (100.0, False, 5)
    assert rec["run_id"] == spec.run_id and "onboard.cost_ms" not in rec["params"]


def test_the_onboard_study_flies_the_five_trackers_at_four_speeds_on_fast_motion_with_20_seeds():
    import tomllib

    from sim.experiments.sweep import load_sweep
    from tracker.registry import TRACKER_NAMES

    path = REPO / "scenes" / "sweeps" / "onboard.toml"
    data = tomllib.loads(path.read_text())
    assert data["base_scene"] == "fast_motion" and data["baseline"] == "srdcf"
    assert data["trackers"] == ["cpcf", "cpcf_paper", "srdcf", "nanotrack", "mil"]
    assert data["grid"] == {"onboard.timing": ["compute"], "onboard.speed_factor": [1.0, 4.0, 8.0, 16.0]}
    assert data["seeds"] == list(range(1, 21)) and data["contrasts"] == [["cpcf_paper", "cpcf"], ["nanotrack", "cpcf"]]
    if "nanotrack" in TRACKER_NAMES:
        sw = load_sweep(path)
        assert len(sw.runs()) == 5 * 4 * 20 and sw.swept == ("onboard.speed_factor", "onboard.timing")


@pytest.mark.rendering
def test_a_tracker_that_fails_while_its_cost_is_calibrated_ends_the_run_tracker_failed(tmp_path):
    from sim.experiments import stats
    from sim.experiments.onboard_costs import sweep_costs
    from sim.experiments.sweep import load_sweep

    quits = "tests.sim.hostile_trackers:QuitWhenLost"  # raises on its 5th update: inside the calibration's frames
    cfg = _scene(**{"onboard.timing": "compute"})
    rec = ClosedLoop(cfg, RunOptions(tracker=quits, duration_s=1.0)).run()
    assert rec.error.startswith("TrackerFailed: ") and "lost it, giving up" in rec.error
    assert "calibrating its onboard cost" in rec.error and len(rec) == 0
    summary = write_summary(rec, tmp_path / "run")
    assert stats.outcome({"summary": summary, "error": rec.error}) == stats.TRACKER_FAILED
    # a sweep keeps the costs of the others and names the failure; its runs then fail the same way, one by one
    p = tmp_path / "onb.toml"
    p.write_text(f'name = "onb"\nbase_scene = "chase_car"\ntrackers = ["oracle", "{quits}"]\nbaseline = "oracle"\n'
                 'seeds = [1]\nduration_s = 0.5\n[grid]\n"onboard.timing" = ["compute"]\n'
                 '"camera.width" = [160]\n"camera.height" = [120]\n')
    data = sweep_costs(load_sweep(p), tmp_path)
    assert set(data["cost_ms"]) == {"oracle"} and "lost it, giving up" in data["failed"][quits]
    from sim.experiments.report import _calibration_lines
    assert f"`{quits}` failed while calibrated" in _calibration_lines(tmp_path)[0]
