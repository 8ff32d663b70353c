"""How many pytest-xdist workers ``-n auto`` starts (conftest's ``pytest_xdist_auto_num_workers``).

Many tests wait without using a core: on real time (sim-arm and listen across processes at 1 kHz, the reflex
runs, a listener's silence and reconnect timeouts) or on a subprocess (a CLI run, a compiler, the UML guest's
boot). A worker that waits holds its place in the run and leaves its core idle, so one worker per core keeps
the cores busy only part of the time (``tools/bench_suite.py`` prints the fraction as ``cores_busy``).
:data:`PER_CORE` workers per core fill that idle time; the tests that judge timing do so in the arm's sample
clock or by counts, not by wall-clock deadlines, so they do not depend on the number of workers.

``PYTEST_XDIST_AUTO_NUM_WORKERS`` (pytest-xdist's own variable) still sets the number; ``-n N`` too.
"""

from __future__ import annotations

import os

#: workers per core for ``-n auto``
PER_CORE = 2


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def auto_workers() -> int:
    """``PYTEST_XDIST_AUTO_NUM_WORKERS`` if set, else :data:`PER_CORE` per core."""
    given = os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS")
    if given:
        return int(given)
    return PER_CORE * cores()
