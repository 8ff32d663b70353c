"""The cycle assembler's and the listener's fast paths (mode trigger, edge "closes": a routed frame taken inline,
a tick every source sent formed in one pass, its rows filled by one generated function; the listener asking
for stale joints only when one may be) give exactly what the generic code gives, on the Panda's frames with
faults: dropped frames (a lost trigger: superseded frames; a lost feedback frame: a dropped tick), a joint that
goes silent (stale joint, joint timeout, back again), a position jump (restart), truth frames missing, a gap,
a time jump, a duplicate frame, a frame of the wrong length, an unknown ID and an error frame."""

from __future__ import annotations

import math
from dataclasses import replace

import can
import numpy as np
import pytest

from fto_fmi.can.assembler import CycleAssembler
from fto_fmi.can.fastdecode import _signed
from fto_fmi.can.joint_map import JointMap
from fto_fmi.live.listener import LiveEstimator
from fto_fmi.live.protocol import load_dbc
from fto_fmi.live.transmitter import encode_run, scenario_for
from fto_fmi.pipeline import StreamingEstimator, build_observers

PERIOD = 1e-3
T0 = 700.0


@pytest.fixture(scope="module")
def db():  # noqa: ANN201
    return load_dbc()


@pytest.fixture(scope="module")
def panda():  # noqa: ANN201
    pytest.importorskip("pinocchio")
    from fto_fmi.robots.select import robot_from_args

    return robot_from_args("panda")


@pytest.fixture(scope="module")
def faulty_frames(db, panda):  # noqa: ANN001, ANN201
    """0.6 s of the Panda collision run with a fault every few dozen ticks (see the module docstring)."""
    run = scenario_for("panda_collision", duration=0.6).run(seed=0)
    s = run.samples
    q = s.q.copy()
    q[300:, 2] += 0.5  # the arm restarted: joint 3 jumps by 0.5 rad beyond what its velocity explains
    cycles = encode_run(db, s.t, q, s.qd, s.tau, run.tau_d)
    trigger = max(f.arbitration_id for f in cycles[0] if 0x100 < f.arbitration_id < 0x180)  # JOINT7_FEEDBACK
    out: list[can.Message] = []
    t_shift = 0.0
    for k, frames in enumerate(cycles):
        if k == 420:
            t_shift += 0.2  # a gap: 0.2 s of silence
        if k == 480:
            t_shift -= 0.3  # the clock went back: a time jump
        for i, f in enumerate(frames):
            aid = f.arbitration_id
            if k == 40 and aid == trigger:
                continue  # a lost trigger: this tick's frames are superseded by the next tick's
            if k == 60 and i == 2:
                continue  # a lost feedback frame: that tick is dropped
            if 100 <= k < 180 and aid == 0x103:
                continue  # joint 3 goes silent for 80 ms (stale, then back)
            if 200 <= k < 210 and aid >= 0x180:
                continue  # the truth frames stop for 10 ticks
            stamp = T0 + t_shift + k * PERIOD + i * 1e-5
            data = f.data
            if k == 250 and i == 0:
                out.append(can.Message(timestamp=stamp, arbitration_id=aid, data=data[:5], is_extended_id=False))
            out.append(can.Message(timestamp=stamp, arbitration_id=aid, data=data, is_extended_id=False))
            if k == 260 and i == 1:
                out.append(can.Message(timestamp=stamp + 2e-6, arbitration_id=aid, data=data, is_extended_id=False))
        if k == 270:
            out.append(can.Message(timestamp=T0 + t_shift + k * PERIOD + 5e-4, arbitration_id=0x7AB,
                                   data=bytes(8), is_extended_id=False))
            out.append(can.Message(timestamp=T0 + t_shift + k * PERIOD + 6e-4, arbitration_id=0x20000004,
                                   is_error_frame=True, data=bytes(8)))
    return out


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b, equal_nan=True))


def _assemble(db, panda, frames, fast):  # noqa: ANN001, ANN202
    asm = CycleAssembler(JointMap.mit_arm(panda.joint_names), db, fast=fast)
    cycles, stale = [], []
    for m in frames:
        cycles += asm.feed(m)
        stale.append(asm.stale_joints(0.02))
    return cycles + asm.flush(), stale, asm


