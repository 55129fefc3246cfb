"""The tracker seam: what the loop hands a tracker and gets back, wherever the tracker runs.

Both implementations take frames through ``submit`` and hand results back
through ``collect`` in submission order, so the loop runs one code path and
only chooses which object it builds (:func:`open_seam`, used by the closed
loop, the cost calibration and the Gymnasium env):

- :class:`InlineTracker` runs a built-in tracker at ``submit`` in this
  process (built-ins may, for speed: they are this project's code);
- :class:`sim.loop.tracker_process.TrackerProcess` runs a tracker built from
  its spec in a child process of its own, pipelined (it tracks while this
  process renders the next frame) or synchronous.

A user's tracker (an entry point or a module spec) always runs in a
``TrackerProcess``, in every command (:func:`open_seam`;
:class:`sim.loop.tracker_process.ProcessTracker` for the offline benchmark):
none of its code, not even its module's import, runs in the process that
holds the ground truth. Only frames, the first box (and the ``diagnostics``
flag) cross to it; only plain data comes back. That process keeps the user's
rights: it can still read files on disk (the annotations among them) and
``/proc``, as ``docs/notes/plugins.md`` sets out.

Both seams hand the tracker a read-only frame, turn each result's score into
the flight stack's 0-1 confidence where the tracker object lives
(:func:`with_confidence`), so the result reaches the loop with
``TrackResult.confidence`` filled in, and expose the tracker's
``confidence_is_evidence`` (:mod:`tracker.confidence`). Both refuse a result
that is not a ``TrackResult`` of 4 numbers and a score
(:func:`tracker.result.checked_result`) as a ``MalformedResult``. Tracker
errors surface at the ``collect`` of the frame that caused them, never at
``submit``, with the tracker's own exception type; :func:`tracker_failure`
names such a failure in one line. A misuse of the seam itself is a
:class:`SeamError`.

Neither seam takes the ground truth: ``submit`` has no truth argument. The
ground-truth oracle is a separate, internal seam (:class:`sim.loop.oracle.Oracle`).
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque

import numpy as np

from tracker import errors as tracker_errors
from tracker.confidence import confidence_is_evidence, confidence_of
from tracker.errors import TrackerFailed
from tracker.result import TrackResult, checked_result


class SeamError(RuntimeError):
    """The seam itself was misused (collect with nothing submitted, a full ring, a closed seam): the caller's bug."""


def with_confidence(tracker, result: TrackResult) -> TrackResult:
    """``result`` with ``confidence`` set from its score by ``tracker``'s own mapping (:func:`confidence_of`)."""
    return dataclasses.replace(result, confidence=confidence_of(tracker, result.score))


def track_one(tracker, frame: np.ndarray, init_box=None) -> TrackResult:
    """One call of ``tracker`` (``initialize`` when ``init_box`` is given, else ``update``), checked, with its confidence.

    Raises
    ------
    MalformedResult
        The call returned something that is not a usable ``TrackResult``.
    Exception
        Whatever the tracker's ``initialize``, ``update`` or ``confidence`` raised.
    """
    if init_box is not None:
        return with_confidence(tracker, checked_result(tracker.initialize(frame, init_box), "initialize"))
    return with_confidence(tracker, checked_result(tracker.update(frame), "update"))


