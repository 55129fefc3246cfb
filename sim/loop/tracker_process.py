"""A tracker in a child process of its own: the process seam of :mod:`sim.loop.seam`.

:class:`TrackerProcess` copies each frame into a shared-memory ring slot and
lets a child process (started with ``spawn``; MuJoCo/EGL state must never be
forked) run a tracker built there from its spec (:mod:`tracker.specs`: a
built-in name, an entry point or ``module:attr``). Pipelined, the child
tracks while this process renders the next frame; synchronous
(``TrackerProcessConfig.synchronous``), ``submit`` waits for the answer, for
callers whose processes fill every core already. Results come back through
a pipe: the same floats, bit for bit, as the in-process tracker gives on the
same frames. A restricted unpickler accepts nothing but ``TrackResult``,
numpy arrays and builtin values, so an answer cannot run code here.
:class:`ProcessTracker` puts one behind the plain tracker protocol (for the
offline benchmark and ``check-tracker``), and :func:`probe_tracker` /
:func:`check_spec` resolve a user's spec in a spawned process, never here.

Errors keep their type across the boundary: a ``TrackerInputError`` raised in
the child is raised by ``collect`` as a ``TrackerInputError`` with the same
message (the child's traceback chained as the cause). A child that dies, or
gives no answer within its time-out (``initialize`` 60 s, ``update`` 10 s by
default), gives a :class:`tracker.errors.TrackerFailed` that names the
tracker. While a wait is on, a SIGINT or SIGTERM
(:func:`sim.signals.stop_requested`) gives the child :data:`STOP_WAIT_S` to
answer, then ends it and raises ``KeyboardInterrupt``. ``close()`` (also run by
the context manager, by garbage collection and at interpreter exit) always
ends the child and unlinks the shared memory, and a child whose parent is
killed dies with it (:func:`sim.lifecycle.die_with_parent`).
"""

from __future__ import annotations

import builtins
import dataclasses
import io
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
from sim.signals import stop_requested
from tracker import errors as tracker_errors
from tracker.confidence import confidence_is_evidence, confidence_of
from tracker.errors import TrackerFailed, TrackerInputError
from tracker.frames import FrameGuard
from tracker.result import TrackResult, checked_result

from .seam import SeamError, track_one
from .warm_up import warm_up_tracker

# Thread pools a child must not start: the loop's own process needs the other core.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                     "NUMBA_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}
SHM_PREFIX = "uavtrack"  # shared-memory names: <prefix>-<pid>-<token>-<slot> (in /dev/shm; short for macOS' 31 chars)
STOP_WAIT_S = 1.0  # after a stop signal, how long a wait still gives the child to answer before ending it, s
POLL_S = 0.2  # longest sleep between checks for a stop signal while waiting for the child, s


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
    synchronous: bool = False  # submit waits for the answer (the caller idles while the child tracks)
    startup_timeout_s: float = 120.0  # longest wait for the child to import and build its tracker, s
    init_timeout_s: float = 60.0  # longest wait for one initialize (and each warm-up call), s
    update_timeout_s: float = 10.0  # longest wait for one update, s
    close_timeout_s: float = 2.0  # wait for a clean exit before SIGKILL, s

    def __post_init__(self) -> None:
        if self.slots < 1:
            raise ValueError(f"slots must be >= 1, got {self.slots}")
        for name in ("startup_timeout_s", "init_timeout_s", "update_timeout_s", "close_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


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
    """What the parent needs to raise ``exc`` again: names and text only (the parent unpickles no object of the child's)."""
    return {"type": type(exc).__name__, "module": type(exc).__module__, "message": str(exc),
            "traceback": "".join(traceback.format_exception(exc))}


def _known_exception_type(module: str, name: str) -> type[BaseException] | None:
    """A builtin exception or one of :mod:`tracker.errors` by name; None for anything else (a user's own type)."""
    if module == "builtins":
        kind = getattr(builtins, name, None)
    elif module in ("tracker.errors", "tracker.specs"):
        from tracker import specs

        kind = getattr(tracker_errors, name, None) or getattr(specs, name, None)
    else:
        kind = None
    return kind if isinstance(kind, type) and issubclass(kind, Exception) else None


def _unpack_exception(packed: dict) -> BaseException:
    """The child's exception rebuilt here: the same type and message for builtin and tracker errors, else a
    RuntimeError naming its type (``SystemExit`` and ``KeyboardInterrupt`` of the child's code included)."""
    kind = _known_exception_type(str(packed.get("module")), str(packed.get("type")))
    message = str(packed.get("message", ""))
    exc: BaseException | None = None
    if kind is not None:
        try:
            exc = kind(message)
        except Exception:  # noqa: BLE001 - a type that takes other arguments
            exc = None
    if exc is None:
        exc = RuntimeError(f"{packed.get('type')}: {message}" if message else str(packed.get("type")))
    exc.__cause__ = _RemoteTraceback(f"\n(in the tracker process)\n{packed.get('traceback', '')}")
    return exc


# What an answer of the child may hold: a TrackResult, numpy arrays and scalars, builtin values. A pickle
# naming anything else is refused, so the tracker's process cannot make this one run code by answering.
_ANSWER_GLOBALS = {("tracker.result", "TrackResult"), ("numpy", "ndarray"), ("numpy", "dtype"),
                   ("numpy._core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "scalar"),
                   ("numpy.core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar")}


class _AnswerUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) in _ANSWER_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"the tracker process sent a {module}.{name}, which an answer may not hold")


