"""Report of a sweep: paired differences from the baseline, robustness curves, ranking, track survival, power.

``write_report`` writes ``OUT/report.md`` with its figures, ``OUT/paired.csv``
(one row per selection of runs, parameter, value, metric and tracker against
the baseline, and per contrast: tracker against the contrast's reference) and
``OUT/survival.csv`` (Kaplan-Meier median time to first loss per tracker and
level). :func:`rebuild` makes all of it, and ``results.csv``, again from
``OUT/runs/`` alone (``uavtrack report OUT``). The statistics, and the rule
that counts a crash as the worst outcome, are in :mod:`sim.experiments.stats`.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from scenes.loader import SceneError  # noqa: E402

from . import stats  # noqa: E402
from .sweep import Sweep, load_records, load_sweep, write_results_csv  # noqa: E402

ALPHA = 0.05  # family-wise significance level after Holm
POWER = 0.8  # power target of the seed estimate
AUC_DELTA = 0.05  # the AUC difference the seed estimate should resolve

CURVES = (("closed_loop", "in_frame_ratio", "in-frame ratio"), ("tracking", "auc", "tracking AUC"),
          ("closed_loop", "time_to_first_loss_s", "time to first loss (s)"))
# Paired metrics: (summary section, key, label). Time to first loss is restricted at the run length.
PAIRED = (("closed_loop", "in_frame_ratio", "in-frame ratio"), ("tracking", "auc", "tracking AUC"),
          ("tracking", "precision", "precision"), ("closed_loop", "time_to_first_loss_s", "time to first loss (s)"))
_SECTION = {key: section for section, key, _ in PAIRED + CURVES}
_LABEL = {key: label for _, key, label in PAIRED}
_SHORT = {"in_frame_ratio": "in-frame", "auc": "AUC", "precision": "precision", "time_to_first_loss_s": "TTFL"}


def _value(rec: dict, section: str, key: str, duration: float | None = None) -> float:
    """A run's metric: the paired metrics over its planned frames (a crash counts as failures, see
    :func:`stats.planned_value`; a run never lost counts its length as time to first loss), others as recorded."""
    if not stats.has_result(rec):
        return math.nan
    if key in stats.PLANNED_METRICS:
        return stats.planned_value(rec, key)
    v = ((rec.get("summary") or {}).get(section) or {}).get(key)
    return float(v) if v is not None else math.nan


def metric_of(rec: dict, metric: str) -> float:
    """Metric ``metric`` (a key of :data:`PAIRED`) of one run record; NaN when it has none."""
    return _value(rec, _SECTION[metric], metric)


def _fmt_value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _slug(param: str) -> str:
    return param.replace(".", "_").replace("(", "").replace(")", "")


def _x_positions(values: list) -> tuple[list[float], list[str] | None]:
    """Plot positions of parameter values: the numbers themselves, or 0..k-1 with tick labels for other values."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values], None
    return list(range(len(values))), [_fmt_value(v) for v in values]


def write_paired_csv(rows: list[stats.PairedRow], path: Path) -> None:
    """``paired.csv`` with :data:`stats.PAIRED_COLUMNS` (NaN written as empty)."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=stats.PAIRED_COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_cell(v) for k, v in r.csv_row().items()})
    os.replace(tmp, path)


def _csv_cell(v):
    return "" if isinstance(v, float) and not math.isfinite(v) else v


def survival_inputs(records: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Durations (s) and event flags of the runs with a result (:func:`stats.survival_time`): the first loss, or a
    crash before any loss, is an event; a run never lost is censored at its end."""
    pairs = [p for p in (stats.survival_time(r) for r in records) if p is not None]
    return np.asarray([p[0] for p in pairs], float), np.asarray([p[1] for p in pairs], bool)


def _levels(sweep: Sweep, records: list[dict], param: str) -> list:
    values = {json.dumps(r["params"][param]): r["params"][param] for r in records if param in r["params"]}
    return [values[k] for k in sorted(values, key=lambda k: stats.level_sort_key(values[k]))]


def _records_at(records: list[dict], param: str, value) -> list[dict]:
    if param == stats.NO_PARAMETER:
        return list(records)
    return [r for r in records if param in r["params"] and r["params"][param] == value]


