"""Run a command under a pseudo-terminal (stdout and stderr a terminal, as a user's shell gives), bounded in
time, and return what it wrote with the terminal's carriage-return redraws split into lines."""

from __future__ import annotations

import fcntl
import os
import pty
import select
import struct
import subprocess
import termios
import time
from collections.abc import Sequence


def run_in_tty(cmd: Sequence[str], timeout: float = 300.0, cwd: str | None = None,
               env: dict[str, str] | None = None, columns: int = 120) -> tuple[int, list[str]]:
    """(exit code, output lines) of ``cmd`` run with a pty of ``columns`` as stdin, stdout and stderr; each
    ``\\r`` redraw of a progress bar is its own line. The process is killed after ``timeout`` s (then the
    code is -9)."""
    master, slave = pty.openpty()
    # a terminal of 40 rows: with no size set, width-aware bars (tqdm) draw nothing
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, columns, 0, 0))
    try:
        proc = subprocess.Popen(list(cmd), stdin=slave, stdout=slave, stderr=slave, cwd=cwd,
                                env={**os.environ, "COLUMNS": str(columns), **(env or {})}, close_fds=True)
    finally:
        os.close(slave)
    chunks: list[bytes] = []
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: the child closed the terminal
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        else:
            proc.kill()
        code = proc.wait(timeout=30)
    finally:
        os.close(master)
    text = b"".join(chunks).decode("utf-8", "replace").replace("\r\n", "\n")
    return code, [line for part in text.split("\n") for line in part.split("\r") if line.strip()]