def test_the_fast_assembler_forms_the_generic_samples_and_counts(db, panda, faulty_frames) -> None:  # noqa: ANN001
    (a, stale_a, fast), (b, stale_b, slow) = (_assemble(db, panda, faulty_frames, f) for f in (True, False))
    assert fast._closes_fast and not slow._closes_fast
    assert len(a) == len(b) > 400
    for x, y in zip(a, b, strict=True):
        assert (x.t, x.index, x.reset, x.reason, x.held, x.irregular) == (y.t, y.index, y.reset, y.reason, y.held,
                                                                           y.irregular)
        for field in ("q", "qd", "tau", "tau_ext_ref", "state"):
            assert _same(getattr(x, field), getattr(y, field)), (x.index, field)
    assert fast.counters.as_dict() == slow.counters.as_dict()
    assert stale_a == stale_b and fast.last_seen == slow.last_seen
    c = fast.counters
    # every fault was seen (so the comparison above covered each rule)
    assert c.superseded_frames >= 1 and c.dropped_cycles >= 80 and c.missing["panda_joint3"] >= 80
    assert c.truth_missing >= 3 and c.restarts == 1 and c.gaps == 1 and c.time_jumps == 1
    assert c.bad_dlc == 1 and c.unknown_ids == 1 and c.error_frames == 1
    assert {x.reason for x in a if x.reset} == {"start", "restart", "gap", "time_jump"}
    assert any(x.tau_ext_ref is None for x in a) and any(s == [2] for s in stale_a)


class _AlwaysAsked(CycleAssembler):
    """An assembler that never says its joints are fresh: the listener asks for stale joints at every frame
    (what it did before ``fresh_until``)."""

    @property  # type: ignore[override]
    def fresh_until(self) -> float:
        return -math.inf

    @fresh_until.setter
    def fresh_until(self, value: float) -> None:
        pass


def _listen(db, panda, frames, cls, fast):  # noqa: ANN001, ANN202
    got: list[tuple[float, np.ndarray]] = []
    est = StreamingEstimator(panda, build_observers(["FTO"], 7))
    li = LiveEstimator(cls(JointMap.mit_arm(panda.joint_names), db, fast=fast), est, joint_timeout=0.02,
                       lag_host=False, on_estimate=lambda t, e: got.append((t, e["FTO"])))
    for m in frames:
        li.on_message_received(m)
    li.finish()
    return li, got


def test_the_listener_on_the_fast_paths_raises_the_same_alarms_and_notes(db, panda, faulty_frames) -> None:  # noqa: ANN001
    runs = [_listen(db, panda, faulty_frames, cls, fast)
            for cls, fast in ((CycleAssembler, True), (_AlwaysAsked, False), (_AlwaysAsked, True))]
    (ref, ref_est), others = runs[0], runs[1:]
    timeouts = [e for e in ref.events if e["kind"] == "joint_timeout"]
    # joint 3 went silent, then every joint but the sender of the first frame after the gap
    assert timeouts and timeouts[0]["joints"] == ["panda_joint3"] and ref.counters.joint_timeouts == 2
    assert any(e["kind"] == "joints_reporting" for e in ref.events)
    assert ref.counters.processing_errors == 0 and ref.counters.resets == 3
    for li, est in others:
        assert li.events == ref.events
        assert li.counters == ref.counters and li.assembler.counters == ref.assembler.counters
        assert len(est) == len(ref_est) and all(t == u and np.array_equal(x, y)
                                                for (t, x), (u, y) in zip(est, ref_est, strict=True))
        assert [e.to_dict() for e in li.detector.events()] == [e.to_dict() for e in ref.detector.events()]
        assert li.stale == ref.stale and li.alarm == ref.alarm


