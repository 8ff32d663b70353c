"""Collision detection: comparator, thresholds, events on the collision scenario, batch == stream, scores."""

from __future__ import annotations

import numpy as np
import pytest

from fto_fmi.detect import (
    LEVELS,
    Detector,
    DetectorConfig,
    Event,
    Thresholds,
    detect,
    hysteresis_state,
    reference_episodes,
    score_detection,
    thresholds_from_noise,
)
from fto_fmi.errors import FtoError, ParameterError
from fto_fmi.pipeline import build_observers, estimate
from fto_fmi.sim import get_scenario

OBSERVERS = ("FTO", "ESO", "GMO", "NDOB")


@pytest.fixture(scope="module")
def collision():
    """The collision scenario (seed 0) and the reference-backend estimates of four observers."""
    sc = get_scenario("collision")
    samples = sc.run(seed=0).samples
    est = estimate(samples, sc.robot(), build_observers(list(OBSERVERS), 2), backend="reference")
    return samples, est


def _naive_state(x: np.ndarray, lower: float, upper: float) -> np.ndarray:
    on, out = False, np.zeros(x.size, dtype=bool)
    for k, v in enumerate(x):
        if not on and v > upper:
            on = True
        elif on and v < lower:
            on = False
        out[k] = on
    return out


def test_hysteresis_matches_a_plain_loop() -> None:
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal(5000)) * 0.1
    x[100:110] = np.nan  # NaN keeps the state (comparisons with NaN are false)
    for lower, upper in ((0.5, 1.0), (1.0, 1.0), (-0.5, 2.0)):
        assert np.array_equal(hysteresis_state(x, lower, upper), _naive_state(x, lower, upper))


def test_collision_events_at_the_right_joints_and_times(collision) -> None:
    samples, est = collision
    episodes = reference_episodes(samples.t, samples.tau_ext_ref)
    assert [(e.joint, e.onset) for e in episodes] == [(1, pytest.approx(1.201)), (0, pytest.approx(2.601))]
    for name in OBSERVERS:
        det = detect(samples.t, est.tau_ext[name], samples.joint_names)
        contact = [e for e in det.events if e.level == "contact"]
        hits = [(e.joint, e.joint_name) for e in contact]
        if name != "NDOB":  # NDOB reacts to the other joint's acceleration (the paper says so too)
            assert hits == [(1, "joint2"), (0, "joint1")], name
        scores = score_detection(det.events, episodes, samples.joint_names)
        for jn in samples.joint_names:
            for level in LEVELS:
                s = scores[jn][level]
                assert s["detected"] == 1 and s["missed"] == 0, (name, jn, level)
                assert 0.0 <= s["max_delay"] <= 0.03, (name, jn, level, s)
            # a collision lies inside its contact event: it starts later and ends sooner
        for ev in det.events:
            if ev.level == "collision":
                outer = [c for c in contact if c.joint == ev.joint and c.onset <= ev.onset]
                assert outer and outer[-1].end is not None and ev.end is not None and ev.end <= outer[-1].end
                assert abs(ev.peak) >= det.thresholds.collision_upper[ev.joint]  # type: ignore[union-attr]
    fto = detect(samples.t, est.tau_ext["FTO"], samples.joint_names)
    first = [e for e in fto.events if e.level == "contact"][0]
    assert 1.201 < first.onset < 1.22 and first.peak > 0  # joint 2 hit with +4 N·m
    second = [e for e in fto.events if e.level == "contact"][1]
    assert 2.601 < second.onset < 2.62 and second.peak < 0  # joint 1 hit with -6 N·m


@pytest.mark.parametrize("blanked", [False, True])
@pytest.mark.parametrize("explicit", [False, True])
def test_streaming_gives_the_batch_events(collision, explicit: bool, blanked: bool) -> None:
    """Also with re-settling windows (``blank``: after a gap or a restart), one in the lead-in and one in
    the middle of joint 2's hit at 1.2 s: the live listener blanks them exactly as ``analyze`` does."""
    samples, est = collision
    given = Thresholds.explicit(2, [0.3, 0.2], [1.0, 0.8], 0.4) if explicit else None
    config = DetectorConfig(thresholds=given)
    blank = np.zeros(len(samples), dtype=bool)
    if blanked:
        blank |= (samples.t >= 0.2) & (samples.t < 0.25)
        blank |= (samples.t >= 1.22) & (samples.t < 1.27)
    for name in OBSERVERS:
        tau = est.tau_ext[name]
        batch = detect(samples.t, tau, samples.joint_names, config, blank=blank if blanked else None)
        det = Detector(samples.joint_names, config)
        reported: list[Event] = []
        for k in range(len(samples)):
            reported += det.feed(samples.t[k], tau[k], blank=bool(blank[k]))
        assert det.events() == batch.events, name
        closed = [e for e in reported if e.end is not None]
        opened = [e for e in reported if e.end is None]
        assert sorted(closed + det.finish(), key=lambda e: (e.onset_index, e.joint, e.level)) == sorted(
            batch.events, key=lambda e: (e.onset_index, e.joint, e.level))
        key = [(e.joint, e.level, e.onset) for e in batch.events]
        assert [(e.joint, e.level, e.onset) for e in opened] == key
        assert det.thresholds is not None and batch.thresholds is not None
        assert np.array_equal(det.thresholds.contact_upper, batch.thresholds.contact_upper)
        assert det.armed_at == batch.armed_at


