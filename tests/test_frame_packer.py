"""The shift packer (:mod:`fto_fmi.live.frame_packer`) gives cantools' payloads byte for byte: on the arm
protocol's messages and on a DBC written here with little-endian, signed, unranged and odd-width signals;
a message it does not fit gets None (cantools stays)."""

from __future__ import annotations

import math
import random

import cantools
import pytest

from fto_fmi.errors import ParameterError
from fto_fmi.live.frame_packer import shift_packer
from fto_fmi.live.protocol import load_dbc

DBC = '''VERSION ""

BU_: A

BO_ 256 MIXED: 8 A
 SG_ le_pos : 0|16@1- (0.001,-3) [-20|20] "rad" A
 SG_ le_odd : 16|11@1+ (0.5,10) [10|1000] "" A
 SG_ be_tau : 39|13@0- (0.02,0) [-80|80] "Nm" A
 SG_ flag : 52|1@1+ (1,0) [0|1] "" A
 SG_ free : 56|8@1+ (1,0) [0|0] "" A

BO_ 257 MUX: 8 A
 SG_ sel M : 0|8@1+ (1,0) [0|255] "" A
 SG_ a m0 : 8|16@1+ (1,0) [0|65535] "" A
 SG_ b m1 : 8|16@1+ (1,0) [0|65535] "" A
'''


@pytest.fixture(scope="module")
def db():  # noqa: ANN201
    return cantools.database.load_string(DBC, database_format="dbc")


def _cantools(msg, values: dict[str, float]) -> bytes:  # noqa: ANN001
    clamped = {}
    for sig in msg.signals:
        v = values[sig.name]
        lo = -math.inf if sig.minimum is None else sig.minimum
        hi = math.inf if sig.maximum is None else sig.maximum
        clamped[sig.name] = min(max(v, lo), hi)
    return bytes(msg.encode(clamped, scaling=True, strict=False))


def test_mixed_byte_orders_signed_and_odd_widths_match_cantools(db) -> None:  # noqa: ANN001
    msg = db.get_message_by_name("MIXED")
    dynamic = ("le_pos", "le_odd", "be_tau", "flag")
    pack = shift_packer(msg, dynamic, {"free": 0.0})
    assert pack is not None
    rng = random.Random(7)
    rows = [[-20.0, 10.0, -80.0, 0.0], [20.0, 1000.0, 80.0, 1.0], [-25.0, 0.0, -99.0, -1.0],
            [25.0, 2000.0, 99.0, 2.0], [0.0005, 10.25, 0.01, 0.4999]]
    rows += [[rng.uniform(-30, 30), rng.uniform(0, 1100), rng.uniform(-100, 100), rng.uniform(-1, 2)]
             for _ in range(300)]
    for row in rows:
        assert pack(row) == _cantools(msg, {**dict(zip(dynamic, row, strict=True)), "free": 0.0}), row


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_value_that_is_not_finite_is_an_error(db, bad: float) -> None:  # noqa: ANN001
    arm = load_dbc()
    feedback = shift_packer(arm.get_message_by_name("JOINT1_FEEDBACK"), ("position", "velocity", "torque"),
                            {"motor_id": 1.0, "temperature": 30.0, "error": 0.0})
    mixed = shift_packer(db.get_message_by_name("MIXED"), ("le_pos", "le_odd", "be_tau", "flag"), {"free": 0.0})
    assert feedback is not None and mixed is not None
    with pytest.raises(ParameterError, match=r"JOINT1_FEEDBACK\.velocity: value .* is not finite"):
        feedback([0.0, bad, 0.0])
    with pytest.raises(ParameterError, match=r"MIXED\.be_tau: value .* is not finite"):
        mixed([0.0, 10.0, bad, 0.0])


def test_the_arm_protocols_messages_match_cantools_at_and_beyond_their_ranges() -> None:
    arm = load_dbc()
    msg = arm.get_message_by_name("JOINT3_FEEDBACK")
    pack = shift_packer(msg, ("position", "velocity", "torque"), {"motor_id": 3.0, "temperature": 30.0, "error": 0.0})
    truth = arm.get_message_by_name("ARM_TRUTH_B")
    pack_truth = shift_packer(truth, ("tau_d_5", "tau_d_6", "tau_d_7"), {"tau_d_8": 0.0})
    assert pack is not None and pack_truth is not None
    rng = random.Random(3)
    for _ in range(300):
        q, qd, tau = rng.uniform(-14, 14), rng.uniform(-9, 9), rng.uniform(-100, 100)
        assert pack([q, qd, tau]) == _cantools(msg, {"motor_id": 3, "position": q, "velocity": qd, "torque": tau,
                                                     "temperature": 30, "error": 0})
        d = [rng.uniform(-200, 200) for _ in range(3)]
        assert pack_truth(d) == _cantools(truth, {"tau_d_5": d[0], "tau_d_6": d[1], "tau_d_7": d[2], "tau_d_8": 0})


def test_messages_it_does_not_fit_get_none(db) -> None:  # noqa: ANN001
    assert shift_packer(db.get_message_by_name("MUX"), ("a",), {"sel": 0.0, "b": 0.0}) is None  # multiplexed
    msg = db.get_message_by_name("MIXED")
    assert shift_packer(msg, ("le_pos",), {}) is None  # signals left without a value
    assert shift_packer(msg, ("le_pos", "le_odd", "be_tau", "flag", "free"), {"free": 0.0}) is None  # both
