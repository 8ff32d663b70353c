"""The subcommand table and the subparsers action that builds a subcommand's parser only when it is used.

``fto-fmi --help`` needs each command's name and one-line help (kept here, the one place they are written);
a command's own module (its options, their choices from the registries, and the implementation behind
``func``) is imported when that command is parsed, or when a caller looks it up in ``choices``. So
``fto-fmi info LOG`` does not import the simulator, the live stack, matplotlib, ….
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable, ItemsView, ValuesView
from typing import Any

#: (command, module of this package, one-line help), in the order ``--help`` lists them.
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("reproduce", "reproduce", "reproduce the paper's Table 1 and Figures 3-4"),
    ("tune", "tune", "tune every observer to the same residual noise and score it there"),
    ("analyze", "analyze", "estimate external torques and detect collisions in logs"),
    ("info", "info", "show what is in a log (topics/frames, counts, rates, joints)"),
    ("sim-arm", "sim_arm", "the simulated arm on a CAN bus (feedback + ground-truth frames)"),
    ("listen", "listen", "estimate external torque live from CAN frames, flag collisions"),
    ("vcan", "vcan", "a virtual SocketCAN interface (vcan0) for sim-arm / listen, here or in a User-Mode "
                     "Linux guest"),
    ("fmu", "fmu", "build the FMI 2.0/3.0 co-simulation FMUs, or list their variables"),
)


class _Commands(dict):  # type: ignore[type-arg]
    """``name -> parser`` of the subparsers action: every name is present from the start (so ``in`` and the
    "invalid choice" message see them all); a parser is made by ``load(name)`` on first access."""

    def __init__(self, load: Callable[[str], None]) -> None:
        super().__init__()
        self._load = load
        self._pending: set[str] = set()

    def declare(self, name: str) -> None:
        super().__setitem__(name, None)
        self._pending.add(name)

    def __getitem__(self, name: str) -> argparse.ArgumentParser:
        if name in self._pending:
            self._pending.discard(name)
            self._load(name)
        return super().__getitem__(name)  # type: ignore[no-any-return]

    def get(self, name: str, default: Any = None) -> Any:  # noqa: ANN401 - dict's own signature
        return self[name] if name in self else default

    def values(self) -> ValuesView[argparse.ArgumentParser]:  # type: ignore[override]
        for name in list(self):
            self[name]
        return super().values()

    def items(self) -> ItemsView[str, argparse.ArgumentParser]:  # type: ignore[override]
        self.values()
        return super().items()


class LazySubParsers(argparse._SubParsersAction):  # type: ignore[type-arg]
    """A subparsers action whose commands are declared by name and help (:data:`COMMANDS`); the first use of
    one imports ``fto_fmi.cli.<module>``, runs its ``add_parser(self)`` and then ``finish(parser)``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:  # noqa: ANN401 - argparse's own signature
        super().__init__(*args, **kwargs)
        self._name_parser_map = self.choices = _Commands(self._load)  # type: ignore[assignment]
        self._modules: dict[str, str] = {}
        self.finish: Callable[[argparse.ArgumentParser], None] = lambda parser: None

    def declare(self, name: str, module: str, help: str) -> None:  # noqa: A002 - argparse's word
        """``name`` listed in ``--help`` with ``help``; its parser comes from ``module`` when it is used."""
        self._choices_actions.append(self._ChoicesPseudoAction(name, (), help))
        self._modules[name] = module
        self.choices.declare(name)  # type: ignore[attr-defined]

    def _load(self, name: str) -> None:
        importlib.import_module(f"{__package__}.{self._modules[name]}").add_parser(self)
        self.finish(dict.__getitem__(self.choices, name))

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:  # noqa: ANN401
        """The parser of a declared command (in its place, no second help line) or, as argparse, a new one."""
        if name not in self._modules:
            return super().add_parser(name, **kwargs)  # type: ignore[no-any-return]
        if "help" in kwargs or "aliases" in kwargs:
            raise ValueError(f"{name!r}: its help is written in fto_fmi.cli.commands.COMMANDS, not given again")
        if kwargs.get("prog") is None:
            kwargs["prog"] = f"{self._prog_prefix} {name}"
        parser: argparse.ArgumentParser = self._parser_class(**kwargs)
        dict.__setitem__(self.choices, name, parser)
        return parser


def declare_all(sub: LazySubParsers) -> None:
    """Every command of :data:`COMMANDS` on ``sub``."""
    for name, module, text in COMMANDS:
        sub.declare(name, module, text)
