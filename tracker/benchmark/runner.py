"""Run trackers over a dataset and write boxes, metrics and plots."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MalformedResult, TrackerFailed
from ..result import checked_result
from ..specs import build as build_tracker
from ..specs import classify as classify_tracker
from .dataset import Sequence, valid_box_mask
from .metrics import SequenceScore, score_sequence


@dataclass(frozen=True)
class TrackerRun:
    """One tracker's pass over one sequence.

    Attributes
    ----------
    boxes : ndarray, shape (N, 4), float64
        x, y, w, h per frame (frame 0 is the init box).
    scores : ndarray, shape (N,), float64
        Per-frame confidence (PSRM for the CPCF family; NaN on frame 0).
    frame_seconds : ndarray, shape (N,), float64
        Tracker wall time per frame, initialisation included (NaN from a failure on).
    failure : TrackerFailed or None
        Why the tracker stopped early (its ``frame`` is the index into the
        frames given); its boxes are NaN from that frame on, failed frames in
        every metric.
    """

    boxes: np.ndarray
    scores: np.ndarray
    frame_seconds: np.ndarray
    failure: TrackerFailed | None = None

    @property
    def fps(self) -> float:
        done = self.frame_seconds[np.isfinite(self.frame_seconds)]
        return float(len(done) / done.sum()) if done.size and done.sum() > 0 else float("nan")


def first_valid_box(gt: np.ndarray) -> int:
    """Index of the first frame whose ground truth can initialise a tracker."""
    ok = np.flatnonzero(valid_box_mask(gt))
    if ok.size == 0:
        raise ValueError("sequence has no valid ground-truth box")
    return int(ok[0])


def run_tracker(tracker, frames: list[np.ndarray], init_box, progress=None, on_frame=None,
                name: str | None = None) -> TrackerRun:
    """Track ``frames`` from ``init_box``; only tracker calls are timed.

    Whatever the tracker's code does wrong (raises, returns something that is
    not a ``TrackResult`` with 4 numbers, its process dies or hangs) ends the
    pass there: the run comes back with ``failure`` set and NaN boxes from
    that frame on, which every metric counts as failed frames.

    Parameters
    ----------
    tracker : object with ``initialize`` and ``update``
    frames : list of ndarray
        Decoded frames.
    init_box : sequence of 4 float
        x, y, w, h on ``frames[0]``.
    progress : callable(int), optional
        Called with 1 after each frame.
    on_frame : callable(int, TrackResult), optional
        Observer of each result (used for logging).
    name : str, optional
        The tracker's spec, for the failure's message.
    """
    n = len(frames)
    boxes = np.full((n, 4), np.nan)
    scores = np.full(n, np.nan)
    seconds = np.full(n, np.nan)
    clock = time.perf_counter
    name = name or str(getattr(tracker, "name", type(tracker).__name__))
    for i, frame in enumerate(frames):
        t0 = clock()
        method = "initialize" if i == 0 else "update"
        try:
            result = tracker.initialize(frame, init_box) if i == 0 else tracker.update(frame)
            result = checked_result(result, method)
        except Exception as exc:  # noqa: BLE001 - the tracker's failure, counted against it
            if isinstance(exc, (TrackerFailed, MalformedResult)):
                reason = getattr(exc, "reason", None) or str(exc)
            else:
                text = str(exc).strip().splitlines()
                reason = f"{method} raised {type(exc).__name__}" + (f": {text[0]}" if text and text[0] else "")
            failure = TrackerFailed(f"tracker {name!r} failed on frame {i}: {reason}", tracker=name, frame=i,
                                    reason=reason)
            if progress is not None:
                progress(n - i)
            return TrackerRun(boxes=boxes, scores=scores, frame_seconds=seconds, failure=failure)
        seconds[i] = clock() - t0
        boxes[i] = result.box
        scores[i] = result.score
        if on_frame is not None:
            on_frame(i, result)
        if progress is not None:
            progress(1)
    return TrackerRun(boxes=boxes, scores=scores, frame_seconds=seconds)


def write_boxes(path: Path, boxes: np.ndarray) -> None:
    """Write boxes as x,y,w,h lines with 3 decimals, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    np.savetxt(tmp, boxes, fmt="%.3f", delimiter=",")
    os.replace(tmp, path)


def _median_ms(seconds: np.ndarray) -> float:
    done = seconds[np.isfinite(seconds)]
    return float(1e3 * np.median(done)) if done.size else float("nan")


def _mean(values) -> float:
    vals = [v for v in values if np.isfinite(v)]
    return float(np.mean(vals)) if vals else float("nan")


