"""``uavtrack check-tracker SPEC``: try a tracker the way the loop will use it, and report each check by name.

The checks, in order:

- **interface**: the spec resolves and builds; ``initialize`` and ``update``
  return :class:`tracker.result.TrackResult`; which optional members it has;
- **boxes**: on a synthetic sequence (a textured square moving over a
  textured background, then gone), every box is 4 finite numbers with a
  positive size, and the median IoU with the truth while the square is there
  is at least :data:`MIN_MEDIAN_IOU`;
- **determinism**: a second pass, with a freshly built tracker, gives
  bit-identical boxes and scores, unless the tracker declares
  ``deterministic = False``;
- **confidence**: its confidence (its own ``confidence(score)`` or the
  clipped score) is in [0, 1] on every frame, and is reported on target and
  with the target gone (a tracker whose confidence does not drop is flagged:
  the loss check then relies on its gate and plausibility checks alone);
- **spawn**: it builds in a freshly spawned interpreter, as the loop's
  tracker process and every pool worker build it, and gives the same results
  there;
- **speed**: the median time of an ``update``, as frames per second.

A user's tracker (an entry point or a module spec) runs every pass in a
process of its own (:class:`sim.loop.tracker_process.ProcessTracker`), as
the loop runs it, with its time-outs (``--init-timeout``,
``--update-timeout``): a call that dies, raises ``SystemExit`` or hangs fails
the check by name. A built-in runs in this process and is trusted not to hang.

Failures are named; the command exits 1 when any check fails (2 when the
spec names nothing buildable, as everywhere else).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from tracker.benchmark.metrics import overlaps
from tracker.result import TrackResult
from sim.commands.arguments import add_tracker_timeout_options, tracker_config_of
from tracker.specs import TrackerSource, build, is_isolated

NAME = "check-tracker"

MIN_MEDIAN_IOU = 0.5  # a sane tracker follows an unoccluded square on texture at least this well
FRAME_HW = (480, 640)  # the default camera's frame, px
TARGET_SIDE_PX = 48  # the square's side, px
ON_TARGET_FRAMES = 60  # frames with the square (the first initialises)
GONE_FRAMES = 20  # frames after it has left, background only
SPAWN_FRAMES = 10  # frames also tracked in the spawned process
SEPARATION = 0.1  # on-target median confidence must exceed the target-gone median by this, or it is flagged

try:  # the flight stack's own reading of a tracker's confidence, where this tree has it
    from tracker.confidence import confidence_of
except ImportError:  # pragma: no cover - the same rule, until tracker.confidence exists
    def confidence_of(tracker, score: float) -> float:
        """``tracker.confidence(score)`` if it defines one, else ``score`` clipped to [0, 1]; NaN is 0."""
        own = getattr(tracker, "confidence", None)
        if callable(own):
            return float(own(score))
        return 0.0 if not math.isfinite(score) else min(max(float(score), 0.0), 1.0)


def register(subparsers) -> None:
    check = subparsers.add_parser(NAME, help="try a tracker as the loop uses it and report each check")
    check.add_argument("spec", help="built-in name, installed plugin name or package.module:attr")
    check.add_argument("--no-spawn", action="store_true", help="skip building it in a spawned process")
    check.add_argument("--cn-table", help="Color Names .npy for CPCF-family trackers")
    add_tracker_timeout_options(check)


def run(args: argparse.Namespace) -> int:
    source, checks = check_tracker(args.spec, spawn=not args.no_spawn, cn_table=args.cn_table or "auto",
                                   config=tracker_config_of(args))
    print(report(source, checks))
    return 1 if any(c.status == "FAIL" for c in checks) else 0


@dataclass(frozen=True, kw_only=True)
class Check:
    """The outcome of one check."""

    name: str
    status: str  # "ok", "warn" (works, with a caveat) or "FAIL"
    detail: str


@dataclass(kw_only=True)
class _Pass:
    """One pass over the sequence."""

    boxes: np.ndarray  # (N, 4), x, y, w, h, 1-based px; NaN where no valid box
    scores: np.ndarray  # (N,)
    confidences: np.ndarray  # (N,) the flight stack's reading of each score, 0-1 (NaN: no result)
    update_s: list[float] = field(default_factory=list)  # compute time of each update, s
    error: str | None = None  # why the pass stopped early
    malformed: str | None = None  # the first result that is not a TrackResult with a 4-number box


def synthetic_sequence(seed: int = 0) -> tuple[list[np.ndarray], np.ndarray]:
    """A textured square moving on a smooth curve over a textured background, then gone.

    Returns
    -------
    frames : list of ndarray, (480, 640, 3) uint8 BGR
        :data:`ON_TARGET_FRAMES` with the square, then :data:`GONE_FRAMES` without it.
    boxes : ndarray, (ON_TARGET_FRAMES, 4)
        The square's x, y, w, h, 1-based px, on the frames that show it.
    """
    rng = np.random.default_rng(seed)
    h, w = FRAME_HW
    noise = rng.integers(0, 256, (h // 8, w // 8, 3), dtype=np.uint8)
    background = cv2.GaussianBlur(cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC), (0, 0), 3)
    cells = rng.integers(0, 256, (TARGET_SIDE_PX // 6, TARGET_SIDE_PX // 6, 3), dtype=np.uint8)
    square = cv2.resize(cells, (TARGET_SIDE_PX, TARGET_SIDE_PX), interpolation=cv2.INTER_NEAREST)
    frames, boxes = [], []
    for k in range(ON_TARGET_FRAMES):
        phase = 2 * math.pi * k / ON_TARGET_FRAMES  # up to about 5 px per frame
        x0 = int(round(w / 2 - TARGET_SIDE_PX / 2 + 50 * math.sin(phase)))
        y0 = int(round(h / 2 - TARGET_SIDE_PX / 2 + 30 * math.sin(2 * phase)))
        img = background.copy()
        img[y0:y0 + TARGET_SIDE_PX, x0:x0 + TARGET_SIDE_PX] = square
        frames.append(img)
        boxes.append((x0 + 1.0, y0 + 1.0, float(TARGET_SIDE_PX), float(TARGET_SIDE_PX)))
    frames += [background.copy() for _ in range(GONE_FRAMES)]
    return frames, np.asarray(boxes)


def _as_box(result) -> tuple[float, float, float, float] | None:
    """The result's box as 4 floats, or None if it is not a TrackResult with a 4-number box."""
    if not isinstance(result, TrackResult):
        return None
    try:
        box = tuple(float(v) for v in result.box)
        float(result.score)
    except (TypeError, ValueError):
        return None
    return box if len(box) == 4 else None