def write_report(sweep: Sweep, records: list[dict], out: Path, planned: int | None = None) -> Path:
    """Write ``out/report.md``, its PNGs, ``out/paired.csv`` and ``out/survival.csv``; returns the report path.

    Parameters
    ----------
    records : list of dict
        The sweep's run records (as :func:`sim.experiments.sweep.run_sweep` returns them).
    out : Path
        The sweep's output folder; ``summary.json`` there, if present,
        supplies the wall time and runs per minute.
    planned : int, optional
        Runs the sweep defines (default: ``len(sweep.runs())``), to say how
        many are missing.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    planned = len(sweep.runs()) if planned is None else planned
    kinds = [r.get("outcome") or stats.outcome(r) for r in records]
    usable = [r for r, k in zip(records, kinds) if k != stats.ERROR]
    crashed = [r for r, k in zip(records, kinds) if k == stats.CRASHED]
    tracker_failed = [r for r, k in zip(records, kinds) if k == stats.TRACKER_FAILED]
    errors = [r for r, k in zip(records, kinds) if k == stats.ERROR]
    complete = [r for r, k in zip(records, kinds) if k == stats.COMPLETED]
    duration = max((r["summary"]["runtime"]["sim_seconds"] for r in complete), default=sweep.duration_s or 0.0)
    varying = analysed_parameters(sweep)
    params = list(varying) or [stats.NO_PARAMETER]
    rows = stats.paired_rows(records, comparisons=sweep.comparisons(), swept=varying,
                             metrics=[k for _, k, _ in PAIRED], value_of=metric_of, alpha=ALPHA, power=POWER)
    clear = stats.paired_rows(records, comparisons=sweep.comparisons(), swept=varying,
                              metrics=[k for _, k, _ in PAIRED], value_of=metric_of, alpha=ALPHA, power=POWER,
                              pair_filter=stats.both_unoccluded, runs=stats.UNOCCLUDED)
    write_paired_csv(rows + clear, out / "paired.csv")
    significant = [r for r in rows if math.isfinite(r.p_holm) and r.p_holm <= ALPHA]

    missing = planned - len(records)
    lines = [f"# Sweep `{sweep.name}`", "",
             f"Base scene `{sweep.base_scene}`, trackers {', '.join(f'`{t}`' for t in sweep.trackers)} "
             f"(baseline `{sweep.baseline}`), seeds {_seed_text(sweep.seeds)}, {len(records)} runs: "
             f"{len(complete)} completed, {len(crashed)} crashed (counted as failures), {len(tracker_failed)} "
             f"ended by their tracker's failure (counted as failures), {len(errors)} errors"
             + (f"; {missing} of the {planned} planned runs are not done" if missing else "")
             + ". Every tracker ran every cell with the same seeds, so each seed is a paired comparison with the "
             "baseline.", ""]
    lines += _code_lines(out / "summary.json")
    lines += _throughput_lines(out / "summary.json")
    lines += _calibration_lines(out)
    lines += _crash_rule_lines(crashed)
    lines += _tracker_failure_rule_lines(tracker_failed)
    lines += _verdict_lines(sweep, rows, significant)
    lines += _unoccluded_lines(sweep, records, rows, clear, params)
    lines += _ranking_lines(sweep, usable, duration, rows)
    for param in params:
        name = _difference_figure(sweep, rows, param, out)
        if name:
            lines += [f"## Difference from `{sweep.baseline}` vs `{param}`", "",
                      f"Mean paired difference (tracker − `{sweep.baseline}`"
                      + ("; dashed: the contrasts, tracker − reference as labelled" if sweep.contrasts else "")
                      + ") with its 95 % bootstrap interval; filled markers are significant after "
                      f"Holm (α = {ALPHA}), hollow ones are not.", "",
                      f"![difference vs {param}]({name})", ""]
    for param in params:
        name = _robustness_figure(sweep, usable, param, duration, out)
        lines += [f"## Robustness vs `{param}`", "",
                  "Mean over seeds (and over the other swept parameters) with its 95 % t-interval; a run that "
                  f"never lost the target counts its full length ({duration:g} s) as time to first loss, a crashed "
                  "run its scores over its planned frames.", "",
                  f"![{param}]({name})", ""]
        lines += breakdown_table(sweep, usable, param, duration, rows)
    lines += _survival_section(sweep, records, params, out)
    lines += _resolution_lines(sweep, rows)
    lines += _power_lines(sweep, records, rows)
    lines += _ended_runs_table("Crashed runs", "Counted as failures over their planned frames (see the rule above), "
                               "and as a loss at the crash in the survival curves.", crashed, ("struck", "error"))
    lines += _ended_runs_table("Runs their tracker ended", "The tracker raised, returned something that is not a "
                               "box, its process died, or it gave no answer in time. Counted as failures over their "
                               "planned frames, as crashes are.", tracker_failed, ("reason",))
    if errors:
        lines += ["## Failed runs (errors)", "",
                  "Runs that failed for a reason other than the flight (an exception in the code, a missing asset, a "
                  "worker that died) have no result: they are left out of the comparisons (their pairs are dropped; "
                  "`n` in `paired.csv` counts the pairs kept). `uavtrack sweep --retry-failed` runs them again.", "",
                  "| tracker | seed | parameters | error |", "|---|---|---|---|"]
        lines += [f"| `{r['tracker']}` | {r['seed']} | {r['params']} | {r.get('error')} |" for r in errors]
        lines.append("")
    path = out / "report.md"
    tmp = out / "report.md.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def rebuild(out: Path, sweep_file: str | Path | None = None) -> tuple[Path, int, int]:
    """``uavtrack report OUT``: write ``results.csv``, ``paired.csv``, ``survival.csv``, ``report.md`` and its figures
    again from ``OUT/runs/`` alone, running nothing.

    Parameters
    ----------
    out : Path
        A sweep's output folder.
    sweep_file : path, optional
        The sweep's definition; by default the one ``OUT/summary.json``
        recorded (with the seeds of its latest invocation, ``--seeds`` included).

    Returns
    -------
    (report path, runs found, runs planned)

    Raises
    ------
    SceneError
        ``OUT`` holds no runs, or no definition of the sweep.
    """
    out = Path(out)
    if not (out / "runs").is_dir():
        raise SceneError(f"{out}: no sweep here (no runs/ folder)")
    if sweep_file is not None:
        sweep = load_sweep(sweep_file)
    else:
        summary = out / "summary.json"
        try:
            definition = json.loads(summary.read_text()).get("sweep")
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            definition = None
        if not isinstance(definition, dict):
            raise SceneError(f"{summary}: missing, unreadable or without the sweep's definition; pass --sweep FILE")
        try:
            sweep = Sweep.from_dict(definition)
        except (KeyError, TypeError, ValueError) as exc:
            raise SceneError(f"{summary}: sweep: malformed definition ({exc}); pass --sweep FILE") from None
    records, missing = load_records(sweep, out)
    if not records:
        raise SceneError(f"{out / 'runs'}: none of the {len(missing)} runs of sweep {sweep.name!r} is there")
    write_results_csv(sweep, records, out / "results.csv")
    planned = len(sweep.runs())
    return write_report(sweep, records, out, planned), len(records), planned


def _code_lines(path: Path) -> list[str]:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return []
    commits = data.get("commits") or []
    if not commits:
        return []
    text = (f"**Code**: commit `{commits[0][:12]}`" if len(commits) == 1
            else "**Code**: commits " + ", ".join(f"`{c[:12]}`" for c in commits))
    if data.get("mixed_code"):
        text += (" — **mixed**: the runs come from more than one commit, or from a tree with uncommitted changes "
                 "(`summary.json` → `sessions[].code`), so they may not all be the same code.")
    else:
        text += ", clean tree."
    return [text, ""]


def _struck_text(rec: dict) -> str:
    """What a crashed run struck and when (its summary's ``strike``), or "-" (the ground, a blow-up)."""
    strike = (rec.get("summary") or {}).get("strike")
    if not strike:
        return "-"
    return f"{strike['what']} ({strike['kind']}) at {strike['t_s']:.2f} s"


def _ended_runs_table(title: str, intro: str, ended: list[dict], last: tuple[str, ...]) -> list[str]:
    """One row per run that ended early (crashed, or its tracker failed), with what ended it; none: no section."""
    if not ended:
        return []
    heads = ("tracker", "seed", "parameters", "frames flown") + last
    lines = [f"## {title}", "", intro, "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in ended:
        tail = ([_struck_text(r)] if "struck" in last else []) + [str(r.get("error"))]
        lines.append(f"| `{r['tracker']}` | {r['seed']} | {r['params']} | {r['summary'].get('frames')}/"
                     f"{r['summary'].get('frames_planned')} | " + " | ".join(tail) + " |")
    return lines + [""]


def _crash_rule_lines(crashed: list[dict]) -> list[str]:
    return ["**Crashes count as failures.** A run that ended in `SimulationDiverged` (the vehicle hit the ground or "
            "its physics blew up) or `VehicleStruck` (it struck a solid, named in the crash table) is scored over its planned frames: the frames after the crash count as out of "
            "frame, with IoU 0 and an infinite centre error, in the in-frame ratio, precision and AUC; in the "
            "survival curves the crash is a loss at its time, never a censoring"
            + (f" ({len(crashed)} crashed run{'s' if len(crashed) != 1 else ''} here, listed at the end)."
               if crashed else " (no run crashed here)."), ""]


def _tracker_failure_rule_lines(failed: list[dict]) -> list[str]:
    return ["**A tracker's failure counts against it, as a crash does.** A run its tracker ended (outcome "
            "`tracker_failed`) is scored over its planned frames, the frames after the failure as failures, so a "
            "tracker cannot drop its bad runs by failing on them"
            + (f" ({len(failed)} such run{'s' if len(failed) != 1 else ''} here, listed at the end)."
               if failed else " (no tracker failed here)."), ""]


def analysed_parameters(sweep: Sweep) -> tuple[str, ...]:
    """Swept key paths that take at least two values: a key fixed across the sweep adds no level, and rows for it
    would only repeat the pooled comparison and enlarge the Holm family."""
    values: dict[str, set[str]] = defaultdict(set)
    for ps in sweep.param_sets:
        for key, value in ps:
            values[key].add(json.dumps(value))
    return tuple(k for k in sweep.swept if len(values[k]) > 1)


def _seeds(n: int) -> str:
    return f"{n} seed" + ("s" if n != 1 else "")


def _seed_text(seeds) -> str:
    s = list(seeds)
    if len(s) > 3 and s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}–{s[-1]} ({len(s)})"
    return str(s)


def _throughput_lines(path: Path) -> list[str]:
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError:
        return []
    if not data.get("runs_executed"):
        return []
    sessions = data.get("sessions", [])

    def where(s: dict) -> str:
        if s["backend"] == "ray":
            return f"Ray ({s.get('ray_address')})"
        return f"{s['workers']} local worker" + ("s" if s["workers"] != 1 else "")

    line = (f"**Throughput**: {data['runs_executed']} runs in {data['wall_s']:.0f} s wall, "
            f"{data['runs_per_minute']:.2f} runs per minute")
    if len(sessions) == 1:
        line += f", on {where(sessions[0])}."
    else:
        line += " over " + "; ".join(f"{s['runs_executed']} runs in {s['wall_s']:.0f} s on {where(s)} "
                                     f"({s['runs_per_minute']:.2f} runs/min)" for s in sessions) + "."
    pr = data.get("per_run") or {}
    if pr.get("wall_s"):
        split = ", ".join(f"{k} {pr[f'{k}_s']:.1f} s" for k in ("render", "truth", "track", "control", "physics")
                          if pr.get(f"{k}_s") is not None)
        line += (f" Per run, mean: {pr['wall_s']:.1f} s wall for {pr.get('sim_s') or 0:g} s simulated ({split}; "
                 "machine-dependent, kept out of the run records' comparable part).")
    return [line, ""]


def _calibration_lines(out: Path) -> list[str]:
    """Each tracker's calibrated onboard cost (``OUT/calibration.json``), when the sweep flew compute timing."""
    from .onboard_costs import read_costs

    try:
        data = read_costs(out)
    except SceneError:
        return ["**Onboard cost**: `calibration.json` is unreadable, so the costs the runs flew are not known.", ""]
    if data is None:
        return []
    costs = ", ".join(f"`{t}` {ms:.3f} ms ({1e3 / ms:.0f} fps)" if ms > 0 else f"`{t}` {ms:.3f} ms"
                      for t, ms in data["cost_ms"].items())
    where = ", ".join(f"`{k}` = {_fmt_value(v)}" for k, v in sorted((data.get("params") or {}).items()))
    return [f"**Onboard cost** (`onboard.timing = \"compute\"`): each tracker's per-frame cost on this machine, the "
            f"median update time over {data.get('frames')} frames after {data.get('warmup')} warm-up frames of "
            f"`{data.get('scene')}` (seed {data.get('seed')}{', ' + where if where else ''}), calibrated once before "
            f"its runs: {costs or 'none'}. Every run of a tracker flies that cost times `onboard.speed_factor` "
            "(`calibration.json`)."
            + "".join(f" `{t}` failed while calibrated ({reason}); each of its runs calibrates again, and ends "
                      "`tracker_failed` when it fails the same way." for t, reason in (data.get("failed") or {}).items()),
            ""]


def _verdict_lines(sweep: Sweep, rows: list[stats.PairedRow], significant: list[stats.PairedRow]) -> list[str]:
    lines = ["## Verdict: paired differences", ""]
    if len(sweep.trackers) < 2:
        return lines + ["Only one tracker: there is nothing to compare.", ""]
    sizes = sorted({stats.family_size(rows, r.metric, r.tracker, r.baseline) for r in rows} - {0})
    size_text = " or ".join(str(k) for k in sizes) if sizes else "0"
    contrasts = "".join(f", and `{t}` − `{ref}`" for t, ref in sweep.contrasts)
    lines.append(f"Paired differences per seed: every tracker − `{sweep.baseline}`{contrasts}. 95 % bootstrap "
                 f"interval of the mean (expanded percentile interval, {stats.BOOTSTRAP_RESAMPLES} resamples, fixed "
                 f"seed); p from a two-sided sign-flip permutation test (exact up to {stats.MAX_EXACT_PAIRS} pairs), "
                 "Holm-corrected across the sweep's cells: one family per metric and comparison, holding every level "
                 f"of every swept parameter ({size_text} tests). Families are not corrected against each other, so "
                 "across all comparisons and metrics of this report more than 5 % of \"significant\" marks can be "
                 f"chance. Significant: Holm p ≤ {ALPHA}. Time to first loss is restricted at the run length (a run "
                 "never lost counts its length; a crash is a loss at the crash).")
    lines.append("")
    if not significant:
        lines += [f"**No difference is significant** after Holm correction (no tracker against `{sweep.baseline}`"
                  + (", no contrast" if sweep.contrasts else "") + "), on any metric, at any level.", ""]
    else:
        lines += [f"Significant differences (Holm p ≤ {ALPHA}):", "",
                  "| metric | tracker | − reference | at | mean diff | 95 % CI | p (Holm) | n |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in significant:
            at = "all cells" if r.parameter == stats.NO_PARAMETER else f"{r.parameter} = {_fmt_value(r.value)}"
            lines.append(f"| {_LABEL[r.metric]} | `{r.tracker}` | `{r.baseline}` | {at} | {r.diff.mean_diff:+.3f} | "
                         f"[{r.diff.ci_low:+.3f}, {r.diff.ci_high:+.3f}] | {r.p_holm:.4f} | {r.diff.n} |")
        quiet = [f"`{t}` − `{ref}`" for t, ref in sweep.comparisons()
                 if not any((r.tracker, r.baseline) == (t, ref) for r in significant)]
        none = [_LABEL[m] for _, m, _ in PAIRED if not any(r.metric == m for r in significant)]
        lines.append("")
        if quiet:
            lines.append(f"No difference is significant for: {', '.join(quiet)}.")
        if none:
            lines.append(f"No difference is significant on: {', '.join(none)}.")
        lines.append("")
    ns = [r.diff.n for r in rows if r.diff.n > 0]
    if ns:
        n_min = min(ns)
        m = max(sizes)
        floor = stats.seeds_for_holm_floor(m, ALPHA)
        if n_min < floor:
            p_min = stats.min_attainable_p(n_min)
            lines += [f"With {n_min} pairs the exact sign-flip test's smallest p is {p_min:.4f}; "
                      f"after Holm over {m} tests nothing can be significant with fewer than {floor} pairs "
                      "(pairs with zero difference, such as two runs that both kept the target in frame throughout, "
                      "add nothing).", ""]
    short = [r for r in rows if r.dropped]
    if short:
        lines += [f"{len(short)} of {len(rows)} rows lost pairs because a run is an error, is missing or has no value "
                  "for the metric (e.g. AUC of a completed run whose tracker never produced a scored frame); those "
                  "pairs are dropped and `n` in `paired.csv` counts the pairs kept.", ""]
    return lines


def _gap_text(rows: list[stats.PairedRow], tracker: str, baseline: str) -> str:
    """Significant gaps of one tracker, grouped by metric: ``AUC +0.081 at 450, +0.120 at 600*``."""
    groups = []
    for _, metric, _ in PAIRED:
        sig = [r for r in rows if r.tracker == tracker and r.baseline == baseline and r.metric == metric
               and math.isfinite(r.p_holm) and r.p_holm <= ALPHA]
        if sig:
            at = [f"{r.diff.mean_diff:+.3f}" + ("" if r.parameter == stats.NO_PARAMETER
                                                else f" at {_param_tail(r.parameter)} {_fmt_value(r.value)}")
                  for r in sig]
            groups.append(f"{_SHORT[metric]} {', '.join(at)}*")
    return "; ".join(groups) if groups else "none significant"


def _param_tail(param: str) -> str:
    return param.rsplit(".", 1)[-1]


def _ranking_lines(sweep: Sweep, ok: list[dict], duration: float, rows: list[stats.PairedRow]) -> list[str]:
    lines = ["## Ranking", "",
             "Pooled over all cells (mean ± 95 % t half-width). The last column lists the gaps to the baseline that "
             "are significant after Holm (`*`), with the level where they occur.", "",
             f"| rank | tracker | tracking AUC | in-frame ratio | time to first loss (s) | track losses | runs | "
             f"significant gaps vs `{sweep.baseline}` |", "|---|---|---|---|---|---|---|---|"]
    table = []
    for tracker in sweep.trackers:
        rs = [r for r in ok if r["tracker"] == tracker]
        auc = stats.mean_ci(_value(r, "tracking", "auc", duration) for r in rs)
        inf = stats.mean_ci(_value(r, "closed_loop", "in_frame_ratio", duration) for r in rs)
        ttl = stats.mean_ci(_value(r, "closed_loop", "time_to_first_loss_s", duration) for r in rs)
        losses = stats.mean_ci(_value(r, "closed_loop", "track_losses", duration) for r in rs)
        table.append((auc[0] if np.isfinite(auc[0]) else -1, tracker, auc, inf, ttl, losses, len(rs)))
    for rank, (_, tracker, auc, inf, ttl, losses, n) in enumerate(sorted(table, key=lambda t: (-t[0], t[1])), 1):
        gaps = "baseline" if tracker == sweep.baseline else _gap_text(rows, tracker, sweep.baseline)
        lines.append(f"| {rank} | `{tracker}` | {auc[0]:.3f} ± {auc[1]:.3f} | {inf[0]:.3f} ± {inf[1]:.3f} | "
                     f"{ttl[0]:.1f} ± {ttl[1]:.1f} | {losses[0]:.2f} | {n} | {gaps} |")
    return lines + [""]


def _difference_figure(sweep: Sweep, rows: list[stats.PairedRow], param: str, out: Path) -> str | None:
    mine = [r for r in rows if r.parameter == param]
    if not mine:
        return None
    values = sorted({json.dumps(r.value): r.value for r in mine}.values(), key=stats.level_sort_key)
    xs, labels = _x_positions(values)
    where = {json.dumps(v): x for v, x in zip(values, xs)}
    comparisons = sweep.comparisons()
    span = (max(xs) - min(xs)) if len(xs) > 1 else 1.0
    offsets = [(i - (len(comparisons) - 1) / 2) * 0.015 * span for i in range(len(comparisons))]  # keep bars apart
    fig, axes = plt.subplots(1, len(PAIRED), figsize=(4.6 * len(PAIRED), 3.8), dpi=100)
    for ax, (_, metric, label) in zip(np.atleast_1d(axes), PAIRED):
        ax.axhline(0.0, color="0.3", lw=1)
        for (tracker, reference), offset in zip(comparisons, offsets):
            colour = f"C{sweep.trackers.index(tracker)}"  # the same colour per tracker in every figure
            contrast = reference != sweep.baseline
            pts = [r for r in mine if r.metric == metric and (r.tracker, r.baseline) == (tracker, reference)
                   and r.diff.n > 0]
            if not pts:
                continue
            x = np.array([where[json.dumps(r.value)] + offset for r in pts])
            m = np.array([r.diff.mean_diff for r in pts])
            err = np.array([[r.diff.mean_diff - r.diff.ci_low for r in pts],
                            [r.diff.ci_high - r.diff.mean_diff for r in pts]])
            sig = np.array([math.isfinite(r.p_holm) and r.p_holm <= ALPHA for r in pts])
            ax.errorbar(x, m, yerr=err, color=colour, capsize=3, lw=1.2, fmt="--" if contrast else "-",
                        label=f"{tracker} − {reference}" if contrast else tracker)
            marker = "s" if contrast else "o"
            ax.scatter(x[sig], m[sig], color=colour, zorder=3, s=36, marker=marker)
            ax.scatter(x[~sig], m[~sig], facecolors="white", edgecolors=colour, zorder=3, s=36, marker=marker)
        if labels:
            ax.set_xticks(xs, labels)
        ax.set_xlabel(param)
        ax.set_ylabel(f"Δ {label} vs {sweep.baseline}")
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(f"{sweep.name}: paired difference from {sweep.baseline} "
                 "(95 % bootstrap CI; filled = significant after Holm)")
    fig.tight_layout()
    name = f"difference_{_slug(param)}.png"
    fig.savefig(out / name)
    plt.close(fig)
    return name


def _robustness_figure(sweep: Sweep, ok: list[dict], param: str, duration: float, out: Path) -> str:
    fig, axes = plt.subplots(1, len(CURVES), figsize=(5 * len(CURVES), 3.8), dpi=100)
    values = _levels(sweep, ok, param) if param != stats.NO_PARAMETER else [""]
    xs, labels = _x_positions(values)
    for ax, (section, key, label) in zip(np.atleast_1d(axes), CURVES):
        for tracker in sweep.trackers:
            pts = [(x, stats.mean_ci(_value(r, section, key, duration) for r in _records_at(ok, param, v)
                                     if r["tracker"] == tracker)) for x, v in zip(xs, values)]
            pts = [(x, m) for x, m in pts if np.isfinite(m[0])]
            if pts:
                ax.errorbar([p[0] for p in pts], [p[1][0] for p in pts], yerr=[p[1][1] for p in pts], marker="o",
                            capsize=3, label=tracker, color=f"C{sweep.trackers.index(tracker)}")
        if labels:
            ax.set_xticks(xs, labels)
        ax.set_xlabel(param)
        ax.set_ylabel(label)
        ax.set_ylim(0, 1.05 if key != "time_to_first_loss_s" else max(duration, 1.0) * 1.05)
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(f"{sweep.name}: robustness vs {param}")
    fig.tight_layout()
    name = f"robustness_{_slug(param)}.png"
    fig.savefig(out / name)
    plt.close(fig)
    return name


def breakdown_table(sweep: Sweep, ok: list[dict], param: str, duration: float,
                    rows: list[stats.PairedRow] | None = None) -> list[str]:
    """Markdown table: AUC and in-frame ratio per tracker at each value of ``param``.

    With paired ``rows``, each non-baseline cell also shows its AUC and
    in-frame differences from the baseline, ``*`` marking those significant
    after Holm.
    """
    values = _levels(sweep, ok, param) if param != stats.NO_PARAMETER else []
    if not values:
        return []
    lookup = {(r.metric, r.tracker, json.dumps(r.value)): r for r in rows or []
              if r.parameter == param and r.baseline == sweep.baseline}
    head = "| tracker | " + " | ".join(f"{param} = {_fmt_value(v)}" for v in values) + " |"
    out = [head, "|---|" + "---|" * len(values)]
    for tracker in sweep.trackers:
        cells = []
        for v in values:
            rs = [r for r in _records_at(ok, param, v) if r["tracker"] == tracker]
            auc = stats.mean_ci(_value(r, "tracking", "auc", duration) for r in rs)[0]
            inf = stats.mean_ci(_value(r, "closed_loop", "in_frame_ratio", duration) for r in rs)[0]
            cell = f"AUC {auc:.2f} / in-frame {inf:.2f}"
            diffs = []
            for metric in ("auc", "in_frame_ratio"):
                pr = lookup.get((metric, tracker, json.dumps(v)))
                if pr is not None and pr.diff.n > 0:
                    star = "*" if math.isfinite(pr.p_holm) and pr.p_holm <= ALPHA else ""
                    diffs.append(f"{pr.diff.mean_diff:+.2f}{star}")
            if diffs:
                cell += f" (Δ {' / '.join(diffs)})"
            cells.append(cell)
        out.append(f"| `{tracker}` | " + " | ".join(cells) + " |")
    note = (f"Δ: paired difference from `{sweep.baseline}` (AUC / in-frame), `*` significant after Holm."
            if rows else "")
    return out + ([""] + [note] if note else []) + [""]


def _survival_section(sweep: Sweep, records: list[dict], params: list[str], out: Path) -> list[str]:
    """Kaplan-Meier curves of time to first loss per tracker and level, and ``survival.csv`` with the medians."""
    usable = [r for r in records if stats.has_result(r)]
    lines = ["## Survival of the track", "",
             "Kaplan-Meier estimate of the time to the first track loss, per tracker and level; a run that never lost "
             "the target is censored at its end (`+` marks). A crash before any loss is a loss at the crash, not a "
             f"censoring. Runs with an error have no result and are left out ({len(records) - len(usable)} here). "
             "Median: the first time S(t) ≤ 0.5, \"not reached\" when the curve stays above 0.5.", ""]
    csv_rows = []
    for param in params:
        values = _levels(sweep, usable, param) if param != stats.NO_PARAMETER else [""]
        ncol = min(len(values), 5)
        nrow = math.ceil(len(values) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.8 * ncol, 3.2 * nrow), dpi=100, squeeze=False, sharey=True)
        table = {}
        for k, v in enumerate(values):
            ax = axes[k // ncol][k % ncol]
            for i, tracker in enumerate(sweep.trackers):
                t, e = survival_inputs([r for r in _records_at(usable, param, v) if r["tracker"] == tracker])
                if not t.size:
                    continue
                km = stats.kaplan_meier(t, e)
                end = float(t.max())
                xs = np.concatenate(([0.0], km.times, [end]))
                ys = np.concatenate(([1.0], km.survival, [km.survival[-1] if km.survival.size else 1.0]))
                ax.step(xs, ys, where="post", color=f"C{i}", label=tracker)
                if km.censored_times.size:
                    ax.plot(km.censored_times, km.at(km.censored_times), "+", color=f"C{i}", ms=8)
                table[(tracker, k)] = km
                csv_rows.append({"parameter": param, "value": v, "tracker": tracker, "n": km.n,
                                 "losses": int(km.events.sum()), "median_s": km.median,
                                 "censored_at_s": float(km.censored_times.max()) if km.censored_times.size else ""})
            ax.set_title(f"{param} = {_fmt_value(v)}" if param != stats.NO_PARAMETER else "all runs", fontsize=9)
            ax.set_xlabel("time (s)")
            ax.set_ylim(-0.03, 1.03)
            ax.grid(True, alpha=0.3)
        for k in range(len(values), nrow * ncol):
            axes[k // ncol][k % ncol].set_visible(False)
        axes[0][0].set_ylabel("P(track not yet lost)")
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f"{sweep.name}: time to first loss (Kaplan-Meier)")
        fig.tight_layout()
        name = f"survival_{_slug(param)}.png"
        fig.savefig(out / name)
        plt.close(fig)
        lines += [f"![survival vs {param}]({name})", "",
                  "| tracker | " + " | ".join(f"{param} = {_fmt_value(v)}" if param != stats.NO_PARAMETER else "all"
                                               for v in values) + " |",
                  "|---|" + "---|" * len(values)]
        for tracker in sweep.trackers:
            cells = []
            for k in range(len(values)):
                km = table.get((tracker, k))
                if km is None:
                    cells.append("–")
                elif math.isfinite(km.median):
                    cells.append(f"{km.median:.1f} s ({int(km.events.sum())}/{km.n} lost)")
                else:
                    cells.append(f"not reached ({int(km.events.sum())}/{km.n} lost)")
            lines.append(f"| `{tracker}` | " + " | ".join(cells) + " |")
        lines.append("")
    tmp = out / "survival.csv.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["parameter", "value", "tracker", "n", "losses", "median_s", "censored_at_s"])
        w.writeheader()
        for row in csv_rows:
            w.writerow({k: _csv_cell(v) for k, v in row.items()})
    os.replace(tmp, out / "survival.csv")
    return lines


def _power_lines(sweep: Sweep, records: list[dict], rows: list[stats.PairedRow]) -> list[str]:
    """Seeds needed to resolve an AUC difference of AUC_DELTA at the observed spread of the paired differences."""
    others = [t for t in sweep.trackers if t != sweep.baseline]
    if not others:
        return []
    cells: dict[tuple[str, str], dict[int, float]] = defaultdict(dict)
    for r in records:
        if stats.has_result(r):
            v = metric_of(r, "auc")
            if math.isfinite(v):
                cells[(json.dumps(sorted(r["params"].items())), r["tracker"])][r["seed"]] = v
    m = max(stats.family_size(rows, "auc", t, sweep.baseline) for t in others)
    lines = ["## Power: seeds needed", "",
             f"Seeds needed to resolve a mean AUC difference of {AUC_DELTA} from `{sweep.baseline}` at the observed "
             "variance of the paired AUC differences (standard deviation pooled within cells, so level effects do not "
             f"inflate it); normal approximation n = ((z₁₋α/₂ + z_power)·σ_d / {AUC_DELTA})², "
             f"two-sided α = {ALPHA}, "
             f"power {POWER}. The last column uses α/{max(m, 1)}, the Bonferroni bound of the Holm family of "
             f"{m} AUC tests, which is what a Holm-significant result needs at worst.", "",
             f"| tracker | σ_d (AUC) | seeds at α = {ALPHA} | seeds at α/{max(m, 1)} |", "|---|---|---|---|"]
    needs, needs_family = [], []
    for tracker in others:
        groups = []
        for (cell, t), by_seed in cells.items():
            if t != tracker:
                continue
            base = cells.get((cell, sweep.baseline), {})
            groups.append([v - base[s] for s, v in by_seed.items() if s in base])
        sd = stats.pooled_sd(groups)
        if not math.isfinite(sd):
            lines.append(f"| `{tracker}` | – (fewer than 2 pairs in every cell) | – | – |")
            continue
        n = stats.seeds_for_power(sd, AUC_DELTA, ALPHA, POWER)
        n_family = stats.seeds_for_power(sd, AUC_DELTA, ALPHA / max(m, 1), POWER)
        needs.append(n)
        needs_family.append(n_family)
        lines.append(f"| `{tracker}` | {sd:.3f} | {n} | {n_family} |")
    lines.append("")
    if needs:
        floor = stats.seeds_for_holm_floor(m, ALPHA)
        plan = max(max(needs_family), floor)
        lines += [f"To resolve a {AUC_DELTA} AUC difference for every tracker: **{_seeds(max(needs))}** per cell "
                  f"by the normal approximation at α = {ALPHA}, {_seeds(max(needs_family))} with the family "
                  "correction (the normal approximation understates n when n is small). The exact sign-flip test "
                  "cannot reach "
                  f"significance after Holm over {m} tests with fewer than {_seeds(floor)} (its smallest p is "
                  f"2^(1−n)), so plan for at least **{_seeds(plan)}**; this sweep has {len(sweep.seeds)}. "
                  "`uavtrack sweep --seeds N` reruns with seeds 1..N and reuses the runs already done.", ""]
    return lines


def _fmt_mdd(v: float) -> str:
    if math.isinf(v):
        return "∞"
    return f"{v:.3f}" if math.isfinite(v) else "–"


def _resolution_lines(sweep: Sweep, rows: list[stats.PairedRow]) -> list[str]:
    """Per comparison: the observed mean difference beside the smallest one its pairs resolve at POWER after Holm."""
    if len(sweep.trackers) < 2:
        return []
    lines = ["## What the seeds can resolve", "",
             f"For each comparison and level: the observed mean paired difference, then the smallest difference "
             f"these pairs would find significant with probability {POWER:g} after Holm (the *minimum detectable "
             f"difference*, MDD): (t_(n−1, 1−α/(2m)) + t_(n−1, {POWER:g}))·σ_d/√n with the observed σ_d, n pairs "
             f"and m the tests of the family (α/m is Holm's threshold for its first test, the worst case). "
             "`*`: significant after Holm. ∞: too few pairs for the exact sign-flip test to reach significance at "
             "all; –: no spread to estimate (fewer than 2 pairs, or every pair tied). So \"not significant, MDD 0.08\" "
             "reads: these seeds would have found a true difference of 0.08 four times in five.", ""]
    for tracker, reference in sweep.comparisons():
        mine = [r for r in rows if (r.tracker, r.baseline) == (tracker, reference)]
        levels = []
        for r in mine:
            key = (r.parameter, json.dumps(r.value))
            if key not in levels:
                levels.append(key)
        lines += [f"`{tracker}` − `{reference}` (observed / MDD):", "",
                  "| level | " + " | ".join(_LABEL[m] for _, m, _ in PAIRED) + " | n |",
                  "|---|" + "---|" * (len(PAIRED) + 1)]
        for param, vkey in levels:
            cells, n = [], 0
            for _, metric, _ in PAIRED:
                r = next((x for x in mine if (x.parameter, json.dumps(x.value), x.metric) == (param, vkey, metric)),
                         None)
                if r is None or r.diff.n == 0:
                    cells.append("–")
                    continue
                n = max(n, r.diff.n)
                star = "*" if math.isfinite(r.p_holm) and r.p_holm <= ALPHA else ""
                sd_zero = r.diff.sd_diff == 0.0
                cells.append(f"{r.diff.mean_diff:+.3f}{star} / " + ("–" if sd_zero else _fmt_mdd(r.mdd)))
            at = ("all cells" if param == stats.NO_PARAMETER
                  else f"{_param_tail(param)} = {_fmt_value(json.loads(vkey))}")
            lines.append(f"| {at} | " + " | ".join(cells) + f" | {n} |")
        lines.append("")
    return lines


def _occlusion_table(sweep: Sweep, records: list[dict], param: str) -> list[str]:
    usable = [r for r in records if stats.has_result(r)]
    values = _levels(sweep, usable, param) if param != stats.NO_PARAMETER else [""]
    head = "| tracker | " + " | ".join(f"{param} = {_fmt_value(v)}" if param != stats.NO_PARAMETER else "all"
                                       for v in values) + " |"
    out = [head, "|---|" + "---|" * len(values)]
    for tracker in sweep.trackers:
        cells = []
        for v in values:
            rs = [r for r in _records_at(usable, param, v) if r["tracker"] == tracker]
            flags = [stats.occluded(r) for r in rs]
            measured = [r for r, f in zip(rs, flags) if f is not None]
            if not measured:
                cells.append("–")
                continue
            hidden = [r["summary"]["disturbances"]["hidden_fraction"] for r in measured]
            low = [r["summary"]["disturbances"].get("min_visible_in_view") for r in measured]
            low = [x for x in low if x is not None]
            cells.append(f"{sum(1 for f in flags if f)}/{len(measured)} occluded, hidden {np.mean(hidden):.1%}"
                         + (f", min visible {min(low):.2f}" if low else ""))
        out.append(f"| `{tracker}` | " + " | ".join(cells) + " |")
    return out + [""]


def _unoccluded_lines(sweep: Sweep, records: list[dict], rows: list[stats.PairedRow],
                      clear: list[stats.PairedRow], params: list[str]) -> list[str]:
    """Occlusion as a covariate: how many runs had the target hidden, and the verdicts on the pairs that had none."""
    threshold = _visible_threshold()
    lines = ["## Occlusion: verdicts on unoccluded pairs", "",
             f"**Rule.** A run is *occluded* when in any frame the target's box was in the image but less than "
             f"{threshold:.0%} of it was visible (hidden behind a tree, a building or another car; the same threshold "
             "below which frames are not scored). `results.csv` gives each run's `hidden_fraction` (such frames over "
             "frames flown) and `min_visible_in_view`. The unoccluded verdicts keep only the pairs in which *neither* "
             "run was occluded, as a second analysis beside the pooled one, with its own Holm families (rows with "
             "`runs = unoccluded` in `paired.csv`). Occlusion is measured on each run's own flight, so a tracker "
             "whose drift takes the camera behind a tree loses that pair: read the two analyses together.", ""]
    if not any(stats.occluded(r) is not None for r in records):
        return lines + ["Not measured in these records (they predate the occlusion covariate).", ""]
    for param in params:
        lines += _occlusion_table(sweep, records, param)
    kept = [r for r in clear if r.diff.n > 0]
    pooled = {(r.parameter, json.dumps(r.value), r.metric, r.tracker, r.baseline): r for r in rows}
    sig = lambda r: math.isfinite(r.p_holm) and r.p_holm <= ALPHA  # noqa: E731
    shown = [r for r in clear if sig(r) or sig(pooled[(r.parameter, json.dumps(r.value), r.metric, r.tracker,
                                                        r.baseline)])]
    n_all = sum(r.diff.n for r in rows if r.metric == "auc")
    n_clear = sum(r.diff.n for r in clear if r.metric == "auc")
    lines.append(f"Unoccluded pairs: {n_clear} of the {n_all} AUC pairs of the pooled analysis"
                 + ("." if kept else "; none is left to compare."))
    lines.append("")
    if not shown:
        lines += ["No difference is significant after Holm in either analysis.", ""]
        return lines
    lines += ["Every difference significant after Holm in either analysis (Holm p ≤ "
              f"{ALPHA}; `*` marks which):", "",
              "| metric | tracker | − reference | at | pooled: diff [95 % CI], p, n "
              "| unoccluded: diff [95 % CI], p, n |",
              "|---|---|---|---|---|---|"]

    def cell(r: stats.PairedRow) -> str:
        if r.diff.n == 0:
            return "no pairs"
        return (f"{r.diff.mean_diff:+.3f}{'*' if sig(r) else ''} [{r.diff.ci_low:+.3f}, {r.diff.ci_high:+.3f}], "
                f"{r.p_holm:.4f}, {r.diff.n}")

    for r in shown:
        p = pooled[(r.parameter, json.dumps(r.value), r.metric, r.tracker, r.baseline)]
        at = "all cells" if r.parameter == stats.NO_PARAMETER else f"{r.parameter} = {_fmt_value(r.value)}"
        lines.append(f"| {_LABEL[r.metric]} | `{r.tracker}` | `{r.baseline}` | {at} | {cell(p)} | {cell(r)} |")
    return lines + [""]


def _visible_threshold() -> float:
    from sim.loop.record import VISIBLE_MIN

    return VISIBLE_MIN
