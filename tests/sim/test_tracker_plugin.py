"""The example plugin (examples/tracker_plugin), as a package this project has never seen, everywhere a built-in runs.

Its distribution metadata (what ``pip install`` would register: the
``uavtrack.trackers`` entry point) is written to a temporary folder on
``PYTHONPATH``, which is cheaper than a pip install and looks the same to
``importlib.metadata``. Every command runs in a fresh interpreter, as a user's
would, by entry-point name and by ``module:attr``.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.tracker.plugin_dist import write_dist_info

REPO = Path(__file__).resolve().parents[2]
PLUGIN_SRC = REPO / "examples" / "tracker_plugin"
MODULE_SPEC = "uavtrack_ncc:NCCTracker"
TINY = ["--set", "camera.width=160", "--set", "camera.height=120", "--set", "environment.texture_px=256"]


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    """Environment of a shell in which ``pip install examples/tracker_plugin`` was run."""
    site = write_dist_info(tmp_path_factory.mktemp("site"), "uavtrack-ncc", "0.1.0", {"ncc": MODULE_SPEC})
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), str(PLUGIN_SRC), str(REPO), env.get("PYTHONPATH", "")])
    return env


def _uavtrack(env, *args, timeout=300):
    res = subprocess.run([sys.executable, "-m", "sim.cli", *args], env=env, capture_output=True, text=True,
                         timeout=timeout, cwd=REPO)
    assert res.returncode == 0, res.stderr[-2000:]
    return res


def test_the_example_declares_its_entry_point_and_stays_small():
    import tomllib

    project = tomllib.loads((PLUGIN_SRC / "pyproject.toml").read_text())
    assert project["project"]["entry-points"]["uavtrack.trackers"] == {"ncc": MODULE_SPEC}
    assert len((PLUGIN_SRC / "uavtrack_ncc" / "tracker.py").read_text().splitlines()) < 150


@pytest.mark.rendering
def test_run_by_entry_point_records_the_tracker_and_the_overrides(plugin_env, tmp_path):
    out = tmp_path / "run"
    _uavtrack(plugin_env, "run", "chase_car", "--tracker", "ncc", "--duration", "3", *TINY,
              "--set", "camera.hfov_deg=70.0", "--out", str(out), "--no-rrd", "--quiet")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tracker"] == "ncc" and summary["frames"] == 90
    assert summary["tracker_features"] == ["gray", "ncc"]
    assert summary["overrides"] == {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256,
                                    "camera.hfov_deg": 70.0}
    with open(out / "frames.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 90 and all(float(r["confidence"]) > 0.5 for r in rows[1:])  # its own confidence()


@pytest.mark.shared_data
def test_bench_by_entry_point_and_by_module_gives_the_same_boxes(plugin_env, uav123_root, tmp_path):
    out = tmp_path / "bench"
    _uavtrack(plugin_env, "bench", "--data", str(uav123_root), "--sequences", "wakeboard10",
              "--trackers", f"ncc,{MODULE_SPEC}", "--out", str(out), "--quiet")
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"ncc", MODULE_SPEC} and metrics["ncc"]["features"] == ["gray", "ncc"]
    by_name = np.loadtxt(out / "ncc" / "wakeboard10.txt", delimiter=",")
    by_module = np.loadtxt(out / "uavtrack_ncc_NCCTracker" / "wakeboard10.txt", delimiter=",")
    assert by_name.shape[0] > 100 and np.array_equal(by_name, by_module, equal_nan=True)
    assert metrics["ncc"]["mean"]["auc"] == metrics[MODULE_SPEC]["mean"]["auc"] > 0.0


@pytest.mark.rendering
def test_a_two_worker_sweep_runs_the_plugin_by_entry_point_and_by_module(plugin_env, tmp_path):
    scene = tmp_path / "tiny.toml"
    scene.write_text(_uavtrack(plugin_env, "scenes", "show", "chase_car", *TINY).stdout)
    sweep = tmp_path / "plugin.toml"
    sweep.write_text(f'name = "plugin"\nbase_scene = "{scene}"\ntrackers = ["ncc", "{MODULE_SPEC}"]\n'
                     "seeds = [3]\nduration_s = 1.0\n")
    _uavtrack(plugin_env, "sweep", str(sweep), "--workers", "2", "--out", str(tmp_path / "out"), "--quiet")
    records = [json.loads(p.read_text()) for p in (tmp_path / "out" / "runs").glob("*.json")]
    assert sorted(r["tracker"] for r in records) == sorted(["ncc", MODULE_SPEC]) and all(r["ok"] for r in records)
    # one tracker under two names, same scene and seed: the same run, bit for bit
    a, b = (r["summary"] for r in records)
    assert a["frames"] == 30 and {**a, "tracker": ""} == {**b, "tracker": ""}


def test_check_tracker_passes_the_example_and_trackers_lists_it(plugin_env, monkeypatch, capsys):
    from sim.cli import main

    for entry in reversed(plugin_env["PYTHONPATH"].split(os.pathsep)[:2]):  # the child it spawns inherits sys.path
        monkeypatch.syspath_prepend(entry)
    assert main(["check-tracker", "ncc"]) == 0
    out = capsys.readouterr().out
    assert out.rstrip().endswith("passed") and "entry point: uavtrack-ncc 0.1.0: uavtrack_ncc:NCCTracker" in out, out
    assert main(["trackers"]) == 0
    listing = capsys.readouterr().out
    assert any(line.split()[:4] == ["ncc", "entry", "point", "yes"] for line in listing.splitlines()), listing
