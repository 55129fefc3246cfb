"""Parameter sweeps over scenes, trackers and seeds: local process pool or Ray, resumable.

A sweep file (TOML)::

    name = "vibration"
    base_scene = "vibration"
    trackers = ["cpcf", "cpcf_paper", "srdcf", "mil"]   # tracker specs: built-in, plugin or module:attr
    baseline = "srdcf"                 # optional (default: the first tracker): paired differences against it
    contrasts = [["cpcf_paper", "cpcf"]]   # optional further (tracker, reference) paired comparisons
    seeds = [1, 2, 3]                  # every tracker runs every cell with these seeds (paired design)
    duration_s = 20.0                  # optional, overrides the scene's
    [grid]                             # cartesian product over key paths ...
    "disturbances.imbalance_gmm" = [0.0, 60.0, 120.0]
    [[list]]                           # ... and/or explicit parameter sets
    "chase.orbit_rate_dps" = 5.0

Each run is written atomically to ``OUT/runs/<id>.json`` as soon as it ends;
the id hashes everything that defines the run, so rerunning a sweep skips
what is already there. ``OUT/summary.json`` records each invocation's wall
time and runs per minute, and the mean per-run wall-time split.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import hashlib
import itertools
import json
import math
import multiprocessing as mp
import os
import time
import tomllib
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from scenes.loader import SCENES_DIR, SceneError, load_scene
from sim.seeds import MAX_SEED


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep."""

    base_scene: str
    params: tuple[tuple[str, Any], ...]  # sorted (key path, value)
    tracker: str
    seed: int
    duration_s: float | None

    @property
    def run_id(self) -> str:
        blob = json.dumps([self.base_scene, list(self.params), self.tracker, self.seed, self.duration_s], sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def overrides(self) -> dict[str, Any]:
        return {**dict(self.params), "seed": self.seed}


@dataclass(frozen=True, kw_only=True)
class Sweep:
    """A validated sweep: every tracker runs in every parameter set with every seed."""

    name: str
    base_scene: str
    trackers: tuple[str, ...]
    baseline: str  # the tracker the paired differences are taken against
    contrasts: tuple[tuple[str, str], ...] = ()  # further (tracker, reference) paired comparisons
    seeds: tuple[int, ...]
    duration_s: float | None  # simulated seconds per run, s (None: the scene's)
    swept: tuple[str, ...]  # key paths that vary
    param_sets: tuple[tuple[tuple[str, Any], ...], ...] = field(default_factory=tuple)

    def runs(self) -> list[RunSpec]:
        return [RunSpec(self.base_scene, ps, t, s, self.duration_s)
                for ps in self.param_sets for t in self.trackers for s in self.seeds]

    def comparisons(self) -> list[tuple[str, str]]:
        """(tracker, reference) pairs of the paired analysis: every tracker against the baseline, then the contrasts."""
        return [(t, self.baseline) for t in self.trackers if t != self.baseline] + list(self.contrasts)

    def with_seeds(self, n: int) -> "Sweep":
        """The same sweep with seeds 1..n (``uavtrack sweep --seeds N``); runs of seeds already done are reused."""
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise SceneError(f"--seeds: expected a positive integer, got {n!r}")
        return replace(self, seeds=tuple(range(1, n + 1)))


def _is_number(v) -> bool:
    """A real number: TOML booleans are ints to Python, and they are refused here."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (every parameter set is checked against the base scene)."""
    p = Path(path)
    if not p.is_file():
        alt = SCENES_DIR / "sweeps" / f"{path}.toml"
        if alt.is_file():
            p = alt
        else:
            raise SceneError(f"{p}: sweep file not found")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{p}: invalid TOML: {exc}") from None
    known = {"name", "base_scene", "trackers", "baseline", "contrasts", "seeds", "duration_s", "grid", "list"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SceneError(f"{p}: {unknown[0]}: unknown key (known: {', '.join(sorted(known))})")
    for key, kind in (("base_scene", str), ("trackers", list), ("seeds", list)):
        if not isinstance(data.get(key), kind):
            raise SceneError(f"{p}: {key}: required, expected {kind.__name__}")
    for key in ("name", "baseline"):
        if key in data and not isinstance(data[key], str):
            raise SceneError(f"{p}: {key}: expected a string, got {type(data[key]).__name__} {data[key]!r}")
    from tracker.specs import TrackerSpecError, resolve

    if not data["trackers"]:
        raise SceneError(f"{p}: trackers: expected a non-empty list of tracker specs")
    for i, t in enumerate(data["trackers"]):
        if not isinstance(t, str):
            raise SceneError(f"{p}: trackers[{i}]: expected a tracker spec (a string), got {t!r}")
        try:
            resolve(t, allow_oracle=True)
        except TrackerSpecError as exc:
            raise SceneError(f"{p}: trackers[{i}]: {exc}") from None
    if len(set(data["trackers"])) != len(data["trackers"]):
        raise SceneError(f"{p}: trackers: a tracker is listed twice")
    baseline = data.get("baseline", data["trackers"][0])
    if baseline not in data["trackers"]:
        raise SceneError(f"{p}: baseline: {baseline!r} is not one of the sweep's trackers "
                         f"({', '.join(data['trackers'])})")
    contrasts = data.get("contrasts", [])
    if not isinstance(contrasts, list) or not all(
            isinstance(c, list) and len(c) == 2 and all(isinstance(t, str) for t in c) for c in contrasts):
        raise SceneError(f"{p}: contrasts: expected a list of [tracker, reference] pairs of tracker names")
    for i, (tracker, reference) in enumerate(contrasts):
        if tracker not in data["trackers"] or reference not in data["trackers"] or tracker == reference:
            raise SceneError(f"{p}: contrasts[{i}]: {[tracker, reference]} must name two different trackers of the "
                             "sweep")
        if baseline in (tracker, reference):
            raise SceneError(f"{p}: contrasts[{i}]: every tracker is compared with the baseline {baseline!r} already")
    if len({frozenset(c) for c in contrasts}) != len(contrasts):
        raise SceneError(f"{p}: contrasts: a pair is listed twice")
    if not data["seeds"] or not all(isinstance(s, int) and not isinstance(s, bool) for s in data["seeds"]):
        raise SceneError(f"{p}: seeds: expected a non-empty list of integers")
    if any(not 0 <= s <= MAX_SEED for s in data["seeds"]) or len(set(data["seeds"])) != len(data["seeds"]):
        raise SceneError(f"{p}: seeds: expected distinct integers in [0, 2**63-1]")
    grid = data.get("grid", {})
    explicit = data.get("list", [])
    if not isinstance(grid, dict) or not isinstance(explicit, list) or not all(isinstance(d, dict) for d in explicit):
        raise SceneError(f"{p}: grid must be a table and list an array of tables")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SceneError(f"{p}: grid.{key}: expected a non-empty list of values")
    keys = sorted(grid)
    sets = [tuple(sorted(zip(keys, combo))) for combo in itertools.product(*(grid[k] for k in keys))] if keys else []
    sets += [tuple(sorted(d.items())) for d in explicit]
    if not sets:
        sets = [()]
    duration = data.get("duration_s")
    if duration is not None and not _is_number(duration):
        raise SceneError(f"{p}: duration_s: expected a number of seconds, got {type(duration).__name__} {duration!r}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise SceneError(f"{p}: duration_s: must be a positive, finite number of seconds, got {duration!r}")
    for ps in sets:
        try:
            load_scene(data["base_scene"], dict(ps))
        except SceneError as exc:
            raise SceneError(f"{p}: parameter set {dict(ps)}: {exc}") from None
    swept = tuple(sorted({k for ps in sets for k, _ in ps}))
    return Sweep(name=data.get("name", p.stem), base_scene=data["base_scene"], trackers=tuple(data["trackers"]),
                 baseline=baseline, contrasts=tuple(tuple(c) for c in contrasts), seeds=tuple(data["seeds"]),
                 duration_s=float(duration) if duration else None, swept=swept, param_sets=tuple(sets))


def execute(spec: RunSpec) -> dict:
    """Run one spec to completion and return its result record (never raises)."""
    import sim  # noqa: F401  (MUJOCO_GL before mujoco loads)
    from sim.loop.record import summarise
    from sim.loop.runner import ClosedLoop, RunOptions

    base = {"run_id": spec.run_id, "base_scene": spec.base_scene, "params": dict(spec.params),
            "tracker": spec.tracker, "seed": spec.seed, "duration_s": spec.duration_s}
    try:
        cfg = load_scene(spec.base_scene, spec.overrides())
        rec = ClosedLoop(cfg, RunOptions(tracker=spec.tracker, duration_s=spec.duration_s)).run()
        summary = summarise(rec)
        # Machine-dependent timings are kept out of the comparable record, in "timing".
        wall = {k: summary["runtime"].pop(k, None) for k in ("wall_seconds", "realtime_factor", "tracker_fps",
                                                            "render_fps", "physics_seconds", "split_seconds")}
        return {**base, "ok": rec.error is None, "error": rec.error, "summary": summary, "timing": wall}
    except Exception as exc:  # a failing run is recorded, the sweep goes on
        return {**base, "ok": False, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=4)}


def _pool_worker_init(sweep_pid: int) -> None:
    """Pool worker start-up: die with the sweep process, even when it is SIGKILLed (no orphaned renderers).

    The sweep's pid is passed in rather than read here: if the sweep died
    while this worker was still starting, ``getppid()`` would already name
    the reaper, and the worker would wait for work forever.
    """
    from sim.lifecycle import die_with_parent

    die_with_parent(sweep_pid)


def _write_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def _ray_remote(address: str):
    try:
        import ray
    except ImportError:
        raise SceneError("--ray needs Ray: pip install 'uavtrack[ray]' (or pip install 'ray[default]')") from None
    if not ray.is_initialized():
        ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False,
                 num_cpus=os.cpu_count() if address == "local" else None)
    return ray, ray.remote(num_cpus=1)(execute)


def run_sweep(sweep: Sweep, out: Path, workers: int = 1, ray_address: str | None = None,
              progress=None, retry_failed: bool = False) -> list[dict]:
    """Run every pending run of ``sweep`` and write results; returns all result records.

    Parameters
    ----------
    workers : int
        Local processes (one MuJoCo renderer each); ignored with Ray.
    ray_address : str, optional
        ``"local"`` or a cluster address: run as Ray tasks instead.
    progress : callable(done, failed, remaining), optional
    retry_failed : bool
        Run again the runs whose stored record has an error.

    Besides ``runs/`` and ``results.csv`` this writes ``summary.json``: the
    wall time and runs per minute of this and earlier invocations, and the
    mean per-run wall-time split (see :func:`write_sweep_summary`).
    """
    started = time.perf_counter()
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    specs = sweep.runs()
    results: dict[str, dict] = {}
    pending = []
    for spec in specs:
        path = runs_dir / f"{spec.run_id}.json"
        if path.exists():
            rec = json.loads(path.read_text())
            if rec.get("ok") or not retry_failed:
                results[spec.run_id] = rec
                continue
        pending.append(spec)
    done = sum(1 for r in results.values() if r.get("ok"))
    failed = len(results) - done
    executed = 0

    def finish(rec: dict) -> None:
        nonlocal done, failed, executed
        _write_atomic(runs_dir / f"{rec['run_id']}.json", rec)
        results[rec["run_id"]] = rec
        executed += 1
        done, failed = (done + 1, failed) if rec.get("ok") else (done, failed + 1)
        if progress:
            progress(done, failed, len(specs) - done - failed)

    if progress:
        progress(done, failed, len(specs) - done - failed)
    try:
        if ray_address:
            ray, remote = _ray_remote(ray_address)
            futures = {remote.remote(s): s for s in pending}
            remaining = list(futures)
            while remaining:
                ready, remaining = ray.wait(remaining, num_returns=1)
                finish(ray.get(ready[0]))
        elif workers <= 1:
            for spec in pending:
                finish(execute(spec))
        else:
            with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                        initializer=_pool_worker_init, initargs=(os.getpid(),)) as pool:
                futs = [pool.submit(execute, s) for s in pending]
                for fut in cf.as_completed(futs):
                    finish(fut.result())
    finally:
        ordered = [results[s.run_id] for s in specs if s.run_id in results]
        write_results_csv(sweep, ordered, out / "results.csv")
        backend = "ray" if ray_address else ("pool" if workers > 1 else "serial")
        session = {"backend": backend, "workers": None if ray_address else max(1, workers),
                   "ray_address": ray_address, "runs_executed": executed,
                   "wall_s": time.perf_counter() - started}
        write_sweep_summary(sweep, ordered, out / "summary.json", session, len(specs))
    return ordered


