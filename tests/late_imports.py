"""Run ``fto-fmi`` in this process and note every module imported while it is on the bus.

    python tests/late_imports.py OUT.json MODULE:FUNCTION fto-fmi-arguments…

``MODULE:FUNCTION`` (``fto_fmi.live.listener:run``, ``fto_fmi.live.transmitter:Transmitter.run``) is the
function during which the command is live: the listener's receive loop, the arm's send loop. Every module
imported between its entry and its return (the audit hook's ``import`` event, first time each module is
imported, from any thread: a recorder's writer too) is written to OUT.json as a list with the command's exit
code. A module imported there costs its import time while frames arrive (tens of ms for some: a listener
falls behind, an arm sends late): the command must import it before it announces itself or opens its bus.
"""

from __future__ import annotations

import importlib
import json
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any


def watch(target: str, late: list[str]) -> None:
    """Wrap ``target`` so that modules imported while it runs go to ``late``."""
    module_name, _, qualname = target.partition(":")
    owner: Any = importlib.import_module(module_name)
    *path, name = qualname.split(".")
    for part in path:
        owner = getattr(owner, part)
    func: Callable[..., Any] = getattr(owner, name)
    live = threading.Event()
    seen = set(sys.modules)

    def hook(event: str, args: tuple[Any, ...]) -> None:
        if event == "import" and live.is_set() and args[0] not in seen:
            seen.add(args[0])
            late.append(args[0])

    def wrapped(*a: Any, **kw: Any) -> Any:  # noqa: ANN401 - any target
        seen.update(sys.modules)
        live.set()
        try:
            return func(*a, **kw)
        finally:
            live.clear()

    sys.addaudithook(hook)
    setattr(owner, name, wrapped)


def main() -> int:
    out, target, *argv = sys.argv[1:]
    late: list[str] = []
    watch(target, late)
    from fto_fmi.cli import main as cli

    code = cli(argv)
    Path(out).write_text(json.dumps({"late_imports": late, "exit_code": code}))
    return code


if __name__ == "__main__":
    sys.exit(main())