def test_event_still_on_at_the_end_is_open_in_both_forms() -> None:
    t = np.arange(100) * 0.01
    x = np.zeros((100, 1))
    x[60:, 0] = 3.0
    x[80, 0] = 4.0
    config = DetectorConfig(thresholds=Thresholds.explicit(1, 1.0, 2.0))
    batch = detect(t, x, ["j"], config)
    assert [(e.level, e.onset_index, e.end, e.peak, e.peak_time) for e in batch.events] == [
        ("contact", 60, None, 4.0, t[80]), ("collision", 60, None, 4.0, t[80])]
    det = Detector(["j"], config)
    for k in range(100):
        det.feed(t[k], x[k])
    assert det.finish() == batch.events


def test_thresholds_from_noise_scale_with_sigma() -> None:
    rng = np.random.default_rng(0)
    sigma = np.array([0.2, 0.05])
    lead = 0.3 + sigma * rng.standard_normal((20000, 2))
    thr = thresholds_from_noise(lead, DetectorConfig(k_contact=6, k_collision=12, hysteresis=0.5))
    assert thr.contact_upper == pytest.approx(0.3 + 6 * sigma, rel=0.03)
    assert thr.collision_upper == pytest.approx(0.3 + 12 * sigma, rel=0.03)
    assert np.array_equal(thr.contact_lower, 0.5 * thr.contact_upper)
    quiet = thresholds_from_noise(np.zeros((50, 2)), DetectorConfig(floor=0.07))
    assert np.array_equal(quiet.contact_upper, [0.07, 0.07])
    assert np.array_equal(quiet.collision_upper, [0.07, 0.07])


def test_noise_thresholds_arm_after_the_lead_in(collision) -> None:
    samples, est = collision
    det = detect(samples.t, est.tau_ext["FTO"], samples.joint_names, DetectorConfig(lead_in=0.3))
    assert det.armed_at == pytest.approx(0.3)
    assert all(e.onset >= 0.3 for e in det.events)
    short = detect(samples.t[:200], est.tau_ext["FTO"][:200], samples.joint_names)
    assert short.events == [] and short.thresholds is None and "shorter than" in short.warnings[0]


def test_one_threshold_applies_to_every_joint() -> None:
    thr = Thresholds.explicit(1, 1.0, 2.0).for_joints(3)
    assert thr.n == 3 and np.array_equal(thr.collision_upper, [2.0, 2.0, 2.0])
    with pytest.raises(ParameterError, match="given for 2 joints, the record has 3"):
        Thresholds.explicit(2, 1.0, 2.0).for_joints(3)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"contact": 3.0, "collision": 1.0}, "contact threshold .* exceeds the collision threshold"),
    ({"contact": [1.0, 1.0, 1.0], "collision": 2.0}, "needs 1 or 2 values"),
    ({"contact": -1.0, "collision": 2.0}, "must be finite and > 0"),
    ({"contact": 1.0, "collision": 2.0, "hysteresis": 1.5}, r"hysteresis .* must be in \(0, 1\]"),
])
def test_bad_thresholds_say_what_is_wrong(kwargs: dict, message: str) -> None:
    with pytest.raises(FtoError, match=message):
        Thresholds.explicit(2, **kwargs)


def test_bad_config_and_shapes() -> None:
    with pytest.raises(ParameterError, match="skip < lead_in"):
        DetectorConfig(lead_in=0.01, skip=0.05)
    with pytest.raises(ParameterError, match="k_contact <= k_collision"):
        DetectorConfig(k_contact=10, k_collision=5)
    with pytest.raises(FtoError, match="1 joint names"):
        detect(np.arange(10.0), np.zeros((10, 2)), ["a"])
    det = Detector(["a", "b"], DetectorConfig(thresholds=Thresholds.explicit(2, 1.0, 2.0)))
    with pytest.raises(FtoError, match="sample 0 has 3 values for 2 joints"):
        det.feed(0.0, np.zeros(3))


