"""The listener's lag behind the bus (fto_fmi.live.lag): frames fed with chosen timestamps and a host clock
the test sets, so nothing here depends on how fast the machine runs. The listener-level runs model a machine:
frames reach the listener at a chosen host time (a late sender: later than their stamps), and each cycle
costs the listener a chosen time; a cycle waits until the listener is done with the previous one."""

from __future__ import annotations

import time
from dataclasses import replace

import can
import numpy as np
import pytest

from fto_fmi.can.joint_map import JointMap
from fto_fmi.cli.listen import _status_line, _summary_text
from fto_fmi.live.assembler import CycleAssembler
from fto_fmi.live.lag import LagMeter
from fto_fmi.live.listener import WAITS, LiveEstimator
from fto_fmi.live.protocol import decode_alarm, load_dbc
from fto_fmi.live.transmitter import scenario_frames
from fto_fmi.pipeline import StreamingEstimator, build_observers
from fto_fmi.sim import get_scenario

PERIOD = 1e-3
T0 = 1000.0


@pytest.fixture(scope="module")
def db():  # noqa: ANN201
    return load_dbc()


def test_lag_by_the_frames_alone_is_newest_frame_minus_sample_time() -> None:
    m = LagMeter(limit=0.05)
    for stamp in (10.000, 10.001, 10.0004):  # the newest counts, not the latest
        m.frame(stamp)
    assert m.sample(9.990) is None and m.current == pytest.approx(0.011)
    m.frame(10.070)
    assert m.sample(10.000) == "over" and m.lagging and m.episodes == 1
    assert m.sample(10.040) is None and m.lagging  # 30 ms: above half the limit, still lagging
    assert m.sample(10.050) == "back" and not m.lagging  # 20 ms < 25 ms
    assert m.over == 2 and m.describe()["lagging_samples"] == 2
    assert m.describe()["max_ms"] == pytest.approx(70.0, abs=0.1)


def test_host_clock_reveals_a_backlog_the_frames_cannot_show() -> None:
    m = LagMeter(limit=0.05)
    for k in range(10):  # in step with the bus, waiting for each sample's frame: 0.3 ms transit
        m.frame(5.0 + k * PERIOD)
        m.sample(5.0 + k * PERIOD, host=5.0003 + k * PERIOD, fresh=True)
    assert m.offset == pytest.approx(0.0003) and m.current == pytest.approx(0.0, abs=1e-12)
    m.frame(5.010)
    # the listener reads the frame of 5.010 s at host time 5.0903 without having waited for it: 80 ms of
    # frames queued behind it
    assert m.sample(5.010, host=5.0903) == "over" and m.current == pytest.approx(0.080)
    assert m.describe()["current_ms"] == pytest.approx(80.0)
    assert m.describe()["clock_offset_ms"] == pytest.approx(0.3)


def test_a_late_sender_is_not_a_lagging_listener() -> None:
    """A sender that stamps each frame with its planned sample time and falls behind its plan (a stall, then
    a drift): the frames reach the listener ever later than their stamps, but the listener waits for each one
    (fresh), so it is not behind the bus. The smallest-transit estimate took the sender's lateness for lag."""
    m = LagMeter(limit=0.05)
    late = 0.0
    for k in range(2000):
        stamp = 20.0 + k * PERIOD
        if k == 500:
            late += 0.2    # the sender stalled 200 ms
        elif k > 1000:
            late += 3e-4   # then it runs 30 % slow: 300 ms later still by the end
        m.frame(stamp)
        assert m.sample(stamp, host=stamp + 3e-4 + late, fresh=True) is None
    d = m.describe()
    assert d["max_ms"] == 0.0 and d["episodes"] == 0 and not d["lagging"]
    assert d["clock_offset_ms"] == pytest.approx((0.2 + 999 * 3e-4 + 3e-4) * 1e3)
    # and a backlog on top of the late sender still shows: 30 ms of frames queued behind the one read
    m.frame(22.0)
    m.sample(22.0, host=22.0 + 3e-4 + late + 0.030)
    assert m.current == pytest.approx(0.030)


def test_limit_must_be_positive() -> None:
    with pytest.raises(ValueError, match="lag limit must be > 0 s"):
        LagMeter(limit=0.0)


class _Capture(can.BusABC):
    """A bus that keeps what is sent."""

    def __init__(self) -> None:
        super().__init__(channel="capture")
        self.sent: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[None, bool]:
        return None, False


