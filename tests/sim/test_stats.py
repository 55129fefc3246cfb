"""Paired statistics against hand-computed and scipy values, and the pairing of sweep records."""

import itertools
import math

import numpy as np
import pytest
from scipy import stats as sps

from sim.experiments import stats
from sim.seeds import stream


# ---------------------------------------------------------------- sign-flip permutation test


def test_mean_ci():
    m, h = stats.mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and abs(h - 2.4841) < 1e-3
    assert stats.mean_ci([5.0]) == (5.0, 0.0)


def test_sign_flip_exact_hand_example():
    # +-1 +-2 +-3: sums 6, 4, 2, 0, 0, -2, -4, -6; |sum| >= 6 in 2 of 8 patterns.
    assert stats.sign_flip_p([1.0, 2.0, 3.0]) == 0.25
    # |sum| >= 2 for [1, 1, 1, -1]... observed |0| -> every pattern reaches it.
    assert stats.sign_flip_p([1.0, -1.0]) == 1.0
    # Zero differences are no-ops: all 2**n patterns tie with the observed sum.
    assert stats.sign_flip_p([0.0, 0.0, 0.0]) == 1.0
    assert stats.min_attainable_p(10) == 2.0 ** -9


def test_sign_flip_matches_brute_force_enumeration_with_float_ties():
    rng = np.random.default_rng(3)
    for n in (5, 8, 11):
        d = np.round(rng.normal(0.05, 0.1, n), 2)  # rounded: many sums tie in exact arithmetic
        obs = abs(d.sum())
        count = sum(abs(sum(s * x for s, x in zip(signs, d))) >= obs - 1e-9
                    for signs in itertools.product((1, -1), repeat=n))
        assert stats.sign_flip_p(d) == count / 2**n


def test_sign_flip_matches_scipy_permutation_test():
    d = np.random.default_rng(7).normal(0.3, 1.0, 9)
    res = sps.permutation_test((d,), lambda x: np.mean(x), permutation_type="samples", alternative="two-sided",
                               n_resamples=np.inf)
    # scipy's one-sample "samples" permutation flips signs: the same null distribution.
    assert stats.sign_flip_p(d) == pytest.approx(res.pvalue, abs=1e-12)


def test_sign_flip_monte_carlo_agrees_with_exact_above_the_enumeration_limit():
    d = np.random.default_rng(11).normal(0.25, 1.0, 21)
    exact = stats.sign_flip_p(d, max_exact=21)
    mc = stats.sign_flip_p(d, rng=stream(0, "test"), max_exact=20, n_resamples=50_000)
    assert 0.01 < exact < 0.9  # an informative case
    assert abs(mc - exact) < 4 * math.sqrt(exact * (1 - exact) / 50_000)
    assert mc == stats.sign_flip_p(d, rng=stream(0, "test"), max_exact=20, n_resamples=50_000)  # seeded
    with pytest.raises(ValueError, match="Generator"):
        stats.sign_flip_p(d, max_exact=20)


# ---------------------------------------------------------------- Holm


