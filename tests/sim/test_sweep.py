"""Sweeps: grid expansion, validation, resume after a kill, workers die with a killed sweep, failures recorded,
pool and Ray give identical metrics, and the paired report on synthetic records."""

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from scenes.loader import SceneError
from sim.experiments.report import write_report
from sim.experiments.sweep import Sweep, load_sweep, run_sweep, write_sweep_summary

REPO = Path(__file__).resolve().parents[2]

SWEEP = """
name = "tiny"
base_scene = "chase_car"
trackers = ["oracle"]
seeds = [1, 2]
duration_s = {duration}
[grid]
"environment.texture_px" = [256]
"disturbances.sensor_noise_std" = {noise}
"""


def _sweep_file(tmp_path, duration=1.0, noise="[0.0]"):
    p = tmp_path / "tiny.toml"
    p.write_text(SWEEP.format(duration=duration, noise=noise))
    return p


def test_grid_expands_and_validates(tmp_path):
    sw = load_sweep(_sweep_file(tmp_path, noise="[0.0, 5.0]"))
    assert len(sw.runs()) == 4 and sw.swept == ("disturbances.sensor_noise_std", "environment.texture_px")
    assert len({r.run_id for r in sw.runs()}) == 4
    bad = tmp_path / "bad.toml"
    bad.write_text(SWEEP.format(duration=1.0, noise="[-3.0]"))
    with pytest.raises(SceneError, match="disturbances.sensor_noise_std"):
        load_sweep(bad)


@pytest.mark.rendering
def test_failed_run_is_recorded_and_others_go_on(tmp_path, monkeypatch):
    import sim.loop.runner

    real_run = sim.loop.runner.ClosedLoop.run

    def flaky(self, progress=None):
        if self.cfg.seed == 2:
            raise RuntimeError("injected failure")
        return real_run(self, progress)

    monkeypatch.setattr(sim.loop.runner.ClosedLoop, "run", flaky)
    sw = load_sweep(_sweep_file(tmp_path))
    records = run_sweep(sw, tmp_path / "out")
    from sim.world import model as world_model

    assert world_model._static_cache_size == 0 and not world_model._STATIC_BUILDS  # a serial sweep cleans up
    by_seed = {r["seed"]: r for r in records}
    assert by_seed[1]["ok"] and not by_seed[2]["ok"] and "injected failure" in by_seed[2]["error"]
    csv_text = (tmp_path / "out" / "results.csv").read_text()
    assert csv_text.count("\n") == 3 and "injected failure" in csv_text
    report = write_report(sw, records, tmp_path / "out").read_text()
    assert "## Failed runs" in report and "## Ranking" in report


@pytest.mark.rendering
def test_killed_sweep_resumes_without_repeating(tmp_path):
    sweep = _sweep_file(tmp_path, duration=3.0, noise="[0.0, 2.0]")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sim.cli", "sweep", str(sweep), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = out / "runs"
    deadline = time.time() + 300
    while time.time() < deadline and len(list(runs.glob("*.json"))) < 1:
        time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.json")}
    assert 1 <= len(first) < 4
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    after = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.json")}
    assert len(after) == 4
    assert all(after[name] == mtime for name, mtime in first.items())  # finished runs were not repeated
    assert (out / "report.md").exists() and (out / "results.csv").read_text().count("\n") == 5


@pytest.mark.rendering
def test_local_pool_and_ray_give_identical_metrics(tmp_path):
    pytest.importorskip("ray", reason="the ray extra is not installed")
    sw = load_sweep(_sweep_file(tmp_path, duration=1.0))
    pool = run_sweep(sw, tmp_path / "pool", workers=2)
    ray_records = run_sweep(sw, tmp_path / "ray", ray_address="local")
    strip = lambda rs: sorted((json.dumps(r["summary"], sort_keys=True), r["run_id"]) for r in rs)  # noqa: E731
    assert all(r["ok"] for r in pool + ray_records)
    assert strip(pool) == strip(ray_records)


