"""A run owns its folder: an exclusive lock held for the run's whole life, so two runs never share one."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path


class RunFolderBusy(Exception):
    """Another process holds the run folder."""


class RunFolderLock:
    """An exclusive ``flock`` on the run folder itself (no lock file is left behind).

    The kernel drops the lock when the holding process ends, however it ends
    (SIGKILL included), so a crashed run never leaves its folder locked.

    Parameters
    ----------
    folder : Path
        An existing folder.

    Raises
    ------
    RunFolderBusy
        Another run holds it.
    OSError
        The folder cannot be opened.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._fd: int | None = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            self._fd = None
            raise RunFolderBusy(f"{folder}: another run is writing into this folder; wait for it to end or "
                                "choose another --out") from None

    def release(self) -> None:
        """Let another run have the folder (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)  # closing the last descriptor drops the flock
            self._fd = None

    def __enter__(self) -> "RunFolderLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