def _loads_answer(blob: bytes):
    """An answer of the child, decoded with :class:`_AnswerUnpickler`."""
    return _AnswerUnpickler(io.BytesIO(blob)).load()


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


def _caught(records) -> list[tuple[str, str]]:
    return [(r.category.__name__, str(r.message)) for r in records]


_WARNING_KINDS = {"AssetWarning": tracker_errors.AssetWarning}


def _warning_kind(name: str) -> type[Warning]:
    kind = _WARNING_KINDS.get(name) or getattr(builtins, name, None)
    return kind if isinstance(kind, type) and issubclass(kind, Warning) else UserWarning


def _as_spec_error(spec: str, exc: BaseException) -> BaseException:
    """``exc``, raised while a child resolved or built ``spec``; what is no ``Exception`` (``SystemExit``) as a
    ``TrackerSpecError``, so every command reports it in one line."""
    if isinstance(exc, Exception):
        return exc
    from tracker.specs import TrackerSpecError

    text = str(exc).strip().splitlines()
    return TrackerSpecError(f"tracker {spec!r}: building it raised {type(exc).__name__}"
                            + (f": {text[0]}" if text and text[0] else ""))


def _handshake(tracker, name: str) -> dict:
    """What the parent may know of the child's tracker: its optional members, as plain values."""
    mapping = getattr(tracker, "confidence", None)
    try:
        at_nan: float | str = confidence_of(tracker, math.nan)
    except BaseException as exc:  # noqa: BLE001 - reported by check-tracker
        at_nan = f"{type(exc).__name__}: {exc}"
    own = {attr: repr(getattr(tracker, attr)) for attr in ("name", "deterministic", "features")
           if hasattr(tracker, attr)}
    return {"pid": os.getpid(), "name": str(getattr(tracker, "name", None) or name),
            "deterministic": bool(getattr(tracker, "deterministic", True)),
            "features": [str(f) for f in getattr(tracker, "features", [])],
            "confidence_is_evidence": confidence_is_evidence(tracker), "has_confidence": callable(mapping),
            "confidence_at_nan": at_nan, "members": own}


