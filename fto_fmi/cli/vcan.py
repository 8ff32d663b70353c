"""``fto-fmi vcan``: a virtual SocketCAN interface for sim-arm / listen.

``vcan up`` / ``vcan down`` create (delete) ``vcan0`` on this host's kernel (Linux with the vcan module).
``vcan run [--rate HZ] [-- COMMAND…]`` needs no CAN in this kernel: it boots a User-Mode Linux guest (Debian's
``user-mode-linux`` and ``busybox-static``; the host's / is the guest's root, read-only) with ``vcan0`` up and
runs COMMAND in it (words joined into one shell line, as ssh does) in the current folder, which the guest
may write; COMMAND's output and exit code are this command's. Without COMMAND it runs the live demo:
``listen --send`` and ``sim-arm`` at --rate on vcan0, and prints what both counted.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from ..errors import BusError

#: Where the kernel lists the protocol families it supports; CAN is family 29 (PF_CAN).
NO_CAN_HINT = ("this kernel has no SocketCAN support (CONFIG_CAN is off), so no vcan interface can exist; "
               "run inside a User-Mode Linux guest instead: fto-fmi vcan run -- COMMAND (or the loopback "
               "bridge: python -m can_remote -i virtual -c arm -H 127.0.0.1 -p 54701, "
               "then sim-arm and listen with -i remote -c ws://127.0.0.1:54701/)")
#: Seconds of the demo's scenario and of silence before its listener stops.
DEMO_SECONDS, DEMO_IDLE = 3.0, 2.0


def _add_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--channel", default="vcan0", help="interface name, default %(default)s")
    p.add_argument("--dry-run", action="store_true", help="up/down: print the ip commands instead of running them")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="run without COMMAND: the demo's cycle rate, default 500")
    p.add_argument("--fd", action="store_true", help="run: a CAN FD interface (MTU 72) instead of classic CAN")
    p.add_argument("--txqueuelen", type=int, default=None, metavar="N",
                   help="run: the interface's transmit queue length, frames (default the kernel's, 1000)")
    p.add_argument("--timeout", type=float, default=300.0, metavar="S",
                   help="run: stop the guest after S seconds, default %(default)s")


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``vcan``."""
    p = sub.add_parser("vcan", description=__doc__,
                       usage="fto-fmi vcan {up,down,run} [options] [-- COMMAND…]")
    p.add_argument("action", choices=("up", "down", "run"),
                   help="up: create and raise; down: delete; run: boot a UML guest with vcan0 and run COMMAND")
    _add_options(p)
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)  # options after the action, -- COMMAND
    p.set_defaults(func=run)


def split_rest(args: argparse.Namespace) -> list[str]:
    """Parse the options given after the action into ``args``; the words after ``--`` (the guest's command)."""
    rest = list(args.rest or [])
    if "--" in rest:
        cut = rest.index("--")
        options, command = rest[:cut], rest[cut + 1:]
    elif rest and not rest[0].startswith("-"):  # argparse drops a "--" right after the action
        options, command = [], rest
    else:
        options, command = rest, []
    parser = argparse.ArgumentParser(prog=f"fto-fmi vcan {args.action}", add_help=False)
    _add_options(parser)
    defaults = {a.dest: a.default for a in parser._actions}  # only what is given here overrides
    given = parser.parse_args(options)
    for key, value in vars(given).items():
        if value != defaults.get(key):
            setattr(args, key, value)
    return command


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
    """up/down: check for kernel support, then run (or print) the ip commands; run: the guest."""
    command = split_rest(args)
    if args.action == "run":
        return run_in_guest(args, command)
    if command:
        raise BusError(f"vcan {args.action} takes no command (got {' '.join(command)!r}); did you mean 'vcan run'?")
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


def demo_command(rate: float, channel: str, fd: bool) -> str:
    """The demo's shell line: listen --send in the background, sim-arm once it announced itself."""
    bus = f"-i socketcan -c {channel}" + (" --fd" if fd else "")
    return (f"fto-fmi listen {bus} --send --quiet --summary listen.json --stop-when-idle {DEMO_IDLE} "
            f"> listen.out 2>&1 & LP=$!; "
            f"fto-fmi sim-arm {bus} --rate {rate:g} --duration {DEMO_SECONDS:g} --wait-for-listener 120 "
            f"--summary arm.json > arm.out 2>&1; A=$?; wait $LP; L=$?; cat arm.out listen.out; "
            f"[ $A -eq 0 ] && [ $L -eq 0 ]")


def run_in_guest(args: argparse.Namespace, command: list[str]) -> int:
    """Boot the guest, run the command (or the demo), print its output, return its exit code."""
    from .. import uml

    if args.rate is not None and command:
        raise BusError("vcan run: --rate sets the demo's rate; give your own command its options instead")
    if args.dry_run:
        raise BusError("vcan run: --dry-run is for up/down")
    rate = 500.0 if args.rate is None else float(args.rate)
    if not 1.0 <= rate <= 20000.0:
        raise BusError(f"vcan run: --rate must be in 1 … 20000 Hz, got {rate:g}")
    itf = uml.Interface(args.channel, mtu=uml.CANFD_MTU if args.fd else uml.CAN_MTU, txqueuelen=args.txqueuelen)
    uml.find_tools()  # one line saying what is missing, before anything else
    if command:
        result = uml.run_guest([" ".join(command)], Path.cwd(), interfaces=[itf], timeout=args.timeout)
        _report(result)
        res = result.commands[0]
        sys.stdout.write(res.stdout)
        sys.stderr.write(res.stderr)
        return res.returncode if res.returncode is not None else 124
    with tempfile.TemporaryDirectory(prefix="fto-vcan-") as folder:
        result = uml.run_guest([demo_command(rate, args.channel, args.fd)], folder, interfaces=[itf],
                               timeout=args.timeout)
        _report(result)
        res = result.commands[0]
        sys.stdout.write(res.stdout)
        arm, got = Path(folder) / "arm.json", Path(folder) / "listen.json"
        if res.returncode != 0 or not (arm.exists() and got.exists()):
            raise BusError(f"vcan run: the demo failed ({result.failure() or 'no summaries written'})")
        print(demo_figures(json.loads(arm.read_text()), json.loads(got.read_text()), rate))
    return 0


def demo_figures(arm: dict, got: dict, rate: float) -> str:  # type: ignore[type-arg]
    """The demo's result in one line: cycles sent and estimated, dropped, lateness, latency."""
    a, li, lat = got["assembler"], got["listener"], got["latency"]
    return (f"vcan run: {rate:g} Hz on a real SocketCAN socket: sim-arm sent {arm['cycles']} cycles "
            f"({arm['late_cycles']} late, worst {arm['max_lateness'] * 1e3:.1f} ms); listen estimated "
            f"{li['estimates']} cycles, {a['dropped_cycles']} dropped, {li['rx_overflows']} frames lost in the "
            f"kernel; latency p50 {lat['p50_ms']} ms, p99 {lat['p99_ms']} ms")


def _report(result: object) -> None:
    from .. import uml

    assert isinstance(result, uml.GuestRun)
    if not result.powered_off:
        raise BusError(f"vcan run: {result.failure()}")
    print(f"vcan run: guest booted in {result.boot_s:.1f} s, done in {result.elapsed_s:.1f} s", file=sys.stderr)
