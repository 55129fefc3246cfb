"""Run ``uavtrack`` in a child process and wait for its progress bar instead of sleeping."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time

# tqdm's bar: "scene tracker:  10%|#         | 30/300 [00:01<00:09, 29.5fr/s]"
_FRAMES = re.compile(rb"(\d+)/(\d+) \[")


class Child:
    """A ``python -m sim.cli ...`` child whose stderr is drained in a thread (so the pipe never fills)."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "sim.cli", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE)
        self._err = bytearray()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        while chunk := self.proc.stderr.read1(4096):
            with self._lock:
                self._err += chunk

    def frames_done(self) -> int:
        """Frames the progress bar has reported so far (0 before the first update)."""
        with self._lock:
            counts = _FRAMES.findall(bytes(self._err))
        return int(counts[-1][0]) if counts else 0

    def wait_for_frames(self, n: int, timeout_s: float = 300.0) -> int:
        """Block until the progress bar shows at least ``n`` frames; returns the count seen.

        Raises AssertionError (with the child's stderr) if the child exits or
        the timeout passes first.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            done = self.frames_done()
            if done >= n:
                return done
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        self.proc.kill()
        raise AssertionError(f"child never reported {n} frames (exit {self.proc.poll()}): {self.stderr()[-2000:]}")

    def finish(self, timeout_s: float = 120.0) -> tuple[int, str, str]:
        """Wait for the exit; returns (exit code, stdout, stderr)."""
        out = self.proc.stdout.read().decode(errors="replace")
        self.proc.wait(timeout=timeout_s)
        self._reader.join(timeout=10)
        self.proc.stdout.close()
        self.proc.stderr.close()
        return self.proc.returncode, out, self.stderr()

    def stderr(self) -> str:
        with self._lock:
            return bytes(self._err).decode(errors="replace")


def last_stderr_line(stderr: str) -> str:
    """The last line of ``stderr`` once tqdm's carriage-return redraws are removed."""
    lines = [ln for ln in re.split(r"[\r\n]+", stderr) if ln.strip()]
    return lines[-1] if lines else ""