def test_scoring_counts_delays_misses_and_false_alarms() -> None:
    t = np.arange(1000) * 1e-3
    ref = np.zeros((1000, 2))
    ref[200:300, 0] = 2.0     # episode on joint 0, detected 7 ms late
    ref[600:650, 1] = -1.0    # episode on joint 1, never detected
    est = np.zeros((1000, 2))
    est[207:320, 0] = 1.5
    est[500:510, 0] = 1.5     # false alarm on joint 0
    est[610:640, 0] = 1.5     # joint 0 reacts to joint 1's episode: not an isolation, a false alarm
    det = detect(t, est, ["a", "b"], DetectorConfig(thresholds=Thresholds.explicit(2, 1.0, 2.0)))
    eps = reference_episodes(t, ref)
    scores = score_detection(det.events, eps, ["a", "b"], grace=0.05)
    a, b = scores["a"]["contact"], scores["b"]["contact"]
    assert a["detected"] == 1 and a["delays"] == [pytest.approx(0.007)] and a["false_alarms"] == 2
    assert b["episodes"] == 1 and b["missed"] == 1 and b["mean_delay"] is None and b["false_alarms"] == 0
    assert scores["a"]["collision"]["missed"] == 1  # 1.5 N·m never reaches the 2 N·m collision level


def _naive_delays(events: list[Event], episodes: list, grace: float) -> list:
    used: set[int] = set()
    out = []
    for ep in episodes:
        stop = np.inf if ep.end is None else ep.end + grace
        hit = None
        for i, ev in enumerate(events):
            if i in used:
                continue
            on_before = ev.onset < ep.onset and (ev.end is None or ev.end > ep.onset)
            if on_before or ep.onset <= ev.onset <= stop:
                used.add(i)
                hit = round(max(0.0, ev.onset - ep.onset), 9)
                break
        out.append(hit)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_scoring_cursor_agrees_with_an_exhaustive_search(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(20000) * 1e-3
    ref = np.zeros((20000, 1))
    est = np.zeros((20000, 1))
    for k0 in np.sort(rng.choice(19800, 25, replace=False)):
        ref[k0:k0 + rng.integers(5, 150), 0] = 1.0
    for k0 in np.sort(rng.choice(19800, 40, replace=False)):
        est[k0:k0 + rng.integers(1, 300), 0] = 2.0
    det = detect(t, est, ["a"], DetectorConfig(thresholds=Thresholds.explicit(1, 1.0, 1.5)))
    eps = reference_episodes(t, ref)
    contact = [e for e in det.events if e.level == "contact"]
    for grace in (0.0, 0.05, 0.5):
        s = score_detection(det.events, eps, ["a"], grace)["a"]["contact"]
        assert s["delays"] == _naive_delays(contact, eps, grace)
        assert s["false_alarms"] == len(contact) - s["detected"]


def test_one_value_in_a_list_is_every_joints_threshold() -> None:
    """``--contact 1.5`` parses to [1.5]: one value for every joint, as the help says (not "needs 1, got 1")."""
    thr = Thresholds.explicit(3, [1.5], [3.0])
    assert thr.contact_upper.tolist() == [1.5] * 3 and thr.collision_upper.tolist() == [3.0] * 3


def test_hysteresis_episodes_equal_the_state_path_on_random_signals() -> None:
    """The on-periods found from the runs above the lower threshold are those of the full [N] state
    (NaN holding the state, lower == upper, a lower above the upper taking the state path)."""
    from fto_fmi.detect import _episodes, hysteresis_episodes, hysteresis_state

    rng = np.random.default_rng(11)
    for trial in range(300):
        n = int(rng.integers(1, 400))
        x = np.abs(rng.normal(0.0, 1.0, n)) * rng.choice([0.5, 1.0, 3.0])
        if trial % 3 == 0:
            x[rng.random(n) < 0.1] = np.nan
        lo, hi = sorted(rng.uniform(0.0, 2.5, 2))
        if trial % 7 == 0:
            lo = hi
        if trial % 11 == 0:
            lo, hi = hi + 0.5, lo  # lower above upper
        want = _episodes(hysteresis_state(x, lo, hi))
        got = hysteresis_episodes(x, lo, hi)
        assert got[0].tolist() == want[0].tolist() and got[1].tolist() == want[1].tolist(), trial


def test_column_reductions_equal_numpys() -> None:
    """The per-column sums, maxima and standard deviations the scores use equal NumPy's axis-0 results
    (to 1e-13 relative: the same additions, in the same order, on this NumPy; any order is that close)."""
    from fto_fmi.metrics import column_max, column_std, column_sums

    rng = np.random.default_rng(5)
    for n_rows, n_cols in ((1, 3), (2, 2), (1000, 1), (12345, 2), (5000, 7)):
        x = rng.normal(3.0, 2.0, (n_rows, n_cols)) * 10.0 ** rng.integers(-3, 4, n_cols)
        np.testing.assert_allclose(column_sums(x), np.sum(x, axis=0), rtol=1e-13)
        np.testing.assert_array_equal(column_max(x), x.max(axis=0))
        np.testing.assert_allclose(column_std(x), np.std(x, axis=0), rtol=1e-13)
    x = rng.normal(size=(100, 2))
    x[7, 1] = np.nan
    assert np.isnan(column_max(x)[1]) and np.isnan(column_std(x)[1]) and np.isfinite(column_std(x)[0])
