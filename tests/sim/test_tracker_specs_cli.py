"""Tracker specs through the CLI and the loop: one-line refusals, the oracle's private truth, listing and checking."""

from __future__ import annotations

import numpy as np
import pytest

import sim.experiments.export  # noqa: F401  (imported now, it binds the real ClosedLoop before a test patches it)
import sim.loop.runner as runner_mod
from scenes.loader import SceneError, load_scene
from sim.cli import main
from sim.experiments.sweep import load_sweep
from sim.loop.observers import Observer
from sim.loop.runner import ClosedLoop, RunOptions
from tests.tracker.plugin_dist import write_dist_info

PLUGINS = "tests.tracker.plugin_trackers"
TINY = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256}
TINY_SETS = [arg for k, v in TINY.items() for arg in ("--set", f"{k}={v}")]


@pytest.fixture
def no_simulation(monkeypatch):
    """Fails the test if the CLI gets as far as building the closed loop."""
    def refuse(*args, **kwargs):
        raise AssertionError("the closed loop was built: the bad input was not refused up front")

    monkeypatch.setattr(runner_mod, "ClosedLoop", refuse)


def _one_error(capfd, command: str) -> str:
    err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith(f"uavtrack {command}: error: "), err
    return err[0]


BAD_SPECS = [
    ("nope", "unknown tracker"),
    ("tests.tracker.plugin_broken:Anything", "importing tests.tracker.plugin_broken failed: ModuleNotFoundError"),
    (f"{PLUGINS}:Missing", "has no attribute 'Missing'"),
]


@pytest.mark.parametrize("spec,reason", BAD_SPECS)
def test_run_bench_and_export_refuse_a_bad_spec_in_one_line_before_anything_runs(capfd, tmp_path, no_simulation,
                                                                                spec, reason):
    for command, args in (("run", ["run", "chase_car", "--out", str(tmp_path / "run")]),
                          ("bench", ["bench", "--data", str(tmp_path / "no-data"), "--trackers", f"cpcf,{spec}"]),
                          ("export", ["export", "chase_car", "--out", str(tmp_path / "export")])):
        assert main(args + ["--tracker", spec] if command != "bench" else args) == 2
        line = _one_error(capfd, command)
        assert f"tracker {spec!r}: " in line and reason in line, line
    assert not any(tmp_path.iterdir())  # nothing created


def test_a_sweep_file_names_the_bad_tracker_and_its_index(tmp_path, capfd):
    path = tmp_path / "s.toml"
    path.write_text('base_scene = "chase_car"\ntrackers = ["cpcf", "nomod:make"]\nseeds = [1]\n')
    with pytest.raises(SceneError, match=r"s\.toml: trackers\[1\]: tracker 'nomod:make': importing nomod failed"):
        load_sweep(path)
    path.write_text(f'base_scene = "chase_car"\ntrackers = ["cpcf", "{PLUGINS}:Follower", "oracle"]\nseeds = [1]\n')
    assert load_sweep(path).trackers == ("cpcf", f"{PLUGINS}:Follower", "oracle")


@pytest.mark.parametrize("command", ["run", "render", "export"])
@pytest.mark.parametrize("assignment,names", [
    ("camera.widht=320", ["camera.widht", "unknown key"]),
    ("disturbances.imbalance_gmm=5000.0", ["disturbances.imbalance_gmm", "must be in [0, 1000]"]),
    ("flight.chase.mode=orbit", ["flight.chase.mode", "not a TOML value"]),
])
def test_set_refuses_bad_keys_and_values_in_one_line(capfd, tmp_path, no_simulation, command, assignment, names):
    args = {"run": ["run", "chase_car", "--out", str(tmp_path / "o")], "render": ["render", "chase_car", "--out",
            str(tmp_path / "o")], "export": ["export", "chase_car", "--out", str(tmp_path / "o")]}[command]
    assert main(args + ["--set", assignment]) == 2
    line = _one_error(capfd, command)
    assert all(n in line for n in names), line


@pytest.mark.rendering
def test_a_tracker_without_update_is_refused_before_the_first_frame(capfd, tmp_path):
    out = tmp_path / "run"
    assert main(["run", "chase_car", *TINY_SETS, "--tracker", f"{PLUGINS}:NoUpdate", "--out", str(out),
                 "--no-rrd", "--quiet"]) == 2
    line = _one_error(capfd, "run")
    assert f"tracker '{PLUGINS}:NoUpdate': " in line and "without update" in line, line
    assert not out.exists()  # no frame simulated, no folder left behind


class _Rows(Observer):
    def __init__(self) -> None:
        self.rows = []

    def on_frame(self, row, image, result) -> None:
        self.rows.append(row)