def _child_main(conn, spec: _ChildSpec) -> None:
    """The child's loop: build the tracker, say ready, then track frames until told to close.

    Everything the tracker's code raises, ``SystemExit`` included, is sent to
    the parent; a tracker that ends the process anyway (``os._exit``, a
    signal) is seen by the parent as a dead child.
    """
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
    records: list = []
    try:
        with warnings.catch_warnings(record=True) as records:
            segments += [_attach_untracked(n) for n in spec.shm_names]
            views = [np.ndarray(spec.frame_shape, np.uint8, buffer=s.buf) for s in segments]
            for view in views:  # the parent's ring, refilled with later frames: a tracker only reads it
                view.flags.writeable = False
            t_imported = time.monotonic()
            tracker = build_tracker(spec.name, **spec.tracker_kwargs)
            t_built = time.monotonic()
            if spec.warm_up:
                try:
                    warm_up_tracker(spec.name, spec.frame_shape, announce=lambda doing: conn.send(("phase", doing)),
                                    **spec.tracker_kwargs)
                except Exception as exc:  # noqa: BLE001 - only the first frame gets slower
                    warnings.warn(f"tracker {spec.name!r} warm-up failed ({type(exc).__name__}: {exc}); "
                                  "the first frame includes JIT compilation", RuntimeWarning)
            t_warm = time.monotonic()
            info = _handshake(tracker, spec.name)
    except BaseException as exc:  # noqa: BLE001 - the parent re-raises it (SystemExit of the tracker's code too)
        conn.send(("fatal", _pack_exception(_as_spec_error(spec.name, exc)), _caught(records)))
        conn.close()
        return
    info.update({"entry_monotonic": t_entry, "import_s": t_imported - t_entry, "construct_s": t_built - t_imported,
                 "warm_up_s": t_warm - t_built, "ready_monotonic": time.monotonic()})
    conn.send(("ready", info, _caught(records)))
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
                try:
                    setattr(tracker, attr, value)
                except Exception:  # noqa: BLE001 - a read-only member: the tracker keeps its own
                    pass
            continue
        _, k, slot, init_box = msg
        frame = views[slot]
        with warnings.catch_warnings(record=True) as records:
            t0 = time.perf_counter()
            try:
                result = track_one(tracker, frame, init_box)
                reply = ("result", k, result, time.perf_counter() - t0,
                         [str(f) for f in getattr(tracker, "features", [])])
            except BaseException as exc:  # noqa: BLE001 - re-raised by the parent's collect, SystemExit included
                reply = ("error", k, _pack_exception(exc), time.perf_counter() - t0, None)
        try:
            conn.send(reply + (_caught(records),))
        except (BrokenPipeError, OSError):
            break
        except Exception as exc:  # noqa: BLE001 - a result that does not pickle
            conn.send(("error", k, _pack_exception(exc), 0.0, None, []))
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
        self._in_flight: deque[_InFlight] = deque()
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
    def usable(self) -> bool:
        """Not closed, and the child has not failed."""
        return self._broken is None and self._finalizer.alive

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
        """Block until the child has built its tracker (and warmed it up); returns its handshake.

        The import and the build get ``timeout_s`` (default
        ``config.startup_timeout_s``); each warm-up call of the tracker gets
        ``config.init_timeout_s``.

        Raises
        ------
        Exception
            What building the tracker raised in the child (e.g. ``TrackerUnavailableError``), same type and message.
        TrackerFailed
            If the child died or did not get ready in time.
        KeyboardInterrupt
            A stop signal came while waiting (:data:`STOP_WAIT_S`).
        """
        if self._info is not None:
            return self._info
        self._check_usable()
        t0 = time.monotonic()
        startup = self.config.startup_timeout_s if timeout_s is None else timeout_s
        msg = self._receive(startup, "starting up")
        while msg[0] == "phase":  # the warm-up: each of its calls gets its own time-out
            doing = str(msg[1])
            msg = self._receive(startup if doing.endswith("build") else self.config.init_timeout_s, doing)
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
        if not isinstance(info, dict) or msg[0] != "ready":
            self._fail(f"sent {msg[0]!r} instead of its handshake")
        info["ready_s"] = info["ready_monotonic"] - self._t_start
        self._info = info
        self._features = info["features"]
        return info

    def submit(self, k: int, frame: np.ndarray, init_box=None) -> None:
        """Copy frame ``k`` into the next ring slot and have the child track it.

        Pipelined, it returns as soon as the frame is copied; synchronous
        (``config.synchronous``), once the child has answered. Either way
        ``frame`` may be overwritten then, and tracker errors (including a
        frame the ring cannot take, a dead child and a time-out) are raised by
        the matching :meth:`collect`.

        Parameters
        ----------
        k : int
            Frame index, for messages.
        frame : ndarray, ``frame_shape`` uint8
        init_box : sequence of 4 float, optional
            (x, y, w, h), 1-based px: (re)initialize on this frame.

        Raises
        ------
        SeamError
            If ``config.slots`` frames are already in flight or the tracker is closed.
        TrackerFailed
            The child is gone (it died, or an earlier frame timed out).
        KeyboardInterrupt
            A stop signal came while a synchronous submit waited.
        """
        self._check_usable()
        if len(self._in_flight) >= self.config.slots:
            raise SeamError(f"tracker process {self.name!r} already has {len(self._in_flight)} frames in flight "
                            f"(its ring has {self.config.slots} slots); collect() before submitting frame {k}")
        self.wait_ready()
        entry = _InFlight(k=k, init=init_box is not None)
        try:
            FrameGuard.check_one(frame)
            if frame.shape != self.frame_shape:
                raise TrackerInputError(f"frame {k} has shape {frame.shape}; the tracker process was set up for "
                                        f"{self.frame_shape}")
        except TrackerInputError as exc:
            entry.refused = exc
            self._in_flight.append(entry)
            return
        slot = self._next_slot
        np.copyto(np.ndarray(self.frame_shape, np.uint8, buffer=self._segments[slot].buf), frame)
        self._send(("frame", k, slot, None if init_box is None else tuple(float(v) for v in init_box)),
                   f"sending frame {k}")
        self._next_slot = (slot + 1) % self.config.slots
        if self.config.synchronous:
            try:
                entry.reply = self._receive(self._timeout_of(entry), self._doing(entry))
            except TrackerFailed as exc:  # raised by this frame's collect, as a pipelined seam would
                entry.failure = exc
        self._in_flight.append(entry)

    def collect(self, timeout_s: float | None = None) -> tuple[TrackResult, float]:
        """The oldest submitted frame's result and the tracker's compute time in the child, s.

        Parameters
        ----------
        timeout_s : float, optional
            Longest wait for a live child, s (default ``config.init_timeout_s``
            for an initialising frame, else ``config.update_timeout_s``).

        Raises
        ------
        Exception
            What the tracker raised on that frame in the child, same type and message (builtin and tracker errors;
            a RuntimeError naming any other type); ``MalformedResult`` for a result that is not one.
        TrackerFailed
            The child died, gave no answer in time or sent something that is not an answer (the tracker is
            unusable then).
        SeamError
            If nothing was submitted.
        KeyboardInterrupt
            A stop signal came while waiting.
        """
        ready = self._in_flight and (self._in_flight[0].failure is not None or self._in_flight[0].reply is not None)
        if not ready:
            self._check_usable()
        if not self._in_flight:
            raise SeamError(f"collect() on tracker process {self.name!r} with no frame submitted")
        entry = self._in_flight.popleft()
        if entry.refused is not None:
            raise entry.refused
        if entry.failure is not None:
            raise entry.failure
        msg = entry.reply
        if msg is None:
            msg = self._receive(self._timeout_of(entry) if timeout_s is None else timeout_s, self._doing(entry))
        try:
            kind, k_done, payload, seconds, features, caught = msg
        except (TypeError, ValueError):
            self._fail(f"sent {type(msg).__name__} instead of the answer to frame {entry.k}")
        if k_done != entry.k:  # cannot happen with one caller; if it does, no later result can be trusted
            self._fail(f"answered frame {k_done} when frame {entry.k} was expected")
        self._reissue(caught)
        if kind == "error":
            raise _unpack_exception(payload)
        # the child checked it too, but a tracker's process may send anything: check it here, where it counts
        result = checked_result(payload, "initialize" if entry.init else "update")
        self._features = [str(f) for f in features] if isinstance(features, list) else []
        return result, float(seconds)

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
    def _timeout_of(self, entry: "_InFlight") -> float:
        return self.config.init_timeout_s if entry.init else self.config.update_timeout_s

    @staticmethod
    def _doing(entry: "_InFlight") -> str:
        return f"tracking frame {entry.k}" + (" (initialize)" if entry.init else "")

    def _check_usable(self) -> None:
        if self._broken is not None:
            if isinstance(self._broken, TrackerFailed):
                raise TrackerFailed(f"tracker process {self.name!r} is unusable: {self._broken}", tracker=self.name,
                                    reason=self._broken.reason) from self._broken
            raise SeamError(f"tracker process {self.name!r} is unusable: {self._broken}") from self._broken
        if not self._finalizer.alive:
            raise SeamError(f"tracker process {self.name!r} is closed")

    def _send(self, msg: tuple, doing: str) -> None:
        try:
            self._conn.send(msg)
        except (BrokenPipeError, ConnectionResetError, OSError):
            self._proc.join(1.0)
            self._fail(f"died ({exit_text(self._proc.exitcode)}) before {doing}")

    def _receive(self, timeout_s: float, doing: str) -> tuple:
        """The child's next message; a dead or silent child becomes a TrackerFailed, never a hang (:func:`_answer`)."""
        try:
            return _answer(self._conn, self._proc, timeout_s, doing)
        except _ChildGone as gone:
            self._fail(str(gone))
        except KeyboardInterrupt:
            self._end_now()
            raise

    def _end_now(self) -> None:
        """Kill the child at once (it is stuck, or a stop came) and release everything."""
        try:
            if self._proc.is_alive():
                self._proc.kill()
        except (AssertionError, ValueError):
            pass
        self.close()

    def _fail(self, what: str):
        self._broken = TrackerFailed(f"tracker process for {self.name!r} (pid {self.pid}) {what}", tracker=self.name,
                                     reason=what)
        self._end_now()
        raise self._broken

    @staticmethod
    def _reissue(caught) -> None:
        for category, message in caught if isinstance(caught, list) else []:
            warnings.warn(str(message), _warning_kind(str(category)), stacklevel=3)