@pytest.mark.rendering
def test_export_is_a_uav123_sequence_bench_can_read(tmp_path):
    from tracker.benchmark import load_dataset

    res = subprocess.run([sys.executable, "-m", "sim.cli", "export", "person_walk", "--out", str(tmp_path), "--frames",
                          "12"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    manifest = json.loads((tmp_path / "sequences.json").read_text())
    assert manifest["person_walk"] == {"folder": "person_walk", "first_frame": 1, "last_frame": 12}
    (seq,) = load_dataset(tmp_path)
    assert len(seq) == 12 and seq.ground_truth.shape == (12, 4)
    out = tmp_path / "bench"
    res = subprocess.run([sys.executable, "-m", "sim.cli", "bench", "--data", str(tmp_path), "--trackers", "cpcf",
                          "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "metrics.json").read_text())["cpcf"]["sequences"]["person_walk"]["precision"] >= 0.9


# ---------------------------------------------------------------- validation


def test_sweep_refuses_booleans_and_non_finite_numbers_naming_file_and_key(tmp_path):
    for text, key in (("true", "duration_s"), ("nan", "duration_s"), ("inf", "duration_s"), ("-1.0", "duration_s")):
        p = tmp_path / "b.toml"
        p.write_text(SWEEP.format(duration=text, noise="[0.0]"))
        with pytest.raises(SceneError) as exc:
            load_sweep(p)
        msg = str(exc.value)
        assert str(p) in msg and key in msg and "\n" not in msg, msg
    p = tmp_path / "g.toml"
    p.write_text(SWEEP.format(duration=1.0, noise="[true]"))  # a boolean where the scene wants a number
    with pytest.raises(SceneError, match=r"g\.toml.*disturbances\.sensor_noise_std"):
        load_sweep(p)
    p.write_text(SWEEP.format(duration=1.0, noise="[0.0]").replace('name = "tiny"', "name = true"))
    with pytest.raises(SceneError, match=r"g\.toml: name: expected a string"):
        load_sweep(p)
    for seeds, why in (("[1, true]", "a non-empty list of integers"), ("[1, 1]", "distinct"), ("[-1]", "distinct"),
                       ("[9223372036854775807, 1]", None)):
        p.write_text(SWEEP.format(duration=1.0, noise="[0.0]").replace("seeds = [1, 2]", f"seeds = {seeds}"))
        if why is None:
            assert load_sweep(p).seeds[0] == 2**63 - 1
        else:
            with pytest.raises(SceneError, match=r"g\.toml: seeds: expected " + why):
                load_sweep(p)
    p.write_text(SWEEP.format(duration=1.0, noise="[0.0]").split("[grid]")[0] + "list = [1, 2]\n")
    with pytest.raises(SceneError, match=r"g\.toml: grid must be a table and list an array of tables"):
        load_sweep(p)


def test_sweep_cli_prints_one_line_and_exits_2_on_a_boolean_duration(tmp_path):
    p = tmp_path / "b.toml"
    p.write_text(SWEEP.format(duration="true", noise="[0.0]"))
    res = subprocess.run([sys.executable, "-m", "sim.cli", "sweep", str(p), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120, cwd=REPO)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "duration_s" in res.stderr and str(p) in res.stderr, res.stderr
    assert not (tmp_path / "o").exists()


def test_sweep_cli_refuses_a_non_positive_seed_count(tmp_path):
    res = subprocess.run([sys.executable, "-m", "sim.cli", "sweep", str(_sweep_file(tmp_path)), "--seeds", "0",
                          "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "--seeds" in res.stderr, res.stderr
    assert not (tmp_path / "o").exists()


def test_baseline_is_validated_and_defaults_to_the_first_tracker(tmp_path):
    base = SWEEP.format(duration=1.0, noise="[0.0]").replace('trackers = ["oracle"]', 'trackers = ["oracle", "srdcf"]')
    p = tmp_path / "s.toml"
    p.write_text(base)
    assert load_sweep(p).baseline == "oracle"
    p.write_text(base.replace('seeds = [1, 2]', 'baseline = "srdcf"\nseeds = [1, 2]'))
    assert load_sweep(p).baseline == "srdcf"
    p.write_text(base.replace('seeds = [1, 2]', 'baseline = "cpcf"\nseeds = [1, 2]'))
    with pytest.raises(SceneError, match=r"s\.toml: baseline: 'cpcf' is not one of the sweep's trackers"):
        load_sweep(p)
    three = base.replace('["oracle", "srdcf"]', '["oracle", "srdcf", "cpcf"]')
    p.write_text(three.replace('seeds = [1, 2]', 'contrasts = [["cpcf", "srdcf"]]\nseeds = [1, 2]'))
    sw = load_sweep(p)
    assert sw.comparisons() == [("srdcf", "oracle"), ("cpcf", "oracle"), ("cpcf", "srdcf")]
    for bad, why in (('[["cpcf", "mil"]]', "must name two different trackers of the sweep"),
                     ('[["cpcf", "cpcf"]]', "must name two different trackers"),
                     ('[["cpcf", "oracle"]]', "compared with the baseline 'oracle' already"),
                     ('[["cpcf", "srdcf"], ["srdcf", "cpcf"]]', "listed twice"),
                     ('["cpcf", "srdcf"]', "expected a list of \\[tracker, reference\\] pairs")):
        p.write_text(three.replace('seeds = [1, 2]', f'contrasts = {bad}\nseeds = [1, 2]'))
        with pytest.raises(SceneError, match=r"s\.toml: contrasts.*" + why):
            load_sweep(p)


def test_seeds_override_reuses_the_runs_of_seeds_already_in_the_file(tmp_path):
    sw = load_sweep(_sweep_file(tmp_path))  # seeds 1, 2
    more = sw.with_seeds(4)
    assert more.seeds == (1, 2, 3, 4) and len(more.runs()) == 4
    assert {r.run_id for r in sw.runs()} < {r.run_id for r in more.runs()}
    with pytest.raises(SceneError, match="--seeds"):
        sw.with_seeds(0)


def test_shipped_studies_define_the_issue_11_levels_trackers_and_seeds():
    import tomllib

    from tracker.registry import TRACKER_NAMES

    expected = {"vibration": ("disturbances.imbalance_gmm", [0.0, 150.0, 300.0, 450.0, 600.0]),
                "viewpoint": ("flight.chase.orbit_rate_dps", [0.0, 12.0, 24.0, 36.0, 48.0])}
    for name, (key, levels) in expected.items():
        data = tomllib.loads((REPO / "scenes" / "sweeps" / f"{name}.toml").read_text())
        assert data["grid"] == {key: levels}
        assert data["trackers"] == ["cpcf", "cpcf_paper", "srdcf", "nanotrack", "mil"] and data["baseline"] == "srdcf"
        assert data["seeds"] == list(range(1, 11))
        assert data["contrasts"] == [["cpcf_paper", "cpcf"], ["nanotrack", "cpcf"]]
        if "nanotrack" in TRACKER_NAMES:  # registered by the NanoTrack change; until then the loader refuses it
            sw = load_sweep(REPO / "scenes" / "sweeps" / f"{name}.toml")
            assert len(sw.runs()) == 5 * 5 * 10


# ---------------------------------------------------------------- workers die with the sweep


def _children(pid: int) -> set[int]:
    kids = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited; only its reaping is pending


TINY = '"environment.texture_px" = 256\n"camera.width" = 160\n"camera.height" = 120\n'


def _mixed_sweep_file(tmp_path, tracker="oracle", seeds="[1, 2, 3]", long_s=60.0) -> Path:
    """Short (1 s) and long runs in turn: a run file appears while the other worker is still in a long run."""
    p = tmp_path / "mixed.toml"
    p.write_text(f'name = "mixed"\nbase_scene = "chase_car"\ntrackers = ["{tracker}"]\nseeds = {seeds}\n'
                 f'[[list]]\n"duration_s" = 1.0\n{TINY}[[list]]\n"duration_s" = {long_s}\n{TINY}')
    return p


def _wait_for_run_files(runs: Path, n: int, proc, timeout_s: float = 240.0) -> int:
    """Block until ``runs`` holds ``n`` run records (observable progress, not a guessed sleep)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = len(list(runs.glob("*.json"))) if runs.is_dir() else 0
        if found >= n:
            return found
        assert proc.poll() is None, f"the sweep exited ({proc.returncode}) before {n} runs were done"
        time.sleep(0.05)
    raise AssertionError(f"no {n} run records in {runs} within {timeout_s:g} s")


def _workers_of(pid: int) -> set[int]:
    return {c for c in _children(pid) if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()}


def _session_members(sid: int) -> list[int]:
    """Live processes of session ``sid`` (the sweep was started as a session leader): workers, trackers, helpers."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] not in ("Z", "X"):
            found.append(int(stat.parent.name))
    return found


@pytest.mark.rendering
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find the pool workers")
@pytest.mark.parametrize("moment", ["while-workers-start", "mid-run"])
def test_sigkilled_sweep_leaves_no_pool_worker_alive(tmp_path, moment):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sim.cli", "sweep", str(_mixed_sweep_file(tmp_path)), "--out", str(out),
           "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(workers) < 2 and proc.poll() is None:
            workers = _workers_of(proc.pid)
            time.sleep(0.05)
        assert len(workers) == 2, "the sweep did not start two pool workers"
        if moment == "mid-run":  # a short run finished: one worker is in a long run, the other starts its next
            _wait_for_run_files(out / "runs", 1, proc)
        # while-workers-start: the workers are still importing, before they bound themselves to the sweep
        everyone = workers | _children(proc.pid)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_alive(c) for c in everyone):
        time.sleep(0.05)
    survivors = [c for c in everyone if _alive(c)]
    for c in survivors:  # do not leak them into the rest of the session
        os.kill(c, signal.SIGKILL)
    assert not survivors, f"processes of the killed sweep still alive after 5 s: {survivors}"


@pytest.mark.rendering
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc for the sweep's processes")
@pytest.mark.parametrize("signum, to_group, tracker, tracking", [
    (signal.SIGTERM, False, "mil", "process"),  # kill PID: workers with a tracker process each
    (signal.SIGINT, True, "oracle", "auto"),  # Ctrl-C at the terminal: the whole process group
], ids=["sigterm-to-sweep", "sigint-to-group"])
def test_signalled_pool_sweep_stops_keeping_its_finished_runs(tmp_path, signum, to_group, tracker, tracking):
    out = tmp_path / "out"
    shm_before = set(os.listdir("/dev/shm"))
    cmd = [sys.executable, "-m", "sim.cli", "sweep", str(_mixed_sweep_file(tmp_path, tracker=tracker)), "--out",
           str(out), "--workers", "2", "--quiet", "--tracking", tracking]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO, start_new_session=True,
                            text=True)
    try:
        _wait_for_run_files(out / "runs", 1, proc)  # a run is done, the long one runs, four are queued
        workers = _workers_of(proc.pid)
        if to_group:
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        sent = time.monotonic()
        stdout, stderr = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    # processes that exit with the sweep (the resource tracker, a tracker process being reaped) get the rest of
    # the 15 s to finish exiting
    while _session_members(proc.pid) and time.monotonic() < sent + 15.0:
        time.sleep(0.05)
    left = {}
    for pid in _session_members(proc.pid):
        try:
            left[pid] = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")[:200]
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    assert proc.returncode == 128 + signum, stderr
    assert took < 15.0, f"the sweep took {took:.1f} s to stop"
    assert not left, f"processes of the stopped sweep still alive: {left}"
    assert "leaked" not in stderr and "Traceback" not in stderr, stderr
    assert f"stopped by {signal.Signals(signum).name}" in stderr and stderr.strip().count("\n") == 0, stderr
    kept = sorted(p.stem for p in (out / "runs").glob("*.json"))
    assert 1 <= len(kept) < 6  # the long runs were ended, the queue dropped
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["run_id"] for r in rows) == kept and all(r["outcome"] == "completed" for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sessions"][-1]["stopped_by"] == signal.Signals(signum).name
    assert summary["runs_ok"] == len(kept) and summary["runs_missing"] == 6 - len(kept)
    assert "of the 6 planned runs are not done" in (out / "report.md").read_text()
    # the tracker processes' frame rings are named uavtrack-<pid of the worker that made them>-...
    ours = {n for n in set(os.listdir("/dev/shm")) - shm_before
            if n.startswith("uavtrack-") and n.split("-")[1].isdigit() and int(n.split("-")[1]) in workers}
    assert not ours, f"shared memory left behind: {ours}"


# ---------------------------------------------------------------- the report on synthetic records

LEVELS = (0.0, 300.0, 600.0)
SEEDS = tuple(range(1, 11))


def _synthetic_records(effect: bool) -> list[dict]:
    """Run records as run_sweep returns them, built directly: no simulation.

    With ``effect`` tracker ``good`` beats ``base`` by 0.1 AUC at 600 on every seed and never loses the
    target, ``base`` loses it at 0.9 * seed s, ``same`` differs from ``base`` by symmetric noise; seed 3 of
    ``same`` failed at 300.
    """
    recs = []
    for level in LEVELS:
        for seed in SEEDS:
            difficulty = 0.05 * seed
            for tracker in ("base", "good", "same"):
                auc = 0.75 - difficulty
                ttfl = 0.9 * seed
                if tracker == "good" and effect:
                    auc += (0.1 if level == 600.0 else 0.0) + 0.002 * seed
                    ttfl = None
                if tracker == "same":
                    auc += 0.01 * (-1) ** seed * (seed % 4)
                ok = not (tracker == "same" and level == 300.0 and seed == 3)
                rec = {"run_id": f"{tracker}-{level}-{seed}", "base_scene": "x", "params": {"d.imb": level},
                       "tracker": tracker, "seed": seed, "duration_s": 10.0, "ok": ok,
                       "error": None if ok else "RuntimeError: injected"}
                if ok:
                    rec["summary"] = {"tracking": {"auc": auc, "precision": min(1.0, auc + 0.2)},
                                      "closed_loop": {"in_frame_ratio": 1.0, "time_to_first_loss_s": ttfl,
                                                      "track_losses": 0 if ttfl is None else 1},
                                      "runtime": {"sim_seconds": 10.0}}
                    rec["timing"] = {"wall_seconds": 12.0, "split_seconds": {"render": 6.0, "truth": 1.0, "track": 3.0,
                                                                             "control": 0.5, "physics": 1.0}}
                recs.append(rec)
    return recs


def _synthetic_sweep() -> Sweep:
    return Sweep(name="synthetic", base_scene="x", trackers=("base", "good", "same"), baseline="base",
                 contrasts=(("good", "same"),), seeds=SEEDS,
                 duration_s=10.0, swept=("d.imb",), param_sets=tuple(((("d.imb", v),)) for v in LEVELS))


def test_report_marks_significant_gaps_survival_and_power_on_synthetic_records(tmp_path):
    sweep, recs = _synthetic_sweep(), _synthetic_records(effect=True)
    write_sweep_summary(sweep, recs, tmp_path / "summary.json",
                        {"backend": "pool", "workers": 2, "ray_address": None, "runs_executed": 90, "wall_s": 540.0}, 90)
    report = write_report(sweep, recs, tmp_path).read_text()
    with open(tmp_path / "paired.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["runs", "parameter", "value", "metric", "tracker", "baseline", "n", "mean_diff",
                             "ci_low", "ci_high", "p_holm", "mdd"]
    # (pooled + unoccluded) x metrics x levels x (2 non-baseline trackers + 1 contrast)
    assert len(rows) == 2 * 4 * len(LEVELS) * 3
    # the synthetic records do not measure occlusion: no pair enters the unoccluded analysis
    assert all(r["n"] == "0" for r in rows if r["runs"] == "unoccluded")
    rows = [r for r in rows if r["baseline"] == "base" and r["runs"] == "all"]
    sig = {(r["metric"], r["tracker"], float(r["value"])) for r in rows if r["p_holm"] and float(r["p_holm"]) <= 0.05}
    # every seed better: exact p = 2/1024, Holm over the 3 levels of (AUC, good - base) keeps it below 0.05
    assert ("auc", "good", 600.0) in sig and not any(t == "same" for _, t, _ in sig)
    assert ("time_to_first_loss_s", "good", 600.0) in sig  # never lost vs lost at 0.9 * seed
    good600 = next(r for r in rows if (r["metric"], r["tracker"], float(r["value"])) == ("auc", "good", 600.0))
    assert float(good600["p_holm"]) == pytest.approx(3 * 2 / 1024)
    assert float(good600["mean_diff"]) == pytest.approx(0.1 + 0.002 * 5.5)
    assert float(good600["ci_low"]) <= float(good600["mean_diff"]) <= float(good600["ci_high"])
    assert float(good600["ci_low"]) > 0.1  # every difference is above 0.1
    same300 = next(r for r in rows if (r["metric"], r["tracker"], float(r["value"])) == ("auc", "same", 300.0))
    assert same300["n"] == "9"  # the failed run broke its pair
    flat = [r for r in rows if r["metric"] == "in_frame_ratio"]
    assert all(float(r["mean_diff"]) == 0.0 and float(r["p_holm"]) == 1.0 for r in flat)  # all ties

    assert "Significant differences" in report and "AUC +0.011 at imb 0, +0.011 at imb 300, +0.111 at imb 600*" in report
    assert "No difference is significant for: `same` − `base`." in report
    assert "No difference is significant on: in-frame ratio" in report
    assert "| tracking AUC | `good` | `same` | d.imb = 600 |" in report  # the contrast
    assert "**Throughput**: 90 runs in 540 s wall, 10.00 runs per minute, on 2 local workers." in report
    assert "render 6.0 s" in report and "track 3.0 s" in report
    assert "| `good` | not reached (0/10 lost)" in report and "4.5 s (10/10 lost)" in report
    # sd of the paired AUC differences: good 0.002 * seed -> 0.006, same -> 0.018: both need 2 seeds at 0.05
    assert "| `same` | 0.018 | 2 | 2 |" in report and "for every tracker: **2 seeds** per cell" in report
    assert "over 3 tests with fewer than 7 seeds" in report  # Holm over 3 levels: 3 * 2^(1-n) <= 0.05 needs n >= 7
    assert "plan for at least **7 seeds**" in report
    assert "## Failed runs" in report and "RuntimeError: injected" in report
    for png in ("difference_d_imb.png", "robustness_d_imb.png", "survival_d_imb.png"):
        assert (tmp_path / png).stat().st_size > 10_000 and f"]({png})" in report
    with open(tmp_path / "survival.csv", newline="") as fh:
        surv = {(r["tracker"], float(r["value"])): r for r in csv.DictReader(fh)}
    assert surv[("base", 0.0)]["median_s"] == "4.5" and surv[("good", 600.0)]["median_s"] == ""
    # deterministic: the same records give the same table
    first = (tmp_path / "paired.csv").read_text()
    write_report(sweep, list(reversed(recs)), tmp_path)
    assert (tmp_path / "paired.csv").read_text() == first


def test_report_says_plainly_when_no_difference_is_significant(tmp_path):
    report = write_report(_synthetic_sweep(), _synthetic_records(effect=False), tmp_path).read_text()
    assert "**No difference is significant** after Holm correction (no tracker against `base`, no contrast)" in report
    assert "Significant differences" not in report and "none significant" in report


def test_sweep_summary_accumulates_sessions_and_runs_per_minute(tmp_path):
    sweep, recs = _synthetic_sweep(), _synthetic_records(effect=True)
    path = tmp_path / "summary.json"
    write_sweep_summary(sweep, recs, path, {"backend": "pool", "workers": 2, "ray_address": None,
                                             "runs_executed": 30, "wall_s": 120.0}, 90)
    write_sweep_summary(sweep, recs, path, {"backend": "serial", "workers": 1, "ray_address": None,
                                             "runs_executed": 0, "wall_s": 1.0}, 90)  # nothing to do: not a session
    data = write_sweep_summary(sweep, recs, path, {"backend": "ray", "workers": None, "ray_address": "local",
                                                    "runs_executed": 60, "wall_s": 120.0}, 90)
    assert [s["runs_per_minute"] for s in data["sessions"]] == [15.0, 30.0]
    assert data["runs_per_minute"] == pytest.approx(22.5) and data["wall_s"] == 240.0
    assert data["runs_failed"] == 1 and data["per_run"]["render_s"] == 6.0
    assert json.loads(path.read_text()) == data
    assert not math.isnan(data["per_run"]["wall_s"])


def test_a_key_fixed_across_the_sweep_is_not_a_level_of_the_paired_analysis():
    from sim.experiments.report import analysed_parameters

    sw = Sweep(name="s", base_scene="x", trackers=("a", "b"), baseline="a", seeds=(1,), duration_s=1.0,
               swept=("camera.width", "d.imb"),
               param_sets=((("camera.width", 160), ("d.imb", 0.0)), (("camera.width", 160), ("d.imb", 1.0))))
    assert analysed_parameters(sw) == ("d.imb",)


# ---------------------------------------------------------------- hostile sweep files (issue 17 item 12)


def test_a_grid_or_list_over_seed_is_refused_seeds_belong_in_seeds(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SWEEP.format(duration=1.0, noise="[0.0]") + "seed = [1, 2, 3]\n")
    with pytest.raises(SceneError, match=r"s\.toml: grid\.seed: the seed is not a swept parameter; list the seeds "
                                         r"in 'seeds'"):
        load_sweep(p)
    p.write_text(SWEEP.format(duration=1.0, noise="[0.0]") + '[[list]]\n"environment.texture_px" = 512\nseed = 4\n')
    with pytest.raises(SceneError, match=r"s\.toml: list\[0\]\.seed: the seed is not a swept parameter"):
        load_sweep(p)


def test_duplicate_parameter_sets_are_refused_in_one_line(tmp_path):
    base = SWEEP.format(duration=1.0, noise="[0.0]").split("[grid]")[0]
    entry = '[[list]]\n"disturbances.sensor_noise_std" = 2.0\n'
    p = tmp_path / "d.toml"
    for text, why in ((base + entry + entry, r"list\[1\]: the same scene as list\[0\]"),
                      # 2 and 2.0 are the same scene, though not the same text
                      (base + entry + entry.replace("2.0", "2"), r"list\[1\]: the same scene as list\[0\]"),
                      (SWEEP.format(duration=1.0, noise="[0.0, 2.0]") + entry + '"environment.texture_px" = 256\n',
                       r"list\[0\]: the same scene as grid \{'disturbances.sensor_noise_std': 2.0")):
        p.write_text(text)
        with pytest.raises(SceneError, match=r"d\.toml: " + why) as exc:
            load_sweep(p)
        assert "\n" not in str(exc.value) and "every parameter set must differ" in str(exc.value)
    p.write_text(base + entry + entry.replace("2.0", "3.0"))
    assert len(load_sweep(p).param_sets) == 2


def test_a_sweep_duration_is_capped_as_run_caps_it(tmp_path):
    p = tmp_path / "long.toml"
    p.write_text(SWEEP.format(duration="1e9", noise="[0.0]"))
    with pytest.raises(SceneError, match=r"long\.toml: duration_s: .*at most 3600 \(as for 'uavtrack run'\), "
                                         r"got 1000000000\.0"):
        load_sweep(p)
    p.write_text(SWEEP.format(duration="3600.0", noise="[0.0]"))
    assert load_sweep(p).duration_s == 3600.0


@pytest.mark.parametrize("encoding", ["latin-1", "utf-16"])
def test_a_sweep_file_that_is_not_utf8_gets_one_line_and_exit_2(tmp_path, encoding):
    p = tmp_path / "enc.toml"
    p.write_bytes(SWEEP.format(duration=1.0, noise="[0.0]").replace('"tiny"', '"vibração"').encode(encoding))
    with pytest.raises(SceneError, match=r"enc\.toml: not UTF-8 text .*TOML files are UTF-8") as exc:
        load_sweep(p)
    assert "\n" not in str(exc.value)
    if encoding == "latin-1":  # the CLI's one line and exit 2 (the same path for every SceneError)
        res = subprocess.run([sys.executable, "-m", "sim.cli", "sweep", str(p), "--out", str(tmp_path / "o")],
                             capture_output=True, text=True, timeout=120, cwd=REPO)
        assert res.returncode == 2 and res.stderr.count("\n") == 1 and "not UTF-8" in res.stderr, res.stderr
        assert not (tmp_path / "o").exists()
    p.write_bytes(b"\xef\xbb\xbf" + SWEEP.format(duration=1.0, noise="[0.0]").encode())  # UTF-8 with a BOM is fine
    assert load_sweep(p).name == "tiny"


def test_a_sweep_with_a_tracker_that_cannot_be_built_refuses_to_start(tmp_path):
    p = tmp_path / "nt.toml"
    p.write_text(SWEEP.format(duration=1.0, noise="[0.0]").replace('["oracle"]', '["oracle", "nanotrack"]'))
    empty = tmp_path / "no_weights"
    empty.mkdir()
    env = {**os.environ, "UAVTRACK_NANOTRACK": str(empty)}
    res = subprocess.run([sys.executable, "-m", "sim.cli", "sweep", str(p), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120, cwd=REPO, env=env)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "tracker 'nanotrack' cannot be built, so the sweep did not start" in res.stderr
    assert "uavtrack assets fetch nanotrack" in res.stderr and "UAVTRACK_NANOTRACK" in res.stderr  # the fix
    assert not (tmp_path / "o").exists()  # nothing recorded


# ---------------------------------------------------------------- resume, provenance and rebuild, without simulating


def _fake_execute(spec, tracker_process=True, reuse_builds=True):
    """A run record as execute writes it, made up from the spec (no simulation): AUC depends on tracker and seed."""
    from sim.experiments import stats

    auc = 0.5 + 0.01 * spec.seed + (0.1 if spec.tracker == "srdcf" else 0.0)
    rec = {"run_id": spec.run_id, "base_scene": spec.base_scene, "params": dict(spec.params), "tracker": spec.tracker,
           "seed": spec.seed, "duration_s": spec.duration_s, "ok": True, "error": None,
           "summary": {"frames": 30, "frames_planned": 30,
                       "tracking": {"auc": auc, "precision": auc, "scored_frames": 30},
                       "closed_loop": {"in_frame_ratio": 1.0, "time_to_first_loss_s": None, "track_losses": 0},
                       "disturbances": {"hidden_fraction": 0.0, "min_visible_in_view": 1.0},
                       "runtime": {"sim_seconds": 1.0}},
           "timing": {"wall_seconds": 2.0, "split_seconds": {k: 0.4 for k in ("render", "truth", "track", "control",
                                                                              "physics")}}}
    rec["outcome"] = stats.outcome(rec)
    return rec


@pytest.fixture
def fake_runs(monkeypatch):
    import sim.experiments.sweep as sweep_module

    calls = []

    def fake(spec, tracker_process=True, reuse_builds=True):
        calls.append(spec.run_id)
        return _fake_execute(spec, tracker_process, reuse_builds)

    monkeypatch.setattr(sweep_module, "execute", fake)
    return calls


def _two_tracker_sweep(tmp_path) -> Sweep:
    p = tmp_path / "two.toml"
    p.write_text(SWEEP.format(duration=1.0, noise="[0.0, 2.0]").replace('["oracle"]', '["oracle", "srdcf"]'))
    return load_sweep(p)


def test_a_truncated_run_record_is_run_again_with_a_warning(tmp_path, fake_runs):
    sw = _two_tracker_sweep(tmp_path)
    out = tmp_path / "out"
    run_sweep(sw, out, check=False)
    assert len(fake_runs) == 8
    victim = sw.runs()[3]
    path = out / "runs" / f"{victim.run_id}.json"
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # a torn write, e.g. a full disk
    other = out / "runs" / f"{sw.runs()[5].run_id}.json"
    other.write_text(json.dumps({"run_id": "0123456789abcdef"}))  # someone else's record under this name
    fake_runs.clear()
    from sim.experiments.pool import SweepWarning

    with pytest.warns(SweepWarning) as caught:
        records = run_sweep(sw, out, check=False)
    assert sorted(fake_runs) == sorted([victim.run_id, sw.runs()[5].run_id])  # only those two ran again
    messages = [str(w.message) for w in caught]
    assert f"{path}: unreadable run record (truncated or not JSON); the run is treated as not done" in messages
    assert f"{other}: not the record of run {sw.runs()[5].run_id}; the run is treated as not done" in messages
    assert len(records) == 8 and json.loads(path.read_text())["run_id"] == victim.run_id


def test_runs_go_out_seed_by_seed_so_a_partial_study_holds_whole_pairs(tmp_path, fake_runs):
    sw = _two_tracker_sweep(tmp_path)
    run_sweep(sw, tmp_path / "out", check=False)
    order = {r.run_id: (r.seed, r.params, r.tracker) for r in sw.runs()}
    seeds = [order[i][0] for i in fake_runs]
    assert seeds == sorted(seeds) == [1, 1, 1, 1, 2, 2, 2, 2]
    fake_runs.clear()
    run_sweep(sw.with_seeds(3), tmp_path / "out", check=False)  # --seeds 3: only seed 3 is new
    assert len(fake_runs) == 4 and {order.get(i) for i in fake_runs} == {None}


def test_summary_records_the_sweep_the_commit_and_whether_the_tree_was_clean(tmp_path, fake_runs):
    sw = _two_tracker_sweep(tmp_path)
    run_sweep(sw, tmp_path / "out", check=False)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode != 0:
        assert summary["commit"] is None and summary["clean"] is None  # not a git checkout: said so, not guessed
    else:
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain"], capture_output=True, text=True)
        assert summary["commit"] == head.stdout.strip() and summary["commits"] == [summary["commit"]]
        assert summary["clean"] is (dirty.stdout.strip() == "") and summary["mixed_code"] is (not summary["clean"])
    session = summary["sessions"][-1]
    assert session["code"]["commit"] == summary["commit"] and session["stopped_by"] is None
    assert Sweep.from_dict(summary["sweep"]) == sw
    assert [s.run_id for s in Sweep.from_dict(summary["sweep"]).runs()] == [s.run_id for s in sw.runs()]


def test_report_rebuilds_every_table_and_figure_from_the_runs_alone(tmp_path, fake_runs):
    sw = _two_tracker_sweep(tmp_path)
    out = tmp_path / "out"
    write_report(sw, run_sweep(sw, out, check=False), out)
    names = ("results.csv", "paired.csv", "survival.csv", "report.md", "difference_disturbances_sensor_noise_std.png",
             "robustness_disturbances_sensor_noise_std.png", "survival_disturbances_sensor_noise_std.png")
    first = {n: (out / n).read_bytes() for n in names}
    for n in names:
        (out / n).unlink()
    fake_runs.clear()
    res = subprocess.run([sys.executable, "-m", "sim.cli", "report", str(out)], capture_output=True, text=True,
                         timeout=300, cwd=REPO)
    assert res.returncode == 0, res.stderr
    assert "from 8 of 8 runs" in res.stdout
    for n in names[:4]:
        assert (out / n).read_bytes() == first[n], n  # the same tables, byte for byte
    for n in names[4:]:
        assert (out / n).stat().st_size > 10_000
    assert not fake_runs  # nothing ran
    from sim.experiments.report import rebuild

    (out / "summary.json").unlink()
    with pytest.raises(SceneError, match=r"summary\.json: missing, unreadable or without the sweep's definition; "
                                         r"pass --sweep FILE"):
        rebuild(out)
    assert rebuild(out, tmp_path / "two.toml")[1:] == (8, 8)  # the definition from the sweep file instead
    with pytest.raises(SceneError, match="no sweep here"):
        rebuild(tmp_path / "nothing")


def test_tracking_is_inline_once_the_workers_fill_the_cores(monkeypatch):
    import sim.experiments.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "usable_cores", lambda: 2)
    assert sweep_module.choose_tracking("auto", 1, ray=False) is True  # one worker, a spare core: pipeline
    assert sweep_module.choose_tracking("auto", 2, ray=False) is False  # two workers fill two cores
    assert sweep_module.choose_tracking("auto", 1, ray=True) is False  # Ray tasks reserve one CPU each
    monkeypatch.setattr(sweep_module, "usable_cores", lambda: 16)
    assert sweep_module.choose_tracking("auto", 8, ray=False) is True
    assert sweep_module.choose_tracking("auto", 9, ray=False) is False
    assert sweep_module.choose_tracking("process", 9, ray=False) is True
    assert sweep_module.choose_tracking("inline", 1, ray=False) is False
    with pytest.raises(ValueError, match="tracking"):
        sweep_module.choose_tracking("threads", 1, ray=False)


@pytest.mark.rendering
def test_a_crashed_run_is_recorded_as_a_crash_with_its_summary(tmp_path, monkeypatch):
    import sim.world.model
    from sim.experiments import stats
    from sim.experiments.sweep import execute

    real_step = sim.world.model.World.step
    calls = {"n": 0}

    def crashing_step(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 4 * 12:  # 12 frames of 4 control steps
            raise sim.world.model.SimulationDiverged(f"crash into the ground at t={self.data.time:.3f}")
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(sim.world.model.World, "step", crashing_step)
    sw = load_sweep(_sweep_file(tmp_path, duration=1.0))
    rec = execute(sw.runs()[0], tracker_process=False)
    assert rec["outcome"] == "crashed" and not rec["ok"] and rec["error"].startswith("SimulationDiverged: crash")
    s = rec["summary"]
    assert s["frames"] < s["frames_planned"] == 30 and s["tracking"]["scored_frames"] == s["frames"]
    assert stats.planned_value(rec, "in_frame_ratio") == pytest.approx(s["frames"] / 30)
    assert stats.survival_time(rec) == (pytest.approx(s["frames"] / 30), True)


@pytest.mark.rendering
def test_a_run_from_a_reused_world_build_is_bit_identical_to_a_fresh_one(tmp_path):
    from sim.experiments.sweep import execute
    from sim.world import model as world_model

    sw = load_sweep(_sweep_file(tmp_path, duration=1.0))
    spec = sw.runs()[0]
    other = replace(spec, tracker="srdcf")
    comparable = lambda rec: json.dumps(rec["summary"], sort_keys=True)  # noqa: E731
    try:
        execute(spec, tracker_process=False, reuse_builds=True)  # builds the scene and keeps it
        (kept,) = world_model._STATIC_BUILDS.values()
        reused = execute(other, tracker_process=False, reuse_builds=True)  # the same scene and seed: reused
        assert list(world_model._STATIC_BUILDS.values()) == [kept] and kept.model.nbody > 0
    finally:
        world_model.cache_static_builds(0)
    fresh = execute(other, tracker_process=False, reuse_builds=False)
    assert not world_model._STATIC_BUILDS
    assert reused["outcome"] == fresh["outcome"] == "completed"
    assert comparable(reused) == comparable(fresh)


def _pool_task(x: int) -> int:
    """A WorkerPool task for the test below: 3 dies, 4 is stopped by a SIGTERM from outside."""
    if x == 3:
        os._exit(3)
    if x == 4:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)  # the handler interrupts this
    return x * x


def test_worker_pool_records_a_dead_worker_and_replaces_it(recwarn):
    from sim.experiments.pool import SweepWarning, WorkerPool
    from sim.signals import StopSignals

    results, deaths = {}, {}
    pool = WorkerPool(2, f"{__name__}:_pool_task")
    pool.run([1, 2, 3, 4, 5], on_result=results.__setitem__, on_death=deaths.__setitem__,
             stop=StopSignals(second_interrupts=False))
    assert results == {1: 1, 2: 4, 5: 25}  # the pool went on with new workers
    assert deaths == {3: "exit code 3"}  # a crash is recorded as the run's error ...
    stopped = [w for w in recwarn if issubclass(w.category, SweepWarning)]
    assert len(stopped) == 1 and "was ended by SIGTERM during a run; the run is not recorded" in str(stopped[0].message)


def test_check_trackers_turns_any_build_failure_into_one_line(monkeypatch):
    import tracker.registry
    from sim.experiments.sweep import check_trackers
    from tracker.errors import AssetError, TrackerError

    def broken(name, **kwargs):
        if name == "cpcf":
            raise AssetError("Color Names table corrupt: /x/cn.npy (re-run 'uavtrack assets fetch cn')")
        raise RuntimeError("cv2 exploded")

    monkeypatch.setattr(tracker.registry, "create_tracker", broken)
    check_trackers(["oracle"])  # nothing to build
    with pytest.raises(AssetError, match=r"^tracker 'cpcf' cannot be built, so the sweep did not start: Color Names "
                                         r"table corrupt: .*uavtrack assets fetch cn"):
        check_trackers(["oracle", "cpcf"])
    with pytest.raises(TrackerError, match=r"^tracker 'mil' cannot be built, .*: RuntimeError: cv2 exploded$"):
        check_trackers(["mil"])


def test_a_sweep_records_its_machine_and_warns_when_a_later_one_computes_differently(tmp_path):
    import sim.experiments.machine as machine
    from sim.experiments.pool import SweepWarning

    sw = load_sweep(_sweep_file(tmp_path, duration=0.2, noise="[0.0]"))
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    here, recorded = machine.record(out)
    assert recorded is None and machine.read(out) == json.loads(json.dumps(here))
    other = {**here, "numeric": {**here["numeric"], "opencv": "0" * 16}}
    (out / machine.FILE).write_text(json.dumps(other))
    for spec in sw.runs():  # every run done: the sweep only checks the machine and writes its tables
        (out / "runs" / f"{spec.run_id}.json").write_text(json.dumps(
            {"run_id": spec.run_id, "ok": False, "error": "x", "outcome": "error", "tracker": spec.tracker,
             "seed": spec.seed, "params": dict(spec.params), "base_scene": spec.base_scene}))
    with pytest.warns(SweepWarning, match="computes floating point differently"):
        run_sweep(sw, out, workers=1)
    assert machine.read(out)["numeric"]["opencv"] == "0" * 16  # the first machine's record is kept


# ---------------------------------------------------------------- a sweep owns its folder

_HOLDING_SWEEP = """
import json, sys
from pathlib import Path
import sim.experiments.sweep as sweep_module
from tests.sim.test_sweep import _fake_execute

def held(spec, tracker_process=True, reuse_builds=True):
    print("running", flush=True)
    sys.stdin.readline()  # the first run waits for the test's go; the others find the pipe closed
    return _fake_execute(spec, tracker_process, reuse_builds)

sweep_module.execute = held
sweep_module.run_sweep(sweep_module.load_sweep(sys.argv[1]), Path(sys.argv[2]), check=False)
print("done", flush=True)
"""


def test_a_second_sweep_into_a_busy_folder_is_refused_in_one_line(tmp_path, capfd, fake_runs):
    from sim.cli import main

    sweep_file = _sweep_file(tmp_path)
    out = tmp_path / "out"
    first = subprocess.Popen([sys.executable, "-c", _HOLDING_SWEEP, str(sweep_file), str(out)], cwd=REPO,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert first.stdout.readline().strip() == "running"  # the first sweep is in its first run
        capfd.readouterr()
        assert main(["sweep", str(sweep_file), "--out", str(out), "--quiet"]) == 2
        err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
        assert err == [f"uavtrack sweep: error: {out}: another sweep is writing into this folder; wait for it to end "
                       "(then run the same command to go on) or choose another --out"], err
        assert fake_runs == []  # the second sweep ran nothing
    finally:
        first.stdin.close()
        rest = first.stdout.read()
        first.wait(timeout=60)
        first.stdout.close()
    assert first.returncode == 0 and rest.split() == ["running", "done"], rest
    summary = json.loads((out / "summary.json").read_text())
    assert [s["runs_executed"] for s in summary["sessions"]] == [2]  # only the first sweep's session, its 2 runs
    # the folder is free again: a later sweep goes on where the first ended (nothing left to run)
    assert len(run_sweep(load_sweep(sweep_file), out, check=False)) == 2 and fake_runs == []
    assert len(json.loads((out / "summary.json").read_text())["sessions"]) == 1  # one that ran nothing adds none


def test_the_fft_reference_times_cpcfs_transform_and_scales_with_its_size(monkeypatch):
    import sim.experiments.machine as machine

    ms = machine.fft_reference_ms(repeats=20)
    assert 0.0 < ms < 1e3
    monkeypatch.setattr(machine, "FFT_SHAPE", (42 * 8, 50, 50))  # eight times the transforms: clearly slower
    assert machine.fft_reference_ms(repeats=20) > 2 * ms
    line = machine.speed_context()
    assert line.startswith("load average ") and "FFT reference (rfft2 336x50x50 float32, one thread)" in line