def test_holm_worked_example():
    # sorted 0.005, 0.01, 0.03, 0.04 -> x4, x3, x2, x1 = 0.02, 0.03, 0.06, 0.04 -> running max 0.02, 0.03, 0.06, 0.06
    np.testing.assert_allclose(stats.holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    # NaN is no test: the family has two members.
    out = stats.holm([0.01, math.nan, 0.04])
    assert out[0] == pytest.approx(0.02) and math.isnan(out[1]) and out[2] == pytest.approx(0.04)
    np.testing.assert_allclose(stats.holm([0.5, 0.6]), [1.0, 1.0])  # capped at 1


# ---------------------------------------------------------------- bootstrap


def test_bootstrap_interval_covers_the_true_mean_difference_at_its_nominal_rate_with_ten_pairs():
    rng = np.random.default_rng(5)
    true_diff = 0.08
    trials = 400
    hits = {True: 0, False: 0}
    for i in range(trials):
        base = rng.uniform(0.3, 0.8, 10)  # shared per-seed difficulty, cancels in the pairs
        tracker = base + true_diff + rng.normal(0, 0.05, 10)
        for expanded in (True, False):
            low, high = stats.bootstrap_mean_ci(tracker - base, stream(0, "boot", i), n_resamples=2000,
                                                expanded=expanded)
            hits[expanded] += low <= true_diff <= high
    # expanded percentile interval: nominal 95 % (SE of the estimate 1.1 %); the plain one is ~91 % at n = 10
    assert 0.92 <= hits[True] / trials <= 0.98
    assert hits[False] < hits[True]


def test_bootstrap_matches_scipy_percentile_interval_and_is_deterministic():
    d = np.random.default_rng(2).normal(0.1, 0.2, 12)
    low, high = stats.bootstrap_mean_ci(d, stream(0, "x"), expanded=False)
    ref = sps.bootstrap((d,), np.mean, method="percentile", n_resamples=20_000, random_state=np.random.default_rng(1))
    assert low == pytest.approx(ref.confidence_interval.low, abs=0.01)
    assert high == pytest.approx(ref.confidence_interval.high, abs=0.01)
    assert (low, high) == stats.bootstrap_mean_ci(d, stream(0, "x"), expanded=False)
    wide = stats.bootstrap_mean_ci(d, stream(0, "x"))
    assert wide[0] < low and wide[1] > high  # the small-sample expansion widens it
    assert wide == stats.bootstrap_mean_ci(d, stream(0, "x"))  # seeded: bit-identical
    assert stats.bootstrap_mean_ci([0.2], stream(0, "x")) == (0.2, 0.2)
    assert all(math.isnan(v) for v in stats.bootstrap_mean_ci([], stream(0, "x")))


# ---------------------------------------------------------------- Kaplan-Meier


def test_kaplan_meier_hand_example():
    # t:     2  3  3+ 5  6+ 8      (+ censored)
    # at 2: 6 at risk, 1 loss -> 5/6; at 3: 5 at risk (the 3+ is still at risk), 1 loss -> 5/6*4/5 = 2/3;
    # at 5: 3 at risk -> 2/3*2/3 = 4/9; at 8: 1 at risk -> 0.
    km = stats.kaplan_meier([2, 3, 3, 5, 6, 8], [True, True, False, True, False, True])
    np.testing.assert_array_equal(km.times, [2, 3, 5, 8])
    np.testing.assert_array_equal(km.at_risk, [6, 5, 3, 1])
    np.testing.assert_allclose(km.survival, [5 / 6, 2 / 3, 4 / 9, 0.0])
    assert km.median == 5.0
    np.testing.assert_allclose(km.at([0.0, 2.0, 2.5, 5.99, 100.0]), [1.0, 5 / 6, 5 / 6, 4 / 9, 0.0])
    np.testing.assert_array_equal(km.censored_times, [3, 6])


def test_kaplan_meier_median_not_reached_and_all_censored():
    km = stats.kaplan_meier([1.0, 10.0, 10.0, 10.0], [True, False, False, False])
    np.testing.assert_allclose(km.survival, [0.75])
    assert math.isnan(km.median)
    none_lost = stats.kaplan_meier([10.0, 10.0], [False, False])
    assert none_lost.times.size == 0 and none_lost.at([5.0])[0] == 1.0 and math.isnan(none_lost.median)
    with pytest.raises(ValueError, match="shape"):
        stats.kaplan_meier([1.0, 2.0], [True])


def test_kaplan_meier_without_censoring_is_the_empirical_survival():
    t = np.array([4.0, 1.0, 3.0, 2.0])
    km = stats.kaplan_meier(t, np.ones(4, bool))
    np.testing.assert_allclose(km.survival, [0.75, 0.5, 0.25, 0.0])
    assert km.median == 2.0


# ---------------------------------------------------------------- power


def test_seeds_for_power_hand_values():
    # z_0.975 + z_0.8 = 1.959964 + 0.841621 = 2.801585; (2.801585 * 0.1 / 0.05)^2 = 31.40 -> 32
    assert stats.seeds_for_power(0.1, 0.05) == 32
    assert stats.seeds_for_power(0.05, 0.05) == 8  # 7.85 -> 8
    assert stats.seeds_for_power(0.0, 0.05) == 1
    # Holm over 20 tests: 20 * 2^(1-n) <= 0.05 needs n >= 1 + log2(400) = 9.64 -> 10
    assert stats.seeds_for_holm_floor(20) == 10
    assert stats.seeds_for_holm_floor(1) == 6  # 2^-5 = 0.031 <= 0.05, 2^-4 is not
    assert stats.pooled_sd([[1.0, 3.0], [10.0, 12.0, 14.0]]) == pytest.approx(math.sqrt((2 + 8) / 3))


# ---------------------------------------------------------------- pairing sweep records


def _rec(tracker, seed, level, auc, ok=True):
    return {"tracker": tracker, "seed": seed, "params": {"p": level}, "ok": ok,
            "summary": {"tracking": {"auc": auc}} if ok else None}


def test_paired_rows_pair_by_seed_drop_broken_pairs_and_holm_within_metric_and_comparison():
    recs = []
    for level in (0.0, 1.0):
        for seed in range(1, 7):
            base = 0.5 + 0.05 * seed  # per-seed difficulty shared by both trackers
            recs.append(_rec("base", seed, level, base))
            recs.append(_rec("b", seed, level, base))  # no difference at all: p = 1 in its own family
            recs.append(_rec("a", seed, level, base + (0.1 if level == 1.0 else 0.0) + 0.001 * seed,
                             ok=not (level == 1.0 and seed == 6)))
    rows = stats.paired_rows(recs, comparisons=[("a", "base")], swept=("p",), metrics=("auc",),
                             value_of=lambda r, m: float(r["summary"]["tracking"][m]))
    assert [(r.parameter, r.value, r.tracker, r.baseline) for r in rows] == [("p", 0.0, "a", "base"),
                                                                             ("p", 1.0, "a", "base")]
    lo, hi = rows
    assert lo.diff.n == 6 and hi.diff.n == 5 and hi.dropped == 1  # seed 6 failed at level 1: its pair is gone
    assert hi.diff.mean_diff == pytest.approx(0.1 + 0.001 * 3)  # seeds 1..5
    assert hi.diff.ci_low <= hi.diff.mean_diff <= hi.diff.ci_high
    # all 5 differences positive: exact p = 2/32; all 6 positive at level 0: 2/64; Holm over the 2 rows.
    assert lo.diff.p_value == pytest.approx(2 / 64) and hi.diff.p_value == pytest.approx(2 / 32)
    assert lo.p_holm == pytest.approx(2 * 2 / 64) and hi.p_holm == pytest.approx(2 / 32)
    # Each comparison is its own family: b's rows and the contrast a - b leave a's Holm values alone.
    more = stats.paired_rows(recs, comparisons=[("a", "base"), ("b", "base"), ("a", "b")], swept=("p",),
                             metrics=("auc",), value_of=lambda r, m: float(r["summary"]["tracking"][m]))
    by = {(r.tracker, r.baseline, r.value): r for r in more}
    assert len(more) == 6 and by[("a", "base", 0.0)].p_holm == lo.p_holm and by[("a", "base", 1.0)].p_holm == hi.p_holm
    assert by[("b", "base", 1.0)].diff.mean_diff == 0.0 and by[("b", "base", 1.0)].p_holm == 1.0
    assert by[("a", "b", 1.0)].csv_row()["p_holm"] == hi.p_holm and by[("a", "b", 1.0)].baseline == "b"
    assert stats.family_size(more, "auc", "a", "b") == 2
    again = stats.paired_rows(list(reversed(recs)), comparisons=[("a", "base")], swept=("p",),
                              metrics=("auc",), value_of=lambda r, m: float(r["summary"]["tracking"][m]))
    assert [r.csv_row() for r in again] == [r.csv_row() for r in rows]  # order of records does not matter


# ---------------------------------------------------------------- crashes are the worst outcome, not missing values


def _run(tracker, seed, *, frames=300, planned=300, in_frame=1.0, auc=0.8, precision=0.9, scored=None, loss=None,
         error=None, summary=True, hidden=0.0, level=0.0):
    """A sweep run record as ``execute`` writes it, at 30 fps."""
    rec = {"tracker": tracker, "seed": seed, "params": {"p": level}, "error": error, "ok": error is None and summary}
    if summary:
        rec["summary"] = {"frames": frames, "frames_planned": planned,
                          "tracking": {"auc": auc, "precision": precision,
                                       "scored_frames": frames if scored is None else scored},
                          "closed_loop": {"in_frame_ratio": in_frame, "time_to_first_loss_s": loss},
                          "disturbances": {"hidden_fraction": hidden},
                          "runtime": {"sim_seconds": frames / 30}}
    return rec


def test_outcome_tells_a_crash_from_an_error():
    assert stats.outcome(_run("a", 1)) == stats.COMPLETED
    assert stats.outcome(_run("a", 1, frames=90, error="SimulationDiverged: crash into the ground at t=3.000")) \
        == stats.CRASHED
    assert stats.outcome(_run("a", 1, summary=False, error="AssetError: NanoTrack weights not found")) == stats.ERROR
    assert stats.outcome(_run("a", 1, frames=40, error="interrupted")) == stats.ERROR  # not a result either
    struck = _run("a", 1, frames=60, error="VehicleStruck: struck tree 3 trunk (at (1.0, 2.0)) at t=2.008 s")
    assert stats.outcome(struck) == stats.CRASHED  # a strike is a crash: the worst outcome, over the planned frames
    assert stats.planned_value(struck, "in_frame_ratio") == pytest.approx(60 / 300)
    assert not stats.has_result(None) and stats.has_result(_run("a", 1, frames=9, error="SimulationDiverged: NaN"))


def test_a_crash_counts_over_its_planned_frames_with_iou_0_and_infinite_centre_error():
    # 90 of 300 frames flown, all in frame; 80 of them scored with AUC 0.8 and precision 0.9
    crash = _run("a", 1, frames=90, auc=0.8, precision=0.9, scored=80, error="SimulationDiverged: crash at t=3.000")
    assert stats.planned_value(crash, "in_frame_ratio") == pytest.approx(90 / 300)
    # the 210 frames after the crash are scored frames with IoU 0 (no success) and infinite centre error (no hit)
    assert stats.planned_value(crash, "auc") == pytest.approx(0.8 * 80 / (80 + 210))
    assert stats.planned_value(crash, "precision") == pytest.approx(0.9 * 80 / (80 + 210))
    assert stats.planned_value(crash, "time_to_first_loss_s") == pytest.approx(3.0)  # the crash ends the track
    lost_first = _run("a", 1, frames=90, loss=1.5, error="SimulationDiverged: crash at t=3.000")
    assert stats.planned_value(lost_first, "time_to_first_loss_s") == 1.5
    nothing_scored = _run("a", 1, frames=3, auc=None, precision=None, scored=0, error="SimulationDiverged: NaN")
    assert stats.planned_value(nothing_scored, "auc") == 0.0 and stats.planned_value(nothing_scored, "precision") == 0.0
    # a completed run keeps its values; never lost: its length is the (restricted) time to first loss
    done = _run("a", 1, auc=0.7, precision=0.95, in_frame=0.9)
    assert [stats.planned_value(done, m) for m in stats.PLANNED_METRICS] == [0.9, 0.7, 0.95, 10.0]
    assert math.isnan(stats.planned_value(_run("a", 1, auc=None, scored=0), "auc"))  # no scored frame: no value
    with pytest.raises(ValueError, match="unknown metric"):
        stats.planned_value(done, "fps")


def test_results_csv_writes_the_values_the_statistics_use():
    """Each results.csv metric is stats.planned_value's; a run never lost has its length as time to first loss."""
    from sim.experiments.sweep import Sweep, flat_row

    sw = Sweep(name="s", base_scene="x", trackers=("a",), baseline="a", seeds=(1, 2, 3, 4), duration_s=10.0,
               swept=("p",), param_sets=((("p", 0.0),),))
    never_lost = _run("a", 1, in_frame=0.9)
    lost = _run("a", 2, loss=4.0)
    crashed = _run("a", 3, frames=90, scored=80, error="SimulationDiverged: crash at t=3.000")
    failed = _run("a", 4, summary=False, error="RuntimeError: a bug")
    rows = {}
    for i, rec in enumerate((never_lost, lost, crashed, failed)):
        rows[rec["seed"]] = flat_row(sw, {**rec, "run_id": f"r{i}"})
    assert rows[1]["time_to_first_loss_s"] == 10.0  # was empty: the statistics count the run's length
    assert rows[2]["time_to_first_loss_s"] == 4.0 and rows[3]["time_to_first_loss_s"] == pytest.approx(3.0)
    for seed, rec in ((1, never_lost), (2, lost), (3, crashed)):
        assert [rows[seed][m] for m in stats.PLANNED_METRICS] == [stats.planned_value(rec, m)
                                                                  for m in stats.PLANNED_METRICS], seed
    assert rows[3]["outcome"] == stats.CRASHED and rows[3]["auc"] == pytest.approx(0.8 * 80 / (80 + 210))
    assert rows[4]["outcome"] == stats.ERROR and all(rows[4][m] is None for m in stats.PLANNED_METRICS)


def test_a_crash_is_an_event_at_its_time_in_the_survival_curves():
    runs = [_run("a", 1, frames=60, error="SimulationDiverged: crash at t=2.000"),  # crash, no loss: event at 2 s
            _run("a", 2, loss=4.0),  # lost at 4 s
            _run("a", 3),  # never lost: censored at 10 s
            _run("a", 4, frames=150, loss=1.0, error="SimulationDiverged: crash at t=5.000"),  # lost, then crashed
            _run("a", 5, summary=False, error="RuntimeError: a bug")]  # an error: no result
    pairs = [stats.survival_time(r) for r in runs]
    assert pairs == [(2.0, True), (4.0, True), (10.0, False), (1.0, True), None]
    km = stats.kaplan_meier(*zip(*[p for p in pairs if p is not None]))
    np.testing.assert_allclose(km.survival, [3 / 4, 2 / 4, 1 / 4])  # 1, 2, 4 s: three events, none censored early
    assert km.median == 2.0  # with the crash censored it would be 4.0


def test_a_tracker_that_crashes_keeps_its_worst_pairs_in_the_comparison():
    recs = []
    for seed in range(1, 11):
        recs.append(_run("base", seed, auc=0.6))
        # "crashy" tracks better while it flies, but crashes on half the seeds after 30 of 300 frames
        crash = seed % 2 == 0
        recs.append(_run("crashy", seed, auc=0.7, frames=30 if crash else 300,
                         error="SimulationDiverged: crash at t=1.000" if crash else None))
    rows = stats.paired_rows(recs, comparisons=[("crashy", "base")], swept=(), metrics=("auc", "in_frame_ratio"),
                             value_of=stats.planned_value)
    auc, inf = rows
    assert auc.diff.n == 10 and auc.dropped == 0  # no pair is dropped for a crash
    assert auc.diff.mean_diff == pytest.approx(0.5 * (0.7 - 0.6) + 0.5 * (0.7 * 30 / 300 - 0.6))
    assert auc.diff.mean_diff < 0 < 0.7 - 0.6  # dropping the crashes would have made it look better
    assert inf.diff.mean_diff == pytest.approx(0.5 * (30 / 300 - 1.0))
    # an error (no result) still breaks its pair
    recs[3] = _run("crashy", 2, summary=False, error="AssetError: weights missing")
    auc = stats.paired_rows(recs, comparisons=[("crashy", "base")], swept=(), metrics=("auc",),
                            value_of=stats.planned_value)[0]
    assert auc.diff.n == 9 and auc.dropped == 1


def test_unoccluded_pairs_keep_only_pairs_where_neither_run_had_the_target_hidden():
    recs = []
    for seed in range(1, 9):
        hidden = 0.2 if seed <= 3 else 0.0  # seeds 1-3 take the camera behind a canopy, whoever tracks
        recs.append(_run("base", seed, auc=0.5, hidden=hidden))
        recs.append(_run("a", seed, auc=0.5 + (0.3 if hidden else 0.01 * seed), hidden=hidden if seed != 8 else 0.05))
    recs.append(_run("a", 9, auc=0.9, hidden=None))  # not measured: never unoccluded
    recs.append(_run("base", 9, auc=0.5, hidden=0.0))
    pooled, clear = (stats.paired_rows(recs, comparisons=[("a", "base")], swept=(), metrics=("auc",),
                                       value_of=stats.planned_value, **kw)[0]
                     for kw in ({}, {"pair_filter": stats.both_unoccluded, "runs": stats.UNOCCLUDED}))
    assert pooled.diff.n == 9 and clear.diff.n == 4 and clear.dropped == 5  # seeds 4-7
    assert clear.diff.mean_diff == pytest.approx(0.01 * 5.5) and clear.runs == "unoccluded"
    assert stats.occluded(_run("a", 1, hidden=0.0)) is False and stats.occluded(_run("a", 1, hidden=None)) is None


# ---------------------------------------------------------------- what the seeds can resolve


def test_min_detectable_difference_has_the_stated_power_after_holm():
    sd, n, m, alpha = 0.1, 20, 5, 0.05
    mdd = stats.min_detectable_difference(sd, n, m, alpha, 0.8)
    # exact power of the two-sided paired t test at alpha/m with true difference mdd: noncentral t
    crit = sps.t.ppf(1 - alpha / (2 * m), n - 1)
    nc = mdd * math.sqrt(n) / sd
    power = sps.nct.sf(crit, n - 1, nc) + sps.nct.cdf(-crit, n - 1, nc)
    assert 0.79 <= power <= 0.82
    assert stats.min_detectable_difference(sd, 4 * n, m) < mdd / 1.9  # about 1/sqrt(n)
    assert stats.min_detectable_difference(sd, 7, 5) == math.inf  # 5 * 2^(1-7) > 0.05: nothing can be significant
    assert math.isnan(stats.min_detectable_difference(sd, 1, 5))
    assert math.isfinite(stats.min_detectable_difference(sd, 8, 5))


def test_paired_rows_give_the_mdd_of_their_holm_family():
    recs = [_run(t, seed, auc=0.5 + (0.02 * ((-1) ** seed) if t == "a" else 0.0), level=level)
            for level in (0.0, 1.0, 2.0) for seed in range(1, 13) for t in ("a", "base")]
    rows = stats.paired_rows(recs, comparisons=[("a", "base")], swept=("p",), metrics=("auc",),
                             value_of=stats.planned_value)
    for r in rows:
        assert r.mdd == pytest.approx(stats.min_detectable_difference(r.diff.sd_diff, 12, 3))
        assert r.csv_row()["mdd"] == r.mdd and abs(r.diff.mean_diff) < r.mdd  # not resolvable: and it says how far
