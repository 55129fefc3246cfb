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
from pathlib import Path

import pytest

from scenes.loader import SceneError
from sim.experiments.report import mean_ci, write_report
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


def test_mean_ci():
    m, h = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and abs(h - 2.4841) < 1e-3
    assert mean_ci([5.0]) == (5.0, 0.0)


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


@pytest.mark.rendering
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find the pool workers")
@pytest.mark.parametrize("delay_s", [0.0, 3.0], ids=["while-workers-start", "mid-run"])
def test_sigkilled_sweep_leaves_no_pool_worker_alive(tmp_path, delay_s):
    sweep = _sweep_file(tmp_path, duration=60.0, noise="[0.0, 2.0]")  # runs far longer than the test waits
    cmd = [sys.executable, "-m", "sim.cli", "sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "2",
           "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    try:
        workers: set[int] = set()
        deadline = time.time() + 120
        while time.time() < deadline and len(workers) < 2:
            workers = {c for c in _children(proc.pid)
                       if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()} if proc.poll() is None else set()
            time.sleep(0.2)
        assert len(workers) == 2, "the sweep did not start two pool workers"
        time.sleep(delay_s)  # 0: the workers are still importing, before their initializer ran; 3: in their runs
        everyone = workers | _children(proc.pid)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.time() + 5.0
    while time.time() < deadline and any(_alive(c) for c in everyone):
        time.sleep(0.1)
    survivors = [c for c in everyone if _alive(c)]
    for c in survivors:  # do not leak them into the rest of the session
        os.kill(c, signal.SIGKILL)
    assert not survivors, f"processes of the killed sweep still alive after 5 s: {survivors}"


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
