"""Parameter sweeps over scenes, trackers and seeds: local worker processes or Ray, resumable, stoppable.

A sweep file (TOML, UTF-8)::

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
what is already there (``--seeds N`` extends a study). Runs are handed out
seed by seed, every cell and tracker of a seed before the next seed, so a
study stopped part-way holds complete pairs. ``OUT/summary.json`` records the
sweep's definition, the code's git commit and whether its tree was clean, each
invocation's wall time and runs per minute, and the mean per-run wall-time
split.

SIGINT and SIGTERM stop a sweep: queued runs are dropped, running ones are
ended, and ``results.csv`` and ``summary.json`` are written for the runs
finished before the signal (see :mod:`sim.experiments.pool`).
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import subprocess
import time
import tomllib
import traceback
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from scenes.loader import MAX_DURATION_S, SCENES_DIR, SceneError, load_scene
from sim.run_folder import RunFolderBusy, RunFolderLock
from sim.seeds import MAX_SEED
from sim.signals import StopSignals

from . import machine, stats
from .onboard_costs import needs_cost, sweep_costs
from .pool import SweepWarning, WorkerPool, usable_cores

INTERRUPTED = "interrupted"  # the runner's error for a run stopped by a signal: such a run has no record
Tracking = Literal["auto", "inline", "process"]


class SweepFolderBusy(SceneError):
    """Another sweep is writing into the sweep folder (the CLI says so in one line, exit 2)."""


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

    def dispatch_order(self) -> list[RunSpec]:
        """The runs seed by seed (every cell and tracker of seed 1, then of seed 2, ...).

        A study stopped part-way then holds whole pairs, balanced over the
        cells, instead of some trackers' runs and none of the others'.
        """
        return [RunSpec(self.base_scene, ps, t, s, self.duration_s)
                for s in self.seeds for ps in self.param_sets for t in self.trackers]

    def comparisons(self) -> list[tuple[str, str]]:
        """(tracker, reference) pairs of the paired analysis: every tracker against the baseline, then the contrasts."""
        return [(t, self.baseline) for t in self.trackers if t != self.baseline] + list(self.contrasts)

    def with_seeds(self, n: int) -> "Sweep":
        """The same sweep with seeds 1..n (``uavtrack sweep --seeds N``); runs of seeds already done are reused."""
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise SceneError(f"--seeds: expected a positive integer, got {n!r}")
        return replace(self, seeds=tuple(range(1, n + 1)))

    def to_dict(self) -> dict:
        """JSON-ready definition; :meth:`from_dict` gives back a sweep with the same run ids."""
        return json.loads(json.dumps(asdict(self)))  # tuples become lists, as they come back from the file

    @classmethod
    def from_dict(cls, d: dict) -> "Sweep":
        return cls(name=d["name"], base_scene=d["base_scene"], trackers=tuple(d["trackers"]), baseline=d["baseline"],
                   contrasts=tuple(tuple(c) for c in d.get("contrasts", ())), seeds=tuple(d["seeds"]),
                   duration_s=d.get("duration_s"), swept=tuple(d.get("swept", ())),
                   param_sets=tuple(tuple((k, v) for k, v in ps) for ps in d["param_sets"]))


def _is_number(v) -> bool:
    """A real number: TOML booleans are ints to Python, and they are refused here."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _read_toml_text(p: Path) -> str:
    """The file's text, refusing what is not UTF-8 (TOML's only encoding) with one line."""
    raw = p.read_bytes()
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")) or b"\x00" in raw:
        raise SceneError(f"{p}: not UTF-8 text (it holds NUL bytes: UTF-16?); TOML files are UTF-8, re-save it so")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{p}: not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start}: latin-1?); "
                         "TOML files are UTF-8, re-save it so") from None