@pytest.mark.rendering
@pytest.mark.parametrize("in_child", [False, True], ids=["in-process", "tracker-process"])
def test_a_user_tracker_that_defines_truth_box_never_receives_the_truth(in_child):
    rows = _Rows()
    loop = ClosedLoop(load_scene("chase_car", TINY), RunOptions(tracker=f"{PLUGINS}:TruthPeeker", duration_s=0.5,
                                                                tracker_process=in_child), observer=rows)
    # a user's tracker always has a process of its own; asked for in-process tracking, it is a synchronous one
    assert type(loop.tracking).__name__ == "TrackerProcess" and loop.tracking.config.synchronous == (not in_child)
    rec = loop.run()
    assert rec.error is None and len(rows.rows) == 15
    truth = np.array([r.truth_box for r in rows.rows])
    assert np.abs(truth[-1] - truth[0]).max() > 1.0  # the truth moved: a tracker handed it would have moved too
    # TruthPeeker scores 0 and reports the truth from the first frame it is handed one
    assert [r.score for r in rows.rows[1:]] == [1.0] * 14
    assert all(np.array_equal(r.track_box, rows.rows[0].truth_box) for r in rows.rows)


def test_trackers_lists_builtins_the_oracle_and_entry_points_with_buildability(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(write_dist_info(tmp_path, "uavtrack-test-plugin", "1.0", {
        "follower": f"{PLUGINS}:Follower", "needs_weights": f"{PLUGINS}:failing_factory",
        "mil": f"{PLUGINS}:Follower"})))
    assert main(["trackers"]) == 0
    lines = capsys.readouterr().out.splitlines()[1:-1]
    rows = {line.split()[0]: line for line in lines}
    builtin = {line.split()[0]: line.split()[1:3] for line in lines if line.split()[1] in ("built-in", "optional")}
    assert rows["cpcf"].split()[1:3] == ["built-in", "yes"]
    # every built-in builds here (NanoTrack with the shared weights); the adapters for OpenCV's contrib build
    # (which replaces cv2) are optional
    from tests.conftest import shared_path
    from tracker import registry

    shared_path("UAVTRACK_NANOTRACK")
    assert {n: builtin[n] for n in registry.TRACKER_NAMES if n not in registry.OPTIONAL} == {
        n: ["built-in", "yes"] for n in registry.TRACKER_NAMES if n not in registry.OPTIONAL}
    assert set(registry.OPTIONAL) == {"csrt_opencv", "kcf_opencv"} and builtin["kcf_opencv"][0] == "optional"
    assert rows["oracle"].split()[1:2] == ["internal"]
    assert rows["follower"].split()[1:4] == ["entry", "point", "yes"]
    assert "uavtrack-test-plugin 1.0: tests.tracker.plugin_trackers:Follower" in rows["follower"]
    assert rows["needs_weights"].split()[3] == "no" and "weights missing" in rows["needs_weights"]
    assert "shadowed by the built-in" in next(line for name, line in rows.items() if "shadowed" in line)


@pytest.mark.parametrize("attr,failed,detail", [
    ("Jittery", "determinism", "two passes differ from frame 1"),
    ("TupleResult", "interface", "update returned tuple"),
    ("Follower", "boxes", "a sane tracker keeps median IoU >= 0.5"),
])
def test_check_tracker_names_each_failure_and_exits_1(capsys, attr, failed, detail):
    assert main(["check-tracker", f"{PLUGINS}:{attr}", "--no-spawn"]) == 1
    out = capsys.readouterr().out
    assert out.rstrip().endswith(f"FAILED: {failed}"), out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith(failed))
    assert "FAIL" in line and detail in line, line


def test_check_tracker_flags_a_score_off_the_confidence_scale_and_a_tracker_a_child_cannot_build(capfd):
    assert main(["check-tracker", f"{PLUGINS}:Brightness", "--no-spawn"]) == 1  # it also stands still: boxes fail
    confidence = next(ln for ln in capfd.readouterr().out.splitlines() if ln.strip().startswith("confidence"))
    assert "warn" in confidence and "define confidence(score)" in confidence, confidence
    # a user's tracker is only ever built in a process of its own: one that builds only here cannot fly at all
    assert main(["check-tracker", f"{PLUGINS}:parent_only"]) == 2
    assert "needs the session's display" in _one_error(capfd, "check-tracker")


def test_check_tracker_refuses_an_unbuildable_spec_like_every_command(capfd):
    assert main(["check-tracker", f"{PLUGINS}:NoUpdate"]) == 2
    assert "without update" in _one_error(capfd, "check-tracker")


@pytest.mark.rendering
def test_export_flies_a_module_spec_tracker_with_overrides(tmp_path):
    out = tmp_path / "data"
    assert main(["export", "chase_car", *TINY_SETS, "--tracker", f"{PLUGINS}:Matcher", "--frames", "6",
                 "--out", str(out)]) == 0
    assert len((out / "anno" / "chase_car.txt").read_text().splitlines()) == 6
    assert len(list((out / "data_seq" / "chase_car").glob("*.jpg"))) == 6
