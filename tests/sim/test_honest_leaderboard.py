"""Issue 27: no tracker reads the answer, every tracker failure counts, nothing hangs.

The hostile trackers are in :mod:`tests.sim.hostile_trackers`; each test
names the rule it holds and would fail on the code before the fix.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from scenes.loader import load_scene
from sim.cli import main
from sim.loop.runner import ClosedLoop, RunOptions
from sim.loop.tracker_process import TrackerProcess
from tests.tracker.test_dataset_cli import _write_dataset

HOSTILE = "tests.sim.hostile_trackers"
TINY = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}
rendering = pytest.mark.rendering


def _scores(tracker: str, duration_s: float = 1.5, **options) -> dict:
    rec = ClosedLoop(load_scene("chase_car", {**TINY, "latency_frames": 0}),
                     RunOptions(tracker=tracker, duration_s=duration_s, **options)).run()
    assert rec.error is None, rec.error
    tracking = rec.summary()["tracking"]
    return {k: tracking[k] for k in ("precision", "auc", "mean_center_error_px")}


# ------------------------------------------------------------------------------------------------ 1. no cheating


@rendering
def test_a_cheat_in_run_scores_as_a_frozen_box_never_as_the_oracle():
    frozen = _scores(f"{HOSTILE}:Frozen")
    oracle = _scores("oracle")
    assert oracle["auc"] > frozen["auc"] + 0.05  # the cheat would have something to gain
    # latency 0 tracks synchronously; tracker_process=False asked for in-process tracking: a plugin never gets it
    for in_process in (False, True):
        assert _scores(f"{HOSTILE}:Cheat", tracker_process=not in_process) == frozen


@rendering
def test_a_user_tracker_runs_in_its_own_process_even_when_inline_tracking_is_asked():
    loop = ClosedLoop(load_scene("chase_car", TINY), RunOptions(tracker=f"{HOSTILE}:Frozen", duration_s=0.1,
                                                                tracker_process=False))
    try:
        assert isinstance(loop.tracking, TrackerProcess) and loop.tracking.config.synchronous
    finally:
        loop.run()
    builtin = ClosedLoop(load_scene("chase_car", TINY), RunOptions(tracker="srdcf", duration_s=0.1,
                                                                   tracker_process=False, cn_table=None))
    try:
        assert type(builtin.tracking).__name__ == "InlineTracker"  # built-ins may stay in-process, for speed
    finally:
        builtin.run()


def test_a_plugin_module_is_never_imported_by_the_loops_process(tmp_path, monkeypatch):
    """Even its import is code of the user's: it runs in the tracker's process only."""
    import sys

    from sim.loop.tracker_process import check_spec

    (tmp_path / "loud_plugin.py").write_text("import os\nopen(os.environ['MARK'], 'a').write(str(os.getpid()) + '\\n')\n"
                                             "from tests.sim.hostile_trackers import Frozen\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("MARK", str(tmp_path / "imported_in"))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}:{__import__('os').environ.get('PYTHONPATH', '')}")
    assert check_spec("loud_plugin:Frozen").kind == "module"
    pids = (tmp_path / "imported_in").read_text().split()
    assert pids and str(__import__("os").getpid()) not in pids and "loud_plugin" not in sys.modules


@rendering
def test_a_cheat_in_an_inline_sweep_scores_as_a_frozen_box(tmp_path):
    from sim.experiments.sweep import load_sweep, run_sweep

    path = tmp_path / "s.toml"
    path.write_text(f'base_scene = "chase_car"\ntrackers = ["{HOSTILE}:Cheat", "{HOSTILE}:Frozen"]\nseeds = [1]\n'
                    'duration_s = 1.0\n[[list]]\n"camera.width" = 160\n"camera.height" = 120\n'
                    '"environment.texture_px" = 256\nlatency_frames = 0\n')
    records = run_sweep(load_sweep(path), tmp_path / "out", workers=1, tracking="inline")
    by = {r["tracker"].split(":")[1]: r["summary"]["tracking"] for r in records}
    assert all(r["outcome"] == "completed" for r in records)
    assert (by["Cheat"]["precision"], by["Cheat"]["auc"]) == (by["Frozen"]["precision"], by["Frozen"]["auc"])


@rendering
def test_a_cheat_in_the_env_sees_no_truth_box():
    from sim.envs.active_tracking import ActiveTrackingEnv

    tracks = {}
    for name in ("Cheat", "Frozen"):
        env = ActiveTrackingEnv("chase_car", TINY, tracker=f"{HOSTILE}:{name}", obs_size=(32, 24))
        try:
            obs, info = env.reset(seed=1)
            seen, truths = [obs["track"]], [info["truth"]["box"]]
            for _ in range(6):
                obs, *_, info = env.step(np.zeros(6, np.float32))
                seen.append(obs["track"])
                truths.append(info["truth"]["box"])
        finally:
            env.close()
        tracks[name] = np.array(seen)
    # the truth moved (a little, at the start): a cheat handed it would have moved too, far over float32 rounding
    assert np.abs(truths[-1] - truths[0]).max() > 0.05
    np.testing.assert_array_equal(tracks["Cheat"], tracks["Frozen"])


def test_a_cheat_in_bench_scores_as_a_frozen_box(tmp_path, capsys):
    _write_dataset(tmp_path / "data")
    out = tmp_path / "out"
    assert main(["bench", "--data", str(tmp_path / "data"), "--trackers", f"{HOSTILE}:Cheat,{HOSTILE}:Frozen",
                 "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    cheat, frozen = (metrics[f"{HOSTILE}:{n}"]["sequences"]["toy"] for n in ("Cheat", "Frozen"))
    assert (cheat["precision"], cheat["auc"]) == (frozen["precision"], frozen["auc"]) and frozen["auc"] < 0.9


# ------------------------------------------------------------------------------------------------ 2. failures count


def test_a_tracker_failure_is_its_own_outcome_counted_as_a_crash_is():
    from sim.experiments import stats

    summary = {"frames": 30, "frames_planned": 90, "closed_loop": {"in_frame_ratio": 1.0, "time_to_first_loss_s": None},
               "tracking": {"precision": 0.9, "auc": 0.6, "scored_frames": 30}, "runtime": {"sim_seconds": 1.0}}
    failed = {"summary": summary, "error": "TrackerFailed: tracker 'x' failed on frame 30: update raised KeyError"}
    crashed = {"summary": summary, "error": "SimulationDiverged: hit the ground"}
    assert stats.outcome(failed) == stats.TRACKER_FAILED and stats.has_result(failed)
    assert stats.outcome({"summary": summary, "error": "OSError: disk full"}) == stats.ERROR  # the testbed's fault
    for metric in ("in_frame_ratio", "precision", "auc", "time_to_first_loss_s"):
        assert stats.planned_value(failed, metric) == stats.planned_value(crashed, metric)
    assert stats.planned_value(failed, "auc") == pytest.approx(0.6 * 30 / 90)
    assert stats.survival_time(failed) == (1.0, True)  # the failure ends the track: an event, never a censoring


FAILING = ["QuitWhenLost", "ReturnsNone", "ReturnsList", "ReturnsStrBox", "WrongLength", "ExitsHard",
           "RaisesSystemExit", "KillsItself", "Aborts", "RaisesMemoryError"]
REASONS = {"QuitWhenLost": "update raised RuntimeError: lost it, giving up", "ReturnsNone": "update returned NoneType",
           "ReturnsList": "update returned list", "ReturnsStrBox": "the string '1234'",
           "WrongLength": "a box of 3 numbers", "ExitsHard": "died (exit code 3)",
           "RaisesSystemExit": "update raised RuntimeError: SystemExit: 3", "KillsItself": "died (killed by SIGKILL)",
           "Aborts": "died (killed by SIGABRT)", "RaisesMemoryError": "update raised MemoryError: out of memory"}


@rendering
@pytest.mark.parametrize("name", FAILING)
def test_every_kind_of_tracker_failure_ends_the_run_as_tracker_failed_with_the_run_so_far(name):
    from sim.experiments import stats
    from sim.loop.record import summarise
    from tests.sim.hostile_trackers import FAIL_AT

    rec = ClosedLoop(load_scene("chase_car", TINY), RunOptions(tracker=f"{HOSTILE}:{name}", duration_s=0.5)).run()
    assert rec.error.startswith(f"TrackerFailed: tracker '{HOSTILE}:{name}' failed on frame {FAIL_AT} "), rec.error
    assert REASONS[name] in rec.error and "\n" not in rec.error, rec.error
    assert len(rec) == FAIL_AT  # the frames before the failure; the rest count as failures
    assert stats.outcome({"summary": summarise(rec), "error": rec.error}) == stats.TRACKER_FAILED


@rendering
def test_run_with_a_tracker_that_raises_mid_run_says_so_in_one_line_exits_2_and_keeps_the_run(tmp_path, capfd):
    from tests.sim.hostile_trackers import FAIL_AT

    out = tmp_path / "run"
    code = main(["run", "chase_car", "--tracker", f"{HOSTILE}:QuitWhenLost", "--duration", "1", "--out", str(out),
                 "--no-rrd", "--quiet", *[a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]])
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert code == 2
    assert len(err) == 1 and err[0].startswith("uavtrack run: error: TrackerFailed: "), err
    assert f"'{HOSTILE}:QuitWhenLost'" in err[0] and f"frame {FAIL_AT}" in err[0] and "lost it, giving up" in err[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == FAIL_AT and summary["error"].startswith("TrackerFailed")
    assert len((out / "frames.csv").read_text().splitlines()) == FAIL_AT + 1


@rendering
def test_a_negative_width_box_earns_no_precision_in_the_loop():
    rec = ClosedLoop(load_scene("chase_car", TINY), RunOptions(tracker=f"{HOSTILE}:NegWidth", duration_s=0.5)).run()
    tracking = rec.summary()["tracking"]
    assert rec.error is None
    # frame 0 is the init box itself (the truth); every later frame has no area: failed
    assert tracking["precision"] * tracking["scored_frames"] == pytest.approx(1.0)


@rendering
def test_a_sweep_counts_a_tracker_that_quits_as_failed_not_as_an_error(tmp_path):
    from sim.experiments import stats
    from sim.experiments.report import write_report
    from sim.experiments.sweep import load_sweep, run_sweep

    path = tmp_path / "s.toml"
    path.write_text(f'base_scene = "chase_car"\ntrackers = ["{HOSTILE}:Frozen", "{HOSTILE}:QuitWhenLost"]\n'
                    'seeds = [1]\nduration_s = 1.0\n[[list]]\n"camera.width" = 160\n"camera.height" = 120\n'
                    '"environment.texture_px" = 256\n')
    sweep = load_sweep(path)
    records = run_sweep(sweep, tmp_path / "out", workers=1, tracking="inline")
    by = {r["tracker"].split(":")[1]: r for r in records}
    assert by["QuitWhenLost"]["outcome"] == stats.TRACKER_FAILED and by["Frozen"]["outcome"] == stats.COMPLETED
    # the same box as Frozen until it quits, then failures: never better than its honest twin
    for metric in ("in_frame_ratio", "auc", "precision"):
        assert stats.planned_value(by["QuitWhenLost"], metric) < stats.planned_value(by["Frozen"], metric)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["runs_tracker_failed"] == 1 and summary["runs_failed"] == 0
    report = write_report(sweep, records, tmp_path / "out").read_text()
    assert "1 ended by their tracker's failure" in report and "## Runs their tracker ended" in report


def test_bench_keeps_every_finished_trackers_metrics_and_names_each_failure_in_one_line(tmp_path, capfd):
    from tests.sim.hostile_trackers import FAIL_AT

    gt = _write_dataset(tmp_path / "data")
    out = tmp_path / "out"
    names = [f"{HOSTILE}:{n}" for n in ("Frozen", "QuitWhenLost", "NegWidth", "ExitsHard")]
    code = main(["bench", "--data", str(tmp_path / "data"), "--trackers", ",".join(names), "--out", str(out),
                 "--quiet"])
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.startswith("uavtrack bench:")]
    assert code == 2
    # the toy sequence numbers its files from 1: index FAIL_AT is its frame FAIL_AT + 1
    assert len(err) == 2 and all(f"frame {FAIL_AT + 1}: tracker {HOSTILE}:" in ln for ln in err), err
    assert "QuitWhenLost failed: update raised RuntimeError: lost it" in err[0] and "died (exit code 3)" in err[1]
    metrics = json.loads((out / "metrics.json").read_text())
    frozen, quit_, neg, dead = (metrics[n]["sequences"]["toy"] for n in names)
    assert "failures" not in metrics[names[0]] and frozen["frames"] == quit_["frames"] == len(gt)
    assert quit_["auc"] < frozen["auc"] and dead["auc"] == quit_["auc"]
    assert neg["precision"] == pytest.approx(1 / len(gt))  # only its init box counts


def test_trackers_lists_a_plugin_that_exits_as_failing_and_still_lists_the_others(tmp_path, monkeypatch, capsys):
    from tests.tracker.plugin_dist import write_dist_info

    monkeypatch.syspath_prepend(str(write_dist_info(tmp_path, "uavtrack-hostile", "1.0", {
        "a_exits": f"{HOSTILE}:exits_at_build", "b_sysexit": f"{HOSTILE}:system_exit_at_build",
        "c_frozen": f"{HOSTILE}:Frozen"})))
    assert main(["trackers"]) == 0
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()[1:-1]}
    assert rows["a_exits"].split()[3] == "no" and "died (exit code 3)" in rows["a_exits"], rows["a_exits"]
    assert rows["b_sysexit"].split()[3] == "no" and "SystemExit: 4" in rows["b_sysexit"], rows["b_sysexit"]
    assert rows["c_frozen"].split()[3] == "yes" and rows["cpcf"].split()[1:3] == ["built-in", "yes"]


@pytest.mark.parametrize("attr,detail", [("ExitsHard", "died (exit code 3)"),
                                         ("RaisesSystemExit", "RuntimeError: SystemExit: 3")])
def test_check_tracker_reports_a_tracker_that_exits_mid_sequence_as_failing(capsys, attr, detail):
    assert main(["check-tracker", f"{HOSTILE}:{attr}", "--no-spawn"]) == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("interface"))
    assert "FAIL" in line and "update on frame 5" in line and detail in line, line
    assert out.rstrip().endswith("FAILED: interface")


@pytest.mark.parametrize("attr,detail", [("exits_at_build", "died (exit code 3)"),
                                         ("system_exit_at_build", "building it raised SystemExit: 4")])
def test_check_tracker_refuses_a_tracker_that_exits_while_built_in_one_line(capfd, attr, detail):
    assert main(["check-tracker", f"{HOSTILE}:{attr}"]) == 2
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("uavtrack check-tracker: error: ") and detail in err[0], err


# ------------------------------------------------------------------------------------------------ 3. nothing hangs


SHORT = {"init_timeout_s": 1.5, "update_timeout_s": 1.0}


def test_the_default_time_outs_are_60_s_to_initialize_and_10_s_to_update():
    from sim.loop.tracker_process import TrackerProcessConfig

    default = TrackerProcessConfig()
    assert (default.init_timeout_s, default.update_timeout_s) == (60.0, 10.0)
    assert RunOptions().tracker_config == default
    with pytest.raises(ValueError, match="update_timeout_s must be > 0"):
        TrackerProcessConfig(update_timeout_s=0)


@rendering
@pytest.mark.parametrize("name,warm_up,frame,doing", [
    ("HangsInInit", False, 0, "no answer within 1.5 s while tracking frame 0 (initialize)"),
    ("HangsInUpdate", True, 5, "no answer within 1 s while tracking frame 5"),
])
def test_a_hanging_tracker_call_times_out_as_tracker_failed(name, warm_up, frame, doing):
    import time

    from sim.loop.tracker_process import TrackerProcessConfig

    config = TrackerProcessConfig(warm_up=warm_up, **SHORT)
    loop = ClosedLoop(load_scene("chase_car", TINY), RunOptions(tracker=f"{HOSTILE}:{name}", duration_s=0.5,
                                                                tracker_config=config))
    pid = loop.tracking.pid
    t0 = time.monotonic()
    rec = loop.run()
    assert time.monotonic() - t0 < 15.0
    assert rec.error.startswith(f"TrackerFailed: tracker '{HOSTILE}:{name}' failed on frame {frame} ") and doing in rec.error
    assert len(rec) == frame
    with pytest.raises(ProcessLookupError):
        __import__("os").kill(pid, 0)  # the stuck child was ended, not left behind


def test_a_hanging_warm_up_initialize_times_out_before_the_run():
    from sim.loop.tracker_process import TrackerProcessConfig
    from tracker.errors import TrackerFailed

    with pytest.raises(TrackerFailed, match=r"no answer within 1.5 s while warm-up initialize"):
        ClosedLoop(load_scene("chase_car", TINY), RunOptions(tracker=f"{HOSTILE}:HangsInInit", duration_s=0.5,
                                                             tracker_config=TrackerProcessConfig(**SHORT)))


@rendering
def test_an_inline_sweep_times_out_a_hanging_update_and_counts_it_against_the_tracker(tmp_path):
    from sim.experiments import stats
    from sim.experiments.sweep import load_sweep, run_sweep
    from sim.loop.tracker_process import TrackerProcessConfig

    path = tmp_path / "s.toml"
    path.write_text(f'base_scene = "chase_car"\ntrackers = ["{HOSTILE}:HangsInUpdate"]\nseeds = [1]\n'
                    'duration_s = 0.5\n[[list]]\n"camera.width" = 160\n"camera.height" = 120\n'
                    '"environment.texture_px" = 256\n')
    (rec,) = run_sweep(load_sweep(path), tmp_path / "out", workers=1, tracking="inline",
                       tracker_config=TrackerProcessConfig(**SHORT))
    assert rec["outcome"] == stats.TRACKER_FAILED and "no answer within 1 s" in rec["error"]


def test_check_tracker_times_out_a_hanging_update(capsys):
    assert main(["check-tracker", f"{HOSTILE}:HangsInUpdate", "--no-spawn", "--update-timeout", "1"]) == 1
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith("interface"))
    assert "FAIL" in line and "update on frame 5" in line and "no answer within 1 s" in line, line


@rendering
@pytest.mark.parametrize("name,sig,code", [("HangsInInit", "SIGTERM", 143), ("HangsInInit", "SIGINT", 130),
                                           ("HangsInUpdate", "SIGTERM", 143)])
def test_run_honours_a_stop_signal_within_5_s_while_its_tracker_hangs(tmp_path, name, sig, code):
    """Today ``run`` ignores SIGTERM and SIGINT for the 300 s its child may take to start."""
    import os
    import signal
    import subprocess
    import sys
    import time

    mark = tmp_path / "hanging"
    env = {**os.environ, "HOSTILE_HANG_MARK": str(mark)}
    child = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "chase_car", "--tracker", f"{HOSTILE}:{name}",
                              "--duration", "5", "--out", str(tmp_path / "run"), "--no-rrd", "--quiet",
                              *[a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]],
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not mark.exists():
            assert child.poll() is None and time.monotonic() < deadline, child.communicate()
            time.sleep(0.1)
        t0 = time.monotonic()
        child.send_signal(getattr(signal, sig))
        _, err = child.communicate(timeout=30)
        assert time.monotonic() - t0 < 5.0, err
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == code, err
