"""The .rrd file, written by this process through a pipe so that a full disk is an error, never a hang.

rerun 0.41's ``FileSink`` meets a write error (a full disk) by printing
two lines on stderr and ending its writer thread. A flush that was under way
at that moment then never returns, nor does the process's exit: on a 3 MB
file system one run in six hung so, ignoring SIGTERM (issue 17). Here
the ``FileSink`` writes into a pipe (``/dev/fd/N``) that a thread of this
class drains into the real file, so rerun never sees an error. The first
failed write is kept in :attr:`RrdFile.error` for the logger to report, and
the drain goes on reading (and discarding) so rerun never blocks.

A second guard keeps the file whole: :meth:`RrdFile.check` (the logger calls
it every block of frames) refuses to go on once the file system has less
than ``min_free_bytes`` free. The log then ends there with its footer,
and the space left is there for the run's other files.
"""

from __future__ import annotations

import errno
import fcntl
import os
import select
import shutil
import struct
import termios
import threading
import time
from pathlib import Path

MIN_FREE_BYTES = 4 * 2**20  # what the log leaves free on its file system: its last block, footer, the run's summary
_READ_BYTES = 1 << 20
_PIPE_BYTES = 1 << 20  # pipe capacity asked for (Linux): fewer wake-ups of the drain thread


def _pipe_bytes(fd: int) -> int:
    """Bytes waiting in a pipe (FIONREAD)."""
    return struct.unpack("i", fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0"))[0]


class LogWriteError(OSError):
    """The rerun log cannot be written: a full disk, a failed write, a flush that never ended.

    An ``OSError`` with ``filename`` set to the log's path, so the CLI names it in its one line.
    """


class RrdFile:
    """The file behind a recording's ``FileSink``; see the module docstring.

    Parameters
    ----------
    path : Path
        The .rrd to write (created or truncated here: an error names it).
    min_free_bytes : int
        :meth:`check` fails once the file system has less free, bytes.
    """

    def __init__(self, path: Path, min_free_bytes: int = MIN_FREE_BYTES) -> None:
        self.path = Path(path)
        self.min_free_bytes = int(min_free_bytes)
        self.error: LogWriteError | None = None  # the first failed write; later bytes are discarded
        self.bytes_written = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._check_space()  # before the file exists: a refused log leaves nothing behind
        self._out = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o644)
        self._read_fd, self._write_fd = os.pipe()
        try:
            fcntl.fcntl(self._write_fd, fcntl.F_SETPIPE_SZ, _PIPE_BYTES)
        except (AttributeError, OSError):
            pass  # (not Linux) the default capacity only costs wake-ups
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._drain, name="rrd-writer", daemon=True)
        self._thread.start()

    @property
    def sink_path(self) -> str:
        """What to give ``rr.FileSink``: the pipe's write end (this object holds it open until :meth:`close`)."""
        return f"/dev/fd/{self._write_fd}"

    def check(self) -> None:
        """Raise :class:`LogWriteError` if a write failed or the file system is nearly full."""
        if self.error is not None:
            raise self.error
        self._check_space()

    def close(self, timeout_s: float = 30.0) -> None:
        """Let go of the pipe and wait for the drain to write the rest (rerun's sink must be closed first).

        Raises :class:`LogWriteError` when a write failed, or when the pipe
        does not end within ``timeout_s`` (a writer still holds it).
        """
        if self._write_fd >= 0:
            os.close(self._write_fd)
            self._write_fd = -1
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise LogWriteError(errno.ETIMEDOUT, f"rerun did not finish writing the log within {timeout_s:g} s",
                                str(self.path))
        if self._out >= 0:
            os.close(self._out)
            self._out = -1
        if self.error is not None:
            raise self.error

    def _check_space(self) -> None:
        free = shutil.disk_usage(self.path.parent).free
        if free < self.min_free_bytes:
            raise LogWriteError(errno.ENOSPC, f"{free / 1e6:.1f} MB left on its file system, under the "
                                f"{self.min_free_bytes / 1e6:.1f} MB the log leaves free", str(self.path))

    def sync(self, timeout_s: float = 30.0) -> None:
        """Wait until every byte rerun put into the pipe so far is in the file (or discarded after an error)."""
        deadline = time.monotonic() + timeout_s
        while self._thread.is_alive() and time.monotonic() < deadline:
            with self._lock:  # the drain reads and writes under the lock: holding it, nothing is in its hands
                if _pipe_bytes(self._read_fd) == 0:
                    return
            time.sleep(0.002)

    def _drain(self) -> None:
        """Copy the pipe into the file until every writer has let go; after a failed write, read and discard."""
        try:
            while True:
                select.select([self._read_fd], [], [])
                with self._lock:
                    chunk = os.read(self._read_fd, _READ_BYTES)
                    if not chunk:
                        break
                    if self.error is None:
                        self._write(memoryview(chunk))
        except OSError as exc:  # reading a pipe does not fail; if it does, say so rather than stop silently
            self._fail(exc)
        finally:
            os.close(self._read_fd)

    def _write(self, data: memoryview) -> None:
        while data:
            try:
                n = os.write(self._out, data)
            except OSError as exc:
                self._fail(exc)
                return
            self.bytes_written += n
            data = data[n:]

    def _fail(self, exc: OSError) -> None:
        if self.error is None:
            self.error = LogWriteError(exc.errno or errno.EIO, exc.strerror or str(exc), str(self.path))
