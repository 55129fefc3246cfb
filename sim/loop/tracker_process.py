"""The tracker seam of the loop: track in-process, or in a child process while the next frame renders.

Both implementations take frames through ``submit`` and hand results back
through ``collect`` in submission order, so the loop runs one code path and
only chooses which object it builds:

- :class:`InlineTracker` runs the tracker at ``submit`` in this process;
- :class:`TrackerProcess` copies the frame into a shared-memory ring slot and
  lets a child process (started with ``spawn``; MuJoCo/EGL state must never be
  forked) run a tracker built from its spec (:mod:`tracker.specs`: a built-in
  name, an entry point or ``module:attr``), while this process renders the
  next frame. Results come back pickled through a pipe: the same floats, bit
  for bit, as the in-process tracker gives on the same frames.

Both seams also turn each result's score into the flight stack's 0-1
confidence where the tracker object lives (:func:`with_confidence`), so the
result reaches the loop with ``TrackResult.confidence`` filled in, and both
expose the tracker's ``confidence_is_evidence`` (:mod:`tracker.confidence`).

Errors keep their type across the boundary: a ``TrackerInputError`` raised in
the child is raised by ``collect`` as a ``TrackerInputError`` with the same
message (the child's traceback chained as the cause). Tracker errors of both
implementations surface at the ``collect`` of the frame that caused them,
never at ``submit``. A child that dies or hangs gives a ``RuntimeError`` that
names the tracker; ``close()`` (also run by the context manager, by garbage
collection and at interpreter exit) always ends the child and unlinks the
shared memory, and a child whose parent is killed dies with it
(:func:`sim.lifecycle.die_with_parent`).

Neither seam takes the ground truth: ``submit`` has no truth argument, so a
tracker cannot receive the answer whatever attributes it defines. The
ground-truth oracle is a separate, internal seam (:class:`sim.loop.oracle.Oracle`).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import os
import pickle
import secrets
import signal
import sys
import threading
import time
import traceback
import warnings
import weakref
from collections import deque
from dataclasses import dataclass
from multiprocessing import shared_memory
from multiprocessing.connection import wait as wait_for_any

import numpy as np

from sim.process_exit import exit_text
from tracker.confidence import confidence_is_evidence, confidence_of
from tracker.errors import TrackerInputError
from tracker.frames import FrameGuard
from tracker.result import TrackResult

# Thread pools a child must not start: the loop's own process needs the other core.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                     "NUMBA_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}
SHM_PREFIX = "uavtrack"  # shared-memory names: <prefix>-<pid>-<token>-<slot> (in /dev/shm; short for macOS' 31 chars)


def pipeline_depth(latency_s: float, camera_hz: int, control_hz: int) -> int:
    """How many frames later the loop first needs a frame's tracking result.

    The loop makes a result of the frame exposed at ``t`` available to the
    control step at the first ``t + j / control_hz >= t + latency_s``; that
    control step belongs to frame ``j // (control_hz // camera_hz)`` frames
    later. Collecting the result of frame ``k - depth`` at frame ``k`` is
    therefore never too late, and it is the latest collect that is not.

    Parameters
    ----------
    latency_s : float
        Scene latency from exposure to the result reaching the controllers, s (>= 0).
    camera_hz, control_hz : int
        Frame and control rates, Hz; ``control_hz`` is a multiple of ``camera_hz``.

    Returns
    -------
    int
        0 for a zero latency (collect right after submit), 1 for one frame (33 ms at 30 Hz), ...
    """
    if not (latency_s >= 0 and math.isfinite(latency_s)):
        raise ValueError(f"latency must be a finite number >= 0 s, got {latency_s!r}")
    if camera_hz <= 0 or control_hz % camera_hz:
        raise ValueError(f"control rate {control_hz} Hz is not a multiple of the camera rate {camera_hz} Hz")
    first_step = math.ceil(latency_s * control_hz - 1e-6)  # the loop compares times with a 1e-9 s tolerance
    return max(first_step, 0) // (control_hz // camera_hz)


@dataclass(frozen=True, kw_only=True)
class TrackerProcessConfig:
    """How a :class:`TrackerProcess` runs its child."""

    slots: int = 2  # frame buffers in the shared-memory ring = most frames submitted and not yet collected
    warm_up: bool = True  # track a synthetic sequence in the child at start, so JIT compiles before frame 0
    startup_timeout_s: float = 300.0  # longest wait for the child to import, build its tracker and warm up, s
    frame_timeout_s: float = 60.0  # longest wait for one frame's result from a live child, s
    close_timeout_s: float = 5.0  # wait for a clean exit before SIGKILL, s

    def __post_init__(self) -> None:
        if self.slots < 1:
            raise ValueError(f"slots must be >= 1, got {self.slots}")
        for name in ("startup_timeout_s", "frame_timeout_s", "close_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


def with_confidence(tracker, result: TrackResult) -> TrackResult:
    """``result`` with ``confidence`` set from its score by ``tracker``'s own mapping (:func:`confidence_of`)."""
    return dataclasses.replace(result, confidence=confidence_of(tracker, result.score))