SCENARIO = replace(get_scenario("collision"), duration=1.5)
_FRAMES: list[list[can.Message]] = []


class _Slow(StreamingEstimator):
    """A StreamingEstimator whose k-th sample costs ``cost(k)`` s of the machine's clock ``clock[0]``."""

    def __init__(self, clock: list[float], cost, *args, **kw) -> None:  # noqa: ANN001, ANN002, ANN003
        super().__init__(*args, **kw)
        self._clock, self._cost, self._k = clock, cost, 0

    def step(self, *args, **kw):  # noqa: ANN002, ANN003, ANN201
        self._clock[0] += self._cost(self._k)
        self._k += 1
        return super().step(*args, **kw)


def _run(db, cost=lambda k: 1e-4, late=lambda k: 0.0, preempt=lambda k: 0.0, model_waits=True,  # noqa: ANN001, ANN202
         **kw):
    """The collision run's first 1.5 s (hit on joint 2 at 1.2 s) through a listener on a modelled machine:
    the frames of cycle k reach it ``late(k)`` s after their stamps (+ 0.3 ms transport), when it is done
    with the cycles before (it blocks waiting for a frame not there yet: a voluntary switch); cycle k costs
    it ``cost(k)`` s (0.1 ms unless given); before cycle k the OS deschedules it ``preempt(k)`` s (no wait).
    ``model_waits=False``: the listener without the switch counter (idle time alone)."""
    scenario = SCENARIO
    if not _FRAMES:
        _FRAMES.extend(scenario_frames(db, scenario))
    obs = build_observers({"FTO": scenario.observers["FTO"]}, 2)
    clock, waits = [0.0], [0]
    li = LiveEstimator(CycleAssembler(JointMap.default(), db), _Slow(clock, cost, scenario.robot(), obs),
                       host_clock=lambda: clock[0], clock=lambda: clock[0], send=True,
                       waits=(lambda: waits[0]) if model_waits else None, **kw)
    bus = _Capture()
    li.bus = bus
    for k, frames in enumerate(_FRAMES):
        clock[0] += preempt(k)
        for i, f in enumerate(frames):
            stamp = T0 + k * PERIOD + i * 1e-5
            arrives = stamp + 0.0003 + late(k)
            if arrives > clock[0]:  # not there yet: the listener blocks until it comes
                waits[0] += 1
                clock[0] = arrives
            li.on_message_received(can.Message(timestamp=stamp, arbitration_id=f.arbitration_id, data=f.data,
                                               is_extended_id=False))
    li.finish()
    bus.shutdown()
    return li, [decode_alarm(db, m) for m in bus.sent if m.arbitration_id == 0x080]


def test_a_listener_in_step_with_the_bus_does_not_lag(db) -> None:  # noqa: ANN001
    li, alarms = _run(db)
    lag = li.summary()["lag"]
    assert lag["count"] == li.counters.estimates == 1501
    # the first samples come from the grid acquisition's held-back frames (~8 periods late), the rest in step
    assert lag["p99_ms"] <= 0.2 and lag["episodes"] == 0 and not lag["lagging"]
    assert li.counters.lag_warnings == 0 and li.counters.unreliable_alarms == 0
    assert any(a["state"] == "collision" for a in alarms) and not any(a["unreliable"] for a in alarms)
    onsets = [e for e in li.events if e["kind"] == "detection" and e["phase"] == "onset"]
    assert onsets and all(e["reliable"] for e in onsets)


def test_a_late_sender_does_not_make_the_listener_lag(db) -> None:  # noqa: ANN001
    """The sender stalls 200 ms at 0.5 s, then runs 30 % slow (its frames still stamped with their planned
    times); the listener waits for every cycle: no lag, no warning, reliable alarms."""
    li, alarms = _run(db, late=lambda k: (0.2 if k >= 500 else 0.0) + 3e-4 * max(0, k - 1000))
    lag = li.summary()["lag"]
    assert lag["count"] == 1501 and lag["p99_ms"] <= 0.2 and lag["max_ms"] <= 10.0 and lag["episodes"] == 0
    assert lag["clock_offset_ms"] == pytest.approx(200.0 + 0.3 * 500 + 0.4, abs=0.1)
    assert li.counters.lag_warnings == 0 and li.counters.unreliable_alarms == 0
    assert any(a["state"] == "collision" for a in alarms) and not any(a["unreliable"] for a in alarms)


