"""Bus arguments and bus opening shared by ``sim-arm`` and ``listen`` (python-can's own ``can.cli``)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

import can
import can.cli

from ..errors import BusError


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """``-i/--interface``, ``-c/--channel``, ``-b/--bitrate``, ``--bus-kwargs`` … exactly as python-can's
    tools take them; what is not given comes from python-can's config file / environment."""
    can.cli.add_bus_arguments(parser)


def bus_opener(args: argparse.Namespace) -> Callable[[], can.BusABC]:
    """A function that opens the bus the arguments describe; failure is a BusError in one line."""
    def open_bus() -> can.BusABC:
        try:
            return can.cli.create_bus_from_namespace(args)
        except argparse.ArgumentError as exc:
            cause = exc.__cause__
            why = f"{type(cause).__name__}: {cause}" if cause is not None else str(exc)
            where = getattr(args, "interface", None) or "configured interface"
            channel = getattr(args, "channel", None) or "default channel"
            raise BusError(f"cannot open CAN bus {where} {channel} ({why.splitlines()[0]}); check "
                           "-i/--interface and -c/--channel (see 'fto-fmi vcan up' or the remote bridge)") from None
    return open_bus