# ---------------------------------------------------------------------------------------------- in-process


class InlineTracker:
    """The seam around a tracker object that runs in this process.

    The tracker runs inside :meth:`submit`, so the frame buffer may be reused
    as soon as ``submit`` returns (the same contract as
    :class:`TrackerProcess`). Its result, or the exception it raised, waits for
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
            raise RuntimeError(f"tracker {self.name!r} is closed")
        t0 = time.perf_counter()
        try:
            result = self.tracker.initialize(frame, init_box) if init_box is not None else self.tracker.update(frame)
            result = with_confidence(self.tracker, result)
        except Exception as exc:  # noqa: BLE001 - raised at the matching collect, like the child's
            self._done.append((k, None, time.perf_counter() - t0, exc))
            return
        self._done.append((k, result, time.perf_counter() - t0, None))

    def collect(self, timeout_s: float | None = None) -> tuple[TrackResult, float]:
        """The oldest submitted frame's result and the tracker's compute time, s.

        ``timeout_s`` is accepted for symmetry with :meth:`TrackerProcess.collect`;
        the result is always ready here.

        Raises
        ------
        Exception
            Whatever the tracker raised on that frame.
        RuntimeError
            If nothing was submitted.
        """
        if not self._done:
            raise RuntimeError(f"collect() on tracker {self.name!r} with no frame submitted")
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


# ---------------------------------------------------------------------------------------------- warm-up


def warm_up_frames(frame_shape: tuple[int, ...], n_frames: int = 3):
    """A short synthetic sequence: a textured square moving 2 px per frame over a checkerboard.

    Returns
    -------
    frames : list of ndarray, ``frame_shape`` uint8
    box : tuple of float
        (x, y, w, h) of the square in the first frame, 1-based px.
    """
    h, w = frame_shape[:2]
    yy, xx = np.indices((h, w))
    background = (((yy // 8 + xx // 8) % 2) * 120 + 40).astype(np.uint8)
    side = max(min(h, w) // 6, 8)
    target = ((np.add.outer(np.arange(side), np.arange(side)) * 7) % 200 + 30).astype(np.uint8)
    frames = []
    for k in range(n_frames):
        img = background.copy()
        y0, x0 = h // 2 - side // 2 + k, w // 2 - side // 2 + 2 * k
        img[y0:y0 + side, x0:x0 + side] = target
        if len(frame_shape) == 3:
            channels = np.stack([img, np.roll(img, 3, axis=1), 255 - img], axis=-1)  # colour, so CN runs too
            img = np.ascontiguousarray(channels[..., :frame_shape[2]])
        frames.append(img)
    x0, y0 = w // 2 - side // 2, h // 2 - side // 2
    return frames, (x0 + 1.0, y0 + 1.0, float(side), float(side))


def warm_up_tracker(spec: str, frame_shape: tuple[int, ...], **tracker_kwargs) -> float:
    """Run a throwaway tracker ``spec`` on :func:`warm_up_frames` so that JIT compilation happens now.

    The tracker that then tracks the real frames is a different instance, so
    its results do not depend on whether this ran.

    Returns
    -------
    float
        Seconds it took.
    """
    from tracker.specs import build as build_tracker

    t0 = time.perf_counter()
    tracker = build_tracker(spec, **tracker_kwargs)
    if hasattr(tracker, "diagnostics"):
        tracker.diagnostics = True  # compile the consistency-map path too
    frames, box = warm_up_frames(frame_shape)
    tracker.initialize(frames[0], box)
    for frame in frames[1:]:
        tracker.update(frame)
    return time.perf_counter() - t0


# ---------------------------------------------------------------------------------------------- child process


@dataclass(frozen=True, kw_only=True)
class _ChildSpec:
    name: str
    tracker_kwargs: dict
    frame_shape: tuple[int, ...]
    shm_names: tuple[str, ...]
    parent_pid: int
    warm_up: bool


class _RemoteTraceback(Exception):
    """The child's traceback, chained as the cause of an exception re-raised in the parent."""

    def __str__(self) -> str:
        return self.args[0]


