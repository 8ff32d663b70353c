"""The CLI declares its subcommands by name and help and imports a subcommand's module only when it is used
(``fto_fmi.cli.commands``): ``fto-fmi --help`` imports none of them, ``fto-fmi info …`` only ``info``'s, and every
help text is what a parser built eagerly from every module (argparse's own subparsers) prints."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from fto_fmi.cli import Parser, _finish_command, build_parser
from fto_fmi.cli.commands import COMMANDS, LazySubParsers


def _eager_parser() -> Parser:
    """The parser as it was built before: every module imported, argparse's subparsers action, help given."""
    parser = Parser(prog="fto-fmi", description=build_parser().description)
    parser.add_argument("--version", action="version", version="x")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    helps = {name: text for name, _, text in COMMANDS}
    original = sub.add_parser

    def add_parser(name: str, **kwargs: object) -> argparse.ArgumentParser:
        return original(name, help=helps[name], **kwargs)

    sub.add_parser = add_parser  # type: ignore[method-assign]
    for _, module, _ in COMMANDS:
        importlib.import_module(f"fto_fmi.cli.{module}").add_parser(sub)
    for command in sub.choices.values():
        _finish_command(command)
    return parser


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices  # type: ignore[return-value]


def test_every_help_text_is_what_the_eager_parser_prints(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "100")
    lazy, eager = build_parser(), _eager_parser()
    top = lazy.format_help()
    assert top == eager.format_help()
    for name, _, text in COMMANDS:
        assert " ".join(text.split()) in " ".join(top.split()), name
    lazy_commands, eager_commands = _commands(lazy), _commands(eager)
    assert list(lazy_commands) == list(eager_commands) == [name for name, _, _ in COMMANDS]
    for name in lazy_commands:
        assert lazy_commands[name].format_help() == eager_commands[name].format_help(), name
        assert lazy_commands[name].prog == f"fto-fmi {name}"
    assert lazy.format_help() == top  # building every command's parser adds no second line to the listing


def test_a_misspelt_command_is_refused_with_the_nearest_one(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["anlyze", "x.mcap"])
    assert exc.value.code == 2
    names = ", ".join(repr(name) for name, _, _ in COMMANDS)
    assert f"invalid choice: 'anlyze' (choose from {names}); did you mean 'analyze'?" in capsys.readouterr().err


def test_a_command_module_may_not_give_its_help_again() -> None:
    sub = next(a for a in build_parser()._actions if isinstance(a, LazySubParsers))
    with pytest.raises(ValueError, match="'info': its help is written in fto_fmi.cli.commands.COMMANDS"):
        sub.add_parser("info", help="again")


_IMPORTED = ("import sys\nfrom fto_fmi.cli import main\n"
             "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
             "print(' '.join(sorted(m for m in sys.modules if m.startswith('fto_fmi.cli.'))))\n")


@pytest.mark.parametrize(("argv", "modules"), [
    (["--help"], "fto_fmi.cli.commands"),
    (["info", "--help"], "fto_fmi.cli._common fto_fmi.cli.commands fto_fmi.cli.info"),
])
def test_a_fresh_process_imports_only_the_command_it_runs(argv: list[str], modules: str) -> None:
    """A fresh interpreter (the process boundary is the property: what one start imports)."""
    done = subprocess.run([sys.executable, "-c", _IMPORTED, *argv], capture_output=True, text=True, timeout=60,
                          check=True)
    assert done.stdout.strip().splitlines()[-1] == modules