class _ChildGone(Exception):
    """The child died, gave no answer in time, or sent something that is not an answer (the message says which)."""


def _answer(conn, proc, timeout_s: float, doing: str) -> tuple:
    """The next message of child ``proc`` on ``conn``, decoded with :func:`_loads_answer`.

    Polls :func:`sim.signals.stop_requested` every :data:`POLL_S`: once a
    stop is requested the child has :data:`STOP_WAIT_S` more to answer.

    Raises
    ------
    _ChildGone
        The child died, was silent for ``timeout_s`` or sent something that is not an answer.
    KeyboardInterrupt
        A stop signal came and the child did not answer within :data:`STOP_WAIT_S`.
    """
    deadline = time.monotonic() + timeout_s
    stop_seen: float | None = None
    while True:
        if conn.poll(0):
            try:
                blob = conn.recv_bytes()
            except (EOFError, OSError):
                proc.join(1.0)
                raise _ChildGone(f"died ({exit_text(proc.exitcode)}) while {doing}") from None
            try:
                msg = _loads_answer(blob)
            except Exception as exc:  # noqa: BLE001 - whatever it sent, it is not an answer
                raise _ChildGone(f"sent something that is not an answer while {doing} "
                                 f"({type(exc).__name__}: {exc})") from None
            if not isinstance(msg, tuple) or not msg:
                raise _ChildGone(f"sent {type(msg).__name__} instead of an answer while {doing}")
            return msg
        now = time.monotonic()
        if stop_requested():
            stop_seen = now if stop_seen is None else stop_seen
            if now - stop_seen >= STOP_WAIT_S:
                raise KeyboardInterrupt(f"stopped while {doing}")
        remaining = deadline - now
        if remaining <= 0:
            raise _ChildGone(f"gave no answer within {timeout_s:g} s while {doing}")
        ready = wait_for_any([conn, proc.sentinel], timeout=min(remaining, POLL_S))
        if proc.sentinel in ready and not conn.poll(0):
            proc.join(1.0)
            raise _ChildGone(f"died ({exit_text(proc.exitcode)}) while {doing}")