def _pack_exception(exc: BaseException) -> dict:
    try:
        blob = pickle.dumps(exc)
        pickle.loads(blob)  # an exception that pickles but cannot be rebuilt is sent by name
    except Exception:  # noqa: BLE001
        blob = None
    return {"pickle": blob, "type": f"{type(exc).__module__}.{type(exc).__qualname__}", "message": str(exc),
            "traceback": "".join(traceback.format_exception(exc))}


def _unpack_exception(packed: dict) -> BaseException:
    exc: BaseException | None = None
    if packed["pickle"] is not None:
        try:
            exc = pickle.loads(packed["pickle"])
        except Exception:  # noqa: BLE001
            exc = None
    if exc is None:
        exc = RuntimeError(f"{packed['type']}: {packed['message']}")
    exc.__cause__ = _RemoteTraceback(f"\n(in the tracker process)\n{packed['traceback']}")
    return exc


def _attach_untracked(name: str) -> shared_memory.SharedMemory:
    """Attach to the parent's segment without registering it with a resource tracker.

    Before Python 3.13 attaching registers the segment too (bpo-39959), so a
    child with its own tracker would unlink the parent's memory when it exits.
    The parent alone owns the segment's lifetime.
    """
    if sys.version_info >= (3, 13):
        return shared_memory.SharedMemory(name=name, track=False)
    from multiprocessing import resource_tracker

    register = resource_tracker.register
    resource_tracker.register = lambda *args, **kwargs: None
    try:
        return shared_memory.SharedMemory(name=name)
    finally:
        resource_tracker.register = register


def _caught(records) -> list[tuple[type, str]]:
    return [(r.category, str(r.message)) for r in records]


def _child_main(conn, spec: _ChildSpec) -> None:
    """The child's loop: build the tracker, say ready, then track frames until told to close."""
    from sim.lifecycle import die_with_parent

    die_with_parent(spec.parent_pid)
    # Ctrl-C and SIGTERM reach the whole process group; the parent decides when this child ends.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    t_entry = time.monotonic()
    import cv2

    cv2.setNumThreads(1)
    from tracker.specs import build as build_tracker

    segments: list[shared_memory.SharedMemory] = []
    try:
        with warnings.catch_warnings(record=True) as records:
            segments += [_attach_untracked(n) for n in spec.shm_names]
            views = [np.ndarray(spec.frame_shape, np.uint8, buffer=s.buf) for s in segments]
            t_imported = time.monotonic()
            tracker = build_tracker(spec.name, **spec.tracker_kwargs)
            t_built = time.monotonic()
            if spec.warm_up:
                try:
                    warm_up_tracker(spec.name, spec.frame_shape, **spec.tracker_kwargs)
                except Exception as exc:  # noqa: BLE001 - only the first frame gets slower
                    warnings.warn(f"tracker {spec.name!r} warm-up failed ({type(exc).__name__}: {exc}); "
                                  "the first frame includes JIT compilation", RuntimeWarning)
            t_warm = time.monotonic()
    except Exception as exc:  # noqa: BLE001 - the parent re-raises it
        conn.send(("fatal", _pack_exception(exc), _caught(records)))
        conn.close()
        return
    conn.send(("ready", {
        "pid": os.getpid(), "name": getattr(tracker, "name", spec.name),
        "deterministic": getattr(tracker, "deterministic", True),
        "features": list(getattr(tracker, "features", [])),
        "confidence_is_evidence": confidence_is_evidence(tracker),
        "entry_monotonic": t_entry, "import_s": t_imported - t_entry, "construct_s": t_built - t_imported,
        "warm_up_s": t_warm - t_built, "ready_monotonic": time.monotonic()}, _caught(records)))
    del records
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent went away
            break
        op = msg[0]
        if op == "close":
            break
        if op == "set":
            _, attr, value = msg
            if hasattr(tracker, attr):
                setattr(tracker, attr, value)
            continue
        _, k, slot, init_box = msg
        frame = views[slot]
        with warnings.catch_warnings(record=True) as records:
            t0 = time.perf_counter()
            try:
                result = tracker.initialize(frame, init_box) if init_box is not None else tracker.update(frame)
                result = with_confidence(tracker, result)
                reply = ("result", k, result, time.perf_counter() - t0, list(getattr(tracker, "features", [])))
            except Exception as exc:  # noqa: BLE001 - re-raised by the parent's collect
                reply = ("error", k, _pack_exception(exc), time.perf_counter() - t0, None)
        try:
            conn.send(reply + (_caught(records),))
        except (BrokenPipeError, OSError):
            break
    del views
    for s in segments:
        s.close()


