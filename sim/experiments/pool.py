"""Local sweep workers and the signals that stop a sweep.

:class:`WorkerPool` runs tasks in ``spawn``-started worker processes, one task
per worker at a time, so nothing is queued inside a worker: cancelling the
queue is dropping the tasks not yet sent. Each worker talks to the sweep
through its own pipe (no multiprocessing queues, so no semaphores for the
resource tracker to report as leaked when the sweep is stopped).

:class:`sim.signals.StopSignals` turns SIGINT and SIGTERM into a stop request. The pool
then stops sending tasks, asks its workers to end (SIGTERM: the worker
interrupts its run, which closes its tracker process and renderers), waits a
grace period and SIGKILLs what is left. A worker told to end kills its own
tracker process at once, so the run's clean-up is quick. Workers start with SIGINT ignored, so
a Ctrl-C at the terminal, which reaches the whole process group, is handled
once, by the sweep.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import warnings
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import wait as wait_for_any
from typing import Any, Callable

from sim.process_exit import exit_text
from sim.signals import StopSignals

STOP_GRACE_S = 5.0  # after a stop, how long a worker may take to end its run cleanly before SIGKILL, s
FINISH_GRACE_S = 30.0  # at the normal end, how long an idle worker may take to exit, s
POLL_S = 0.25  # longest wait between checks for a stop request, s
# Signals that mean someone stopped the worker on purpose: its run is not recorded (a later invocation runs it).
_STOPPED_BY = {signal.SIGTERM, signal.SIGINT, signal.SIGHUP}
# Threads a worker must not start: a worker is meant to fill one core.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                     "NUMBA_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}


class SweepWarning(UserWarning):
    """Something in a sweep folder or a worker went wrong without stopping the sweep."""


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _worker_main(conn, sweep_pid: int, fn_path: str, kwargs: dict) -> None:
    """A worker: run each task received on ``conn`` with ``fn(task, **kwargs)`` and send its result back.

    ``fn_path`` (``"module:function"``) is imported only after the worker is
    bound to the sweep's life, so a sweep killed while its workers import
    their heavy modules still takes them along. ``None`` ends the worker.
    SIGTERM interrupts the task at hand (its result is not sent) and ends the
    worker; SIGINT is ignored (the sweep decides).
    """
    from sim.lifecycle import die_with_parent

    die_with_parent(sweep_pid)  # even a SIGKILLed sweep takes its workers (and their renderers) with it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stopping = False

    def on_term(signum, frame):
        nonlocal stopping
        if not stopping:
            stopping = True
            # A tracker process has nothing to save, and asked politely it could still be warming up: end it
            # now, so the run's own clean-up (which unlinks its shared memory) does not wait for it.
            for child in mp.active_children():
                child.kill()
            raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    try:
        module, name = fn_path.split(":")
        fn = getattr(importlib.import_module(module), name)
    except KeyboardInterrupt:
        conn.close()
        return
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass
    try:
        while not stopping:
            task = conn.recv()
            if task is None:
                break
            result = fn(task, **kwargs)
            if stopping:
                break
            conn.send(result)
    except (KeyboardInterrupt, EOFError, BrokenPipeError):
        pass
    finally:
        conn.close()
    if stopping:
        sys.exit(128 + signal.SIGTERM)  # says "stopped on purpose" to the pool, which then records nothing


def _stopped_on_purpose(code: int | None) -> bool:
    """Killed by, or exited after handling, a signal that someone sends to stop a process."""
    return code is not None and ((code < 0 and -code in _STOPPED_BY) or (code - 128) in _STOPPED_BY)


@dataclass
class _Worker:
    proc: Any
    conn: Any
    task: Any = None
    busy: bool = False


@dataclass
class WorkerPool:
    """``workers`` spawned processes running ``fn(task, **kwargs)``, one task each at a time.

    Parameters
    ----------
    workers : int
        Worker processes.
    fn : str
        ``"module:function"``, imported by each worker.
    kwargs : dict
        Extra keyword arguments of every call.
    single_thread : bool
        Start the workers with one thread per numeric library
        (:data:`SINGLE_THREAD_ENV`).
    """

    workers: int
    fn: str
    kwargs: dict = field(default_factory=dict)
    single_thread: bool = True

    def __post_init__(self) -> None:
        self._ctx = mp.get_context("spawn")  # MuJoCo/EGL state must never be forked
        self._pool: list[_Worker] = []

    def _spawn(self) -> _Worker:
        parent_conn, child_conn = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_worker_main, args=(child_conn, os.getpid(), self.fn, self.kwargs),
                                 name="uavtrack-sweep-worker")
        env = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV} if self.single_thread else {}
        in_main = threading.current_thread() is threading.main_thread()
        old_int = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main else None  # inherited through exec
        try:
            os.environ.update(SINGLE_THREAD_ENV if self.single_thread else {})
            proc.start()
        finally:
            for k, v in env.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
            if in_main:
                signal.signal(signal.SIGINT, old_int)
        child_conn.close()
        worker = _Worker(proc=proc, conn=parent_conn)
        self._pool.append(worker)
        return worker

    def run(self, tasks, on_result: Callable[[Any, Any], None], on_death: Callable[[Any, str], None],
            stop: StopSignals) -> None:
        """Run ``tasks`` until all are done or ``stop`` is requested.

        Parameters
        ----------
        tasks : iterable
            In the order they are handed out.
        on_result : callable(task, result)
            Called in this process for each finished task, as it arrives.
        on_death : callable(task, why)
            A worker died during ``task`` (not by a stop signal); ``why`` says
            how. A new worker takes its place.
        stop : StopSignals
            Checked at least every :data:`POLL_S`; once requested, no task is
            handed out, results already in the pipes are still taken, and the
            workers are ended.
        """
        queue = deque(tasks)
        finished = False
        try:
            for _ in range(min(self.workers, len(queue))):
                self._spawn()
            while queue or any(w.busy for w in self._pool):
                if stop.requested:
                    break
                for w in self._pool:
                    if not w.busy and queue and w.proc.is_alive():
                        w.task, w.busy = queue.popleft(), True
                        try:
                            w.conn.send(w.task)
                        except (BrokenPipeError, OSError):
                            pass  # it died: its sentinel says so below
                waitables = [w.conn for w in self._pool if w.busy] + [w.proc.sentinel for w in self._pool]
                wait_for_any(waitables, timeout=POLL_S)
                if stop.requested:
                    break
                self._collect(on_result, on_death, queue, stop)
            self._drain(on_result)
            finished = True
        finally:
            # stopped, or an error here (e.g. a full disk in on_result): end the runs in flight, do not wait for them
            self._close(stopping=stop.requested or not finished)

    def _collect(self, on_result, on_death, queue, stop) -> None:
        for w in list(self._pool):
            if w.busy and self._take(w, on_result):
                continue
            if w.proc.is_alive():
                continue
            self._pool.remove(w)
            w.conn.close()
            w.proc.join()
            code, pid = w.proc.exitcode, w.proc.pid
            w.proc.close()
            if w.busy and not stop.requested:
                if _stopped_on_purpose(code):
                    warnings.warn(f"sweep worker {pid} was {exit_text(code, _STOPPED_BY)} during a run; the run "
                                  "is not recorded and the next invocation runs it", SweepWarning, stacklevel=2)
                else:
                    on_death(w.task, exit_text(code, _STOPPED_BY))
            if queue and not stop.requested:
                self._spawn()

    @staticmethod
    def _take(w: _Worker, on_result) -> bool:
        """Take a finished result from ``w``'s pipe if one is there; returns whether it did."""
        try:
            if not w.conn.poll(0):
                return False
            result = w.conn.recv()
        except (EOFError, OSError):
            return False
        task, w.task, w.busy = w.task, None, False
        on_result(task, result)
        return True

    def _drain(self, on_result) -> None:
        """Results that finished before a stop was requested are still in the pipes: keep them."""
        for w in self._pool:
            if w.busy:
                self._take(w, on_result)

    def _close(self, stopping: bool) -> None:
        """End every worker: ask, wait, then SIGKILL; returns once all are reaped."""
        alive = [w for w in self._pool if w.proc.is_alive()]
        if stopping:
            for w in alive:
                try:
                    os.kill(w.proc.pid, signal.SIGTERM)  # interrupts its run: tracker process and renderers close
                except ProcessLookupError:
                    pass
        else:
            for w in alive:
                try:
                    w.conn.send(None)
                except (BrokenPipeError, OSError):
                    pass
        deadline = time.monotonic() + (STOP_GRACE_S if stopping else FINISH_GRACE_S)
        for w in alive:
            w.proc.join(max(0.0, deadline - time.monotonic()))
        for w in alive:
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
        for w in self._pool:
            w.conn.close()
            w.proc.close()
        self._pool.clear()