@dataclass(kw_only=True)
class _InFlight:
    """A frame submitted to a :class:`TrackerProcess` and not yet collected."""

    k: int
    init: bool  # an initialising frame (its own time-out)
    refused: TrackerInputError | None = None  # the ring could not take the frame
    reply: tuple | None = None  # a synchronous seam's answer, already received
    failure: TrackerFailed | None = None  # a synchronous seam's dead or silent child


# ---------------------------------------------------------------------------------------------- the tracker protocol, probes


class ProcessTracker:
    """A tracker in a synchronous :class:`TrackerProcess`, behind the plain :class:`tracker.protocol.Tracker` protocol.

    For callers that hand trackers to code written against the protocol
    (the offline benchmark, ``check-tracker``). The child starts at the first
    ``initialize``, and again when the frame shape changes (a new
    sequence) or after the child failed.

    Parameters
    ----------
    spec : str
    config : TrackerProcessConfig
        Made synchronous.
    **tracker_kwargs
        As :func:`tracker.specs.build`, in the child.
    """

    def __init__(self, spec: str, config: TrackerProcessConfig = TrackerProcessConfig(), **tracker_kwargs) -> None:
        self.spec = spec
        self.config = dataclasses.replace(config, synchronous=True)
        self._kwargs = tracker_kwargs
        self._proc: TrackerProcess | None = None
        self._k = 0
        self._diagnostics = False
        self.last_seconds = math.nan  # the child's compute time of the last call, s

    def start(self, frame_shape: tuple[int, ...]) -> dict:
        """(Re)start the child for frames of ``frame_shape``; returns its handshake (raises what building raised)."""
        self.close()
        self._proc = TrackerProcess(self.spec, tuple(frame_shape), self.config, **self._kwargs)
        info = self._proc.wait_ready()
        if self._diagnostics:
            self._proc.diagnostics = True
        return info

    @property
    def handshake(self) -> dict:
        """The child's report of its tracker (:func:`_handshake`); starts a child for small frames if none runs."""
        if self._proc is None:
            self.start((64, 64, 3))
        return self._proc.wait_ready()

    @property
    def name(self) -> str:
        return self.handshake["name"]

    @property
    def deterministic(self) -> bool:
        return self.handshake["deterministic"]

    @property
    def features(self) -> list[str]:
        return self._proc.features if self._proc is not None else []

    @property
    def confidence_is_evidence(self) -> bool:
        return self.handshake["confidence_is_evidence"]

    @property
    def diagnostics(self) -> bool:
        return self._diagnostics

    @diagnostics.setter
    def diagnostics(self, on: bool) -> None:
        self._diagnostics = bool(on)
        if self._proc is not None and self._proc.usable:
            self._proc.diagnostics = self._diagnostics

    def initialize(self, frame: np.ndarray, box) -> TrackResult:
        if self._proc is None or not self._proc.usable or self._proc.frame_shape != tuple(frame.shape):
            self.start(frame.shape)
        self._k = 0
        return self._call(frame, tuple(float(v) for v in box))

    def update(self, frame: np.ndarray) -> TrackResult:
        if self._proc is None:
            raise TrackerInputError(f"tracker {self.spec!r}: update before initialize")
        self._k += 1
        return self._call(frame, None)

    def _call(self, frame: np.ndarray, init_box) -> TrackResult:
        self._proc.submit(self._k, frame, init_box)
        result, self.last_seconds = self._proc.collect()
        return result

    def close(self) -> None:
        if self._proc is not None:
            self._proc.close()
            self._proc = None

    def __enter__(self) -> "ProcessTracker":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _probe_main(conn, spec: str, build: bool, tracker_kwargs: dict, parent_pid: int) -> None:
    """A probe child: resolve ``spec`` (and build it), send what it found, exit."""
    from sim.lifecycle import die_with_parent

    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    records: list = []
    try:
        from tracker.specs import build as build_tracker
        from tracker.specs import resolve

        with warnings.catch_warnings(record=True) as records:
            source = resolve(spec)
            info = {"kind": source.kind, "origin": source.origin}
            if build:
                info.update(_handshake(build_tracker(source, **tracker_kwargs), spec))
    except BaseException as exc:  # noqa: BLE001 - SystemExit of a plugin's code included
        conn.send(("fatal", _pack_exception(_as_spec_error(spec, exc)), _caught(records)))
    else:
        conn.send(("ready", info, _caught(records)))
    conn.close()