def run_benchmark(sequences: list[Sequence], tracker_names: list[str], out_dir: str | Path,
                  cn_table="auto", show_progress: bool = True, log=print, title: str = "UAV123",
                  observer=None, open_tracker=None) -> dict:
    """Evaluate trackers on sequences and write results under ``out_dir``.

    ``tracker_names`` are tracker specs (:mod:`tracker.specs`); all are
    resolved and built before the first frame is read. ``open_tracker(source,
    cn_table)`` builds each one (default :func:`tracker.specs.build`, in this
    process); the ``bench`` command passes one that runs a user's tracker in a
    process of its own (:class:`sim.loop.tracker_process.ProcessTracker`),
    which this package, below ``sim``, cannot name. Trackers with a
    ``close()`` are closed at the end. Writes
    ``<tracker>/<seq>.txt`` (boxes; ``<tracker>`` is the spec as one path
    component, :attr:`tracker.specs.TrackerSource.slug`), ``<tracker>/<seq>_scores.txt``,
    ``metrics.json``, ``timing.json`` and the precision/success plots.
    A tracker that fails on a sequence (:func:`run_tracker`) is scored there
    with the frames from its failure on as failures, its ``failures`` list in
    ``metrics.json`` says where and why, and it goes on with the next
    sequence (a fresh ``initialize``); the other trackers are unaffected.
    Results are written as each sequence finishes, so an interrupted run
    keeps what it produced.

    ``observer`` (optional) gets ``start_sequence(seq, frames, start)``,
    ``on_frame(tracker, index, result)`` and ``close()``: the rerun adapter
    uses it to log the benchmark.

    Returns
    -------
    dict
        The content of ``metrics.json``.
    """
    from tqdm import tqdm

    from .plots import plot_curves

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sources = {name: classify_tracker(name) for name in tracker_names}  # a spec that names nothing fails first
    opener = open_tracker or (lambda source, cn_table: build_tracker(source, cn_table=cn_table))
    trackers = {name: opener(source, cn_table) for name, source in sources.items()}
    scores: dict[str, dict[str, SequenceScore]] = {n: {} for n in tracker_names}
    metrics: dict = {n: {"sequences": {}, "mean": {}, "features": []} for n in tracker_names}
    timing: dict = {"decode": {}, "tracker_fps": {n: {} for n in tracker_names}}

    def write_summaries() -> None:
        for name in tracker_names:
            seqs = metrics[name]["sequences"]
            metrics[name]["mean"] = {k: _mean(s[k] for s in seqs.values()) for k in ("precision", "auc", "fps")}
        for fname, data in (("metrics.json", metrics), ("timing.json", timing)):
            tmp = out / (fname + ".tmp")
            tmp.write_text(json.dumps(data, indent=1))
            os.replace(tmp, out / fname)
        if any(scores.values()):
            plot_curves(scores, out, title)

    for seq in sequences:
        t0 = time.perf_counter()
        frames = seq.load_frames()
        decode_s = time.perf_counter() - t0
        timing["decode"][seq.name] = {"seconds": decode_s, "ms_per_frame": 1e3 * decode_s / len(frames)}
        start = first_valid_box(seq.ground_truth)
        if observer is not None:
            observer.start_sequence(seq, frames, start)
        for name, tracker in trackers.items():
            bar = tqdm(total=len(frames) - start, desc=f"{name:>14s} {seq.name}", unit="fr",
                       disable=not show_progress, leave=True)
            on_frame = None
            if observer is not None:
                on_frame = (lambda n: lambda i, r: observer.on_frame(n, start + i, r))(name)
                if hasattr(tracker, "diagnostics"):
                    tracker.diagnostics = True
            try:
                run = run_tracker(tracker, frames[start:], seq.ground_truth[start], progress=bar.update,
                                  on_frame=on_frame, name=name)
            finally:
                bar.close()
            if run.failure is not None:  # the rest of the sequence counts as failed frames; the bench goes on
                frame = start + run.failure.frame
                where = f"{seq.where(frame)}: tracker {name}"
                metrics[name].setdefault("failures", []).append(
                    {"sequence": seq.name, "frame": frame, "reason": run.failure.reason, "where": where})
                log(f"{name:>14s} {seq.name:>14s}  FAILED on frame {frame}: {run.failure.reason}")
            boxes = np.full((len(frames), 4), np.nan)
            boxes[start:] = run.boxes
            track_scores = np.full(len(frames), np.nan)
            track_scores[start:] = run.scores
            folder = out / sources[name].slug  # a module:attr spec becomes one path component
            write_boxes(folder / f"{seq.name}.txt", boxes)
            np.savetxt(folder / f"{seq.name}_scores.txt", track_scores, fmt="%.6f")
            sc = score_sequence(boxes[start:], seq.ground_truth[start:])
            scores[name][seq.name] = sc
            metrics[name]["features"] = list(getattr(tracker, "features", []))
            metrics[name]["sequences"][seq.name] = {
                "precision": sc.precision, "auc": sc.auc, "fps": run.fps, "frames": sc.frames}
            timing["tracker_fps"][name][seq.name] = {
                "fps": run.fps, "median_frame_ms": _median_ms(run.frame_seconds)}
            log(f"{name:>14s} {seq.name:>14s}  precision {sc.precision:.3f}  auc {sc.auc:.3f}  "
                f"fps {run.fps:6.1f}  features {'+'.join(metrics[name]['features'])}")
        log(f"{'decode':>14s} {seq.name:>14s}  {timing['decode'][seq.name]['ms_per_frame']:.1f} ms/frame (not timed as tracking)")
        write_summaries()
    write_summaries()
    for tracker in trackers.values():
        if callable(getattr(tracker, "close", None)):
            tracker.close()
    if observer is not None:
        observer.close()
    return metrics
