"""``fto-fmi vcan up``: create and raise a virtual SocketCAN interface (Linux, needs the vcan module)."""

from __future__ import annotations

import argparse
import shutil
import subprocess
from pathlib import Path

from ..errors import BusError

#: Where the kernel lists the protocol families it supports; CAN is family 29 (PF_CAN).
NO_CAN_HINT = ("this kernel has no SocketCAN support (CONFIG_CAN is off), so no vcan interface can exist; "
               "use the loopback bridge instead: python -m can_remote -i virtual -c arm -H 127.0.0.1 -p 54701, "
               "then sim-arm and listen with -i remote -c ws://127.0.0.1:54701/")


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``vcan``."""
    p = sub.add_parser("vcan", help="create a virtual SocketCAN interface (vcan0) for sim-arm / listen",
                       description=__doc__)
    p.add_argument("action", choices=("up", "down"), help="up: create and raise; down: delete")
    p.add_argument("--channel", default="vcan0", help="interface name, default %(default)s")
    p.add_argument("--dry-run", action="store_true", help="print the ip commands instead of running them")
    p.set_defaults(func=run)


def kernel_has_can(proc: Path = Path("/proc")) -> bool:
    """True when the running kernel supports SocketCAN: the CAN sockets are listed in /proc/net/can, or
    the ``can`` module is loaded or loadable."""
    if (proc / "net" / "can").exists():
        return True
    modules = proc / "modules"
    if modules.exists() and any(line.split()[0] in ("can", "vcan") for line in
                                modules.read_text().splitlines() if line.strip()):
        return True
    modprobe = shutil.which("modprobe")
    if modprobe is None:
        return False
    return subprocess.run([modprobe, "-n", "vcan"], capture_output=True).returncode == 0


def commands(action: str, channel: str) -> list[list[str]]:
    """The ip(8) commands for ``action`` on ``channel``."""
    if action == "up":
        return [["ip", "link", "add", "dev", channel, "type", "vcan"], ["ip", "link", "set", "up", channel]]
    return [["ip", "link", "delete", channel]]


def run(args: argparse.Namespace) -> int:
    """Check for kernel support, then run (or print) the ip commands."""
    cmds = commands(args.action, args.channel)
    if args.dry_run:
        for cmd in cmds:
            print(" ".join(cmd))
        return 0
    if not kernel_has_can():
        raise BusError(NO_CAN_HINT)
    if shutil.which("ip") is None:
        raise BusError("the ip command (iproute2) is not installed; install it or create the interface by hand")
    for cmd in cmds:
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            err = (res.stderr or res.stdout).strip().splitlines()
            raise BusError(f"'{' '.join(cmd)}' failed ({err[0] if err else res.returncode}); "
                           "run as root (sudo) or check that the vcan module is available")
    print(f"vcan: {args.channel} is {'up' if args.action == 'up' else 'deleted'}")
    return 0
