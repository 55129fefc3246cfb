"""Paired statistics for sweeps: bootstrap intervals, sign-flip permutation tests, Holm, Kaplan-Meier, power.

A sweep runs every tracker in every cell with the same seeds, so a seed is a
matched pair: tracker and baseline see the same town, trajectory, wind and
vibration. The statistics here work on the per-pair differences
``d_i = metric(tracker, unit i) - metric(baseline, unit i)``, where a unit is
one (parameter set, seed).

A run has one of four outcomes (:func:`outcome`). A *completed* run flew its
planned frames. A *crashed* run ended in ``SimulationDiverged`` (the vehicle
hit the ground, or its physics blew up) or ``VehicleStruck`` (it struck a
building, a tree, a parked or moving car, street furniture or the target;
its summary names what): that is the worst result a tracker
can give, never a missing value, so its scores are counted over its *planned*
frames, the frames after the crash out of frame with IoU 0 and centre error
infinite (:func:`planned_value`), and the crash is an event at its time in the
survival curves (:func:`survival_time`). A run whose tracker failed
(*tracker_failed*: its code raised, returned something that is not a box,
its process died, or it gave no answer in time; the runner's error starts
with ``TrackerFailed``) is counted exactly as a crash is, so a tracker cannot
drop its bad runs by failing on them. Any other failure (an exception in the
testbed's code, a missing asset) is an *error*: it has no result, its pair is
dropped, ``n`` says how many remain, and the report lists it.

Everything is deterministic: resampling draws come from ``sim.seeds.stream``
with a name derived from what is being compared, so the same records give the
same table bit for bit.
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import norm
from scipy.stats import t as t_dist

from sim.seeds import stream

CI_LEVEL = 0.95  # bootstrap interval coverage
BOOTSTRAP_RESAMPLES = 10_000  # bootstrap resamples per interval
MAX_EXACT_PAIRS = 20  # enumerate all 2**n sign flips up to this many pairs ...
PERMUTATION_RESAMPLES = 50_000  # ... else this many seeded Monte Carlo flips
STATS_SEED = 0  # root seed of every resampling stream here
_CHUNK = 1 << 16  # sign patterns evaluated per matrix product (memory bound: _CHUNK x n floats)


# ---------------------------------------------------------------- run outcomes

COMPLETED, CRASHED, ERROR = "completed", "crashed", "error"
TRACKER_FAILED = "tracker_failed"  # the tracker's own failure: counted as the worst outcome, as a crash is
# how the runner names a flight that ended in a crash, a physics blow-up or a strike (str.startswith takes the tuple)
CRASH_ERROR_PREFIX = ("SimulationDiverged", "VehicleStruck")
TRACKER_FAILED_PREFIX = "TrackerFailed"  # how the runner names a run its tracker ended (sim.loop.runner)
ENDED_EARLY = (CRASHED, TRACKER_FAILED)  # outcomes scored over the planned frames, the rest failures
PLANNED_METRICS = ("in_frame_ratio", "auc", "precision", "time_to_first_loss_s")  # what planned_value rescales


def outcome(rec: dict) -> str:
    """A sweep run record's outcome: :data:`COMPLETED`, :data:`CRASHED`, :data:`TRACKER_FAILED` or :data:`ERROR`.

    Crashed: the record has a summary and its error starts with
    ``SimulationDiverged`` or ``VehicleStruck``. Tracker failed: a summary and an error starting
    with ``TrackerFailed``. Completed: a summary and no error. Anything else
    (no summary, or another error such as an interruption) is an error.
    """
    summary, error = rec.get("summary"), rec.get("error")
    if not summary:
        return ERROR
    if not error:
        return COMPLETED
    if str(error).startswith(CRASH_ERROR_PREFIX):
        return CRASHED
    return TRACKER_FAILED if str(error).startswith(TRACKER_FAILED_PREFIX) else ERROR


def has_result(rec: dict | None) -> bool:
    """A completed, crashed or tracker-failed run: one that enters the statistics."""
    return rec is not None and outcome(rec) != ERROR


def _number(v) -> float:
    return float(v) if v is not None else math.nan


def planned_value(rec: dict, metric: str) -> float:
    """``metric`` of a run over its planned frames: a crash or a tracker failure counts the frames not flown as failures.

    Parameters
    ----------
    rec : dict
        A run record with a summary (completed, crashed or tracker failed).
    metric : str
        One of :data:`PLANNED_METRICS`.

    Returns
    -------
    float
        For a completed run the summary's value (NaN where it has none, e.g.
        AUC with no scored frame), except that time to first loss is
        *restricted*: a run never lost counts its own length. For a crashed
        run, or one whose tracker failed, that flew ``n`` of ``N`` planned
        frames, with ``s`` scored frames:

        - ``in_frame_ratio``: frames in frame over ``N``;
        - ``precision``, ``auc``: the ``N - n`` frames after the crash count as
          scored frames with centre error infinite and IoU 0, i.e. the score
          times ``s / (s + N - n)`` (0 when nothing was scored);
        - ``time_to_first_loss_s``: the first loss, else the crash time (the
          crash ends the track).

        NaN for a crashed run whose summary lacks ``tracking.scored_frames``
        (records written before it existed) on precision and AUC.
    """
    s = rec["summary"]
    crashed = outcome(rec) in ENDED_EARLY
    flown = int(s.get("frames") or 0)
    planned = max(int(s.get("frames_planned") or flown), flown)
    missing = planned - flown if crashed else 0
    if metric == "in_frame_ratio":
        v = (s.get("closed_loop") or {}).get("in_frame_ratio")
        if not missing:
            return _number(v)
        return (float(v or 0.0) * flown) / planned
    if metric in ("precision", "auc"):
        tracking = s.get("tracking") or {}
        v = tracking.get(metric)
        if not missing:
            return _number(v)
        scored = tracking.get("scored_frames")
        if scored is None:
            return math.nan
        return float(v or 0.0) * scored / (scored + missing)
    if metric == "time_to_first_loss_s":
        loss = (s.get("closed_loop") or {}).get("time_to_first_loss_s")
        return float(loss) if loss is not None else _number((s.get("runtime") or {}).get("sim_seconds"))
    raise ValueError(f"planned_value: unknown metric {metric!r} (known: {', '.join(PLANNED_METRICS)})")


def survival_time(rec: dict) -> tuple[float, bool] | None:
    """(time, event) of a run for the Kaplan-Meier curves of the time to first loss, s.

    The event is the first track loss; a crash or a tracker failure before any
    loss is an event at its time (the end of the flown frames). A completed
    run never lost is censored at its end. None for an error (no result).
    """
    if not has_result(rec):
        return None
    s = rec["summary"]
    end = _number((s.get("runtime") or {}).get("sim_seconds"))
    loss = (s.get("closed_loop") or {}).get("time_to_first_loss_s")
    if loss is not None:
        return float(loss), True
    if not math.isfinite(end):
        return None
    return end, outcome(rec) in ENDED_EARLY


def occluded(rec: dict) -> bool | None:
    """Whether the target was hidden behind something in any frame of the run (None when not measured).

    Hidden: its box in the image but under the scoring threshold of visible
    fraction (``disturbances.hidden_fraction`` > 0 in the summary).
    """
    hidden = ((rec.get("summary") or {}).get("disturbances") or {}).get("hidden_fraction")
    return None if hidden is None else hidden > 0


def both_unoccluded(a: dict, b: dict) -> bool:
    """A pair of runs in which neither had a hidden frame (the pair filter of the unoccluded verdicts)."""
    return occluded(a) is False and occluded(b) is False


# ---------------------------------------------------------------- means


def mean_ci(values) -> tuple[float, float]:
    """Mean of the finite ``values`` and the half-width of its 95% t-interval (0 for a single value; NaN for none)."""
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    if v.size == 0:
        return math.nan, math.nan
    if v.size == 1:
        return float(v[0]), 0.0
    return float(v.mean()), float(t_dist.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))


# ---------------------------------------------------------------- paired differences


def bootstrap_mean_ci(d, rng: np.random.Generator, n_resamples: int = BOOTSTRAP_RESAMPLES,
                      level: float = CI_LEVEL, expanded: bool = True) -> tuple[float, float]:
    """Bootstrap interval of the mean of ``d``: the expanded percentile interval (or the plain one).

    The plain percentile interval of a mean is too narrow for few pairs: the
    bootstrap distribution has spread ``sqrt((n-1)/n) s / sqrt(n)`` and
    normal rather than t tails (about 91 % actual coverage at n = 10). The
    expanded percentile interval (Hesterberg 2015, "What teachers should know
    about the bootstrap", The American Statistician 69(4)) reads the bootstrap
    quantiles at ``alpha'/2 = Phi(-sqrt(n/(n-1)) t_{n-1, 1-alpha/2})``
    instead, which corrects both.

    Parameters
    ----------
    d : array_like, shape (n,)
        Paired differences (finite).
    rng : numpy.random.Generator
        Source of the resampling indices.
    n_resamples : int
        Bootstrap resamples.
    level : float
        Coverage, e.g. 0.95.
    expanded : bool
        Use the small-sample expansion (the default); False gives the plain
        percentile interval.

    Returns
    -------
    (low, high) : tuple of float
        NaN for an empty sample; the single value twice for n = 1.
    """
    d = np.asarray(d, float)
    if d.size == 0:
        return math.nan, math.nan
    if d.size == 1:
        return float(d[0]), float(d[0])
    means = np.empty(n_resamples)
    # Resample in blocks so memory stays at _CHUNK indices whatever n is.
    per_block = max(1, _CHUNK // d.size)
    for start in range(0, n_resamples, per_block):
        stop = min(n_resamples, start + per_block)
        idx = rng.integers(0, d.size, size=(stop - start, d.size))
        means[start:stop] = d[idx].mean(axis=1)
    alpha = 1.0 - level
    n = d.size
    tail = float(norm.cdf(-math.sqrt(n / (n - 1)) * t_dist.ppf(1 - alpha / 2, n - 1))) if expanded else alpha / 2
    low, high = np.quantile(means, [tail, 1 - tail])
    return float(low), float(high)


def sign_flip_p(d, rng: np.random.Generator | None = None, max_exact: int = MAX_EXACT_PAIRS,
                n_resamples: int = PERMUTATION_RESAMPLES) -> float:
    """Two-sided paired sign-flip permutation p-value for H0: the differences are symmetric about 0.

    The statistic is ``|sum(d)|``. Up to ``max_exact`` pairs every one of the
    ``2**n`` sign patterns is enumerated and ``p = #{|T*| >= |T|} / 2**n``
    (the identity pattern included, so ``p >= 2**(1-n)`` when T != 0). Above
    that, ``n_resamples`` random patterns drawn from ``rng`` give
    ``p = (1 + #{|T*| >= |T|}) / (1 + n_resamples)``.

    Parameters
    ----------
    d : array_like, shape (n,)
        Paired differences (finite).
    rng : numpy.random.Generator, optional
        Needed only when n > max_exact.

    Returns
    -------
    float
        The p-value; NaN for an empty sample.
    """
    d = np.asarray(d, float)
    n = d.size
    if n == 0:
        return math.nan
    observed = abs(d.sum())
    # Sums of the same magnitudes in another order differ in the last bits; count those as ties.
    tol = 1e-9 * float(np.abs(d).sum()) + 1e-300
    if n <= max_exact:
        total = 1 << n
        bits = np.arange(n, dtype=np.int64)
        hits = 0
        for start in range(0, total, _CHUNK):
            patterns = np.arange(start, min(total, start + _CHUNK), dtype=np.int64)[:, None]
            signs = 1.0 - 2.0 * ((patterns >> bits) & 1)
            hits += int(np.count_nonzero(np.abs(signs @ d) >= observed - tol))
        return hits / total
    if rng is None:
        raise ValueError(f"sign_flip_p: {n} pairs exceed max_exact={max_exact}; a Generator is needed")
    hits = 0
    per_block = max(1, _CHUNK // n)
    for start in range(0, n_resamples, per_block):
        rows = min(n_resamples, start + per_block) - start
        signs = 1.0 - 2.0 * rng.integers(0, 2, size=(rows, n))
        hits += int(np.count_nonzero(np.abs(signs @ d) >= observed - tol))
    return (1 + hits) / (1 + n_resamples)


def min_attainable_p(n: int) -> float:
    """Smallest two-sided p the exact sign-flip test can return with ``n`` non-zero pairs: ``2**(1-n)``."""
    return min(1.0, 2.0 ** (1 - n)) if n > 0 else math.nan


def holm(p) -> np.ndarray:
    """Holm step-down adjusted p-values (family-wise error control).

    Parameters
    ----------
    p : array_like, shape (m,)
        Unadjusted p-values; NaN entries (no test) are left NaN and do not
        count towards the family size.

    Returns
    -------
    ndarray, shape (m,)
        ``p_adj_(i) = max_{j <= i} min(1, (m - j + 1) p_(j))`` over the sorted
        finite p-values, in the input order.
    """
    p = np.asarray(p, float)
    out = np.full(p.shape, math.nan)
    finite = np.flatnonzero(np.isfinite(p))
    m = finite.size
    if m == 0:
        return out
    order = finite[np.argsort(p[finite], kind="stable")]
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(scaled)
    return out


@dataclass(frozen=True, kw_only=True)
class PairedDifference:
    """Summary of paired differences tracker - baseline."""

    n: int  # pairs kept
    mean_diff: float  # mean difference, metric units
    ci_low: float  # bootstrap interval, metric units
    ci_high: float
    sd_diff: float  # sample standard deviation of the differences (ddof 1; NaN for n < 2)
    p_value: float  # sign-flip permutation p, unadjusted


def paired_difference(d, rng: np.random.Generator) -> PairedDifference:
    """Mean, bootstrap interval, spread and permutation p of paired differences ``d`` (shape (n,))."""
    d = np.asarray(d, float)
    low, high = bootstrap_mean_ci(d, rng)
    return PairedDifference(n=int(d.size), mean_diff=float(d.mean()) if d.size else math.nan, ci_low=low,
                            ci_high=high, sd_diff=float(d.std(ddof=1)) if d.size > 1 else math.nan,
                            p_value=sign_flip_p(d, rng))


def seeds_for_power(sd: float, delta: float, alpha: float = 0.05, power: float = 0.8) -> int:
    """Pairs needed to detect a mean paired difference ``delta``, normal approximation.

    ``n = ceil(((z_{1-alpha/2} + z_{power}) * sd / delta) ** 2)`` for a
    two-sided test at level ``alpha``.

    Parameters
    ----------
    sd : float
        Standard deviation of the paired differences, metric units.
    delta : float
        The difference to resolve, metric units (> 0).

    Returns
    -------
    int
        At least 1; 1 when ``sd`` is 0 (no spread observed).
    """
    if not delta > 0:
        raise ValueError(f"delta must be positive, got {delta!r}")
    if not math.isfinite(sd) or sd < 0:
        raise ValueError(f"sd must be finite and >= 0, got {sd!r}")
    z = norm.ppf(1 - alpha / 2) + norm.ppf(power)
    return max(1, math.ceil((z * sd / delta) ** 2 - 1e-9))


def seeds_for_holm_floor(family_size: int, alpha: float = 0.05) -> int:
    """Fewest pairs with which the exact sign-flip test can reject at all after Holm over ``family_size`` tests.

    Holm's first step needs ``m * p_min <= alpha`` with ``p_min = 2**(1-n)``.
    """
    if family_size < 1:
        return 1
    return max(1, math.ceil(1 + math.log2(family_size / alpha) - 1e-12))


def min_detectable_difference(sd: float, n: int, family_size: int, alpha: float = 0.05,
                              power: float = 0.8) -> float:
    """Smallest mean paired difference that ``n`` pairs resolve with probability ``power`` after Holm.

    ``delta = (t_{n-1, 1 - alpha / (2 m)} + t_{n-1, power}) * sd / sqrt(n)``:
    the paired t approximation of the power of a two-sided test at
    ``alpha / m``, Holm's threshold for its first (smallest-p) test and so the
    threshold a difference must pass in the worst case (Bonferroni bound).
    The permutation test used here has about the power of the t test once it
    can reach the threshold at all; below :func:`seeds_for_holm_floor` pairs
    it cannot, and nothing is resolvable.

    Parameters
    ----------
    sd : float
        Standard deviation of the paired differences, metric units.
    n : int
        Pairs.
    family_size : int
        Tests in the Holm family (m).

    Returns
    -------
    float
        Metric units; ``inf`` when ``n`` is below the permutation floor, NaN
        for fewer than 2 pairs or a non-finite ``sd``.
    """
    m = max(1, family_size)
    if n < 2 or not math.isfinite(sd):
        return math.nan
    if n < seeds_for_holm_floor(m, alpha):
        return math.inf
    df = n - 1
    return float((t_dist.ppf(1 - alpha / (2 * m), df) + t_dist.ppf(power, df)) * sd / math.sqrt(n))


def pooled_sd(groups) -> float:
    """Pooled within-group standard deviation (ddof 1 per group) of a list of 1-D samples; NaN if no df."""
    ss, df = 0.0, 0
    for g in groups:
        g = np.asarray(g, float)
        if g.size > 1:
            ss += float(((g - g.mean()) ** 2).sum())
            df += g.size - 1
    return math.sqrt(ss / df) if df else math.nan


# ---------------------------------------------------------------- survival


@dataclass(frozen=True, kw_only=True)
class KaplanMeier:
    """Kaplan-Meier estimate of a survival function.

    ``survival[i]`` is S(t) for ``times[i] <= t < times[i+1]``; S = 1 before
    ``times[0]``.
    """

    times: np.ndarray  # (k,) distinct event times, s
    survival: np.ndarray  # (k,) S just after each event time
    at_risk: np.ndarray  # (k,) subjects at risk just before each event time
    events: np.ndarray  # (k,) events at each time
    n: int  # subjects
    censored_times: np.ndarray  # (c,) times of censored subjects, s

    def at(self, t) -> np.ndarray:
        """S(t) for times ``t`` (array_like)."""
        idx = np.searchsorted(self.times, np.asarray(t, float), side="right")
        return np.concatenate(([1.0], self.survival))[idx]

    @property
    def median(self) -> float:
        """Smallest time with S(t) <= 0.5; NaN when the curve never gets there ("not reached")."""
        below = np.flatnonzero(self.survival <= 0.5 + 1e-12)
        return float(self.times[below[0]]) if below.size else math.nan


def kaplan_meier(durations, observed) -> KaplanMeier:
    """Kaplan-Meier product-limit estimate.

    Parameters
    ----------
    durations : array_like, shape (n,)
        Time to the event, or to censoring, s (finite, >= 0).
    observed : array_like of bool, shape (n,)
        True where the event happened at ``durations[i]``; False where the
        subject was censored then. A censoring tied with an event counts as
        still at risk at that event (the usual convention).
    """
    t = np.asarray(durations, float).ravel()
    e = np.asarray(observed, bool).ravel()
    if t.shape != e.shape:
        raise ValueError(f"durations {t.shape} and observed {e.shape} differ in shape")
    if not np.isfinite(t).all() or (t < 0).any():
        raise ValueError("durations must be finite and >= 0")
    times = np.unique(t[e])
    at_risk = (t[None, :] >= times[:, None]).sum(axis=1)
    events = (e[None, :] & (t[None, :] == times[:, None])).sum(axis=1)
    survival = np.cumprod(1.0 - events / at_risk) if times.size else np.zeros(0)
    return KaplanMeier(times=times, survival=survival, at_risk=at_risk, events=events, n=int(t.size),
                       censored_times=np.sort(t[~e]))


# ---------------------------------------------------------------- the sweep's paired table

PAIRED_COLUMNS = ("runs", "parameter", "value", "metric", "tracker", "baseline", "n", "mean_diff", "ci_low",
                  "ci_high", "p_holm", "mdd")
NO_PARAMETER = "(none)"  # the parameter column of a sweep with a single cell
ALL_RUNS = "all"  # the runs column of the pooled analysis
UNOCCLUDED = "unoccluded"  # ... and of the analysis restricted to pairs in which the target was never hidden


@dataclass(frozen=True, kw_only=True)
class PairedRow:
    """One row of ``paired.csv``: tracker - baseline on one metric at one level of one swept parameter."""

    parameter: str
    value: object
    metric: str
    tracker: str
    baseline: str
    diff: PairedDifference
    dropped: int  # units where a run was missing, an error, had no value, or failed the pair filter
    runs: str = ALL_RUNS  # which pairs: ALL_RUNS, or the name of the pair filter (UNOCCLUDED)
    p_holm: float = math.nan
    mdd: float = math.nan  # smallest difference these pairs resolve at 80 % power after Holm, metric units

    def csv_row(self) -> dict:
        d = self.diff
        return {"runs": self.runs, "parameter": self.parameter, "value": self.value, "metric": self.metric,
                "tracker": self.tracker, "baseline": self.baseline, "n": d.n, "mean_diff": d.mean_diff,
                "ci_low": d.ci_low, "ci_high": d.ci_high, "p_holm": self.p_holm, "mdd": self.mdd}


def _cell_key(params: dict) -> str:
    return json.dumps(sorted(params.items()), sort_keys=True)


def _stream_for(*labels) -> np.random.Generator:
    """A resampling stream named by what is compared, so rows do not share draws and order does not matter."""
    return stream(STATS_SEED, "paired", *(zlib.crc32(json.dumps(x, sort_keys=True).encode()) for x in labels))


def paired_rows(records: list[dict], *, comparisons, swept, metrics, value_of, pair_filter=None,
                runs: str = ALL_RUNS, alpha: float = 0.05, power: float = 0.8) -> list[PairedRow]:
    """Pair each compared tracker with its reference per (parameter set, seed) and summarise per level.

    Parameters
    ----------
    records : list of dict
        Sweep run records (``params``, ``tracker``, ``seed``, ``summary``,
        ``error``). Completed and crashed runs enter (see :func:`outcome`);
        errors break their pair.
    comparisons : sequence of (str, str)
        (tracker, reference) pairs: every non-baseline tracker against the
        baseline, plus the sweep's extra contrasts.
    swept : sequence of str
        Key paths that vary; an empty sequence means one cell, reported
        under the parameter ``"(none)"``.
    metrics : sequence of str
        Metric names passed to ``value_of``.
    value_of : callable(record, metric) -> float
        The metric of a run with a result (NaN when it has none: the pair is
        dropped), e.g. :func:`planned_value`.
    pair_filter : callable(record, record) -> bool, optional
        Keep only the pairs (tracker run, reference run) it accepts, e.g.
        :func:`both_unoccluded`; the others count as dropped.
    runs : str
        The label of this selection in the ``runs`` column; a label other
        than :data:`ALL_RUNS` also names the resampling streams, so the two
        analyses do not share draws.
    alpha, power : float
        For the ``mdd`` column (:func:`min_detectable_difference`).

    Returns
    -------
    list of PairedRow
        Ordered by metric, level, comparison. ``p_holm`` is Holm-adjusted
        within each family: one metric and one comparison, over every level
        of every swept parameter (the sweep's cells) with n > 0.
    """
    by_unit: dict[tuple[str, str, int], dict] = {}
    cells: dict[str, dict] = {}
    for r in records:
        key = _cell_key(r["params"])
        cells[key] = r["params"]
        by_unit[(key, r["tracker"], r["seed"])] = r
    seeds = sorted({r["seed"] for r in records})
    levels: list[tuple[str, object, list[str]]] = []
    if swept:
        for param in swept:
            values: dict[str, object] = {}
            for key, params in cells.items():
                if param in params:
                    values.setdefault(json.dumps(params[param]), params[param])
            for vkey in sorted(values, key=lambda k: level_sort_key(values[k])):
                keys = sorted(k for k, p in cells.items() if param in p and json.dumps(p[param]) == vkey)
                levels.append((param, values[vkey], keys))
    else:
        levels.append((NO_PARAMETER, "", sorted(cells)))
    rows: list[PairedRow] = []
    for metric in metrics:
        for param, value, keys in levels:
            for tracker, reference in comparisons:
                diffs, dropped = [], 0
                for key in keys:
                    for seed in seeds:
                        a, b = by_unit.get((key, tracker, seed)), by_unit.get((key, reference, seed))
                        if not (has_result(a) and has_result(b)) or (pair_filter is not None
                                                                      and not pair_filter(a, b)):
                            dropped += 1
                            continue
                        va, vb = value_of(a, metric), value_of(b, metric)
                        if math.isfinite(va) and math.isfinite(vb):
                            diffs.append(va - vb)
                        else:
                            dropped += 1
                labels = (param, value, metric, tracker, reference) + (() if runs == ALL_RUNS else (runs,))
                rows.append(PairedRow(parameter=param, value=value, metric=metric, tracker=tracker,
                                      baseline=reference, diff=paired_difference(diffs, _stream_for(*labels)),
                                      dropped=dropped, runs=runs))
    families: dict[tuple[str, str, str], list[int]] = {}
    for i, r in enumerate(rows):
        families.setdefault((r.metric, r.tracker, r.baseline), []).append(i)
    for members in families.values():
        p_adj = holm([rows[i].diff.p_value for i in members])
        m = sum(1 for i in members if rows[i].diff.n > 0)
        for i, p in zip(members, p_adj):
            d = rows[i].diff
            rows[i] = replace(rows[i], p_holm=float(p),
                              mdd=min_detectable_difference(d.sd_diff, d.n, m, alpha, power) if d.n else math.nan)
    return rows


def family_size(rows: list[PairedRow], metric: str, tracker: str, reference: str) -> int:
    """Tests in the Holm family of (metric, tracker, reference): its rows with at least one pair."""
    return sum(1 for r in rows if (r.metric, r.tracker, r.baseline) == (metric, tracker, reference) and r.diff.n > 0)


def level_sort_key(v):
    """Order of parameter values: numbers by value first, then anything else by its text."""
    return (0, float(v), "") if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0.0, str(v))
