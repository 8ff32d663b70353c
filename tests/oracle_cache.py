"""Runs of the Python plant (the test oracle of the C plant) kept between test runs while nothing that decides
them changes.

A Python-plant run (:func:`fto_fmi.sim.arm.simulate`, :meth:`Scenario.run_python`) steps RK4 in NumPy at
0.3–1 ms of CPU per sample, seconds per run, and is a pure function of its inputs and of the code it runs.
:func:`kept_run` keeps the :class:`~fto_fmi.sim.SimRun` it returns in :func:`run_cache.built_once`'s folder
(pytest's cache), under the SHA-256 of

- the project's sources, NumPy's version and the C compiler's (:func:`run_cache.source_key`: the package, the
  C sources the disturbance profiles and the compiled core are made from, tools/, the tests' C files);
- the whole text of the test module that asks (its scenario, its arguments) and the test's own ``parts``
  (the parametrised variant, the seed);
- the NumPy CPU-feature setting (``NPY_DISABLE_CPU_FEATURES``: another SIMD kernel may round differently)
  and the machine's architecture.

Any change to one of them runs the plant again; otherwise the test compares the C plant against the very
arrays the Python plant gives for these sources and inputs, made by an earlier run on this machine. The
CPU-feature setting is in the entry's name too, so a run under one setting does not replace the other's
(``.ci/run``'s second pass, ``NPY_DISABLE_CPU_FEATURES=X86_V3``, makes its own runs once and the next default
``make test`` still finds its own: :func:`run_cache.built_once` removes only the stale entries of one name).
``FTO_TESTS_NO_ORACLE_CACHE=1`` runs the Python plant every time.
"""

from __future__ import annotations

import os
import pickle
import platform
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

from run_cache import built_once

T = TypeVar("T")
NO_CACHE_ENV = "FTO_TESTS_NO_ORACLE_CACHE"


def kept_run(test_file: str, name: str, parts: Sequence[str], make: Callable[[], T]) -> T:
    """``make()`` (a Python-plant run) of the test module ``test_file`` (its ``__file__``), kept as ``name``
    (unique per module and variant) while the sources, the module's text and ``parts`` stay the same."""
    if os.environ.get(NO_CACHE_ENV):
        return make()
    module = Path(test_file)
    features = os.environ.get("NPY_DISABLE_CPU_FEATURES", "")
    description = [module.read_text(encoding="utf-8"), *parts, f"NPY_DISABLE_CPU_FEATURES={features}",
                   platform.machine()]

    def build(folder: Path) -> None:
        (folder / "run.pickle").write_bytes(pickle.dumps(make(), protocol=pickle.HIGHEST_PROTOCOL))

    setting = re.sub(r"[^A-Za-z0-9_]+", "_", features) or "default"  # a name's part: letters, digits, _
    folder = built_once(f"oracle-{module.stem}-{name}-npy_{setting}", description, build)
    return pickle.loads((folder / "run.pickle").read_bytes())  # type: ignore[no-any-return]