def probe_tracker(spec: str, *, build: bool = True, timeout_s: float = TrackerProcessConfig.startup_timeout_s,
                  **tracker_kwargs) -> dict:
    """Resolve (and build) tracker ``spec`` in a spawned process, never here; returns what it found.

    How the commands check a user's tracker up front without running any of
    its code in their own process.

    Returns
    -------
    dict
        ``kind`` and ``origin`` (:class:`tracker.specs.TrackerSource`); with
        ``build``, also the handshake of :class:`TrackerProcess`.

    Raises
    ------
    Exception
        What resolving or building raised in the child (``TrackerSpecError``, ``TrackerError``: same type and
        message; a RuntimeError naming any other type, ``SystemExit`` included).
    TrackerSpecError
        The child died (``os._exit``, a signal) or gave no answer within ``timeout_s``.
    """
    from tracker.specs import TrackerSpecError

    ctx = mp.get_context("spawn")
    parent_conn, child_conn = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_probe_main, args=(child_conn, spec, build, dict(tracker_kwargs), os.getpid()),
                       name=f"probe-{spec}", daemon=True)
    _start_with_env(proc, SINGLE_THREAD_ENV)
    child_conn.close()
    try:
        msg = _answer(parent_conn, proc, timeout_s, "building it" if build else "importing it")
    except _ChildGone as gone:
        raise TrackerSpecError(f"tracker {spec!r}: its process {gone}") from None
    finally:
        if proc.is_alive():
            proc.join(1.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
        parent_conn.close()
    kind, payload, caught = msg
    TrackerProcess._reissue(caught)
    if kind == "fatal":
        raise _unpack_exception(payload)
    return dict(payload)


def check_spec(spec: str, *, allow_oracle: bool = False):
    """:func:`tracker.specs.resolve` for every command: a user's module is imported in a spawned process, never here.

    Returns
    -------
    TrackerSource
        As :func:`tracker.specs.classify` gives it (no ``factory``).

    Raises
    ------
    TrackerSpecError
        One line naming ``spec`` and why it names nothing importable.
    """
    from tracker.specs import TrackerSpecError, classify, is_isolated

    source = classify(spec, allow_oracle=allow_oracle)
    if is_isolated(source):
        try:
            probe_tracker(spec, build=False)
        except TrackerSpecError:
            raise
        except Exception as exc:  # noqa: BLE001 - a plugin's import that raised something else
            raise TrackerSpecError(f"tracker {spec!r}: importing it raised {type(exc).__name__}: {exc}") from None
    return source