def _refuse_seed_key(p: Path, where: str, keys) -> None:
    if "seed" in keys:
        raise SceneError(f"{p}: {where}.seed: the seed is not a swept parameter; list the seeds in 'seeds' "
                         "(every tracker flies every cell with each of them)")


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
        data = tomllib.loads(_read_toml_text(p))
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
    from sim.loop.tracker_process import check_spec
    from tracker.specs import TrackerSpecError

    if not data["trackers"]:
        raise SceneError(f"{p}: trackers: expected a non-empty list of tracker specs")
    for i, t in enumerate(data["trackers"]):
        if not isinstance(t, str):
            raise SceneError(f"{p}: trackers[{i}]: expected a tracker spec (a string), got {t!r}")
        try:
            check_spec(t, allow_oracle=True)  # a user's module is imported in a process of its own only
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
    _refuse_seed_key(p, "grid", grid)
    for i, entry in enumerate(explicit):
        _refuse_seed_key(p, f"list[{i}]", entry)
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SceneError(f"{p}: grid.{key}: expected a non-empty list of values")
    keys = sorted(grid)
    sets = [tuple(sorted(zip(keys, combo))) for combo in itertools.product(*(grid[k] for k in keys))] if keys else []
    origins = [f"grid {dict(ps)}" for ps in sets] + [f"list[{i}]" for i in range(len(explicit))]
    sets += [tuple(sorted(d.items())) for d in explicit]
    if not sets:
        sets, origins = [()], ["the base scene"]
    duration = data.get("duration_s")
    if duration is not None and not _is_number(duration):
        raise SceneError(f"{p}: duration_s: expected a number of seconds, got {type(duration).__name__} {duration!r}")
    if duration is not None and not (math.isfinite(duration) and 0 < duration <= MAX_DURATION_S):
        raise SceneError(f"{p}: duration_s: must be a positive, finite number of seconds, at most {MAX_DURATION_S:g} "
                         f"(as for 'uavtrack run'), got {duration!r}")
    seen: dict[object, int] = {}
    for i, ps in enumerate(sets):
        try:
            cfg = load_scene(data["base_scene"], dict(ps))
        except SceneError as exc:
            raise SceneError(f"{p}: parameter set {dict(ps)}: {exc}") from None
        if cfg in seen:  # the same scene twice: its runs would be flown, and counted, twice
            raise SceneError(f"{p}: {origins[i]}: the same scene as {origins[seen[cfg]]} ({dict(ps) or 'no change'}); "
                             "every parameter set must differ")
        seen[cfg] = i
    swept = tuple(sorted({k for ps in sets for k, _ in ps}))
    return Sweep(name=data.get("name", p.stem), base_scene=data["base_scene"], trackers=tuple(data["trackers"]),
                 baseline=baseline, contrasts=tuple(tuple(c) for c in contrasts), seeds=tuple(data["seeds"]),
                 duration_s=float(duration) if duration else None, swept=swept, param_sets=tuple(sets))


def check_trackers(trackers) -> None:
    """Build each tracker once, here, so a sweep that cannot build one refuses to start.

    Raises
    ------
    TrackerError
        One line naming the tracker and, from the builder's message, the fix
        (e.g. where NanoTrack's weights go and the command that fetches them).
    """
    from sim.loop.tracker_process import probe_tracker
    from tracker.errors import TrackerError, TrackerUnavailableError
    from tracker.specs import build, classify, is_isolated

    for name in trackers:
        if name == "oracle":
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a missing optional asset (the CN table) is the run's to report
                if is_isolated(classify(name)):
                    probe_tracker(name)  # a user's tracker is built in a process of its own only
                else:
                    build(name)
        except Exception as exc:  # noqa: BLE001 - whatever stops the build stops the sweep, in one line
            kind = type(exc) if isinstance(exc, TrackerError) else TrackerUnavailableError
            why = str(exc) if isinstance(exc, TrackerError) else f"{type(exc).__name__}: {exc}"
            raise kind(f"tracker {name!r} cannot be built, so the sweep did not start: {why}") from None


def choose_tracking(tracking: Tracking, workers: int, ray: bool) -> bool:
    """Whether runs track in a second process (``True``) or in the worker's own (``False``).

    ``auto`` pipelines only while two processes per worker fit in the cores:
    once the workers fill them, a second process per run gains nothing and
    pays for the frame copies and the oversubscription. Ray tasks reserve one
    CPU each, so they track in-process. The results are bit-identical either
    way.
    """
    if tracking == "inline":
        return False
    if tracking == "process":
        return True
    if tracking != "auto":
        raise ValueError(f"tracking must be 'auto', 'inline' or 'process', got {tracking!r}")
    return not ray and 2 * max(1, workers) <= usable_cores()


