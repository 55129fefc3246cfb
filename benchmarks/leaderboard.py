"""One leaderboard: real frames, simulated frames and the closed-loop studies, one row per tracker.

Usage::

    python benchmarks/leaderboard.py [--real DIR] [--sim DIR | --export-sim DIR [--frames N] | --scores JSON]
        [--sim-uav123 DIR | --export-sim-uav123 DIR [--uav123-scenes a,b]]
        [--studies docs/studies/vibration,docs/studies/viewpoint] [--trackers cpcf,cpcf_paper,srdcf,nanotrack,mil]
        [--out docs/leaderboard]

Columns:

- P (precision at 20 px) and AUC, mean over the real UAV123@10fps sequences (``--real``, default
  ``$UAVTRACK_UAV123``), and the median fps over them (one thread, frames preloaded, tracker calls only);
- P and AUC, mean over simulated sequences written by ``uavtrack export`` from each stress scene
  (``--export-sim DIR`` writes them first, oracle-steered, so every tracker sees the same frames);
- ``sim_uav123`` P and AUC, the same over the UAV123-matched scenes (``scenes/uav123/``: UAV123's camera,
  altitudes and target sizes), from ``--sim-uav123 DIR`` or exported first by ``--export-sim-uav123 DIR``
  (``--uav123-scenes`` picks some of them); either simulated column may be left out, not both;
- for each study folder, at its hardest level (the last level of its swept parameter): the mean in-frame
  ratio and the Kaplan-Meier median time to first loss, counted with the studies' own rule (a crash is a
  loss at its time; see docs/notes/stats.md).

Under the table, for each simulated column: Kendall's tau between the ranking by mean AUC on real frames and
on simulated ones, with a 95 % percentile bootstrap interval that resamples the sequences of both sets, each
independently (2000 resamples). With five trackers tau moves in steps of 0.2, so read the interval, not the point.
For the matched column, a table by UAV123 attribute (each scene lists those it exercises): tau between the real
ranking and the ranking over the matched scenes with that attribute, and the trackers whose rank moves by 3 or
more (``by_attribute`` in the JSON).

Writes ``OUT.md`` (the table) and ``OUT.json`` (every per-sequence figure; ``kendall_tau[column]`` =
``{tau, low, high, n_trackers, n_sequences: {real, sim}}``) when ``--out`` is given.
``--scores JSON`` takes the real and simulated scores from such an ``OUT.json`` instead of tracking again (they
do not depend on the flight stack: the exports are oracle-steered), so a study that grew only refreshes its
columns; the JSON then records where its scores came from. With ``--sim-uav123``/``--export-sim-uav123`` as
well, the matched column is scored afresh and the earlier real and stress-scene scores are kept.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.stats import kendalltau

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STRESS_SCENES = ("vibration", "orbit_viewpoint", "occlusion", "fast_motion", "scale_change", "night_low_light")
BOOTSTRAP_RESAMPLES = 2000
SIM_COLUMNS = {"sim": "sim", "sim_uav123": "sim (UAV123-matched)"}  # JSON key: table label


def score_folder(root: str | Path, trackers: list[str]) -> dict[str, dict[str, dict[str, float]]]:
    """P, AUC and fps of each tracker on each sequence of a UAV123-layout folder.

    Returns
    -------
    dict
        ``scores[tracker][sequence] = {"precision", "auc", "fps"}``.
    """
    from tracker.benchmark import load_dataset, score_sequence
    from tracker.benchmark.runner import first_valid_box, run_tracker
    from tracker.specs import build

    scores: dict[str, dict[str, dict[str, float]]] = {t: {} for t in trackers}
    for seq in load_dataset(root):
        frames = seq.load_frames()
        start = first_valid_box(seq.ground_truth)
        for name in trackers:
            run = run_tracker(build(name), frames[start:], seq.ground_truth[start])
            sc = score_sequence(run.boxes, seq.ground_truth[start:])
            scores[name][seq.name] = {"precision": float(sc.precision), "auc": float(sc.auc), "fps": run.fps}
            print(f"  {name:>11s} {seq.name:>16s}  P {sc.precision:.3f}  AUC {sc.auc:.3f}  {run.fps:7.1f} fps",
                  flush=True)
    return scores


def export_stress_scenes(out: Path, frames: int, scenes: tuple[str, ...] | list[str] = STRESS_SCENES) -> None:
    """Write each scene (default: the stress scenes), oracle-steered, into one UAV123-layout folder with
    ``uavtrack export``; a scene already there is kept."""
    for scene in scenes:
        if (out / "data_seq" / scene).is_dir():
            print(f"  export {scene}: already in {out}, kept", flush=True)
            continue
        cmd = [sys.executable, "-m", "sim.cli", "export", scene, "--out", str(out), "--frames", str(frames)]
        print("  " + " ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, check=True, cwd=ROOT)


def uav123_scenes() -> list[str]:
    """The UAV123-matched scenes (``scenes/uav123/``)."""
    from scenes.loader import list_scene_names

    return list_scene_names("uav123")


def kendall_tau_interval(real: np.ndarray, sim: np.ndarray, rng: np.random.Generator,
                         n_resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float, float]:
    """Kendall's tau between trackers' mean AUC on two sequence sets, with a bootstrap interval.

    Parameters
    ----------
    real, sim : ndarray, shape (trackers, sequences)
        AUC per tracker and sequence; the two sets may differ in sequence count.

    Returns
    -------
    (tau, low, high)
        Point estimate and the 2.5 / 97.5 percentiles over resamples of the sequences.
    """
    tau = float(kendalltau(real.mean(axis=1), sim.mean(axis=1)).statistic)
    taus = np.empty(n_resamples)
    for b in range(n_resamples):
        r = real[:, rng.integers(0, real.shape[1], real.shape[1])].mean(axis=1)
        s = sim[:, rng.integers(0, sim.shape[1], sim.shape[1])].mean(axis=1)
        t = kendalltau(r, s).statistic
        taus[b] = 0.0 if not np.isfinite(t) else t  # a resample with all-tied means carries no ordering
    low, high = np.percentile(taus, [2.5, 97.5])
    return tau, float(low), float(high)


def study_columns(study: Path, trackers: list[str]) -> tuple[str, dict[str, tuple[float, float, int]]]:
    """In-frame ratio and KM median time to first loss per tracker at a study's hardest level.

    Returns
    -------
    (level, figures)
        ``level`` names the parameter and value; ``figures[tracker] = (in_frame_mean, ttfl_median_s, runs)``.
    """
    from sim.experiments import report, stats

    records = [json.loads(p.read_text()) for p in sorted((study / "runs").glob("*.json"))]
    records = [r for r in records if r.get("params")]
    params = sorted({k for r in records for k in r["params"]})
    if not params:
        raise SystemExit(f"leaderboard: {study}/runs holds no swept runs")
    param = params[0]
    hardest = max((r["params"][param] for r in records), key=stats.level_sort_key)
    figures = {}
    for name in trackers:
        mine = [r for r in records if r.get("tracker") == name and r["params"].get(param) == hardest]
        if not mine:
            figures[name] = (math.nan, math.nan, 0)
            continue
        in_frame = [report.metric_of(r, "in_frame_ratio") for r in mine]
        t, e = report.survival_inputs(mine)
        km = stats.kaplan_meier(t, e)
        figures[name] = (float(np.nanmean(in_frame)), km.median, len(mine))
    return f"{param.split('.')[-1]} = {hardest}", figures


def _mean_of(scores: dict[str, dict[str, float]], key: str) -> float:
    return float(np.mean([v[key] for v in scores.values()])) if scores else math.nan


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real", default=os.environ.get("UAVTRACK_UAV123"))
    parser.add_argument("--sim", help="UAV123-layout folder of exported stress scenes")
    parser.add_argument("--export-sim", metavar="DIR", help="export the stress scenes into DIR first, then use it")
    parser.add_argument("--sim-uav123", metavar="DIR", help="UAV123-layout folder of exported UAV123-matched scenes")
    parser.add_argument("--export-sim-uav123", metavar="DIR",
                        help="export the UAV123-matched scenes into DIR first, then use it")
    parser.add_argument("--uav123-scenes", default="",
                        help="comma-separated UAV123-matched scenes to export (default: all of scenes/uav123)")
    parser.add_argument("--frames", type=int, default=300, help="frames per exported scene (default 300)")
    parser.add_argument("--studies", default="docs/studies/vibration,docs/studies/viewpoint")
    parser.add_argument("--trackers", default="cpcf,cpcf_paper,srdcf,nanotrack,mil")
    parser.add_argument("--out", help="write OUT.md and OUT.json")
    parser.add_argument("--scores", metavar="JSON", help="real and simulated scores from an earlier OUT.json")
    args = parser.parse_args()
    trackers = args.trackers.split(",")
    matched_dir = args.sim_uav123
    if args.export_sim_uav123:
        export_stress_scenes(Path(args.export_sim_uav123), args.frames,
                             [s for s in args.uav123_scenes.split(",") if s] or uav123_scenes())
        matched_dir = args.export_sim_uav123
    if args.scores:
        try:
            earlier = json.loads(Path(args.scores).read_text())
            real, sims = earlier["real"], {k: earlier[k] for k in SIM_COLUMNS if k in earlier}
            scores_from = earlier.get("scores_from") or str(args.scores)
            matched_from = earlier.get("sim_uav123_from") if "sim_uav123" in sims else None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"leaderboard: --scores {args.scores}: not a leaderboard JSON ({exc})", file=sys.stderr)
            return 2
        if matched_dir:
            sims.pop("sim_uav123", None)  # scored afresh below
        missing = [t for t in trackers if t not in real or any(t not in v for v in sims.values())]
        if missing:
            print(f"leaderboard: --scores {args.scores}: no scores for {', '.join(missing)}", file=sys.stderr)
            return 2
    else:
        if not args.real:
            print("leaderboard: pass --real or set UAVTRACK_UAV123", file=sys.stderr)
            return 2
        sim_dir = args.sim
        if args.export_sim:
            export_stress_scenes(Path(args.export_sim), args.frames)
            sim_dir = args.export_sim
        if not sim_dir and not matched_dir:
            print("leaderboard: pass --sim DIR, --export-sim DIR, --sim-uav123 DIR or --export-sim-uav123 DIR",
                  file=sys.stderr)
            return 2
        print(f"real frames: {args.real}", flush=True)
        real = score_folder(args.real, trackers)
        sims, scores_from, matched_from = {}, None, None
        if sim_dir:
            print(f"simulated frames: {sim_dir}", flush=True)
            sims["sim"] = score_folder(sim_dir, trackers)
    if matched_dir:
        print(f"UAV123-matched simulated frames: {matched_dir}", flush=True)
        sims["sim_uav123"] = score_folder(matched_dir, trackers)
        matched_from = str(matched_dir)
    if not sims:
        print(f"leaderboard: --scores {args.scores}: holds no simulated scores; pass --sim-uav123 DIR or "
              "--export-sim-uav123 DIR", file=sys.stderr)
        return 2
    return _write(args, trackers, real, sims, scores_from, matched_from)


def tau_record(real: dict, sim: dict, trackers: list[str], rng: np.random.Generator) -> dict:
    """Kendall's tau between the real and one simulated column's AUC rankings, as the JSON keeps it.

    Returns
    -------
    dict
        ``{"tau", "low", "high", "n_trackers", "n_sequences": {"real", "sim"}}``: the point estimate and its
        95 % bootstrap interval (sequences of both sets resampled), over ``n_trackers`` trackers.
    """
    real_seqs = sorted(next(iter(real.values())))
    sim_seqs = sorted(next(iter(sim.values())))
    real_auc = np.array([[real[t][s]["auc"] for s in real_seqs] for t in trackers])
    sim_auc = np.array([[sim[t][s]["auc"] for s in sim_seqs] for t in trackers])
    tau, low, high = kendall_tau_interval(real_auc, sim_auc, rng)
    return {"tau": tau, "low": low, "high": high, "n_trackers": len(trackers),
            "n_sequences": {"real": len(real_seqs), "sim": len(sim_seqs)}}


def ranks(mean_auc: dict[str, float]) -> dict[str, int]:
    """Each tracker's rank by mean AUC, 1 = best."""
    order = sorted(mean_auc, key=lambda t: -mean_auc[t])
    return {t: order.index(t) + 1 for t in mean_auc}