def _track(tracker, frames: list[np.ndarray], init_box) -> _Pass:
    n = len(frames)
    run = _Pass(boxes=np.full((n, 4), np.nan), scores=np.full(n, np.nan), confidences=np.full(n, np.nan))
    remote = _is_remote(tracker)
    for k, frame in enumerate(frames):
        try:
            t0 = time.perf_counter()
            result = tracker.initialize(frame, tuple(init_box)) if k == 0 else tracker.update(frame)
            if k:
                run.update_s.append(time.perf_counter() - t0)
        except Exception as exc:  # noqa: BLE001 - reported as the failure it is
            run.error = f"{'initialize' if k == 0 else 'update'} on frame {k} raised {type(exc).__name__}: {exc}"
            return run
        box = _as_box(result)
        if box is None:
            run.malformed = run.malformed or (f"{'initialize' if k == 0 else 'update'} returned "
                                              f"{type(result).__name__} {result!r:.80} on frame {k}, not a "
                                              "TrackResult with a 4-number box and a float score")
            continue
        run.boxes[k] = box
        run.scores[k] = float(result.score)
        try:  # a tracker process maps the score where the tracker lives, as the loop's seam does
            run.confidences[k] = result.confidence if remote else confidence_of(tracker, float(result.score))
        except Exception as exc:  # noqa: BLE001 - reported by the confidence check
            run.error = f"confidence on frame {k} raised {type(exc).__name__}: {exc}"
            return run
    return run


def _is_remote(tracker) -> bool:
    from sim.loop.tracker_process import ProcessTracker

    return isinstance(tracker, ProcessTracker)


def _has_confidence(tracker) -> bool:
    return tracker.handshake["has_confidence"] if _is_remote(tracker) else callable(getattr(tracker, "confidence", None))


def _fmt_box(box) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in box) + ")"


def _interface(tracker, first: _Pass) -> Check:
    if first.error is not None:
        return Check(name="interface", status="FAIL", detail=first.error)
    if first.malformed is not None:
        return Check(name="interface", status="FAIL", detail=first.malformed)
    if _is_remote(tracker):
        own = [f"{attr}={value}" for attr, value in tracker.handshake["members"].items()]
    else:
        own = [f"{attr}={getattr(tracker, attr)!r}" for attr in ("name", "deterministic", "features")
               if hasattr(tracker, attr)]
    if _has_confidence(tracker):
        own.append("confidence()")
    return Check(name="interface", status="ok",
                 detail=f"initialize/update return TrackResult; optional members: {', '.join(own) or 'none'}")