SPLIT_KEYS = ("render", "truth", "track", "control", "physics")


def _runs_per_minute(runs: int, wall_s: float) -> float | None:
    return 60.0 * runs / wall_s if runs and wall_s > 0 else None


def write_sweep_summary(sweep: Sweep, records: list[dict], path: Path, session: dict, planned: int) -> dict:
    """Write ``summary.json``: throughput per invocation and overall, and the mean per-run wall-time split.

    Parameters
    ----------
    session : dict
        This invocation: ``backend``, ``workers``, ``runs_executed``,
        ``wall_s`` (s, from start to the last result). Sessions that ran
        nothing (everything already done) are not appended.
    planned : int
        Runs the sweep defines.

    Returns
    -------
    dict
        What was written. ``runs_per_minute`` is runs executed over wall
        time, summed over the recorded invocations.
    """
    sessions = []
    if path.is_file():
        try:
            sessions = list(json.loads(path.read_text()).get("sessions", []))
        except (json.JSONDecodeError, AttributeError):
            sessions = []  # a torn or foreign file: start the history again rather than fail the sweep
    if session["runs_executed"]:
        sessions.append({**session, "runs_per_minute": _runs_per_minute(session["runs_executed"], session["wall_s"])})
    timed = [r["timing"] for r in records if r.get("ok") and r.get("timing") and r["timing"].get("wall_seconds")]
    per_run = {"runs": len(timed)}
    if timed:
        per_run["wall_s"] = float(sum(t["wall_seconds"] for t in timed) / len(timed))
        for key in SPLIT_KEYS:
            vals = [(t.get("split_seconds") or {}).get(key) for t in timed]
            vals = [v for v in vals if v is not None]
            per_run[f"{key}_s"] = float(sum(vals) / len(vals)) if vals else None
        sims = [r["summary"]["runtime"]["sim_seconds"] for r in records if r.get("ok") and r.get("timing")]
        per_run["sim_s"] = float(sum(sims) / len(sims)) if sims else None
    wall = sum(s["wall_s"] for s in sessions)
    runs = sum(s["runs_executed"] for s in sessions)
    data = {"name": sweep.name, "base_scene": sweep.base_scene, "trackers": list(sweep.trackers),
            "baseline": sweep.baseline, "seeds": list(sweep.seeds), "runs_planned": planned,
            "runs_ok": sum(1 for r in records if r.get("ok")),
            "runs_failed": sum(1 for r in records if not r.get("ok")),
            "runs_executed": runs, "wall_s": wall, "runs_per_minute": _runs_per_minute(runs, wall),
            "sessions": sessions, "per_run": per_run}
    _write_atomic(path, data)
    return data


METRICS = (("closed_loop", "in_frame_ratio"), ("tracking", "auc"), ("tracking", "precision"),
           ("closed_loop", "time_to_first_loss_s"), ("closed_loop", "track_losses"), ("closed_loop", "lost_seconds"),
           ("disturbances", "camera_jitter_rms_deg"), ("disturbances", "occluded_fraction"),
           ("disturbances", "scale_ratio"), ("disturbances", "orbit_angle_deg"))


def flat_row(sweep: Sweep, rec: dict) -> dict:
    row = {"run_id": rec["run_id"], "tracker": rec["tracker"], "seed": rec["seed"], "ok": rec.get("ok", False),
           "error": rec.get("error") or ""}
    for k in sweep.swept:
        row[k] = rec["params"].get(k, "")
    s = rec.get("summary") or {}
    for section, key in METRICS:
        row[key] = (s.get(section) or {}).get(key)
    return row


def write_results_csv(sweep: Sweep, records: list[dict], path: Path) -> None:
    rows = [flat_row(sweep, r) for r in records]
    cols = ["run_id", "tracker", "seed", *sweep.swept, *[k for _, k in METRICS], "ok", "error"]
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for row in rows:
            w.writerow(row)
    os.replace(tmp, path)
