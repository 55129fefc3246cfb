"""A run's folder: its default name, the checks before anything is written into it, and its lock.

A run owns its folder: an exclusive lock held for the run's whole life, so two runs never share one.
"""

from __future__ import annotations

import fcntl
import os
import re
import tempfile
import time
from pathlib import Path

from sim.cli import CLIError

# What a run writes into its folder (the default rerun log included); --overwrite removes exactly these.
RUN_FILES = ("summary.json", "frames.csv", "run.rrd", "summary.json.tmp", "frames.csv.tmp")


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


def safe_path_name(name: str) -> str:
    """``name`` reduced to one harmless path component: runs of other than letters, digits, ``_ . -`` become ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._-") or "scene"


def default_run_dir(root: Path, scene_name: str, tracker: str, seed: int) -> Path:
    """``root/<scene>-<tracker>-<seed>-<timestamp>``, from a sanitised scene name; never an existing folder."""
    base = f"{safe_path_name(scene_name)}-{safe_path_name(tracker)}-{seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, n = root / base, 2
    while out.exists():  # two runs started in the same second
        out, n = root / f"{base}-{n}", n + 1
    return out


def writable_folder(folder: Path, what: str) -> bool:
    """Create ``folder`` if needed and prove it takes files; returns whether it was created here."""
    if folder.exists() and not folder.is_dir():
        raise CLIError(f"{folder}: {what} must be a folder, but a file of that name exists")
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CLIError(f"{folder}: cannot create the {what} ({exc.strerror or exc})") from None
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".uavtrack-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CLIError(f"{folder}: {what} is not writable ({exc.strerror or exc})") from None
    return created


def claim_default_run_dir(root: Path, scene_name: str, tracker: str, seed: int) -> Path:
    """Create :func:`default_run_dir`'s folder exclusively (two runs started in the same second get two)."""
    writable_folder(root, "runs folder")
    while True:
        out = default_run_dir(root, scene_name, tracker, seed)
        try:
            out.mkdir()
            return out
        except FileExistsError:  # another run took that name between the check and the mkdir
            continue
        except OSError as exc:
            raise CLIError(f"{out}: cannot create the run folder ({exc.strerror or exc})") from None


def prepare_run_folder(out: Path, rrd: Path | None, overwrite: bool):
    """Check the output location before anything is simulated and take the folder for this run.

    Refuses a path that is a file, cannot be created or written, that
    another run is writing into, or that holds a previous run (unless
    ``overwrite``, which then removes the previous run's files and nothing
    else).

    Returns
    -------
    created : bool
        Whether ``out`` was created here.
    lock : RunFolderLock
        Held until released: a second run into ``out`` is refused meanwhile.
    """
    if rrd is not None and rrd.exists() and not rrd.is_file():
        raise CLIError(f"{rrd}: --rrd exists and is not a file")
    if out.exists() and not out.is_dir():
        raise CLIError(f"{out}: run folder must be a folder, but a file of that name exists")
    if rrd is not None and rrd.parent != out:
        writable_folder(rrd.parent, "folder of --rrd")
    created = writable_folder(out, "run folder")
    try:
        lock = RunFolderLock(out)
    except RunFolderBusy as exc:
        raise CLIError(str(exc)) from None
    except OSError as exc:
        raise CLIError(f"{out}: cannot lock the run folder ({exc.strerror or exc})") from None
    try:  # checked under the lock: a run that started a moment ago has written at least frames.csv by now
        previous = [out / f for f in RUN_FILES if (out / f).exists()]
        if rrd is not None and rrd.exists() and rrd not in previous:
            previous.append(rrd)
        if previous and not overwrite:
            raise CLIError(f"{out}: holds a previous run ({', '.join(p.name for p in previous)}); "
                           "pass --overwrite to replace it or choose another --out")
        for path in previous:
            try:
                path.unlink()
            except OSError as exc:
                raise CLIError(f"{path}: cannot remove the previous run's file ({exc.strerror or exc})") from None
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()
        lock.release()
        raise
    return created, lock
