"""The loopback bridge for machines without SocketCAN: python-can-remote's server on 127.0.0.1.

``python -m can_remote -i virtual -c <channel> -H 127.0.0.1 -p <port>`` relays frames between every
client that connects with ``-i remote -c ws://127.0.0.1:<port>/`` (each client gets its own virtual bus
on the server's channel). :class:`Bridge` starts that server as a child process, waits until it accepts
connections, and stops it — by its own pid, with bounded timeouts.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path
from types import TracebackType

from ..errors import BusError


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_for_port(port: int, timeout: float = 10.0, proc: subprocess.Popen | None = None) -> None:  # type: ignore[type-arg]
    """Return once 127.0.0.1:port accepts a connection; BusError after ``timeout`` s (or if ``proc`` died)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise BusError(f"the bridge on port {port} exited with code {proc.returncode} before accepting")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise BusError(f"nothing accepts connections on 127.0.0.1:{port} after {timeout} s")


def stop_process(proc: subprocess.Popen, timeout: float = 5.0) -> int:  # type: ignore[type-arg]
    """Terminate ``proc`` (SIGTERM, then SIGKILL after ``timeout`` s); its exit code."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)
    return int(proc.returncode)


class Bridge:
    """python-can-remote's server on 127.0.0.1 as a child process (use as a context manager)."""

    def __init__(self, channel: str = "arm", port: int | None = None, log: str | Path | None = None) -> None:
        self.channel = channel
        self.port = port or free_port()
        self.log = log
        self.proc: subprocess.Popen | None = None  # type: ignore[type-arg]

    @property
    def url(self) -> str:
        """The ``-c`` channel clients pass with ``-i remote``."""
        return f"ws://127.0.0.1:{self.port}/"

    def start(self, timeout: float = 10.0) -> Bridge:
        """Start the server and wait until it accepts connections."""
        cmd = [sys.executable, "-m", "can_remote", "-i", "virtual", "-c", self.channel,
               "-H", "127.0.0.1", "-p", str(self.port)]
        if self.log:
            with open(self.log, "wb") as out:
                self.proc = subprocess.Popen(cmd, stdout=out, stderr=out)
        else:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_for_port(self.port, timeout, self.proc)
        except BusError:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop the server (by its pid)."""
        if self.proc is not None:
            stop_process(self.proc)

    def __enter__(self) -> Bridge:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
