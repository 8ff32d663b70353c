"""One CLI: ``analyze --rate`` (the listener's grid clock for CAN captures), ``--dbc`` wherever a joint map is
taken, ``analyze --json/--quiet``, ``info``'s exit code when it cannot read the joint states, choices listed
in help, and ``reproduce``'s progress through its stages on a terminal (none through a pipe)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pandas as pd
import pytest
from tty_support import run_in_tty

from fto_fmi.cli import build_parser, main

SHIPPED = Path(__file__).resolve().parents[1] / "logs"
FAST = ["--no-plots", "--no-overlay", "--no-report"]
#: s, largest timestamp jitter put on the capture (the grid's resync limit is 20 ms)
JITTER = 2e-4


T = "t [s]"


def estimate_columns(table: pd.DataFrame) -> list[str]:
    """The observers' estimate columns of estimates.csv (``FTO_tau_ext_joint1 [N*m]``, ...)."""
    cols = [c for c in table.columns if "_tau_ext_" in c and not c.startswith("tau_ext_")]
    assert cols
    return cols


def _analyze(log: Path, out: Path, *extra: str) -> pd.DataFrame:
    assert main(["analyze", str(log), "-o", str(out), "--quiet", *FAST, *extra]) == 0
    folder = next(p for p in out.iterdir() if p.is_dir())
    return pd.read_csv(folder / "estimates.csv")


@pytest.fixture(scope="module")
def jittered_capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``logs/collision.log`` (1 kHz, on a perfect grid) with each cycle's frames moved by one random offset
    in ±0.2 ms (the first cycle left in place), written by python-can's own candump writer: what a listener
    on a jittery interface hears."""
    path = tmp_path_factory.mktemp("rate") / "jittered.log"
    rng = np.random.default_rng(7)
    t_first = None
    shifts: dict[float, float] = {}
    with can.Logger(str(path)) as writer:
        for msg in can.LogReader(str(SHIPPED / "collision.log")):
            t = round(msg.timestamp, 6)
            t_first = t if t_first is None else t_first
            if t not in shifts:
                shifts[t] = 0.0 if t == t_first else float(rng.uniform(-JITTER, JITTER))
            msg.timestamp = t + shifts[t]
            writer.on_message_received(msg)
    return path


@pytest.fixture(scope="module")
def clean_estimates(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    """estimates.csv of ``analyze logs/collision.log`` (the capture on a perfect grid), made once for the
    tests that compare a damaged capture's estimates with it."""
    return _analyze(SHIPPED / "collision.log", tmp_path_factory.mktemp("clean"))


def test_analyze_rate_puts_a_jittery_capture_back_on_the_arm_grid(jittered_capture: Path, tmp_path: Path,
                                                                  clean_estimates: pd.DataFrame) -> None:
    clean = clean_estimates
    gridded = _analyze(jittered_capture, tmp_path / "gridded", "--rate", "1000")
    raw = _analyze(jittered_capture, tmp_path / "raw")
    assert len(clean) == len(gridded) == len(raw) == 4001
    np.testing.assert_allclose(np.diff(gridded[T]), 1e-3, atol=1e-9)  # every dt is the nominal period
    np.testing.assert_allclose(gridded[T], clean[T], atol=1e-9)
    assert np.abs(raw[T] - clean[T]).max() > 0.5 * JITTER      # without --rate the jitter stays
    est = estimate_columns(clean)
    assert est
    np.testing.assert_allclose(gridded[est], clean[est], rtol=1e-9, atol=1e-9)
    assert np.abs(raw[est].to_numpy() - clean[est].to_numpy()).max() > 1e-3  # jitter in dt moves the estimate


@pytest.mark.parametrize("rate", ["0", "-5", "nan"])
def test_analyze_rate_out_of_range_is_one_line(rate: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(SHIPPED / "collision.log"), "-o", str(tmp_path), "--rate", rate]) == 2
    err = capsys.readouterr().err
    assert "--rate must be in (0, 100000) Hz" in err and len(err.strip().splitlines()) == 1


def test_analyze_rate_on_a_record_with_its_own_clock_says_so(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(SHIPPED / "paper.mcap"), "-o", str(tmp_path), "--rate", "1000", *FAST]) == 2
    err = capsys.readouterr().err
    assert "(--rate) applies to CAN logs only" in err and len(err.strip().splitlines()) == 1


