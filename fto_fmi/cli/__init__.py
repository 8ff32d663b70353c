"""The ``fto-fmi`` command: one module per subcommand, each with ``add_parser(subparsers)``."""

from __future__ import annotations

import argparse
import difflib
import os
import re
import signal
import sys
from collections.abc import Sequence
from types import FrameType
from typing import NoReturn, cast

from .. import __version__
from ..errors import FtoError
from .commands import COMMANDS, LazySubParsers, declare_all

DESCRIPTION = ("Finite-time disturbance observer (Cao, Gan & Dai 2019) for robot arms: analyse logs, listen on "
               "a CAN bus, reproduce the paper's study, build the FMUs.")

#: Subcommand modules of this package, in the order ``--help`` lists them.
SUBCOMMANDS: tuple[str, ...] = tuple(module for _, module, _ in COMMANDS)


_INVALID_CHOICE = re.compile(r"invalid choice: '([^']*)' \(choose from (.*)\)")


def _closest(word: str, choices: Sequence[str], cutoff: float = 0.6) -> str | None:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=cutoff)
    return close[0] if close else None


class Parser(argparse.ArgumentParser):
    """argparse with "did you mean" on a misspelt choice or option; subcommands get the same class."""

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        found = _INVALID_CHOICE.search(message)
        if found:
            guess = _closest(found.group(1), re.findall(r"'([^']*)'", found.group(2)))
            if guess:
                message += f"; did you mean {guess!r}?"
        super().error(message)

    def option_strings(self) -> list[str]:
        """Every long option this parser takes."""
        return [o for action in self._actions for o in action.option_strings if o.startswith("--")]

    def unrecognized(self, extras: Sequence[str]) -> NoReturn:
        """Refuse arguments this (sub)command does not take, with its usage and the nearest options."""
        hints = []
        for word in extras:
            guess = (_closest(word.split("=", 1)[0], self.option_strings(), cutoff=0.75)
                     if word.startswith("--") else None)
            if guess:
                hints.append(f"{word} → {guess}")
        hint = f" (did you mean: {', '.join(hints)}?)" if hints else ""
        self.error(f"unrecognized arguments: {' '.join(extras)}{hint}")


def build_parser() -> Parser:
    """The top-level parser with every subcommand declared (a command's module is imported on its first use)."""
    parser = Parser(prog="fto-fmi", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    # (action=LazySubParsers: argparse makes the action an instance of it; typeshed says _SubParsersAction)
    sub = cast(LazySubParsers, parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                                     action=LazySubParsers))
    sub.finish = _finish_command
    declare_all(sub)  # each command's module is imported when it is used: see commands.py
    return parser


def _finish_command(command: argparse.ArgumentParser) -> None:
    """--debug after the subcommand too; descriptions come from docstrings: no reST markup on screen."""
    command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                         help="show tracebacks on errors")
    if command.description:
        command.description = command.description.replace("``", "")


def _terminate(signum: int, frame: FrameType | None) -> None:
    """SIGTERM unwinds like Ctrl-C, so every output in progress is removed, never left half written."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse, dispatch to the subcommand's ``func(args)``, turn FtoError into one line."""
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:  # the subcommand's usage and its nearest options, not the top level's
        command = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        command.choices[args.command].unrecognized(extras)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except FtoError as exc:
        if args.debug:
            raise
        print(f"fto-fmi {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `fto-fmi info … | head`: the reader left; no error line, no flush error at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a command killed by it
    except OSError as exc:  # the file system said no (permissions, a folder where a file should be, …)
        if args.debug:
            raise
        where = f": {exc.filename}" if exc.filename else ""
        print(f"fto-fmi {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