def execute(spec: RunSpec, tracker_process: bool = True, reuse_builds: bool = False,
            onboard_costs: dict[str, float] | None = None, tracker_config=None) -> dict:
    """Run one spec to completion and return its result record.

    A failing run is recorded, never raised: ``outcome`` is ``completed``,
    ``crashed`` (the flight ended in ``SimulationDiverged`` or ``VehicleStruck``;
    its summary is kept) or ``error`` (see :func:`sim.experiments.stats.outcome`). A run
    stopped by a signal raises ``KeyboardInterrupt`` instead: it has no
    record, and a later invocation runs it.

    With ``reuse_builds`` this process keeps its last static world build from
    now on (:func:`sim.world.model.cache_static_builds`; a sweep's workers are
    processes of their own, and a serial sweep puts the setting back when it
    ends): runs are handed out seed by seed with the trackers innermost, so a
    worker's next run is mostly the same scene and seed with another tracker,
    and skips most of the build. The results are bit-identical.

    ``onboard_costs`` ({tracker: ms}, :mod:`sim.experiments.onboard_costs`)
    gives a run whose scene would calibrate its tracker's cost
    (``onboard.timing = "compute"``, no ``cost_ms``) the sweep's calibrated
    cost instead; it is not part of the run's params or id.

    ``tracker_config`` (a :class:`sim.loop.tracker_process.TrackerProcessConfig`)
    sets the tracker process's time-outs. Every user's tracker has one, also
    with ``tracker_process=False`` (a synchronous one), so a hanging
    ``initialize`` or ``update`` ends its run as ``tracker_failed``; built-ins
    tracked in the worker's own process are trusted not to hang.
    """
    import sim  # noqa: F401  (MUJOCO_GL before mujoco loads)
    from sim.loop.record import summarise
    from sim.loop.runner import ClosedLoop, RunOptions
    from sim.world.model import cache_static_builds

    if reuse_builds:
        cache_static_builds(1)
    base = {"run_id": spec.run_id, "base_scene": spec.base_scene, "params": dict(spec.params),
            "tracker": spec.tracker, "seed": spec.seed, "duration_s": spec.duration_s}
    try:
        cfg = load_scene(spec.base_scene, spec.overrides())
        if onboard_costs and spec.tracker in onboard_costs and needs_cost(cfg):
            cfg = load_scene(spec.base_scene, {**spec.overrides(), "onboard.cost_ms": onboard_costs[spec.tracker]})
        options = RunOptions(tracker=spec.tracker, duration_s=spec.duration_s, tracker_process=tracker_process)
        if tracker_config is not None:
            options = replace(options, tracker_config=tracker_config)
        rec = ClosedLoop(cfg, options).run()
        if rec.error == INTERRUPTED:
            raise KeyboardInterrupt
        summary = summarise(rec)
        # Machine-dependent timings are kept out of the comparable record, in "timing".
        wall = {k: summary["runtime"].pop(k, None) for k in ("wall_seconds", "realtime_factor", "tracker_fps",
                                                            "render_fps", "physics_seconds", "split_seconds")}
        record = {**base, "ok": rec.error is None, "error": rec.error, "summary": summary, "timing": wall}
    except Exception as exc:  # a failing run is recorded, the sweep goes on
        record = {**base, "ok": False, "error": f"{type(exc).__name__}: {exc}",
                  "traceback": traceback.format_exc(limit=4)}
        if _failed_to_start(spec.tracker, exc):  # the sweep built it up front: now it is the tracker's failure
            record.update(error=f"TrackerFailed: tracker {spec.tracker!r} failed before frame 0: {exc}",
                          summary=_nothing_flown(cfg, spec))
    record["outcome"] = stats.outcome(record)
    return record


def _failed_to_start(tracker: str, exc: Exception) -> bool:
    """Whether ``exc``, raised while a run was set up, is a user's tracker failing to start (its process died,
    hung, or its build raised): that counts against the tracker, never as a testbed error."""
    from tracker.errors import TrackerError
    from tracker.specs import TrackerSpecError, classify, is_isolated

    if not isinstance(exc, TrackerError) or isinstance(exc, SceneError) or tracker == "oracle":
        return False
    try:
        return is_isolated(classify(tracker))
    except TrackerSpecError:
        return False


def _nothing_flown(cfg, spec: RunSpec) -> dict:
    """The summary of a run that flew no frame (its tracker failed to start): every planned frame a failure."""
    from sim.loop.record import RunRecord, summarise
    from sim.sensors.camera import intrinsics_of

    duration = spec.duration_s if spec.duration_s is not None else cfg.duration_s
    rec = RunRecord(cfg, spec.tracker, True, int(round(duration * cfg.rates.camera_hz)), intrinsics_of(cfg))
    summary = summarise(rec)
    summary["runtime"] = {k: v for k, v in summary["runtime"].items()
                          if k not in ("wall_seconds", "realtime_factor", "tracker_fps", "render_fps",
                                       "physics_seconds", "split_seconds")}
    return summary