def test_dbc_option_decodes_a_can_log_in_analyze_and_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the ODrive capture names its DBCs in its joint map; the same DBC given by --dbc (with the force-sensor
    # frames it lacks left out) gives the same estimates without the reference
    mapped = _analyze(SHIPPED / "odrive_collision.log", tmp_path / "mapped",
                      "--joint-map", str(SHIPPED / "odrive_joint_map.toml"))
    edited = tmp_path / "map.toml"
    text = (SHIPPED / "odrive_joint_map.toml").read_text(encoding="utf-8")
    edited.write_text("\n".join(line for line in text.splitlines()
                                if not line.startswith(("dbc =", "truth ="))), encoding="utf-8")
    shutil.copy(SHIPPED / "odrive_cansimple.dbc", tmp_path / "protocol.dbc")
    given = _analyze(SHIPPED / "odrive_collision.log", tmp_path / "given", "--joint-map", str(edited),
                     "--dbc", str(tmp_path / "protocol.dbc"))
    est = estimate_columns(mapped)
    assert any(c.startswith("tau_ext_") for c in mapped.columns)      # the reference, from force_truth.dbc
    np.testing.assert_allclose(given[est], mapped[est], rtol=1e-12, atol=1e-12)
    assert not any(c.startswith("tau_ext_") for c in given.columns)
    capsys.readouterr()
    assert main(["info", str(SHIPPED / "odrive_collision.log"), "--joint-map", str(edited),
                 "--dbc", str(tmp_path / "protocol.dbc"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["joint_states"]["samples"] == len(given)
    assert info["dbc"] == [str(tmp_path / "protocol.dbc")]
    assert any(row["message"] == "Get_Encoder_Estimates @node 10" for row in info["ids"])


def test_dbc_that_lacks_the_maps_messages_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["analyze", str(SHIPPED / "odrive_collision.log"), "-o", str(tmp_path), *FAST,
               "--joint-map", str(SHIPPED / "odrive_joint_map.toml"), "--dbc", str(SHIPPED / "arm.dbc")])
    err = capsys.readouterr().err
    assert rc == 2 and "Get_Encoder_Estimates" in err and len(err.strip().splitlines()) == 1


def test_dbc_on_a_record_that_has_no_frames_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(SHIPPED / "paper.mcap"), "-o", str(tmp_path), "--dbc",
                 str(SHIPPED / "arm.dbc"), *FAST]) == 2
    assert "dbc= (--dbc) applies to CAN logs only" in capsys.readouterr().err


def test_analyze_json_is_the_combined_summary_and_quiet_prints_nothing(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", str(SHIPPED / "collision.csv"), "-o", str(tmp_path / "j"), "--json", *FAST]) == 0
    out = capsys.readouterr().out
    assert len(out.strip().splitlines()) == 1
    data = json.loads(out)
    on_disk = json.loads((tmp_path / "j" / "summary.json").read_text(encoding="utf-8"))
    assert data["out"] == str(tmp_path / "j") and data["logs"] == on_disk["logs"]
    assert [log["name"] for log in data["logs"]] == ["collision"] and data["failed"] == []
    rmse = data["logs"][0]["observers"]["FTO"]["joints"]["joint1"]["rmse"]
    assert isinstance(rmse, float) and 0 < rmse < 1
    assert main(["analyze", str(SHIPPED / "collision.csv"), "-o", str(tmp_path / "q"), "--quiet", *FAST]) == 0
    assert capsys.readouterr().out == ""
    with pytest.raises(SystemExit):
        main(["analyze", str(SHIPPED / "collision.csv"), "--json", "--quiet"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_info_fails_when_it_cannot_read_the_joint_states(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    table = tmp_path / "other.csv"
    table.write_text("a,b\n1,2\n3,4\n", encoding="utf-8")
    good = SHIPPED / "collision.csv"
    assert main(["info", str(table)]) == 2
    captured = capsys.readouterr()
    assert "columns: a, b" in captured.out                     # still described
    assert "joint states not readable" in captured.err and "no time column" in captured.err
    assert main(["info", str(good), str(table)]) == 2           # one bad log fails the run, the good one shown
    assert "joint1" in capsys.readouterr().out
    assert main(["info", str(good)]) == 0


def _help(command: str) -> str:
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return " ".join(sub.choices[command].format_help().split())  # type: ignore[union-attr]


@pytest.mark.parametrize("command", ["analyze", "info", "tune", "listen"])
def test_help_lists_choices_and_the_true_defaults(command: str) -> None:
    text = _help(command)
    if command != "info":
        assert "planar2, panda, ur5" in text and "/robot_description" in text
    if command != "listen":
        assert "--dbc FILE" in text
    if command == "tune":
        assert "{collision,contact,paper}" in text


def test_unknown_scenario_is_one_line_with_a_suggestion(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "--scenario", "papr"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "did you mean 'paper'?" in err and "usage: fto-fmi reproduce" in err


def test_reproduce_shows_its_stages_on_a_terminal_and_nothing_through_a_pipe(tmp_path: Path) -> None:
    cmd = [sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())",
           "reproduce", "--seeds", "2", "--observers", "GMO,FTO"]
    code, lines = run_in_tty([*cmd, "-o", str(tmp_path / "tty")], timeout=600)
    assert code == 0, lines[-5:]
    bars = [line for line in lines if "|" in line and "/" in line]
    for stage, unit in (("simulating", "seed"), ("timing", "observer"), ("writing table, figures", "file")):
        # each stage is drawn with its own total and unit (bars redraw at most every 0.1 s: not every count)
        assert any(line.startswith(stage + ":") and "/2 [" in line and unit in line for line in bars), (stage, bars)
    piped = subprocess.run([*cmd, "-o", str(tmp_path / "pipe")], capture_output=True, text=True, timeout=600)
    assert piped.returncode == 0 and piped.stderr == ""
    assert "Table 1" in piped.stdout or "RMSE" in piped.stdout


@pytest.mark.parametrize("argv", [["analyze", str(SHIPPED / "paper.csv")], ["reproduce"], ["tune"],
                                  ["fmu", "build"]])
def test_out_dash_is_not_a_folder(argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--out", "-"]) == 2
    err = capsys.readouterr().err
    assert "--out -: the outputs are several files and need a folder" in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_fmu_build_json_lists_the_fmus(capsys: pytest.CaptureFixture[str]) -> None:
    dist = SHIPPED.parent / "fmu" / "dist"   # built by `make`; up to date, so nothing is compiled here
    assert main(["fmu", "build", "-o", str(dist), "--json"]) == 0
    paths = json.loads(capsys.readouterr().out)["fmus"]
    assert sorted(Path(p).name for p in paths) == ["FtoObserver-fmi2.fmu", "FtoObserver-fmi3.fmu",
                                                  "TwoLinkArm-fmi2.fmu", "TwoLinkArm-fmi3.fmu"]
    assert all(Path(p).is_file() for p in paths)
    assert main(["fmu", "build", "-o", str(dist), "--quiet"]) == 0 and capsys.readouterr().out == ""


@pytest.fixture(scope="module")
def bursty_capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``logs/collision.log`` with cycles 1000-1019 stamped as a stalled sender's burst: all of them 10 µs
    apart just before cycle 1020 (what an interface that stamps on arrival records), by python-can's writer."""
    path = tmp_path_factory.mktemp("burst") / "bursty.log"
    cycles = sorted({round(m.timestamp, 6) for m in can.LogReader(str(SHIPPED / "collision.log"))})
    end = cycles[1020]
    moved = {cycles[k]: end - (1020 - k) * 1e-5 for k in range(1000, 1020)}
    with can.Logger(str(path)) as writer:
        for msg in can.LogReader(str(SHIPPED / "collision.log")):
            t = round(msg.timestamp, 6)
            msg.timestamp = moved.get(t, t)
            writer.on_message_received(msg)
    return path


def test_a_bursty_capture_is_a_counted_warning_and_rate_puts_it_right(bursty_capture: Path, tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str],
                                                                      clean_estimates: pd.DataFrame) -> None:
    assert main(["analyze", str(bursty_capture), "-o", str(tmp_path / "raw"), "--json", *FAST]) == 0
    log = json.loads(capsys.readouterr().out)["logs"][0]
    # 21 intervals are off; the frame clock's measured period (a running median) follows a long burst after
    # about ten of them, so the count is a lower bound
    assert log["read_report"]["counters"]["irregular_intervals"] >= 5
    assert any("sample interval(s) more than half a period off the cycle" in w and "--rate" in w
               for w in log["read_report"]["warnings"])
    clean = clean_estimates
    gridded = _analyze(bursty_capture, tmp_path / "gridded", "--rate", "1000")
    np.testing.assert_allclose(gridded[T], clean[T], atol=1e-9)
    est = estimate_columns(clean)
    np.testing.assert_allclose(gridded[est], clean[est], rtol=1e-9, atol=1e-9)
