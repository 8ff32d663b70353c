"""Shared fixtures: the paper scenario's simulated run (seed 0), made once per session."""

from __future__ import annotations

import pytest

from fto_fmi.sim import SimRun, paper_scenario


@pytest.fixture(scope="session")
def paper_run() -> SimRun:
    """The paper scenario, noise seed 0 (4001 samples at 1 ms)."""
    return paper_scenario().run(seed=0)


@pytest.fixture(scope="session")
def paper_run_noiseless() -> SimRun:
    """The paper scenario with every noise variance 0."""
    return paper_scenario().without_noise().run(seed=0)
