"""The rerun web viewer served by the ``rerun`` executable, bound to one address (127.0.0.1 unless asked).

The SDK's ``rr.serve_web_viewer`` always listens on every interface; the
``rerun`` executable takes ``--bind``, so ``uavtrack run --serve-web`` and
``uavtrack view --web`` start it instead and stream to (or load into) it.
"""

from __future__ import annotations

import ipaddress
import os
import re
import signal
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_BIND = "127.0.0.1"  # this machine only: a run's frames are not for the network unless asked
GRPC_PORT = 9876  # rerun's default gRPC proxy port
WEB_PORT = 9090  # rerun's default web viewer port
SERVER_MEMORY_LIMIT = "256MiB"  # what the server keeps for viewers that join late
START_TIMEOUT_S = 20.0


class WebViewerError(Exception):
    """The web viewer cannot be started; the message is one line."""


def rerun_executable() -> str:
    """Path of the ``rerun`` viewer executable (beside this Python's, else on ``PATH``)."""
    beside = Path(sys.executable).with_name("rerun")
    exe = str(beside) if beside.exists() else shutil.which("rerun")
    if exe is None:
        raise WebViewerError("the 'rerun' viewer is not installed (pip install 'rerun-sdk~=0.41.0')")
    return exe


def check_bind(address: str) -> str:
    """``address`` if it is an IP address to listen on, else :class:`WebViewerError`."""
    try:
        ipaddress.ip_address(address)
    except ValueError:
        raise WebViewerError(f"--bind {address!r}: expected an IP address such as 127.0.0.1, 0.0.0.0 or ::") from None
    return address


def url_host(bind: str) -> str:
    """The host to put in a printed URL for a server bound to ``bind`` (all interfaces: this machine's name)."""
    if ipaddress.ip_address(bind).is_unspecified:
        return socket.gethostname()
    return f"[{bind}]" if ":" in bind else bind


def viewer_url(bind: str, web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT) -> str:
    """The address to open in a browser."""
    host = url_host(bind)
    return f"http://{host}:{web_port}/?url=rerun%2Bhttp%3A%2F%2F{host}%3A{grpc_port}%2Fproxy"


def view_command(rrd: Path, bind: str, web: bool) -> list[str]:
    """The ``rerun`` command line that opens ``rrd`` natively, or serves it to browsers on ``bind``."""
    cmd = [rerun_executable(), str(rrd)]
    if web:
        cmd += ["--web-viewer", "--bind", check_bind(bind), "--port", str(GRPC_PORT),
                "--web-viewer-port", str(WEB_PORT)]
    return cmd


class WebViewerServer:
    """A ``rerun --serve-web`` child: a gRPC proxy and the web viewer, both bound to ``bind``.

    The run streams to :attr:`grpc_url`; browsers open :attr:`url`. Use as a
    context manager: leaving it ends the server.
    """

    def __init__(self, bind: str = DEFAULT_BIND, grpc_port: int = GRPC_PORT, web_port: int = WEB_PORT) -> None:
        self.bind, self.ports = check_bind(bind), (grpc_port, web_port)
        self.url = viewer_url(bind, web_port, grpc_port)
        local = "::1" if ipaddress.ip_address(bind).version == 6 else "127.0.0.1"
        connect = bind if not ipaddress.ip_address(bind).is_unspecified else local
        self.grpc_url = f"rerun+http://{url_host(connect)}:{grpc_port}/proxy"
        self._log = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(
            [rerun_executable(), "--serve-web", "--bind", bind, "--port", str(grpc_port), "--web-viewer-port",
             str(web_port), "--server-memory-limit", SERVER_MEMORY_LIMIT],
            stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True)  # its own group: the pip-installed "rerun" is a wrapper that runs the binary
        self._wait_listening(connect)

    def _wait_listening(self, host: str) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                self._fail(f"exited with code {self._proc.returncode}")
            try:
                with socket.create_connection((host, self.ports[0]), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.1)
        self._fail(f"not listening on port {self.ports[0]} after {START_TIMEOUT_S:g} s")

    def _fail(self, what: str) -> None:
        self.close()
        self._log.seek(0)
        text = re.sub(r"\x1b\[[0-9;]*m", "", self._log.read().decode(errors="replace"))  # no ANSI colours
        lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
        last = f": {lines[-1][-200:]}" if lines else ""
        raise WebViewerError(f"the rerun web viewer (bind {self.bind}, ports {self.ports[0]} and {self.ports[1]}) "
                             f"{what}{last}")

    def close(self) -> None:
        """End the server and everything it started: the wrapper and the viewer binary it runs (idempotent)."""
        group = self._proc.pid  # start_new_session: the group id is the child's pid
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(group, sig)
            except ProcessLookupError:
                break
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                self._proc.poll()  # reap the wrapper: a zombie still counts as a member of the group
                try:
                    os.killpg(group, 0)
                except ProcessLookupError:
                    self._proc.wait()
                    return
                time.sleep(0.05)
        self._proc.wait()

    def __enter__(self) -> "WebViewerServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
        self._log.close()
