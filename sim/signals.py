"""SIGINT and SIGTERM as a stop request: the one handler that ``uavtrack run``, ``export`` and ``sweep`` install."""

from __future__ import annotations

import signal
import threading
from typing import Any

_ARMED: list["StopSignals"] = []  # the handlers installed in this process, innermost last


def stop_requested() -> bool:
    """Whether a signal has asked this process to stop (any armed :class:`StopSignals` caught one).

    A wait that no frame boundary ends (a tracker process that does not
    answer) polls this, so a stop is honoured there too.
    """
    return any(s.signum is not None for s in _ARMED)


class StopSignals:
    """SIGINT and SIGTERM request a stop instead of killing the process.

    Use as a context manager around the work (the handlers are installed only
    in the main thread; elsewhere it never fires). The first signal sets
    :attr:`signum` and, once a loop is given through :meth:`attach`, sets its
    ``stop_requested``, so a run ends at the next frame boundary and its
    summary and log agree. A signal that arrives before the loop exists (the
    world is being built) is remembered and copied onto the loop by
    :meth:`attach`. While :attr:`interruptible` is set (a run executing in
    this process), the first signal also raises ``KeyboardInterrupt`` there,
    which ends that run at once.

    Parameters
    ----------
    second_interrupts : bool
        What a second signal does. True (a single run): it raises
        ``KeyboardInterrupt`` at once, for a user who will not wait for the
        frame boundary. False (a sweep): it changes nothing, so the final
        writes of the runs done are never cut short.
    """

    def __init__(self, *, second_interrupts: bool) -> None:
        self.second_interrupts = second_interrupts
        self.signum: int | None = None
        self.interruptible = False
        self._loop = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> "StopSignals":
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
            _ARMED.append(self)
        return self

    def __exit__(self, *exc) -> None:
        self.disarm()

    def disarm(self) -> None:
        """Put the previous handlers back (Ctrl-C raises KeyboardInterrupt again)."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
        if self in _ARMED:
            _ARMED.remove(self)

    def _handle(self, signum, frame) -> None:
        if self.signum is not None:
            if self.second_interrupts:
                raise KeyboardInterrupt
            return
        self.signum = signum
        if self._loop is not None:
            self._loop.stop_requested = True
        if self.interruptible:
            self.interruptible = False
            raise KeyboardInterrupt

    def attach(self, loop) -> None:
        """Stop ``loop`` (anything with a ``stop_requested`` flag) on a signal, or now if one came already."""
        self._loop = loop
        if self.signum is not None:
            loop.stop_requested = True

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        """128 + the signal number: 130 for SIGINT (Ctrl-C), 143 for SIGTERM."""
        return 128 + (self.signum if self.signum is not None else signal.SIGINT)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""
