"""Sample times of a late, bursty sender: frames stamped when they were sent (SocketCAN stamps on reception,
so does a bridge that does not keep the sender's stamps) instead of when the arm measured them.

A sender that stalls and then sends its backlog at once compresses the sample intervals; the observers then
integrate over the wrong time steps and their estimates jump — false collision alarms on a quiet arm, the
last session's thousands of false alarms per minute on the loopback bridge. The grid clock (``listen
--rate``) puts such samples back on the arm's period; it must not re-anchor on the burst (that moves the
whole stall into one sample interval). On the frame clock the irregular intervals are counted and the alarms
raised on them marked unreliable. Everything here is fed in process with chosen stamps: no machine timing."""

from __future__ import annotations

from dataclasses import replace

import can
import numpy as np
import pytest

from fto_fmi.can.joint_map import JointMap
from fto_fmi.live.assembler import CycleAssembler
from fto_fmi.live.listener import LiveEstimator
from fto_fmi.live.protocol import load_dbc
from fto_fmi.live.transmitter import scenario_frames
from fto_fmi.pipeline import StreamingEstimator, build_observers
from fto_fmi.sim import get_scenario

PERIOD = 1e-3
T0 = 1000.0


@pytest.fixture(scope="module")
def run():  # noqa: ANN201
    db = load_dbc()
    scenario = replace(get_scenario("collision"), duration=3.0)
    return db, scenario, scenario_frames(db, scenario)


def _send_times(n: int, seed: int = 1) -> np.ndarray:
    """When a loaded sender gets cycle k out (s from the start): due at k·period, but now and then it
    stalls 5 … 30 ms and then sends its backlog 0.1 ms apart until it is on time again."""
    rng = np.random.default_rng(seed)
    out, clock = np.empty(n), 0.0
    for k in range(n):
        if rng.random() < 0.02:
            clock += rng.uniform(0.005, 0.03)
        clock = max(clock + 1e-4, k * PERIOD)
        out[k] = clock
    return out


def _listen(db, scenario, cycles, stamps, period=None):  # noqa: ANN001, ANN202
    got: list[tuple[float, np.ndarray]] = []
    est = StreamingEstimator(scenario.robot(), build_observers({"FTO": scenario.observers["FTO"]}, 2))
    li = LiveEstimator(CycleAssembler(JointMap.default(), db, period=period), est, lag_host=False,
                       on_estimate=lambda t, e: got.append((t, e["FTO"].copy())))
    for k, cycle in enumerate(cycles):
        for i, f in enumerate(cycle):
            li.on_message_received(can.Message(timestamp=T0 + stamps[k] + i * 1e-6, arbitration_id=f.arbitration_id,
                                               data=f.data, is_extended_id=False))
    li.finish()
    return li, np.array([t for t, _ in got]), np.array([e for _, e in got])


def _false_alarms(li: LiveEstimator) -> int:
    score = li.detection_score()
    assert score is not None
    return sum(score[j][level]["false_alarms"] for j in score for level in ("contact", "collision"))


def test_the_grid_clock_keeps_a_bursty_senders_samples_on_the_arms_period(run) -> None:  # noqa: ANN001
    """With ``period`` the bursty run gives the on-time run's sample times and estimates exactly: no
    re-anchoring on a burst, no false alarm."""
    db, scenario, cycles = run
    on_time = np.arange(len(cycles)) * PERIOD
    ref, t_ref, est_ref = _listen(db, scenario, cycles, on_time, period=PERIOD)
    late, t_late, est_late = _listen(db, scenario, cycles, _send_times(len(cycles)), period=PERIOD)
    assert late.assembler.counters.clock_resyncs == 0 and late.counters.estimates == len(cycles)
    np.testing.assert_array_equal(t_late, t_ref)
    np.testing.assert_array_equal(est_late, est_ref)
    assert _false_alarms(ref) == 0 and _false_alarms(late) == 0
    assert [e.to_dict() for e in late.detector.events()] == [e.to_dict() for e in ref.detector.events()]


def test_the_grid_clock_still_re_anchors_when_ticks_were_lost_without_trace(run) -> None:  # noqa: ANN001
    """Frames 50 ms ahead of the grid at the sender's pace (time went on, no tick counted lost): re-anchored
    once, after RESYNC_AFTER samples, on the frame time."""
    from fto_fmi.can.assembler import RESYNC_AFTER

    db, scenario, cycles = run
    stamps = np.arange(len(cycles)) * PERIOD
    stamps[1500:] += 0.05
    li, t, _ = _listen(db, scenario, cycles, stamps, period=PERIOD)
    steps = np.round(np.diff(t) / PERIOD, 6)
    assert li.assembler.counters.clock_resyncs == 1
    jump = int(np.flatnonzero(steps > 2)[0])
    assert jump == 1500 - 1 + RESYNC_AFTER - 1 and steps[jump] == pytest.approx(51.0)
    assert set(np.delete(steps, jump).tolist()) == {1.0}


def test_bursty_stamps_on_the_frame_clock_are_counted_and_their_alarms_unreliable(run) -> None:  # noqa: ANN001
    """On the frame clock the bursty run's estimates are off (false alarms); each irregular interval is
    counted, noted, and every alarm raised on one is marked unreliable. The on-time run: none of it."""
    db, scenario, cycles = run
    ref, _, _ = _listen(db, scenario, cycles, np.arange(len(cycles)) * PERIOD)
    assert ref.assembler.counters.irregular_intervals == 0 and ref.counters.unreliable_alarms == 0
    assert _false_alarms(ref) == 0
    li, _, _ = _listen(db, scenario, cycles, _send_times(len(cycles)))
    assert _false_alarms(li) > 0  # what the sample times do to the estimate
    assert li.assembler.counters.irregular_intervals > 0
    assert any(e["kind"] == "irregular_timing" for e in li.events)
    score = li.detection_score()
    assert score is not None
    onsets = [e for e in li.events if e["kind"] == "detection" and e["phase"] == "onset"]
    assert len(onsets) >= _false_alarms(li) and all(not e["reliable"] for e in onsets)
    assert li.counters.unreliable_alarms > 0
