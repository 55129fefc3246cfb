"""Does the flight stack declare a track loss when the box leaves the target, only then, and recover only onto it?

Usage: python benchmarks/loss_detection.py [--scenes vibration,fast_motion,...] [--trackers cpcf,srdcf,nanotrack,mil]
       [--seeds 1,2,3] [--duration 15] [--workers 2] [--json PATH] [--out DIR]
       python benchmarks/loss_detection.py --table PATH   (print the table of an earlier --json again)

Runs every stress scene (``vibration`` at ``disturbances.imbalance_gmm = 400``,
the strength issue 17 reports; the others as shipped) with each tracker and
seed, closed loop, and scores each run against the projected truth box:

- a *real loss* is a stretch where the tracker's box has IoU < 0.1 with the
  truth for at least 2 s running (a hidden or out-of-frame target counts as
  IoU 0). Its *declared-after* is the time from the stretch's first frame to
  the loss event that the flight stack raised at or after it (0 when the track
  was already declared lost then; "never" when none came before the box was
  back on the target). Target: <= 1.5 s;
- a *false alarm* is a loss declared on a frame whose box still overlaps the
  target (IoU >= 0.3). Target: none;
- a *false recovery* is a recovery declared on a frame whose box does not
  (IoU < 0.1). Target: none;
- the lowest altitude of the vehicle. Target: nothing below 4 m;
- *struck*: the runs that ended striking a solid (a building, a tree, a car,
  street furniture, the target: ``VehicleStruck``, a crash). Target: none.

The table also counts all recoveries, and those onto the target (IoU >= 0.3),
since a policy that never recovers would meet the targets too.

Prints one line per run as runs finish, then one markdown table per scene and
tracker (seeds pooled) and the verdict against the targets; exit 1 when a
target is missed. ``--json`` keeps every run's scores (``--table`` prints them
again); ``--out`` keeps each run's frames.csv and summary.json.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import multiprocessing as mp
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tracker.benchmark.metrics import overlaps  # noqa: E402

STRESS_SCENES = {  # scene -> overrides
    "vibration": {"disturbances.imbalance_gmm": 400.0},
    "fast_motion": {},
    "night_low_light": {},
    "occlusion": {},
    "orbit_viewpoint": {},
    "scale_change": {},
}
TRACKERS = ("cpcf", "srdcf", "nanotrack", "mil")
OFF_IOU, OFF_HOLD_S, ON_IOU = 0.1, 2.0, 0.3  # box off the target below OFF_IOU for OFF_HOLD_S; on it from ON_IOU
TARGET_DECLARED_S, FLOOR_M = 1.5, 4.0


def off_stretches(t: np.ndarray, frame_iou: np.ndarray, hold_s: float = OFF_HOLD_S) -> list[tuple[int, int]]:
    """(first, last) frame indices of every stretch with IoU < 0.1 lasting at least ``hold_s``, in order."""
    off = ~(frame_iou >= OFF_IOU)  # NaN (no result) is off the target too
    out, start = [], None
    for k, is_off in enumerate(np.append(off, False)):
        if is_off and start is None:
            start = k
        elif not is_off and start is not None:
            if t[k - 1] - t[start] >= hold_s - 1e-9:
                out.append((start, k - 1))
            start = None
    return out


def score_run(t: np.ndarray, frame_iou: np.ndarray, lost: np.ndarray, events: list[dict]) -> dict:
    """Real losses with their declared-after, false alarms and false recoveries of one run.

    Parameters
    ----------
    t, frame_iou, lost : ndarray, shape (N,)
        Frame exposure times (s), the tracker box's IoU with the truth, and whether the track was declared lost then.
    events : list of dict
        The run's track events (``t`` availability time, ``frame_t`` exposure time, ``kind``).
    """
    at = {round(float(v), 6): k for k, v in enumerate(t)}

    def iou_at(frame_t: float) -> float:
        k = at.get(round(frame_t, 6))
        return float(frame_iou[k]) if k is not None else math.nan

    losses = [e for e in events if e["kind"] == "lost"]
    real = []
    for first, last in off_stretches(t, frame_iou):
        if lost[first]:
            after = 0.0
        else:
            later = [e["t"] - t[first] for e in losses if t[first] - 1e-9 <= e["frame_t"] <= t[last] + 1e-9]
            after = min(later) if later else math.inf
        real.append({"start": float(t[first]), "end": float(t[last]), "declared_after": after})
    false_alarms = [{"t": e["t"], "iou": iou_at(e["frame_t"]), "reason": e["reason"]} for e in losses
                    if iou_at(e["frame_t"]) >= ON_IOU]
    false_recoveries = [{"t": e["t"], "iou": iou_at(e["frame_t"])} for e in events
                        if e["kind"] == "recovered" and not iou_at(e["frame_t"]) >= OFF_IOU]
    on_target = sum(e["kind"] == "recovered" and iou_at(e["frame_t"]) >= ON_IOU for e in events)
    return {"real_losses": real, "false_alarms": false_alarms, "false_recoveries": false_recoveries,
            "losses": len(losses), "recoveries": sum(e["kind"] == "recovered" for e in events),
            "recoveries_on_target": on_target}


def run_case(scene: str, tracker: str, seed: int, duration: float, out: str | None) -> dict:
    """One closed-loop run, scored (a pool task: it imports the simulator itself)."""
    import sim  # noqa: F401 - picks the GL backend before MuJoCo loads
    from scenes.loader import load_scene
    from sim.loop.observers import Observer
    from sim.loop.runner import ClosedLoop, RunOptions, write_summary

    class Probe(Observer):
        """Keeps a few floats per frame: time, IoU, lost flag, altitude, target in frame."""

        def __init__(self) -> None:
            self.t, self.iou, self.lost, self.z, self.in_frame, self.events = [], [], [], [], [], []

        def on_frame(self, row, image, result) -> None:
            self.t.append(row.t)
            self.iou.append(float(overlaps(row.track_box[None], row.truth_box[None])[0]) if row.tracked
                            else math.nan)
            self.lost.append(row.lost)
            self.z.append(float(row.uav_pos[2]))
            self.in_frame.append(row.in_frame)

        def on_event(self, event: dict) -> None:
            self.events.append(event)

    cfg = load_scene(scene, {**STRESS_SCENES[scene], "seed": seed})
    probe = Probe()
    run_dir = None if out is None else Path(out) / f"{scene}-{tracker}-{seed}"
    loop = ClosedLoop(cfg, RunOptions(tracker=tracker, duration_s=duration), observer=probe,
                      frames_csv=None if run_dir is None else run_dir / "frames.csv")
    rec = loop.run()
    if run_dir is not None:
        write_summary(rec, run_dir)
    t = np.asarray(probe.t)
    scores = score_run(t, np.asarray(probe.iou, float), np.asarray(probe.lost, bool), probe.events)
    return {"scene": scene, "tracker": tracker, "seed": seed, "frames": len(t), "error": rec.error,
            "struck": rec.strike["what"] if rec.strike is not None else None,
            "min_z": min(probe.z) if probe.z else math.nan,
            "in_frame": float(np.mean(probe.in_frame)) if probe.in_frame else math.nan,
            "wall_s": rec.wall_seconds, **scores}


def _fmt(v: float, spec: str = ".2f") -> str:
    return "never" if v == math.inf else ("-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec))


def run_line(r: dict) -> str:
    after = ",".join(_fmt(x["declared_after"]) for x in r["real_losses"]) or "-"
    fa = ",".join(f"{x['t']:.2f}({x['reason']})" for x in r["false_alarms"]) or "0"
    fr = ",".join(f"{x['t']:.2f}" for x in r["false_recoveries"]) or "0"
    return (f"{r['scene']:16s} {r['tracker']:9s} {r['seed']:4d} {r['frames']:6d} {r['in_frame']:6.2f} "
            f"{r['losses']:4d}/{r['recoveries']:<3d} {after:>18s} {fa:>10s} {fr:>8s} {_fmt(r['min_z']):>6s} "
            f"{r['wall_s']:6.0f}  {r['error'] or ''}")


RUN_HEADER = (f"{'scene':16s} {'tracker':9s} {'seed':>4s} {'frames':>6s} {'inframe':>6s} {'lost/rec':>8s} "
              f"{'declared after s':>18s} {'false al':>10s} {'false rc':>8s} {'min z':>6s} {'wall s':>6s}  error")


def table(rows: list[dict]) -> tuple[str, bool]:
    """The markdown table per scene and tracker (seeds pooled), and whether every target is met."""
    lines = ["| scene | tracker | real losses: declared after (s) | false alarms | false recoveries | lowest altitude (m) "
             "| struck | recoveries (on target) |", "|---|---|---|---|---|---|---|---|"]
    ok = True
    for scene in dict.fromkeys(r["scene"] for r in rows):
        for tracker in dict.fromkeys(r["tracker"] for r in rows if r["scene"] == scene):
            rs = sorted((r for r in rows if r["scene"] == scene and r["tracker"] == tracker), key=lambda r: r["seed"])
            after = [x["declared_after"] for r in rs for x in r["real_losses"]]
            fa = sum(len(r["false_alarms"]) for r in rs)
            fr = sum(len(r["false_recoveries"]) for r in rs)
            low = min(r["min_z"] for r in rs)
            errors = [r["error"] for r in rs if r["error"]]
            struck = sum(r.get("struck") is not None for r in rs)  # runs that ended in a strike (their error says what)
            ok &= all(a <= TARGET_DECLARED_S for a in after) and not fa and not fr and low >= FLOOR_M and not errors
            within = sum(a <= TARGET_DECLARED_S for a in after)
            lost_txt = (f"{len(after)}, {within} within {TARGET_DECLARED_S:g} s: max {_fmt(max(after))}, "
                        f"median {_fmt(float(np.median(after)))}" if after else "none")
            rec = sum(r["recoveries"] for r in rs)
            on = sum(r.get("recoveries_on_target", 0) for r in rs)
            lines.append(f"| `{scene}` | `{tracker}` | {lost_txt} | {fa} | {fr} | {low:.1f}"
                         f"{' (' + '; '.join(errors) + ')' if errors else ''} | {struck} | {rec} ({on}) |")
    return "\n".join(lines), ok


def _worker_init(parent_pid: int) -> None:
    from sim.lifecycle import die_with_parent

    die_with_parent(parent_pid)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(STRESS_SCENES))
    parser.add_argument("--trackers", default=",".join(TRACKERS))
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--duration", type=float, default=15.0, help="seconds per run")
    parser.add_argument("--workers", type=int, default=1, help="runs at once (each also starts a tracker process)")
    parser.add_argument("--json", default=None, help="write every run's scores here")
    parser.add_argument("--out", default=None, help="keep each run's frames.csv and summary.json under this folder")
    parser.add_argument("--table", default=None, help="print the table of an earlier --json file and exit")
    args = parser.parse_args()
    if args.table:
        rows = json.loads(Path(args.table).read_text())
    else:
        scenes = args.scenes.split(",")
        unknown = [s for s in scenes if s not in STRESS_SCENES]
        if unknown:
            print(f"loss_detection: --scenes: {', '.join(unknown)} not a stress scene ({', '.join(STRESS_SCENES)})",
                  file=sys.stderr)
            return 2
        cases = [(s, tr, int(seed), args.duration, args.out) for s in scenes for tr in args.trackers.split(",")
                 for seed in args.seeds.split(",")]
        rows = []
        print(RUN_HEADER, flush=True)

        def done(r: dict) -> None:
            rows.append(r)
            print(run_line(r), flush=True)
            if args.json:  # after every run: an interrupted grid keeps what it finished
                Path(args.json).write_text(json.dumps(rows, indent=1))

        if args.workers <= 1:
            for case in cases:
                done(run_case(*case))
        else:
            with cf.ProcessPoolExecutor(max_workers=args.workers, mp_context=mp.get_context("spawn"),
                                        initializer=_worker_init, initargs=(os.getpid(),)) as pool:
                for fut in cf.as_completed([pool.submit(run_case, *case) for case in cases]):
                    done(fut.result())
        order = {c[:3]: i for i, c in enumerate(cases)}
        rows.sort(key=lambda r: order[(r["scene"], r["tracker"], r["seed"])])
    text, ok = table(rows)
    print()
    print(text)
    print(f"\ntargets (every real loss declared within {TARGET_DECLARED_S} s, no false alarm, no false recovery, "
          f"nothing below {FLOOR_M} m, no crash, nothing struck): {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