def _boxes(first: _Pass, truth: np.ndarray) -> Check:
    on = first.boxes[:len(truth)]
    finite = np.isfinite(on).all(axis=1)
    partial = np.isfinite(first.boxes).any(axis=1) & ~np.isfinite(first.boxes).all(axis=1)
    if partial.any():
        k = int(np.argmax(partial))
        return Check(name="boxes", status="FAIL",
                     detail=f"frame {k}: box {_fmt_box(first.boxes[k])} mixes NaN and numbers")
    bad_size = finite & ~((on[:, 2] > 0) & (on[:, 3] > 0))
    if bad_size.any():
        k = int(np.argmax(bad_size))
        return Check(name="boxes", status="FAIL",
                     detail=f"frame {k}: box {_fmt_box(on[k])} has no positive width and height")
    iou = overlaps(on[1:], truth[1:])
    centre = on[1:, :2] + on[1:, 2:] / 2 - (truth[1:, :2] + truth[1:, 2:] / 2)
    offset = np.nanmean(centre, axis=0) if finite[1:].any() else np.full(2, math.nan)
    detail = (f"{len(truth) - 1} frames: median IoU {np.median(iou):.2f} (min {iou.min():.2f}), "
              f"{int((~finite[1:]).sum())} without a box, mean centre offset ({offset[0]:+.2f}, {offset[1]:+.2f}) px")
    if np.median(iou) < MIN_MEDIAN_IOU:
        return Check(name="boxes", status="FAIL", detail=f"{detail}; a sane tracker keeps median IoU >= "
                                                         f"{MIN_MEDIAN_IOU} here (are boxes x, y, w, h and 1-based?)")
    if np.all(np.abs(offset + 1.0) < 0.3):
        return Check(name="boxes", status="warn", detail=f"{detail}: boxes sit one pixel up-left, as 0-based ones "
                                                         "would; boxes are 1-based (UAV123)")
    return Check(name="boxes", status="ok", detail=detail)


def _determinism(tracker, first: _Pass, second: _Pass) -> Check:
    same = (np.array_equal(first.boxes, second.boxes, equal_nan=True)
            and np.array_equal(first.scores, second.scores, equal_nan=True))
    declared = bool(getattr(tracker, "deterministic", True))
    if same:
        note = "" if declared else " (it declares deterministic = False)"
        return Check(name="determinism", status="ok", detail=f"two passes bit-identical (boxes and scores){note}")
    differ = ~(np.isclose(first.boxes, second.boxes, rtol=0, atol=0, equal_nan=True).all(axis=1)
               & np.isclose(first.scores, second.scores, rtol=0, atol=0, equal_nan=True))
    k = int(np.argmax(differ))
    if not declared:
        return Check(name="determinism", status="ok", detail=f"passes differ from frame {k}, as its "
                                                             "deterministic = False declares (runs are not repeatable)")
    return Check(name="determinism", status="FAIL",
                 detail=f"two passes differ from frame {k} (box {_fmt_box(first.boxes[k])} vs {_fmt_box(second.boxes[k])}); "
                        "set deterministic = False on the tracker if that is expected")


def _confidence(tracker, first: _Pass, n_on: int) -> Check:
    conf = np.nan_to_num(first.confidences[1:], nan=0.0)  # a frame without a result: no evidence
    try:
        at_nan = tracker.handshake["confidence_at_nan"] if _is_remote(tracker) else confidence_of(tracker, math.nan)
        if isinstance(at_nan, str):  # the tracker process's report of what confidence(NaN) raised
            raise RuntimeError(at_nan)
    except Exception as exc:  # noqa: BLE001
        return Check(name="confidence", status="FAIL", detail=f"confidence raised {type(exc).__name__}: {exc}")
    bad = ~((conf >= 0) & (conf <= 1))
    if bad.any() or not 0 <= at_nan <= 1:
        what = f"frame {int(np.argmax(bad)) + 1}: {conf[bad][0]!r}" if bad.any() else f"score NaN: {at_nan!r}"
        return Check(name="confidence", status="FAIL", detail=f"confidence outside [0, 1] ({what})")
    on, gone = float(np.median(conf[:n_on - 1])), float(np.median(conf[n_on + 1:]))  # 2 frames to notice
    how = "its confidence()" if _has_confidence(tracker) else "score clipped to [0, 1]"
    detail = f"median {on:.2f} on target, {gone:.2f} with the target gone ({how})"
    if on < gone + SEPARATION:
        return Check(name="confidence", status="warn",
                     detail=f"{detail}: it does not drop when the target leaves, so the loss check relies on the "
                            "innovation gate and plausibility checks alone" + (
                                "" if _has_confidence(tracker)
                                else "; define confidence(score) if the score is not on [0, 1]"))
    return Check(name="confidence", status="ok", detail=detail)


