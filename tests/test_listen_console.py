"""The live console of ``fto-fmi listen``: status line, events in time order with their real peak (the same
as ``analyze`` finds on the same frames), exit 3 and a hint when nothing is heard, ``--log-frames`` read
back by python-can's own readers, ``--json``/``--quiet`` of ``listen`` and ``sim-arm``.

``listen`` runs in process through the CLI (``main``) on python-can's ``virtual`` interface; a thread plays
the arm: it waits for the listener's announcement (``--send`` puts an ``FTO_ALARM`` frame on the bus when
it connects) and then sends frames stamped with their sample times (``preserve_timestamps``), as fast as
the bus takes them. Where the frames form cycles the arm counts the listener's estimate frames (``--send``:
one ``FTO_ESTIMATE_A`` per cycle, sent after the cycle's last frame was read) and, once every cycle is
estimated, stops the listener as Ctrl-C does (the ``stop`` event its signal handlers set); where they form
none the listener stops by itself once the bus stayed quiet (``--stop-when-idle``). Every wait is bounded.
"""

from __future__ import annotations

import contextlib
import csv
import importlib.util
import io
import json
import re
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pytest

from fto_fmi.cli import main
from fto_fmi.cli.listen_console import NO_TRAFFIC_EXIT, SilenceWatch, status_line
from fto_fmi.errors import LogError, ParameterError
from fto_fmi.live.frame_log import FrameLog
from fto_fmi.live.protocol import load_dbc
from fto_fmi.live.transmitter import scenario_frames, wait_for_frame
from fto_fmi.sim import get_scenario

#: Seconds of the collision scenario played per arm run (joint 2 is hit at 1.2 s).
SECONDS = 1.5
#: Absolute time of the first frame (s).
T0 = 1000.0


@pytest.fixture(scope="module")
def db():  # noqa: ANN201
    return load_dbc()


@pytest.fixture(scope="module")
def bridge(tmp_path_factory):  # noqa: ANN001, ANN201
    """One loopback bridge for the module's tests on ``remote`` (each stops its processes before it ends, so
    none hears another's frames), started once."""
    from fto_fmi.live.bridge import Bridge

    with Bridge(channel="console", log=tmp_path_factory.mktemp("bridge") / "bridge.log") as started:
        yield started


def _arm_frames(db, runs: int = 2, seconds: float = SECONDS) -> list[can.Message]:  # noqa: ANN001
    """The collision scenario played ``runs`` times back to back (the arm restarts between runs: its
    positions jump back), frames stamped with their sample times on a µs grid."""
    scenario = replace(get_scenario("collision"), duration=seconds)
    cycles = scenario_frames(db, scenario)
    period = scenario.dt
    out = []
    for r in range(runs):
        offset = T0 + r * (seconds + period)
        for cycle in cycles:
            for f in cycle:
                out.append(can.Message(timestamp=round(offset + f.timestamp, 6), arbitration_id=f.arbitration_id,
                                       data=bytes(f.data), is_extended_id=False))
    return out


class Arm(threading.Thread):
    """Sends ``frames`` on a virtual channel once the listener announced itself (bounded wait); with ``cycles``,
    then reads the listener's estimate frames until ``cycles`` came (bounded wait) and sets ``done``."""

    def __init__(self, channel: str, frames: list[can.Message], alarm_id: int, cycles: int | None = None,
                 estimate_id: int | None = None) -> None:
        super().__init__(daemon=True)
        self.channel, self.frames, self.alarm_id = channel, frames, alarm_id
        self.cycles, self.estimate_id = cycles, estimate_id
        self.heard = False
        self.sent = 0
        self.estimates = 0
        self.done = threading.Event()

    def run(self) -> None:
        bus = can.Bus(interface="virtual", channel=self.channel, preserve_timestamps=True)
        try:
            self.heard = wait_for_frame(bus, self.alarm_id, 60.0)
            if self.heard:
                for f in self.frames:
                    bus.send(f)
                    self.sent += 1
                deadline = time.monotonic() + 60.0
                while self.cycles is not None and self.estimates < self.cycles and time.monotonic() < deadline:
                    m = bus.recv(0.2)
                    self.estimates += m is not None and m.arbitration_id == self.estimate_id
        finally:
            self.done.set()
            bus.shutdown()


