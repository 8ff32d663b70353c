"""Each local Dask worker process in a session of its own.

Linux's scheduler shares the CPU between sessions first when autogrouping is on (the default on desktop
and many server kernels, ``/proc/sys/kernel/sched_autogroup_enabled``), then between the processes of a
session: the workers a local cluster spawns inherit the session of the process that started them, so on a
machine other sessions keep busy, two workers together get the CPU share of one session, as one process
would — ``--workers 2`` ran no faster than ``--jobs 1`` there (measured 0.84x at load 9 on 2 cores; two
busy-looping processes got 1.1 CPU-s each per 6 s in one session, 1.9 each in sessions of their own).
Workers of a real cluster run as services of their own, each in its own session; :func:`dask_setup` (a Dask
worker preload) makes a local cluster's workers do the same. A worker so detached still ends with its
nanny: Dask's worker process exits when the pipe from its parent closes.
"""

from __future__ import annotations

import os

#: The preload module name to give Dask (``preload=[WORKER_PRELOAD]``).
WORKER_PRELOAD = __name__


def own_session() -> bool:
    """Start a new session with this process (``setsid``); False where it cannot (already a process group
    leader, or no ``setsid`` on this platform): the process then stays where it is."""
    setsid = getattr(os, "setsid", None)
    if setsid is None:
        return False
    try:
        setsid()
    except OSError:
        return False
    return True


def dask_setup(worker: object) -> None:
    """Dask's preload hook, run in each worker process as it starts: :func:`own_session`."""
    own_session()
