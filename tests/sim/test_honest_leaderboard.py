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