def _write_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def read_record(path: Path, run_id: str) -> dict | None:
    """The stored record of run ``run_id``, or None with a warning when the file is unreadable or not that run's."""
    try:
        rec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        why = "truncated or not JSON" if isinstance(exc, (json.JSONDecodeError, UnicodeDecodeError)) else str(exc)
        warnings.warn(f"{path}: unreadable run record ({why}); the run is treated as not done", SweepWarning,
                      stacklevel=2)
        return None
    if not isinstance(rec, dict) or rec.get("run_id") != run_id:
        warnings.warn(f"{path}: not the record of run {run_id}; the run is treated as not done", SweepWarning,
                      stacklevel=2)
        return None
    rec.setdefault("outcome", stats.outcome(rec))  # records written before outcomes existed
    return rec


def load_records(sweep: Sweep, out: Path) -> tuple[list[dict], list[RunSpec]]:
    """The stored records of ``sweep``'s runs in ``out/runs`` (in :meth:`Sweep.runs` order) and the runs missing."""
    runs_dir = Path(out) / "runs"
    records, missing = [], []
    for spec in sweep.runs():
        path = runs_dir / f"{spec.run_id}.json"
        rec = read_record(path, spec.run_id) if path.exists() else None
        if rec is None:
            missing.append(spec)
        else:
            records.append(rec)
    return records, missing


def code_provenance() -> dict:
    """The git commit of the code this process runs and whether its tree is clean (None where not a git checkout).

    Spawned workers import the code afresh, so a study run from a tree that
    is being edited mixes versions: run studies from a clean ``git worktree``
    at one commit (docs/notes/stats.md shows how).
    """
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return res.stdout if res.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain") if commit else None
    return {"path": str(root), "commit": commit.strip() if commit else None,
            "clean": (status.strip() == "") if status is not None else None}


def _ray_remote(address: str):
    try:
        import ray
    except ImportError:
        raise SceneError("--ray needs Ray: pip install 'uavtrack[ray]' (or pip install 'ray[default]')") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=None if address == "local" else address, include_dashboard=False, log_to_driver=False,
                 num_cpus=usable_cores() if address == "local" else None)
    return ray, ray.remote(num_cpus=1)(execute), started


def _died(spec: RunSpec, why: str) -> dict:
    rec = {"run_id": spec.run_id, "base_scene": spec.base_scene, "params": dict(spec.params), "tracker": spec.tracker,
           "seed": spec.seed, "duration_s": spec.duration_s, "ok": False,
           "error": f"WorkerDied: the worker process running this run died ({why})"}
    rec["outcome"] = stats.outcome(rec)
    return rec


def run_sweep(sweep: Sweep, out: Path, workers: int = 1, ray_address: str | None = None,
              progress=None, retry_failed: bool = False, tracking: Tracking = "auto",
              stop: StopSignals | None = None, check: bool = True, reuse_builds: bool = True,
              tracker_config=None) -> list[dict]:
    """Run every pending run of ``sweep`` and write results; returns the records of the runs done.

    Parameters
    ----------
    workers : int
        Local worker processes (one MuJoCo renderer each); ignored with Ray.
    ray_address : str, optional
        ``"local"`` or a cluster address: run as Ray tasks instead.
    progress : callable(done, failed, remaining), optional
    retry_failed : bool
        Run again the runs whose stored record is an error (a crash is a
        result, and deterministic: it is kept).
    tracking : {"auto", "inline", "process"}
        Where each run tracks (:func:`choose_tracking`).
    stop : StopSignals, optional
        The caller's stop request (the CLI's, which then also writes the
        report before it exits). Without one, SIGINT and SIGTERM are caught
        for the duration of the call, and a stopped sweep raises
        ``KeyboardInterrupt`` once its results are written.
    check : bool
        Build every tracker once before the first run (:func:`check_trackers`).
    reuse_builds : bool
        Let each worker reuse its last static world build (see :func:`execute`).
    tracker_config : TrackerProcessConfig, optional
        The tracker processes' time-outs (see :func:`execute`; default its defaults).

    Besides ``runs/`` this writes ``results.csv`` and ``summary.json`` (see
    :func:`write_sweep_summary`), also when the sweep is stopped: then they
    hold the runs finished before the signal.

    The sweep owns ``out`` while it runs, as a run owns its folder
    (:class:`sim.run_folder.RunFolderLock`): two sweeps into one folder
    would both run every pending run.

    Raises
    ------
    SweepFolderBusy
        Another sweep holds ``out``; nothing is run or written.
    """
    if check:
        check_trackers(sweep.trackers)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        lock = RunFolderLock(out)
    except RunFolderBusy:
        raise SweepFolderBusy(f"{out}: another sweep is writing into this folder; wait for it to end (then run "
                              "the same command to go on) or choose another --out") from None
    own_stop = stop is None
    if own_stop:
        stop = StopSignals(second_interrupts=False).__enter__()
    try:
        with lock:
            records = _run(sweep, out, workers, ray_address, progress, retry_failed, tracking, stop, reuse_builds,
                           tracker_config)
    finally:
        if own_stop:
            stop.__exit__(None, None, None)
    if own_stop and stop.requested:
        raise KeyboardInterrupt
    return records