def test_microsecond_rounding_is_the_text_round_trip() -> None:
    """The sample time rounded to 1 µs with round(t, 6) is what float(f"{t:.6f}") gives (both correctly
    rounded), on bus-clock and epoch stamps and on near-ties."""
    rng = np.random.default_rng(3)
    values = np.concatenate([rng.uniform(0, 10, 4000), 1.7e9 + rng.uniform(0, 1e5, 4000),
                             T0 + np.arange(4000) * PERIOD + rng.normal(0, 2e-6, 4000),
                             (np.arange(2000) + 0.5) * 1e-6, -(np.arange(200) + 0.5) * 1e-6])
    for t in [*values.tolist(), 0.0, -0.0, 1e-7, 123.4565, 2.0000005, math.inf]:
        assert round(t, 6) == float(f"{t:.6f}"), t


def test_the_inline_sign_extension_is_twos_complement() -> None:
    """fastdecode's generated ``(raw ^ s) − s`` (s the sign bit) is the two's complement of every raw value."""
    rng = np.random.default_rng(4)
    for length in range(1, 65):
        s = 1 << (length - 1)
        raws = {0, 1, s - 1, s, (1 << length) - 1, *(int(x) % (1 << length) for x in rng.integers(0, 2**62, 20))}
        for raw in raws:
            assert (raw ^ s) - s == _signed(raw, length), (length, raw)


def test_a_fast_assembler_of_another_mode_takes_the_generic_path(db) -> None:  # noqa: ANN001
    time_map = replace(JointMap.default(), sampling=replace(JointMap.default().sampling, mode="time"))
    asm = CycleAssembler(time_map, db)
    assert asm.fast and not asm._closes_fast


@pytest.mark.parametrize("layout", ["arm", "odrive", "mit", "canopen"])
def test_every_shipped_layout_gives_the_same_samples_on_both_paths(layout: str) -> None:
    """The layouts' joint maps (their gains, offsets and sampling modes) with frames dropped, a slower effort
    and a restart, through the fast and the generic assembler: the same samples and counters."""
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "tools"))
    import make_can_layout_logs as layouts

    jm = JointMap.load(root / "logs" / f"{layout}_joint_map.toml")
    k = np.arange(240)
    t = k * PERIOD
    q = np.stack([0.3 * np.sin(3 * t), 0.2 * np.cos(2 * t)], axis=1)
    q[150:, 1] += 0.6  # a restart
    qd, tau, tau_d = 0.9 * np.cos(3 * t)[:, None] + 0 * q, 2.0 + 0 * q, 0.5 * np.sin(5 * t)[:, None] + 0 * q
    frames = layouts.layout_frames(layout, t, q, qd, tau, tau_d, effort_every=2 if layout == "odrive" else 1,
                                   drop=lambda k, name: (7 * k + sum(map(ord, name))) % 53 == 0)
    runs = []
    for fast in (True, False):
        asm = CycleAssembler(jm, jm.load_dbc(), fast=fast)
        out = [c for m in frames for c in asm.feed(m)] + asm.flush()
        runs.append((out, asm.counters.as_dict()))
    (a, ca), (b, cb) = runs
    assert ca == cb and len(a) == len(b) > 150
    for x, y in zip(a, b, strict=True):
        assert (x.t, x.reset, x.reason, x.held) == (y.t, y.reset, y.reason, y.held)
        for field in ("q", "qd", "tau", "tau_ext_ref"):
            assert _same(getattr(x, field), getattr(y, field)), (layout, x.index, field)
    assert ca["restarts"] == 1 and ca["dropped_cycles"] + ca["held_values"] >= 3


def test_fresh_until_is_never_past_the_stale_test() -> None:
    """Frames up to ``fresh_until`` need no stale check: ``floor >= now - timeout`` holds there as floats round,
    and it lies within a few ulps of ``floor + timeout``."""
    from fto_fmi.can.assembler import _fresh_until

    rng = np.random.default_rng(5)
    floors = np.concatenate([T0 + rng.uniform(0, 10, 3000), 1.7e9 + rng.uniform(0, 1e4, 3000), rng.uniform(0, 1, 300)])
    for floor in floors.tolist():
        for timeout in (0.05, 0.02, 0.1, float(rng.uniform(1e-3, 1.0))):
            until = _fresh_until(floor, timeout)
            assert floor >= until - timeout
            assert until >= floor + timeout - 8 * math.ulp(floor + timeout)