def test_a_backlog_past_the_limit_warns_and_marks_the_alarms_unreliable(db) -> None:  # noqa: ANN001
    # cycles 850 … 1149 cost the listener 1.5 ms each: it falls 0.5 ms further behind per cycle (150 ms by
    # cycle 1149), then works the backlog off at 0.9 ms per cycle (back below 25 ms near cycle 1289)
    li, alarms = _run(db, cost=lambda k: 1.5e-3 if 850 <= k < 1150 else 1e-4)
    s = li.summary()
    lag = s["lag"]
    assert lag["episodes"] == 1 and li.counters.lag_warnings == 1
    assert lag["max_ms"] == pytest.approx(150.0, abs=1.0)
    warns = [e for e in li.events if e["kind"] == "lag"]
    assert [e["phase"] for e in warns] == ["over", "back"]
    assert warns[0]["t"] == pytest.approx(0.950, abs=3e-3) and warns[0]["limit_ms"] == 50.0
    assert warns[1]["t"] == pytest.approx(1.289, abs=3e-3)
    assert lag["lagging_samples"] == pytest.approx(339, abs=5)
    # the collision at 1.2 s is detected while 200 ms behind: its alarm is marked unreliable, on the bus too
    onsets = [e for e in li.events if e["kind"] == "detection" and e["phase"] == "onset"]
    assert onsets and all(not e["reliable"] for e in onsets if 0.901 <= float(e["onset"]) <= 1.3)
    assert li.counters.unreliable_alarms >= 1
    assert any(a["state"] in ("contact", "collision") and a["unreliable"] for a in alarms)
    text = _summary_text(s)
    assert "lag behind the bus" in text and "WARNING: lagged more than 50.0 ms behind the bus 1 time(s)" in text


def test_a_listener_descheduled_during_a_backlog_has_not_caught_up(db) -> None:  # noqa: ANN001
    """150 ms of backlog as above, and the OS takes the CPU away for 5 ms at cycle 1000 (75 ms behind): the
    long pause before that cycle is no wait for fresh frames (no voluntary switch), so the backlog still
    shows. Judged by the idle time alone, the pause looked like waiting and hid the 75 ms built before it."""
    def cost(k: int) -> float:
        return 1.5e-3 if 850 <= k < 1150 else 1e-4

    def preempt(k: int) -> float:
        return 5e-3 if k == 1000 else 0.0

    li, _ = _run(db, cost=cost, preempt=preempt)
    assert li.summary()["lag"]["max_ms"] == pytest.approx(155.0, abs=1.0)
    li, _ = _run(db, cost=cost, preempt=preempt, model_waits=False)
    assert li.summary()["lag"]["max_ms"] < 100.0  # what the switch counter is for


def test_the_thread_switch_counter_counts_a_blocking_wait() -> None:
    if WAITS is None:
        pytest.skip("no per-thread switch counter on this system (RUSAGE_THREAD)")
    before = WAITS()
    time.sleep(0.01)  # blocks: a voluntary context switch
    assert WAITS() > before


def test_lag_limit_is_an_option_and_frames_alone_judge_a_replay(db) -> None:  # noqa: ANN001
    def cost(k: int) -> float:  # cycles 100 … 149 cost 1.5 ms: 25 ms behind by cycle 149
        return 1.5e-3 if 100 <= k < 150 else 1e-4

    li, _ = _run(db, cost, max_lag=0.01, lag_host=False)  # host clock ignored
    assert li.summary()["lag"]["max_ms"] <= 0.1 and li.counters.lag_warnings == 0
    li, _ = _run(db, cost, max_lag=0.01)
    assert li.counters.lag_warnings == 1 and li.summary()["lag"]["limit_ms"] == 10.0
    with pytest.raises(Exception, match="lag limit must be > 0 s"):
        _run(db, max_lag=0.0)


def test_status_line_shows_the_lag() -> None:
    st = {"elapsed": 1.0, "rate_hz": 1000.0, "cycles": 10, "dropped": 0, "unknown": 0, "p99_ms": 0.2,
          "alarm": "none", "stale": [], "tau_ext": None, "lag_ms": 73.25, "lagging": True}
    line = _status_line(st)
    assert "lag 73.2 ms" in line and "LAGGING (alarms unreliable)" in line
    assert "LAGGING" not in _status_line({**st, "lag_ms": 1.0, "lagging": False})
    assert np.isfinite(st["lag_ms"])