class InlineTracker:
    """The seam around a tracker object that runs in this process.

    The tracker runs inside :meth:`submit`, so the frame buffer may be reused
    as soon as ``submit`` returns (the same contract as
    :class:`~sim.loop.tracker_process.TrackerProcess`). Its result, or the exception it raised, waits for
    the matching :meth:`collect`.

    Parameters
    ----------
    tracker : object
        A :class:`tracker.protocol.Tracker`: ``initialize(frame, box) -> TrackResult``
        and ``update(frame) -> TrackResult``.
    spec : str, optional
        The spec it was built from (its name when the tracker has none).
    """

    def __init__(self, tracker, spec: str | None = None) -> None:
        self.tracker = tracker
        self._spec = spec
        self._done: deque[tuple[int, TrackResult | None, float, BaseException | None]] = deque()
        self._closed = False

    @classmethod
    def create(cls, spec: str, **tracker_kwargs) -> "InlineTracker":
        """Build tracker ``spec`` with :func:`tracker.specs.build` (same kwargs)."""
        from tracker.specs import build as build_tracker

        return cls(build_tracker(spec, **tracker_kwargs), spec=spec)

    @property
    def name(self) -> str:
        """The tracker's ``name``, else the spec it was built from."""
        return str(getattr(self.tracker, "name", None) or self._spec or type(self.tracker).__name__)

    @property
    def deterministic(self) -> bool:
        return getattr(self.tracker, "deterministic", True)

    @property
    def features(self) -> list[str]:
        return list(getattr(self.tracker, "features", []))

    @property
    def confidence_is_evidence(self) -> bool:
        return confidence_is_evidence(self.tracker)

    @property
    def diagnostics(self) -> bool:
        return bool(getattr(self.tracker, "diagnostics", False))

    @diagnostics.setter
    def diagnostics(self, on: bool) -> None:
        if hasattr(self.tracker, "diagnostics"):
            self.tracker.diagnostics = bool(on)

    @property
    def pending(self) -> int:
        """Frames submitted and not yet collected."""
        return len(self._done)

    def wait_ready(self, timeout_s: float | None = None) -> dict:
        """Nothing to wait for: the tracker was built in this process (the seams' common start)."""
        return {"name": self.name}

    def submit(self, k: int, frame: np.ndarray, init_box=None) -> None:
        """Track frame ``k`` now (``initialize`` when ``init_box`` is given, else ``update``).

        Parameters
        ----------
        k : int
            Frame index, for messages.
        frame : ndarray, (H, W, 3) or (H, W) uint8
        init_box : sequence of 4 float, optional
            (x, y, w, h), 1-based px: (re)initialize on this frame.
        """
        if self._closed:
            raise SeamError(f"tracker {self.name!r} is closed")
        view = frame.view()
        view.flags.writeable = False  # the buffer is the log's and the next frame's: a tracker only reads it
        t0 = time.perf_counter()
        try:
            result = track_one(self.tracker, view, init_box)
        except Exception as exc:  # noqa: BLE001 - raised at the matching collect, like the child's
            self._done.append((k, None, time.perf_counter() - t0, exc))
            return
        self._done.append((k, result, time.perf_counter() - t0, None))

    def collect(self, timeout_s: float | None = None) -> tuple[TrackResult, float]:
        """The oldest submitted frame's result and the tracker's compute time, s.

        ``timeout_s`` is accepted for symmetry with :meth:`~sim.loop.tracker_process.TrackerProcess.collect`;
        the result is always ready here.

        Raises
        ------
        Exception
            Whatever the tracker raised on that frame (``MalformedResult`` for a result that is not one).
        SeamError
            If nothing was submitted.
        """
        if not self._done:
            raise SeamError(f"collect() on tracker {self.name!r} with no frame submitted")
        _, result, seconds, exc = self._done.popleft()
        if exc is not None:
            raise exc
        return result, seconds

    def close(self) -> None:
        self._done.clear()
        self._closed = True

    def __enter__(self) -> "InlineTracker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_seam(spec: str, frame_shape: tuple[int, ...], *, pipelined: bool, config=None, **tracker_kwargs):
    """The seam for tracker ``spec``: a user's tracker always in a process of its own, a built-in as asked.

    Parameters
    ----------
    spec : str
        Tracker spec (not ``"oracle"``, which is the loop's own seam).
    frame_shape : tuple of int
        (H, W, 3) or (H, W) of every frame, px.
    pipelined : bool
        Track in a child while the caller goes on. False: a built-in runs in
        this process (:class:`InlineTracker`), and a user's tracker runs in a
        synchronous :class:`~sim.loop.tracker_process.TrackerProcess` (the caller waits while it tracks,
        so the processes never outnumber the cores).
    config : TrackerProcessConfig, optional
        How a child runs (default ``TrackerProcessConfig()``); its
        ``synchronous`` is set from ``pipelined``.
    **tracker_kwargs
        ``cn_table``, ``params``: as :func:`tracker.specs.build`.

    Raises
    ------
    TrackerSpecError
        ``spec`` names nothing (:func:`tracker.specs.classify`); a user's
        module is imported only in its own process.
    """
    from tracker.specs import build as build_tracker
    from tracker.specs import classify, is_isolated

    from .tracker_process import TrackerProcess, TrackerProcessConfig  # it imports this module

    source = classify(spec)
    if pipelined or is_isolated(source):
        config = config if config is not None else TrackerProcessConfig()
        return TrackerProcess(spec, frame_shape, dataclasses.replace(config, synchronous=not pipelined),
                              **tracker_kwargs)
    return InlineTracker(build_tracker(source, **tracker_kwargs), spec=spec)


def tracker_failure(name: str, k: int, exc: BaseException, *, init: bool, t: float | None = None) -> TrackerFailed:
    """What a tracker's failure on frame ``k`` is called, in one line: the tracker, the frame and the reason.

    Parameters
    ----------
    name : str
        The tracker's spec or name.
    k : int
        The frame it failed on.
    exc : BaseException
        What its seam raised: the tracker's own exception (same type as in its
        process), a ``MalformedResult``, or a ``TrackerFailed`` of a dead or
        silent tracker process.
    init : bool
        Whether the frame was an ``initialize``.
    t : float, optional
        The frame's time, s, for the message.
    """
    if isinstance(exc, TrackerFailed):
        reason = exc.reason.replace("\n", " ")
        if exc.frame is not None and exc.tracker == name:
            return exc
    elif isinstance(exc, tracker_errors.MalformedResult):
        reason = str(exc)
    else:
        text = str(exc).strip().splitlines()
        reason = (f"{'initialize' if init else 'update'} raised {type(exc).__name__}"
                  + (f": {text[0]}" if text and text[0] else ""))
    when = f" (t = {t:.3f} s)" if t is not None else ""
    return TrackerFailed(f"tracker {name!r} failed on frame {k}{when}: {reason}", tracker=name, frame=k,
                         reason=reason)