# ---------------------------------------------------------------------------------------------- parent side


_ENV_LOCK = threading.Lock()


def _start_with_env(proc, env: dict[str, str]) -> None:
    """Start ``proc`` with ``env`` added to the environment it inherits (numpy reads it at import)."""
    with _ENV_LOCK:
        saved = {key: os.environ.get(key) for key in env}
        os.environ.update(env)
        try:
            proc.start()
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value


def _shutdown(proc, conn, segments, timeout_s: float) -> None:
    """End the child (politely, then SIGKILL) and unlink the shared memory; safe to call twice."""
    try:
        if proc.is_alive():
            try:
                conn.send(("close",))
            except (OSError, ValueError):
                pass
            proc.join(timeout_s)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout_s)
    except (AssertionError, ValueError):  # never started / already closed
        pass
    conn.close()
    for segment in segments:
        try:
            segment.unlink()
        except FileNotFoundError:
            pass
        try:
            segment.close()
        except BufferError:  # a frame view is still alive; the mapping goes with it, the name is already gone
            pass
    segments.clear()


class TrackerProcess:
    """The seam around a tracker that runs in a child process, built there from its spec.

    The child starts at construction and builds its tracker (and warms it up)
    while the caller goes on, e.g. builds the world; the first ``submit`` (or
    :meth:`wait_ready`) waits for it.

    Parameters
    ----------
    name : str
        Tracker spec (:mod:`tracker.specs`): built-in name, entry-point name or
        ``package.module:attr``, importable in a fresh interpreter.
    frame_shape : tuple of int
        (H, W, 3) or (H, W) of every frame, px; the ring buffers are this size.
    config : TrackerProcessConfig
    **tracker_kwargs
        Passed to :func:`tracker.specs.build` in the child
        (``params``, ``cn_table``; they must pickle).
    """

    def __init__(self, name: str, frame_shape: tuple[int, ...], config: TrackerProcessConfig = TrackerProcessConfig(),
                 **tracker_kwargs) -> None:
        shape = tuple(int(v) for v in frame_shape)
        if len(shape) not in (2, 3) or min(shape) < 1 or (len(shape) == 3 and shape[2] not in (1, 3)):
            raise ValueError(f"frame_shape must be (H, W) or (H, W, 3) with positive sizes, got {frame_shape!r}")
        self.name = name
        self.frame_shape = shape
        self.config = config
        self._nbytes = int(np.prod(shape))
        self._in_flight: deque[tuple[int, TrackerInputError | None]] = deque()
        self._next_slot = 0
        self._info: dict | None = None
        self._broken: BaseException | None = None
        self._features: list[str] = []
        self._diagnostics = False
        self.startup_wait_s = math.nan  # how long wait_ready blocked the caller, s
        # spawn, never fork: the parent's MuJoCo/EGL state must not reach the child. Not forkserver either: its
        # children are the server's, so PDEATHSIG and the parent-pid watchdog would watch the wrong process.
        ctx = mp.get_context("spawn")
        token = secrets.token_hex(4)
        self._segments: list[shared_memory.SharedMemory] = []
        self._conn = child_conn = None
        try:
            for i in range(config.slots):
                self._segments.append(shared_memory.SharedMemory(
                    name=f"{SHM_PREFIX}-{os.getpid()}-{token}-{i}", create=True, size=self._nbytes))
            self._conn, child_conn = ctx.Pipe(duplex=True)
            spec = _ChildSpec(name=name, tracker_kwargs=dict(tracker_kwargs), frame_shape=shape,
                              shm_names=tuple(s.name for s in self._segments), parent_pid=os.getpid(),
                              warm_up=config.warm_up)
            self._proc = ctx.Process(target=_child_main, args=(child_conn, spec), name=f"tracker-{name}", daemon=True)
            self._t_start = time.monotonic()
            _start_with_env(self._proc, SINGLE_THREAD_ENV)
        except BaseException:
            for conn in (self._conn, child_conn):
                if conn is not None:
                    conn.close()
            for s in self._segments:
                s.close()
                s.unlink()
            raise
        child_conn.close()  # the child has its own copy; ours would keep the pipe open after the child died
        self._finalizer = weakref.finalize(self, _shutdown, self._proc, self._conn, self._segments,
                                           config.close_timeout_s)

    # ------------------------------------------------------------------ state
    @property
    def pid(self) -> int | None:
        return self._proc.pid

    @property
    def shm_names(self) -> tuple[str, ...]:
        """Names of the ring's shared-memory segments (files under /dev/shm on Linux)."""
        return tuple(s.name for s in self._segments)

    @property
    def deterministic(self) -> bool:
        return self.wait_ready()["deterministic"]

    @property
    def features(self) -> list[str]:
        """The tracker's feature names as of the last collected frame (from the handshake before any)."""
        return list(self._features)

    @property
    def confidence_is_evidence(self) -> bool:
        """The child's tracker's ``confidence_is_evidence`` (:mod:`tracker.confidence`)."""
        return self.wait_ready()["confidence_is_evidence"]

    @property
    def diagnostics(self) -> bool:
        return self._diagnostics

    @diagnostics.setter
    def diagnostics(self, on: bool) -> None:
        """Forwarded to the child's tracker; applies to every frame submitted after this."""
        self._check_usable()
        self._diagnostics = bool(on)
        self._send(("set", "diagnostics", self._diagnostics), "setting diagnostics")

    @property
    def pending(self) -> int:
        """Frames submitted and not yet collected."""
        return len(self._in_flight)

    @property
    def startup(self) -> dict[str, float]:
        """Child start-up phases, s: ``spawn_s`` (process start to the child's entry), ``import_s``,
        ``construct_s``, ``warm_up_s``, and ``ready_s`` (construction to the child's ready message)."""
        info = self.wait_ready()
        return {"spawn_s": info["entry_monotonic"] - self._t_start, "import_s": info["import_s"],
                "construct_s": info["construct_s"], "warm_up_s": info["warm_up_s"], "ready_s": info["ready_s"]}

    # ------------------------------------------------------------------ protocol
    def wait_ready(self, timeout_s: float | None = None) -> dict:
        """Block until the child has built its tracker; returns its handshake.

        Raises
        ------
        Exception
            What building the tracker raised in the child (e.g. ``TrackerUnavailableError``), same type and message.
        RuntimeError
            If the child died or did not get ready within ``timeout_s`` (default ``config.startup_timeout_s``).
        """
        if self._info is not None:
            return self._info
        self._check_usable()
        t0 = time.monotonic()
        msg = self._receive(self.config.startup_timeout_s if timeout_s is None else timeout_s, "starting up")
        self.startup_wait_s = time.monotonic() - t0
        if msg[0] == "fatal":
            _, packed, caught = msg
            self._reissue(caught)
            exc = _unpack_exception(packed)
            self._broken = exc
            self.close()
            raise exc
        _, info, caught = msg
        self._reissue(caught)
        info["ready_s"] = info["ready_monotonic"] - self._t_start
        self._info = info
        self._features = info["features"]
        return info

    def submit(self, k: int, frame: np.ndarray, init_box=None) -> None:
        """Copy frame ``k`` into the next ring slot and have the child track it.

        Returns as soon as the frame is copied: ``frame`` may be overwritten
        then. Tracker errors (including a frame the ring cannot take) are
        raised by the matching :meth:`collect`.

        Parameters
        ----------
        k : int
            Frame index, for messages.
        frame : ndarray, ``frame_shape`` uint8
        init_box : sequence of 4 float, optional
            (x, y, w, h), 1-based px: (re)initialize on this frame.

        Raises
        ------
        RuntimeError
            If ``config.slots`` frames are already in flight, the tracker is closed, or the child is gone.
        """
        self._check_usable()
        if len(self._in_flight) >= self.config.slots:
            raise RuntimeError(f"tracker process {self.name!r} already has {len(self._in_flight)} frames in flight "
                               f"(its ring has {self.config.slots} slots); collect() before submitting frame {k}")
        self.wait_ready()
        try:
            FrameGuard.check_one(frame)
            if frame.shape != self.frame_shape:
                raise TrackerInputError(f"frame {k} has shape {frame.shape}; the tracker process was set up for "
                                        f"{self.frame_shape}")
        except TrackerInputError as exc:
            self._in_flight.append((k, exc))
            return
        slot = self._next_slot
        np.copyto(np.ndarray(self.frame_shape, np.uint8, buffer=self._segments[slot].buf), frame)
        self._send(("frame", k, slot, init_box), f"sending frame {k}")
        self._in_flight.append((k, None))
        self._next_slot = (slot + 1) % self.config.slots

    def collect(self, timeout_s: float | None = None) -> tuple[TrackResult, float]:
        """The oldest submitted frame's result and the tracker's compute time in the child, s.

        Parameters
        ----------
        timeout_s : float, optional
            Longest wait for a live child, s (default ``config.frame_timeout_s``).

        Raises
        ------
        Exception
            What the tracker raised on that frame in the child, same type and message.
        RuntimeError
            If nothing was submitted, or the child died or timed out (the tracker is unusable then).
        """
        self._check_usable()
        if not self._in_flight:
            raise RuntimeError(f"collect() on tracker process {self.name!r} with no frame submitted")
        k, refused = self._in_flight.popleft()
        if refused is not None:
            raise refused
        msg = self._receive(self.config.frame_timeout_s if timeout_s is None else timeout_s, f"tracking frame {k}")
        kind, k_done, payload, seconds, features, caught = msg
        if k_done != k:  # cannot happen with one caller; if it does, no later result can be trusted
            self._fail(f"answered frame {k_done} when frame {k} was expected")
        self._reissue(caught)
        if kind == "error":
            raise _unpack_exception(payload)
        self._features = features
        return payload, seconds

    def close(self) -> None:
        """End the child and unlink the shared memory (idempotent)."""
        self._in_flight.clear()
        self._finalizer()

    def __enter__(self) -> "TrackerProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if not self._finalizer.alive else exit_text(self._proc.exitcode)
        return f"TrackerProcess({self.name!r}, pid={self.pid}, {state}, {len(self._in_flight)} in flight)"

    # ------------------------------------------------------------------ helpers
    def _check_usable(self) -> None:
        if self._broken is not None:
            raise RuntimeError(f"tracker process {self.name!r} is unusable: {self._broken}") from self._broken
        if not self._finalizer.alive:
            raise RuntimeError(f"tracker process {self.name!r} is closed")

    def _send(self, msg: tuple, doing: str) -> None:
        try:
            self._conn.send(msg)
        except (BrokenPipeError, ConnectionResetError, OSError):
            self._proc.join(1.0)
            self._fail(f"died ({exit_text(self._proc.exitcode)}) before {doing}")

    def _receive(self, timeout_s: float, doing: str) -> tuple:
        """The child's next message; a dead or silent child becomes a RuntimeError, never a hang."""
        deadline = time.monotonic() + timeout_s
        while True:
            if self._conn.poll(0):
                try:
                    return self._conn.recv()
                except (EOFError, OSError):
                    self._proc.join(1.0)
                    self._fail(f"died ({exit_text(self._proc.exitcode)}) while {doing}")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._fail(f"gave no answer within {timeout_s:g} s while {doing}")
            ready = wait_for_any([self._conn, self._proc.sentinel], timeout=remaining)
            if self._proc.sentinel in ready and not self._conn.poll(0):
                self._proc.join(1.0)
                self._fail(f"died ({exit_text(self._proc.exitcode)}) while {doing}")

    def _fail(self, what: str):
        self._broken = RuntimeError(f"tracker process for {self.name!r} (pid {self.pid}) {what}")
        self.close()
        raise self._broken

    @staticmethod
    def _reissue(caught: list[tuple[type, str]]) -> None:
        for category, message in caught:
            warnings.warn(message, category, stacklevel=3)
