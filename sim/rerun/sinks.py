"""Where a recording goes, and the recording itself: started with rerun's allocator set, ended without a hang.

rerun is imported here, when a recording starts, and by the other modules
of this package only inside their functions. That order lets
:func:`configure_allocator` act: rerun's Rust core allocates through
mimalloc, which reads its options once, when rerun loads.
"""

from __future__ import annotations

import errno
import os
import sys
import time
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from sim.rerun.rrd_file import MIN_FREE_BYTES, LogWriteError, RrdFile

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

# Wall time between the batcher's own flushes to the sinks. Each flush makes a chunk per entity logged since
# the last (the frames, three maps, two trails), and a chunk costs ~1.5 kB of file and (rerun 0.41) memory that
# is never given back. For a file the closed-loop logger flushes on its own schedule (at block boundaries, at
# most once per keyframe interval); the tick is only a backstop. A live viewer gets them every second.
BATCH_SECONDS_FILE = 30.0
BATCH_SECONDS_LIVE = 1.0
SERVE_MEMORY_LIMIT = "256MiB"  # what --serve-web keeps in this process for late-joining viewers
FLUSH_TIMEOUT_S = 60.0  # the longest a flush may take before the log is declared stuck
_FLUSH_SLICE_S = 0.5  # flushes wait in slices, so that a signal handler runs between them


class RerunLogError(ValueError):
    """The rerun log cannot be written as asked (a bad option, no sink)."""


@dataclass(frozen=True, kw_only=True)
class RerunSinks:
    """Where the recording goes; any combination."""

    rrd_path: Path | None = None  # write a .rrd file
    spawn: bool = False  # start a native viewer and stream to it
    connect_url: str | None = None  # stream to a running viewer (rerun+http://host:port/proxy)
    serve_web: bool = False  # serve the web viewer on localhost
    rrd_min_free_bytes: int = MIN_FREE_BYTES  # the .rrd stops (an error) once its file system has less free, bytes

    @property
    def live(self) -> bool:
        """Whether a viewer watches as the run goes."""
        return self.spawn or bool(self.connect_url) or self.serve_web


def configure_allocator() -> bool:
    """Tell rerun's allocator to return freed memory at once, if rerun has not loaded yet; returns whether it is set.

    mimalloc keeps freed pages for reuse instead of returning them: measured
    here as ~1-5 kB of RSS per logged frame that never comes back. Purging
    at once keeps a long run's memory flat (``tests/sim/test_soak.py``).
    A value the user set is kept.
    """
    if "rerun_bindings" not in sys.modules:
        os.environ.setdefault("MIMALLOC_PURGE_DELAY", "0")
    return os.environ.get("MIMALLOC_PURGE_DELAY") == "0"


class Recording:
    """A rerun recording stream with its sinks, its .rrd guarded by :class:`RrdFile`.

    Use :func:`open_recording`. ``rec`` is the ``rr.RecordingStream`` to log to.
    """

    def __init__(self, rec: "rr.RecordingStream", file: RrdFile | None, where: str) -> None:
        self.rec, self.file, self.where = rec, file, where
        self.closed = False

    def check(self) -> None:
        """Raise :class:`LogWriteError` if the .rrd cannot take more (a failed write, a nearly full disk)."""
        if self.file is not None:
            self.file.check()

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
        """Write everything logged so far to the sinks; :class:`LogWriteError` if that takes over ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            if self.file is not None and self.file.error is not None:
                raise self.file.error
            try:
                self.rec.flush(timeout_sec=max(0.0, min(_FLUSH_SLICE_S, deadline - time.monotonic())))
                if self.file is not None:
                    self.file.sync(max(0.0, deadline - time.monotonic()))
                return
            except RuntimeError as exc:  # rerun's only way of saying "not yet" or "the sink is gone"
                if "timed out" not in str(exc).lower():
                    raise LogWriteError(errno.EIO, f"rerun could not write the log ({exc})", self.where) from None
                if time.monotonic() >= deadline:
                    raise LogWriteError(errno.ETIMEDOUT, f"rerun did not write the log within {timeout_s:g} s",
                                        self.where) from None

    def close(self) -> None:
        """Flush, close every sink and finish the file; raises :class:`LogWriteError` if the file is not whole.

        A failed flush skips rerun's own (unbounded) disconnect, which would
        wait for the data that did not go out.
        """
        if self.closed:
            return
        self.closed = True
        try:
            self.flush()
        except LogWriteError:
            if self.file is not None and self.file.error is None:
                raise  # the drain is fine but rerun is stuck: disconnecting would wait for it
            # the drain failed a write and discards the rest: rerun's sink can still close
        self.rec.disconnect()
        if self.file is not None:
            self.file.close()


def open_recording(app: str, sinks: RerunSinks, blueprint: Callable[[], "rrb.Blueprint"],
                   recording_id: str | None = None) -> Recording:
    """Start a recording with the requested sinks and a default blueprint, after rerun's allocator is set.

    Parameters
    ----------
    app : str
        rerun application id.
    sinks : RerunSinks
    blueprint : callable
        Builds the default blueprint (called once rerun is loaded).
    recording_id : str, optional

    Raises
    ------
    RerunLogError
        No sink is asked for: a stream without sinks buffers everything in
        memory until one is set, which for a long run is every frame it ever
        logged.
    OSError
        The .rrd cannot be created (it names the path); :class:`LogWriteError`
        when its file system is nearly full.
    """
    if sinks.rrd_path is None and not sinks.live:
        raise RerunLogError("rerun log: no sink (give an .rrd path, --spawn, --connect or --serve-web)")
    configure_allocator()
    import rerun as rr

    file = RrdFile(Path(sinks.rrd_path), sinks.rrd_min_free_bytes) if sinks.rrd_path is not None else None
    try:
        tick = BATCH_SECONDS_LIVE if sinks.live else BATCH_SECONDS_FILE
        batcher = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=tick), flush_num_bytes=8 * 1024 * 1024)
        rec = rr.RecordingStream(app, recording_id=recording_id, send_properties=False, batcher_config=batcher)
        # no wall-clock timeline: the log of a deterministic run is itself deterministic
        rec.set_log_time_enabled(False)
        targets = []
        if file is not None:
            targets.append(rr.FileSink(file.sink_path))
        if sinks.spawn:
            rec.spawn(connect=False)
            targets.append(rr.GrpcSink())
        if sinks.connect_url:
            targets.append(rr.GrpcSink(sinks.connect_url))
        if sinks.serve_web:
            # the server keeps what it has sent for viewers that join later: bound it
            targets.append(rr.GrpcServerSink("127.0.0.1", server_memory_limit=SERVE_MEMORY_LIMIT))
        bp = blueprint()
        rec.set_sinks(*targets, default_blueprint=bp)
        if sinks.serve_web:
            rr.serve_web_viewer(open_browser=False, connect_to="rerun+http://127.0.0.1:9876/proxy")
        rec.send_blueprint(bp, make_active=True, make_default=True)
    except BaseException:
        if file is not None:
            _abandon(file)
        raise
    where = str(sinks.rrd_path) if sinks.rrd_path is not None else sinks.connect_url or "the live viewer"
    return Recording(rec, file, where)


def _abandon(file: RrdFile) -> None:
    """Release a file whose recording never started (nothing of rerun writes to it)."""
    try:
        file.close(timeout_s=5.0)
    except OSError:
        pass