def attribute_rows(real: dict, sim: dict, trackers: list[str], attributes: dict[str, tuple[str, ...]],
                   flip_ranks: int = 3) -> list[dict]:
    """Where the matched simulation ranks trackers as the real clips do, attribute by attribute.

    For each UAV123 attribute that some simulated sequences exercise (``attributes``: sequence -> the
    attributes its scene lists), Kendall's tau between the ranking by mean AUC over the real sequences
    (all of them: their attributes are not in the shared data) and the ranking over those simulated
    sequences alone, and the trackers whose rank moves by at least ``flip_ranks``.

    Returns
    -------
    list of dict
        ``{"attribute", "sequences", "tau", "flips": [(tracker, real rank, sim rank)]}``, by attribute name;
        ``tau`` is None where the trackers tie on those sequences.
    """
    real_mean = {t: float(np.mean([v["auc"] for v in real[t].values()])) for t in trackers}
    real_rank = ranks(real_mean)
    scored = set.intersection(*(set(sim[t]) for t in trackers))  # sequences every tracker was scored on
    rows = []
    for attribute in sorted({a for v in attributes.values() for a in v}):
        seqs = sorted(s for s, v in attributes.items() if attribute in v and s in scored)
        if not seqs:
            continue
        sim_mean = {t: float(np.mean([sim[t][s]["auc"] for s in seqs])) for t in trackers}
        sim_rank = ranks(sim_mean)
        tau = float(kendalltau([real_mean[t] for t in trackers], [sim_mean[t] for t in trackers]).statistic)
        tau = tau if math.isfinite(tau) else None  # every tracker tied: no ranking to compare
        flips = sorted(((t, real_rank[t], sim_rank[t]) for t in trackers
                        if abs(real_rank[t] - sim_rank[t]) >= flip_ranks), key=lambda f: -abs(f[1] - f[2]))
        rows.append({"attribute": attribute, "sequences": seqs, "tau": tau, "flips": flips})
    return rows