@contextlib.contextmanager
def _listening(db, channel: str, frames: list[can.Message], cycles: int | None) -> Iterator[tuple[Arm, list[str]]]:  # noqa: ANN001
    """An :class:`Arm` on ``channel`` and the ``listen`` arguments for the ``main`` call made inside: with
    ``cycles`` the listener is stopped (its ``stop`` event, as Ctrl-C sets it) once the arm counted ``cycles``
    estimate frames, else it stops after 1.5 s of quiet (``--stop-when-idle``). ``--duration 90`` bounds both."""
    import fto_fmi.live.listener as live

    arm = Arm(channel, frames, db.get_message_by_name("FTO_ALARM").frame_id, cycles,
              db.get_message_by_name("FTO_ESTIMATE_A").frame_id)
    real_run = live.run

    def run(*args, stop: threading.Event, **kwargs):  # noqa: ANN002, ANN003, ANN202 - live.run's own
        if cycles is not None:
            threading.Thread(target=lambda: arm.done.wait(120) and stop.set(), daemon=True).start()
        return real_run(*args, stop=stop, **kwargs)

    argv = ["listen", "-i", "virtual", "-c", channel, "--send", "--duration", "90"]
    if cycles is None:
        argv += ["--stop-when-idle", "1.5"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(live, "run", run)
        arm.start()
        try:
            yield arm, argv
        finally:
            arm.join(60)
    assert arm.heard and arm.sent == len(frames), "the arm never heard the listener announce itself"
    if cycles is not None:
        assert arm.estimates == cycles, f"{arm.estimates} of {cycles} cycles estimated within 60 s"


def _listen(db, capsys, channel: str, frames: list[can.Message], *extra: str,  # noqa: ANN001
            cycles: int | None = None) -> tuple[int, str, str]:
    """``fto-fmi listen`` on ``channel`` while an :class:`Arm` sends ``frames`` (``cycles``: see
    :func:`_listening`); (exit code, stdout, stderr)."""
    with _listening(db, channel, frames, cycles) as (_, argv):
        rc = main([*argv, *extra])
    out, err = capsys.readouterr()
    return rc, out, err


def _table(out: str) -> list[list[str]]:
    """The rows of the printed event table (cells split on runs of 2+ spaces)."""
    lines = out.splitlines()
    start = next(k for k, line in enumerate(lines) if line.strip().startswith("onset [s]"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("  ") or line.startswith("  …"):
            break
        rows.append(re.split(r"\s{2,}", line.strip()))
    return rows


@pytest.fixture(scope="module")
def two_runs(db, tmp_path_factory) -> Iterator[dict[str, object]]:  # noqa: ANN001
    """One listen run over two arm runs (a restart between them) with --summary and --log-frames run.log,
    and ``analyze`` of that log: what the console printed, the summary, the batch events."""
    tmp = tmp_path_factory.mktemp("two_runs")
    frames = _arm_frames(db)
    out, err = io.StringIO(), io.StringIO()  # capsys is function scoped: the module's run is captured here
    with _listening(db, "console-two-runs", frames, len(frames) // 3) as (_, argv):
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            # the arm sends faster than real time: a high lag limit keeps lag notes out of the table (mostly)
            rc = main([*argv, "--max-lag", "10", "--summary", str(tmp / "s.json"), "--log-frames",
                       str(tmp / "run.log")])
    assert main(["analyze", str(tmp / "run.log"), "--observers", "FTO", "--no-plots", "--no-report",
                 "-o", str(tmp / "analysis")]) == 0
    with open(tmp / "analysis" / "run" / "events.csv", encoding="utf-8") as fh:
        batch = list(csv.DictReader(fh))
    yield {"rc": rc, "out": out.getvalue(), "err": err.getvalue(), "summary": json.loads((tmp / "s.json").read_text()),
           "batch": batch, "frames": frames, "log": tmp / "run.log"}


def test_events_are_listed_in_time_order_with_resets_between_them(two_runs) -> None:  # noqa: ANN001
    out, s = str(two_runs["out"]), two_runs["summary"]
    assert two_runs["rc"] == 0 and s["exit_code"] == 0
    assert s["assembler"]["frames"] == len(two_runs["frames"])  # type: ignore[arg-type]
    rows = _table(out)
    kinds = ["reset" if "observer reset" in r else r[4] for r in rows if r[1] not in ("lagging", "lag back")]
    assert kinds == ["contact", "collision", "reset", "contact", "collision"], rows
    times = [float(r[0]) for r in rows]
    assert times == sorted(times)
    assert "arm restarted" in rows[2]
    assert abs(times[2] - (SECONDS + 1e-3)) < 2e-3  # the restart: the second run's first cycle
    timeline = s["timeline"]
    assert [r["t"] for r in timeline] == sorted(r["t"] for r in timeline)
    assert "None" not in out and "None" not in str(two_runs["err"])
    assert "listen: alarms 4 (2 collision)" in out


def test_the_real_peak_end_and_duration_are_the_batch_events(two_runs) -> None:  # noqa: ANN001
    """Printed onset, end, duration and peak = ``analyze``'s events.csv of the frames the listener logged;
    the peak is the event's largest |τ̂|, not the value at the threshold crossing."""
    rows = [r for r in _table(str(two_runs["out"])) if "observer reset" not in r]
    batch = two_runs["batch"]
    assert len(rows) == len(batch) == 4  # type: ignore[arg-type]
    for row, ev in zip(rows, batch, strict=True):  # type: ignore[call-overload]
        onset, end, duration, joint, level, peak, peak_at = row[:7]
        assert (joint, level) == (ev["joint"], ev["level"])
        assert float(onset) == pytest.approx(float(ev["onset [s]"]), abs=5e-4)
        assert float(end) == pytest.approx(float(ev["end [s]"]), abs=5e-4)
        assert float(duration) == pytest.approx(float(ev["duration [s]"]), abs=1e-3)
        assert float(peak) == pytest.approx(float(ev["peak [N*m]"]), abs=5e-4)
        assert float(peak_at) == pytest.approx(float(ev["peak_time [s]"]), abs=5e-4)
    s = two_runs["summary"]
    dets = [r for r in s["timeline"] if r["kind"] == "detection"]  # type: ignore[index]
    for det, ev in zip(dets, batch, strict=True):  # type: ignore[call-overload]
        assert det["peak"] == pytest.approx(float(ev["peak [N*m]"]), rel=1e-9, abs=1e-12)
        assert det["open"] is False and det["end"] == pytest.approx(float(ev["end [s]"]), rel=1e-12)
    onset_values = {(e["joint"], e["level"], e["onset_index"]): e["peak"] for e in s["events"]  # type: ignore[index]
                    if e["kind"] == "detection" and e["phase"] == "onset"}
    for det in dets:  # the value at the crossing is below the real peak: the hit goes on rising
        at_onset = onset_values[(det["joint"], det["level"], int(round(det["onset"] * 1000)))]
        assert abs(det["peak"]) > abs(at_onset) + 0.5, (det, at_onset)


def test_log_frames_holds_every_frame_heard(two_runs) -> None:  # noqa: ANN001
    got = list(can.LogReader(two_runs["log"]))
    sent = two_runs["frames"]
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in sent]  # type: ignore[attr-defined]
    assert np.allclose([m.timestamp for m in got], [m.timestamp for m in sent], rtol=0, atol=1e-6)  # type: ignore[attr-defined]


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".csv", ".trc", ".asc.gz"])  # .log: test_log_frames_holds_…
def test_log_frames_in_each_python_can_format_reads_back(db, tmp_path, capsys, suffix: str) -> None:  # noqa: ANN001
    """--log-frames in every format python-can writes (no asammdf here: .mf4 is refused in one line):
    can.LogReader gives back the ids, data and timestamps sent (relative to the first frame: ASC and BLF
    store times from the file's start); --json is one JSON object with the summary fields."""
    frames = _arm_frames(db, runs=1, seconds=0.2)
    path = tmp_path / f"frames{suffix}"
    rc, out, err = _listen(db, capsys, f"console-log{suffix}", frames, "--log-frames", str(path), "--json",
                           cycles=len(frames) // 3)
    assert rc == 0, err
    s = json.loads(out)  # stdout is one JSON object: the start line went to stderr
    assert "listen: FTO on" in err and s["frame_log"] == {"path": str(path), "format": suffix, "frames": len(frames),
                                                          "error": None}
    assert {"assembler", "listener", "latency", "lag", "timeline", "alarms", "exit_code", "bus"} <= set(s)
    assert s["assembler"]["frames"] == len(frames) and s["exit_code"] == 0
    got = list(can.LogReader(path))
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in frames]
    rel = np.array([m.timestamp for m in got]) - got[0].timestamp
    assert np.allclose(rel, np.array([m.timestamp for m in frames]) - frames[0].timestamp, rtol=0, atol=1.5e-6)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary file left


def test_nothing_heard_warns_and_exits_3_without_a_figure_not_measured(capsys) -> None:  # noqa: ANN001
    """A short silent run: the warning and exit 3, no latency/lag figures, no "None", and no hint yet (it
    comes after 3 s of silence: test_silence_on_the_remote_bridge_names_its_url)."""
    rc = main(["listen", "-i", "virtual", "-c", "console-nobody", "--duration", "0.5"])
    out, err = capsys.readouterr()
    assert rc == NO_TRAFFIC_EXIT == 3
    assert "WARNING: no frame heard on -i virtual -c console-nobody" in out and "nothing estimated (exit 3)" in out
    assert "None" not in out + err and "latency" not in out and "lag" not in out
    assert "check that" not in err


def test_quiet_prints_only_the_warning_and_json_says_the_exit_code(capsys) -> None:  # noqa: ANN001
    rc = main(["listen", "-i", "virtual", "-c", "console-quiet", "--duration", "0.3", "-q"])
    out, err = capsys.readouterr()
    assert rc == 3 and out == ""
    assert err.splitlines()[-1].startswith("listen: WARNING: no frame heard on -i virtual -c console-quiet")
    rc = main(["listen", "-i", "virtual", "-c", "console-json", "--duration", "0.3", "--json"])
    out, err = capsys.readouterr()
    s = json.loads(out)
    assert rc == 3 and s["exit_code"] == 3 and s["assembler"]["frames"] == 0 and s["timeline"] == []
    assert "WARNING: no frame heard" in err
    with pytest.raises(SystemExit) as refused:  # one or the other: argparse's usage error
        main(["listen", "-i", "virtual", "-c", "x", "--json", "--quiet"])
    assert refused.value.code == 2 and "-q/--quiet: not allowed with argument --json" in capsys.readouterr().err


def test_frames_that_form_no_cycle_are_a_warning_too(db, capsys) -> None:  # noqa: ANN001
    frames = [can.Message(timestamp=T0 + k * 1e-3, arbitration_id=0x7A0, data=bytes(8), is_extended_id=False)
              for k in range(50)]
    rc, out, err = _listen(db, capsys, "console-unknown", frames)
    assert rc == 3 and ("WARNING: 50 frames heard on -i virtual -c console-unknown (Virtual bus channel "
                        "console-unknown) but none completed a cycle") in out
    assert "50 unknown IDs" in out and "None" not in out


def test_status_line_shows_rate_lag_and_alarms_and_never_none() -> None:
    st = {"elapsed": 2.0, "rate_hz": 998.7, "frames": 6000, "cycles": 2000, "dropped": 0, "unknown": 0,
          "p99_ms": 0.25, "alarm": "collision", "alarms": {"contact": 2, "collision": 1}, "stale": [],
          "tau_ext": [0.1, -4.2], "lag_ms": 1.25, "lagging": False}
    line = status_line(st)
    assert "999 cyc/s" in line and "lag 1.2 ms" in line and "alarms 3 (1 collision)" in line
    assert "alarm collision" in line and "tau_ext [ +0.100  -4.200] N·m" in line
    silent = status_line({**st, "p99_ms": None, "lag_ms": None, "tau_ext": None, "alarms": {}})
    assert "None" not in silent and "p99 -" in silent and "lag -" in silent and "alarms 0 (0 collision)" in silent


def test_silence_watch_says_once_per_silence() -> None:
    watch = SilenceWatch(after=3.0)
    said = [(t, watch.check(t, frames)) for t, frames in
            [(0.5, 0), (2.9, 0), (3.0, 0), (3.5, 0), (4.0, 10), (6.5, 10), (7.0, 10), (8.0, 10), (8.5, 11)]]
    assert [(t, h) for t, h in said if h is not None] == [(3.0, False), (7.0, True)]


def test_frame_log_is_never_left_half_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Aborted: nothing at the target, no temporary file; a writer that fails: LogError, nothing left;
    an unknown suffix or .blf.gz: refused before anything is written."""
    msg = can.Message(timestamp=T0, arbitration_id=0x101, data=bytes(8), is_extended_id=False)
    log = FrameLog(tmp_path / "a.blf")
    log.write(msg)
    log.abort()
    assert list(tmp_path.iterdir()) == []
    log = FrameLog(tmp_path / "b.asc")

    def full(m: can.Message) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(log._writer, "on_message_received", full)
    log.write(msg)  # never raises on the Notifier's thread
    with pytest.raises(LogError, match=r"b.asc: writing failed after 0 frames \(OSError: .*No space left"):
        log.close()
    assert list(tmp_path.iterdir()) == []
    for name, why in [("c.xyz", "python-can has no writer for '.xyz'"), ("d.blf.gz", "gzips only its text"),
                      ("e", "no suffix"),
                      *([("f.mf4", "python-can cannot write it")] if importlib.util.find_spec("asammdf") is None
                        else [])]:
        with pytest.raises(ParameterError, match=re.escape(why)):
            FrameLog(tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_log_frames_with_a_bad_suffix_is_one_line_before_listening(capsys) -> None:  # noqa: ANN001
    rc = main(["listen", "-i", "virtual", "-c", "console-bad", "--log-frames", "x.mp3", "--duration", "0.1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--log-frames x.mp3: python-can has no writer for '.mp3'" in err


def test_a_lag_limit_beyond_10_s_is_refused(capsys) -> None:  # noqa: ANN001
    rc = main(["listen", "-i", "virtual", "-c", "console-lag", "--max-lag", "1000", "--duration", "0.1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--max-lag must be in (0, 10] s, got 1000.0" in err


def test_sim_arm_json_and_quiet(capsys) -> None:  # noqa: ANN001
    rx = can.Bus(interface="virtual", channel="console-sim")
    try:
        assert main(["sim-arm", "-i", "virtual", "-c", "console-sim", "--duration", "0.1", "--rate", "500",
                     "--json"]) == 0
        out, err = capsys.readouterr()
        s = json.loads(out)
        assert s["frames"] == 51 * 3 and s["cycles"] == 51 and s["send_errors"] == 0 and s["scenario"] == "collision"
        assert "sim-arm: collision, 51 cycles" in err  # the start line: on stderr, stdout is the JSON
        got = 0
        for _ in range(10_000):
            if rx.recv(0.05) is None:
                break
            got += 1
        assert got == s["frames"]
        assert main(["sim-arm", "-i", "virtual", "-c", "console-sim", "--duration", "0.1", "--rate", "500",
                     "-q"]) == 0
        out, err = capsys.readouterr()
        assert out == "" and "sent" not in err
    finally:
        rx.shutdown()


@pytest.mark.timeout(120)
def test_silence_on_the_remote_bridge_names_its_url(tmp_path: Path, bridge) -> None:  # noqa: ANN001
    """A listener on the loopback bridge with no arm: after 3 s the hint names the URL and what to check;
    at the end (SIGTERM once the hint is out, as a user stops it) the warning and exit 3 (a separate
    process, as a user runs it)."""
    import subprocess
    import sys
    import time

    from fto_fmi.live.bridge import stop_process

    hint = "no frame heard for 3 s on -i remote -c "
    with open(tmp_path / "out", "wb") as out, open(tmp_path / "err", "wb") as err:
        proc = subprocess.Popen([sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())",
                                 "listen", "-i", "remote", "-c", bridge.url, "--duration", "60"],
                                stdout=out, stderr=err)
    try:
        deadline = time.monotonic() + 60
        # the hint's line, to its end (one print, flushed)
        while ("the arm sends to the same URL\n" not in (tmp_path / "err").read_text()
               and time.monotonic() < deadline and proc.poll() is None):
            time.sleep(0.05)
        proc.send_signal(15)
        assert proc.wait(30) == 3, (tmp_path / "out").read_text() + (tmp_path / "err").read_text()
    finally:
        stop_process(proc)
    stdout, stderr = (tmp_path / "out").read_text(), (tmp_path / "err").read_text()
    assert f"{hint}{bridge.url}" in stderr
    assert "-c is the bridge's URL" in stderr and "check that the arm is started" in stderr
    assert f"WARNING: no frame heard on -i remote -c {bridge.url}" in stdout
    assert "None" not in stdout + stderr
    assert "virtual bus connects nothing" not in stderr  # the hint is the remote interface's


def test_an_event_still_on_at_exit_says_so(db, capsys) -> None:  # noqa: ANN001
    """The arm stops mid-hit (joint 2's collision at 1.2 s still on at 1.25 s): the event is listed open, with
    no end and the peak so far; the JSON says ``open: true`` and ``end: null``."""
    frames = _arm_frames(db, runs=1, seconds=1.25)
    rc, out, err = _listen(db, capsys, "console-open", frames, "--max-lag", "10", "--summary", "/dev/null",
                           cycles=len(frames) // 3)
    assert rc == 0, err
    rows = [r for r in _table(out) if len(r) >= 7]
    assert [r[4] for r in rows] == ["contact", "collision"]
    for r in rows:
        assert r[1] == "open" and r[2] == "-" and "still on at exit: end unknown, peak so far" in r[7]
        assert float(r[5]) > 2.0  # the hit's rise, well above the thresholds
    assert "None" not in out


def test_status_of_a_real_listener_counts_its_alarms(db) -> None:  # noqa: ANN001
    from fto_fmi.can.joint_map import JointMap
    from fto_fmi.live.assembler import CycleAssembler
    from fto_fmi.live.listener import LiveEstimator
    from fto_fmi.pipeline import StreamingEstimator, build_observers

    scenario = get_scenario("collision")
    est = StreamingEstimator(scenario.robot(), build_observers(("FTO",), 2), backend="core")
    li = LiveEstimator(CycleAssembler(JointMap.default(), db), est, lag_host=False)
    assert "alarms 0 (0 collision)" in status_line(li.status()) and "None" not in status_line(li.status())
    for f in _arm_frames(db, runs=1):
        li.on_message_received(f)
    li.finish()
    st = li.status()
    assert st["alarms"] == {"contact": 1, "collision": 1} and st["cycles"] == 1501
    line = status_line(st)
    assert "alarms 2 (1 collision)" in line and "lag 0.0 ms" in line and "cyc/s" in line


@pytest.mark.timeout(150)
def test_a_listener_stopped_by_sigterm_leaves_a_complete_frame_log(db, tmp_path: Path, bridge) -> None:  # noqa: ANN001
    """``listen --log-frames run.blf`` as a process on the loopback bridge, ended by SIGTERM: the BLF is
    finished (python-can's writer stopped: header and last container written) and holds every frame heard,
    as many as the summary counts. The sender knows the listener has them all from its estimate frames
    (``--send``: one ``FTO_ESTIMATE_A`` per cycle)."""
    import subprocess
    import sys
    import time

    from fto_fmi.live.bridge import stop_process

    frames = _arm_frames(db, runs=1, seconds=0.3)
    cycles = len(frames) // 3
    alarm_id = db.get_message_by_name("FTO_ALARM").frame_id
    estimate_id = db.get_message_by_name("FTO_ESTIMATE_A").frame_id
    log = tmp_path / "run.blf"
    out = open(tmp_path / "listen.out", "wb")  # noqa: SIM115 - closed below, after the process
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())",
                             "listen", "-i", "remote", "-c", bridge.url, "--send", "-q", "--duration", "120",
                             "--log-frames", str(log), "--summary", str(tmp_path / "s.json")],
                            stdout=out, stderr=subprocess.STDOUT)
    bus = can.Bus(interface="remote", channel=bridge.url)
    try:
        assert wait_for_frame(bus, alarm_id, 60.0), "the listener never announced itself"
        for f in frames:
            bus.send(f)
        estimates, deadline = 0, time.monotonic() + 60
        while estimates < cycles and time.monotonic() < deadline:
            m = bus.recv(0.2)
            estimates += m is not None and m.arbitration_id == estimate_id
        assert estimates == cycles, f"{estimates} of {cycles} cycles estimated within 60 s"
        proc.send_signal(15)
        assert proc.wait(60) == 0, (tmp_path / "listen.out").read_text()
    finally:
        bus.shutdown()
        stop_process(proc)
        out.close()
    s = json.loads((tmp_path / "s.json").read_text())
    got = list(can.LogReader(log))
    assert s["frame_log"]["frames"] == s["assembler"]["frames"] == len(got) == len(frames)
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in frames]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["listen.out", "run.blf", "s.json"]


def test_a_frame_log_that_fails_is_one_error_line_after_the_summary(db, tmp_path, capsys,  # noqa: ANN001
                                                                     monkeypatch) -> None:  # noqa: ANN001
    def full(self, msg) -> None:  # noqa: ANN001
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(can.CanutilsLogWriter, "on_message_received", full)
    frames = _arm_frames(db, runs=1, seconds=0.1)
    rc, out, err = _listen(db, capsys, "console-full", frames, "--log-frames", str(tmp_path / "run.log"),
                           cycles=len(frames) // 3)
    assert rc == 2 and f"listen: {tmp_path / 'run.log'} not written: OSError:" in out  # the listener still ran
    assert err.strip().splitlines()[-1].startswith(f"fto-fmi listen: error: --log-frames {tmp_path / 'run.log'}: "
                                                   "writing failed after 0 frames (OSError: [Errno 28] No space")
    assert list(tmp_path.iterdir()) == []