def _spawned(source: TrackerSource, first: _Pass, frames, init_box, deterministic: bool, cn_table) -> Check:
    from sim.loop.tracker_process import TrackerProcess, TrackerProcessConfig

    config = TrackerProcessConfig(warm_up=False, startup_timeout_s=120.0, init_timeout_s=60.0, update_timeout_s=60.0)
    t0 = time.perf_counter()
    try:
        with TrackerProcess(source.spec, frames[0].shape, config, cn_table=cn_table) as proc:
            proc.wait_ready()
            ready_s = time.perf_counter() - t0
            boxes = []
            for k in range(SPAWN_FRAMES):
                proc.submit(k, frames[k], init_box=tuple(init_box) if k == 0 else None)
                result, _ = proc.collect()
                boxes.append(_as_box(result) or (math.nan,) * 4)
    except Exception as exc:  # noqa: BLE001 - the failure to report
        return Check(name="spawn", status="FAIL", detail=f"cannot run in a spawned process ({type(exc).__name__}: "
                                                         f"{exc}); the loop's tracker process and pool workers "
                                                         "import it afresh: is it importable there?")
    same = np.array_equal(np.asarray(boxes), first.boxes[:SPAWN_FRAMES], equal_nan=True)
    detail = f"built in a fresh interpreter in {ready_s:.1f} s"
    if same:
        return Check(name="spawn", status="ok", detail=f"{detail}; {SPAWN_FRAMES} frames bit-identical to in-process")
    if not deterministic:
        return Check(name="spawn", status="ok", detail=f"{detail}; results differ, as deterministic = False allows")
    return Check(name="spawn", status="FAIL", detail=f"{detail}, but its boxes differ from the in-process ones")


def _speed(first: _Pass, second: _Pass) -> Check:
    times = first.update_s + second.update_s
    if not times:
        return Check(name="speed", status="FAIL", detail="no update completed")
    median = float(np.median(times))
    fps = 1.0 / median if median > 0 else math.inf
    slow = "" if fps >= 30 else "; slower than the 30 Hz camera: --realtime runs skip frames"
    return Check(name="speed", status="ok" if fps >= 30 else "warn",
                 detail=f"median {fps:.0f} fps ({1e3 * median:.2f} ms an update, {FRAME_HW[1]}x{FRAME_HW[0]} frames, "
                        f"{TARGET_SIDE_PX} px target){slow}")


def _open(source: TrackerSource, cn_table, config):
    """The tracker to check: a built-in here, a user's in a process of its own (built now: a spec error is raised)."""
    from sim.loop.tracker_process import ProcessTracker

    if not is_isolated(source):
        return build(source, cn_table=cn_table)
    tracker = ProcessTracker(source.spec, config, cn_table=cn_table)
    try:
        tracker.start(FRAME_HW + (3,))
    except BaseException:
        tracker.close()
        raise
    return tracker


def check_tracker(spec: str, spawn: bool = True, cn_table="auto",
                  config=None) -> tuple[TrackerSource, list[Check]]:
    """Run every check on ``spec``.

    Parameters
    ----------
    config : TrackerProcessConfig, optional
        How a user's tracker's process runs (its time-outs); default :class:`TrackerProcessConfig()`.

    Raises
    ------
    TrackerSpecError, TrackerError
        The spec names nothing buildable (what :func:`tracker.specs.build` raises).
    """
    from sim.loop.tracker_process import TrackerProcessConfig, check_spec

    config = config or TrackerProcessConfig()
    source = check_spec(spec)
    frames, truth = synthetic_sequence()
    tracker = _open(source, cn_table, config)
    again = None
    try:
        first = _track(tracker, frames, truth[0])
        checks = [_interface(tracker, first)]
        if checks[0].status == "FAIL":
            return source, checks
        again = _open(source, cn_table, config)
        return source, _the_rest(source, tracker, first, _track(again, frames, truth[0]), frames, truth, spawn,
                                 cn_table, checks)
    finally:
        for t in (tracker, again):
            if callable(getattr(t, "close", None)):
                t.close()


def _the_rest(source, tracker, first: _Pass, second: _Pass, frames, truth, spawn: bool, cn_table,
              checks: list[Check]) -> list[Check]:
    checks += [_boxes(first, truth), _determinism(tracker, first, second),
               _confidence(tracker, first, len(truth))]
    deterministic = bool(getattr(tracker, "deterministic", True))
    if spawn:
        checks.append(_spawned(source, first, frames, truth[0], deterministic, cn_table))
    checks.append(_speed(first, second))
    return checks


def report(source: TrackerSource, checks: list[Check]) -> str:
    """The printed report: one line per check, then the verdict."""
    lines = [f"check-tracker {source.spec} ({source.kind}: {source.origin})"]
    lines += [f"  {c.name:<12s} {c.status:<4s}  {c.detail}" for c in checks]
    failed = [c.name for c in checks if c.status == "FAIL"]
    lines.append(f"FAILED: {', '.join(failed)}" if failed else "passed" + (
        f" (warnings: {', '.join(c.name for c in checks if c.status == 'warn')})"
        if any(c.status == "warn" for c in checks) else ""))
    return "\n".join(lines)