def _run(sweep: Sweep, out: Path, workers: int, ray_address: str | None, progress, retry_failed: bool,
         tracking: Tracking, stop: StopSignals, reuse_builds: bool, tracker_config=None) -> list[dict]:
    started = time.perf_counter()
    code = code_provenance()
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    here, recorded = machine.record(out)
    if recorded is not None and recorded["numeric"] != here["numeric"]:
        warnings.warn(f"{out / machine.FILE}: this machine computes floating point differently from the one the "
                      "study's earlier runs were made on, so its runs are not bit-identical to theirs", SweepWarning,
                      stacklevel=2)
    specs = sweep.runs()
    results: dict[str, dict] = {}
    for spec in specs:
        path = runs_dir / f"{spec.run_id}.json"
        rec = read_record(path, spec.run_id) if path.exists() else None
        if rec is not None and (rec["outcome"] != stats.ERROR or not retry_failed):
            results[spec.run_id] = rec
    pending = [s for s in sweep.dispatch_order() if s.run_id not in results]
    done = sum(1 for r in results.values() if r["outcome"] != stats.ERROR)
    failed = len(results) - done
    executed = 0

    def finish(rec: dict) -> None:
        nonlocal done, failed, executed
        _write_atomic(runs_dir / f"{rec['run_id']}.json", rec)
        results[rec["run_id"]] = rec
        executed += 1
        done, failed = (done + 1, failed) if rec["outcome"] != stats.ERROR else (done, failed + 1)
        if progress:
            progress(done, failed, len(specs) - done - failed)

    if progress:
        progress(done, failed, len(specs) - done - failed)
    tracker_process = choose_tracking(tracking, 1 if ray_address else workers, bool(ray_address))
    calibration = None
    try:
        calibration = _calibrate(sweep, out, pending, stop)
        costs = calibration["cost_ms"] if calibration else None
        # execute's optional keywords, given only when set (so a plain execute keeps its plain signature)
        onboard = {"onboard_costs": costs} if costs else {}
        if tracker_config is not None:
            onboard["tracker_config"] = tracker_config
        if stop.requested:
            pending = []
        if ray_address:
            _run_ray(ray_address, pending, finish, stop, tracker_process, reuse_builds, costs, tracker_config)
        elif workers <= 1:
            from sim.world.model import cache_static_builds

            previous = cache_static_builds(1 if reuse_builds else 0)  # this process is the caller's: put it back
            try:
                for spec in pending:
                    if stop.requested:
                        break
                    stop.interruptible = True
                    try:
                        rec = execute(spec, tracker_process=tracker_process, **onboard)
                    except KeyboardInterrupt:
                        break
                    finally:
                        stop.interruptible = False
                    finish(rec)
            finally:
                cache_static_builds(previous)
        else:
            pool = WorkerPool(workers, f"{__name__}:execute", {"tracker_process": tracker_process,
                                                                "reuse_builds": reuse_builds, **onboard})
            pool.run(pending, on_result=lambda spec, rec: finish(rec),
                     on_death=lambda spec, why: finish(_died(spec, why)), stop=stop)
    finally:
        ordered = [results[s.run_id] for s in specs if s.run_id in results]
        write_results_csv(sweep, ordered, out / "results.csv")
        backend = "ray" if ray_address else ("pool" if workers > 1 else "serial")
        session = {"backend": backend, "workers": None if ray_address else max(1, workers),
                   "ray_address": ray_address, "runs_executed": executed,
                   "tracking": "process" if tracker_process else "inline", "reuse_builds": reuse_builds,
                   "wall_s": time.perf_counter() - started, "code": code,
                   "stopped_by": stop.name or None}
        end_code = code_provenance()
        if (end_code["commit"], end_code["clean"]) != (code["commit"], code["clean"]):
            session["code_at_end"] = end_code  # the tree changed while the sweep ran: its runs may mix versions
        write_sweep_summary(sweep, ordered, out / "summary.json", session, len(specs), calibration=calibration)
    return ordered


