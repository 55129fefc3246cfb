"""A child process's exit code in words, as the tracker process and the sweep's workers report it."""

from __future__ import annotations

import signal
from collections.abc import Collection


def exit_text(code: int | None, ended_by: Collection[int] = ()) -> str:
    """``multiprocessing``'s ``exitcode`` in words.

    Parameters
    ----------
    code : int or None
        None while running, -N when killed by signal N, else the exit status.
    ended_by : collection of int
        Signals whose handler in the child exits with 128 + N: that status
        reads "ended by SIGNAME" instead of "exit code 128+N".
    """
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    if (code - 128) in ended_by:
        return f"ended by {signal.Signals(code - 128).name}"
    return f"exit code {code}"