def _scene_attributes(sequences) -> dict[str, tuple[str, ...]]:
    """The UAV123 attributes each exported scene lists (a sequence is named after its scene; others have none)."""
    from scenes.loader import SceneError, load_scene

    out = {}
    for s in sequences:
        try:
            out[s] = load_scene(s).attributes
        except SceneError:
            print(f"leaderboard: sequence {s!r} is no shipped scene: left out of the table by attribute", flush=True)
    return out


def _write(args, trackers: list[str], real: dict, sims: dict[str, dict], scores_from: str | None,
           matched_from: str | None = None) -> int:
    """The table from the scores and the study folders; OUT.md and OUT.json when ``--out`` is given.

    ``sims`` maps a simulated column's JSON key (:data:`SIM_COLUMNS`) to its scores; ``matched_from`` names the
    folder the ``sim_uav123`` scores were tracked on.
    """
    studies = [Path(s) for s in args.studies.split(",") if s and (Path(s) / "runs").is_dir()]
    study_figs = {s.name: study_columns(s, trackers) for s in studies}

    header = ["tracker", "real P", "real AUC", "fps (median)"]
    for key in sims:
        header += [f"{SIM_COLUMNS[key]} P", f"{SIM_COLUMNS[key]} AUC"]
    for name, (level, _) in study_figs.items():
        header += [f"{name} in-frame ({level})", f"{name} median time to first loss, s"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for t in trackers:
        fps = float(np.median([v["fps"] for v in real[t].values()]))
        cells = [f"`{t}`", f"{_mean_of(real[t], 'precision'):.3f}", f"{_mean_of(real[t], 'auc'):.3f}", f"{fps:.0f}"]
        for sim in sims.values():
            cells += [f"{_mean_of(sim[t], 'precision'):.3f}", f"{_mean_of(sim[t], 'auc'):.3f}"]
        for _, (_, figs) in study_figs.items():
            in_frame, ttfl, n = figs[t]
            cells += [f"{in_frame:.3f} (n={n})" if n else "-",
                      ("not reached" if not math.isfinite(ttfl) else f"{ttfl:.1f}") if n else "-"]
        lines.append("| " + " | ".join(cells) + " |")

    taus = {}
    lines.append("")
    for key, sim in sims.items():
        # one generator per column, seeded alike: a column's interval does not depend on which others are shown
        taus[key] = tau_record(real, sim, trackers, np.random.default_rng(20201025))
        k = taus[key]
        lines.append(f"Kendall's tau between the AUC rankings on real ({k['n_sequences']['real']} sequences) and "
                     f"{SIM_COLUMNS[key]} ({k['n_sequences']['sim']} sequences) frames over {k['n_trackers']} "
                     f"trackers: **{k['tau']:+.2f}** (95 % bootstrap interval over sequences {k['low']:+.2f} to "
                     f"{k['high']:+.2f}).")
    by_attribute = []
    if "sim_uav123" in sims:
        sim = sims["sim_uav123"]
        by_attribute = attribute_rows(real, sim, trackers, _scene_attributes(next(iter(sim.values()))))
        lines += ["", "By UAV123 attribute, on the matched scenes that list it: Kendall's tau between the real "
                  "ranking (all real clips) and the ranking over those scenes alone, and the trackers whose rank "
                  "moves by 3 or more (real rank -> simulated rank).", "",
                  "| attribute | scenes | tau | rank moves of 3 or more |", "|---|---|---|---|"]
        for row in by_attribute:
            flips = ", ".join(f"`{t}` {a} -> {b}" for t, a, b in row["flips"]) or "none"
            tau = "n/a (tied)" if row["tau"] is None else f"{row['tau']:+.2f}"
            lines.append(f"| {row['attribute']} | {len(row['sequences'])} | {tau} | {flips} |")
    table = "\n".join(lines)
    print("\n" + table)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.with_suffix(".md").write_text(table + "\n")
        out.with_suffix(".json").write_text(json.dumps(
            {"real": real, **sims, "scores_from": scores_from,
             **({"sim_uav123_from": matched_from} if "sim_uav123" in sims else {}), "kendall_tau": taus,
             "by_attribute": by_attribute,
             "studies": {k: {"level": lv, "figures": {t: list(f) for t, f in figs.items()}}
                         for k, (lv, figs) in study_figs.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