def _calibrate(sweep: Sweep, out: Path, pending: list[RunSpec], stop: StopSignals) -> dict | None:
    """The sweep's onboard cost model (:func:`sim.experiments.onboard_costs.sweep_costs`), measured before any run.

    Nothing is calibrated when no run is pending (the stored costs are read
    back for the summary). A signal during the calibration stops the sweep
    before its first run.
    """
    from .onboard_costs import read_costs

    if not pending:
        return read_costs(out)
    stop.interruptible = True
    try:
        return sweep_costs(sweep, out)
    except KeyboardInterrupt:
        return read_costs(out)
    finally:
        stop.interruptible = False


def _run_ray(address: str, pending: list[RunSpec], finish, stop: StopSignals, tracker_process: bool,
             reuse_builds: bool, onboard_costs: dict | None = None, tracker_config=None) -> None:
    ray, remote, started = _ray_remote(address)
    futures = {remote.remote(s, tracker_process=tracker_process, reuse_builds=reuse_builds,
                             onboard_costs=onboard_costs, tracker_config=tracker_config): s for s in pending}
    remaining = list(futures)
    try:
        while remaining and not stop.requested:
            ready, remaining = ray.wait(remaining, num_returns=1, timeout=0.25)
            for ref in ready:
                try:
                    finish(ray.get(ref))
                except KeyboardInterrupt:
                    raise
                except Exception as exc:  # noqa: BLE001 - Ray wraps a dead worker in several types
                    finish(_died(futures[ref], f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"))
    finally:
        if remaining:
            for ref in remaining:
                ray.cancel(ref, force=True)
        if started and stop.requested:
            ray.shutdown()


SPLIT_KEYS = ("render", "truth", "track", "control", "physics")


def _runs_per_minute(runs: int, wall_s: float) -> float | None:
    return 60.0 * runs / wall_s if runs and wall_s > 0 else None


def write_sweep_summary(sweep: Sweep, records: list[dict], path: Path, session: dict, planned: int,
                        calibration: dict | None = None) -> dict:
    """Write ``summary.json``: the sweep, the code, throughput per invocation and overall, the mean per-run split.

    Parameters
    ----------
    session : dict
        This invocation: ``backend``, ``workers``, ``runs_executed``,
        ``wall_s`` (s, from start to the last result), and ``code`` (see
        :func:`code_provenance`). Sessions that ran nothing (everything
        already done) are not appended.
    planned : int
        Runs the sweep defines.
    calibration : dict, optional
        The onboard cost model its runs flew (``OUT/calibration.json``,
        :mod:`sim.experiments.onboard_costs`), recorded as ``onboard_calibration``
        (absent when the sweep needs none).

    Returns
    -------
    dict
        What was written. ``runs_per_minute`` is runs executed over wall
        time, summed over the recorded invocations. ``commit`` and ``clean``
        are the latest session's code; ``commits`` lists every commit that
        produced runs here, and ``mixed_code`` is true when that is more than
        one, or a session ran from a dirty tree, or its tree changed while it
        ran.
    """
    sessions = []
    if path.is_file():
        try:
            sessions = list(json.loads(path.read_text()).get("sessions", []))
        except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
            sessions = []  # a torn or foreign file: start the history again rather than fail the sweep
    if session["runs_executed"]:
        sessions.append({**session, "runs_per_minute": _runs_per_minute(session["runs_executed"], session["wall_s"])})
    timed = [r["timing"] for r in records if stats.has_result(r) and r.get("timing")
             and r["timing"].get("wall_seconds")]
    per_run = {"runs": len(timed)}
    if timed:
        per_run["wall_s"] = float(sum(t["wall_seconds"] for t in timed) / len(timed))
        for key in SPLIT_KEYS:
            vals = [(t.get("split_seconds") or {}).get(key) for t in timed]
            vals = [v for v in vals if v is not None]
            per_run[f"{key}_s"] = float(sum(vals) / len(vals)) if vals else None
        sims = [r["summary"]["runtime"]["sim_seconds"] for r in records if stats.has_result(r) and r.get("timing")]
        per_run["sim_s"] = float(sum(sims) / len(sims)) if sims else None
    wall = sum(s["wall_s"] for s in sessions)
    runs = sum(s["runs_executed"] for s in sessions)
    code = session.get("code") or {}
    codes = [s.get("code") or {} for s in sessions]
    commits = sorted({c.get("commit") for c in codes if c.get("commit")})
    mixed = (len(commits) > 1 or any(c.get("clean") is False for c in codes)
             or any("code_at_end" in s for s in sessions))
    outcomes = [r.get("outcome") or stats.outcome(r) for r in records]
    data = {"name": sweep.name, "base_scene": sweep.base_scene, "trackers": list(sweep.trackers),
            "baseline": sweep.baseline, "seeds": list(sweep.seeds), "runs_planned": planned,
            "runs_ok": outcomes.count(stats.COMPLETED), "runs_crashed": outcomes.count(stats.CRASHED),
            "runs_tracker_failed": outcomes.count(stats.TRACKER_FAILED),
            "runs_failed": outcomes.count(stats.ERROR), "runs_missing": planned - len(records),
            "commit": code.get("commit"), "clean": code.get("clean"), "commits": commits, "mixed_code": mixed,
            "runs_executed": runs, "wall_s": wall, "runs_per_minute": _runs_per_minute(runs, wall),
            "sessions": sessions, "per_run": per_run, "sweep": sweep.to_dict()}
    if calibration is not None:
        data["onboard_calibration"] = calibration
    _write_atomic(path, data)
    return data


# results.csv: (column, summary section, key); the four paired metrics follow the crash rule of stats.planned_value.
COVARIATES = (("track_losses", "closed_loop", "track_losses"), ("lost_seconds", "closed_loop", "lost_seconds"),
              ("camera_jitter_rms_deg", "disturbances", "camera_jitter_rms_deg"),
              ("occluded_fraction", "disturbances", "occluded_fraction"),
              ("hidden_fraction", "disturbances", "hidden_fraction"),
              ("min_visible_in_view", "disturbances", "min_visible_in_view"),
              ("scale_ratio", "disturbances", "scale_ratio"), ("orbit_angle_deg", "disturbances", "orbit_angle_deg"))


def flat_row(sweep: Sweep, rec: dict) -> dict:
    """One ``results.csv`` row: the statistics' values of a run (over its planned frames) and its covariates.

    ``time_to_first_loss_s`` is the value the statistics use
    (:func:`stats.planned_value`): the first loss, else the crash time, else
    the run's length (a run never lost; the Kaplan-Meier curves censor it
    there). Empty for an error only.
    """
    kind = rec.get("outcome") or stats.outcome(rec)
    s = rec.get("summary") or {}
    row = {"run_id": rec["run_id"], "tracker": rec["tracker"], "seed": rec["seed"], "outcome": kind,
           "frames": s.get("frames"), "frames_planned": s.get("frames_planned")}
    for k in sweep.swept:
        row[k] = rec["params"].get(k, "")
    has = kind != stats.ERROR
    for metric in ("in_frame_ratio", "auc", "precision", "time_to_first_loss_s"):
        v = stats.planned_value(rec, metric) if has else math.nan
        row[metric] = v if math.isfinite(v) else None
    for column, section, key in COVARIATES:
        row[column] = (s.get(section) or {}).get(key)
    row["ok"] = rec.get("ok", False)
    row["error"] = rec.get("error") or ""
    return row


def results_columns(sweep: Sweep) -> list[str]:
    return ["run_id", "tracker", "seed", *sweep.swept, "outcome", "frames", "frames_planned", "in_frame_ratio", "auc",
            "precision", "time_to_first_loss_s", *[c for c, _, _ in COVARIATES], "ok", "error"]


def write_results_csv(sweep: Sweep, records: list[dict], path: Path) -> None:
    rows = [flat_row(sweep, r) for r in records]
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=results_columns(sweep))
        w.writeheader()
        for row in rows:
            w.writerow(row)
    os.replace(tmp, path)
