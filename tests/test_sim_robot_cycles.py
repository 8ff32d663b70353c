"""The n-DOF simulated arm in real time: the C plant stepped one sample at a time (SteppedRobotPlant) gives the
batch record of ``NLinkScenario.run``, and ``sim-arm``'s cycles made on demand (RobotCycles) are the frames
``scenario_frames`` encodes from that record, byte for byte and stamp for stamp."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi.errors import ParameterError
from fto_fmi.live.arm_cycles import RobotCycles
from fto_fmi.live.protocol import load_dbc
from fto_fmi.live.transmitter import scenario_for, scenario_frames


@pytest.fixture(scope="module")
def scenario():  # noqa: ANN201
    return scenario_for("panda_collision", duration=0.3)


def test_the_stepped_plant_is_the_batch_run_sample_for_sample(scenario) -> None:  # noqa: ANN001
    run = scenario.run(seed=5)
    plant = scenario.stepped(seed=5)
    n = plant.n
    rows = [plant.row.copy()] + [plant.advance().copy() for _ in range(len(run.samples) - 1)]
    got = np.array(rows)
    s = run.samples
    np.testing.assert_array_equal(got[:, 0], np.arange(len(s)) * scenario.dt)
    for k, ref in enumerate((s.q, s.qd, s.tau, run.tau_d)):  # same C code: bit for bit
        np.testing.assert_array_equal(got[:, 1 + k * n:1 + (k + 1) * n], ref)


def test_cycles_made_on_demand_are_the_encoded_record_and_later_passes_repeat_them(scenario) -> None:  # noqa: ANN001
    db = load_dbc()
    ref = scenario_frames(db, scenario, seed=3)
    cycles = RobotCycles(db, scenario, 3)
    assert len(cycles) == len(ref)
    got = [cycles[i] for i in range(len(cycles))]
    for want, have in zip(ref, got, strict=True):
        assert [(f.arbitration_id, bytes(f.data), f.timestamp, f.dlc) for f in have] == \
               [(f.arbitration_id, bytes(f.data), f.timestamp, f.dlc) for f in want]
    again = [cycles[i] for i in range(len(cycles))]  # --loop: the same record, not computed anew
    assert all(a is b for a, b in zip(again, got, strict=True)) and cycles.loops == 2
    with pytest.raises(ParameterError, match="asked for out of order"):
        cycles[7]


def test_fd_cycles_carry_the_same_payloads(scenario) -> None:  # noqa: ANN001
    db = load_dbc()
    plain, fd = RobotCycles(db, scenario, 1), RobotCycles(db, scenario, 1, fd=True)
    a, b = plain[0], fd[0]
    assert [bytes(f.data) for f in a] == [bytes(f.data) for f in b]
    assert all(f.is_fd and f.bitrate_switch for f in b) and not any(f.is_fd for f in a)
