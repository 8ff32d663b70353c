"""The ``fto-fmi`` command as a whole: bad input gives one line and exit 2, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from fto_fmi.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    rc = main(argv)
    return rc, capsys.readouterr().err


def test_help_texts_have_no_rest_markup() -> None:
    parser = build_parser()
    assert "``" not in parser.format_help()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, command in sub.choices.items():  # type: ignore[union-attr]
        assert "``" not in command.format_help(), name
        assert "--debug" in command.format_help(), name


def test_debug_after_the_subcommand_shows_the_traceback(tmp_path: Path) -> None:
    from fto_fmi.errors import FtoError

    with pytest.raises(FtoError, match="no such file"):
        main(["analyze", str(tmp_path / "missing.mcap"), "--out", str(tmp_path / "o"), "--debug"])


@pytest.mark.parametrize("argv, message", [
    (["reproduce", "--observers", ""], "name at least one observer"),
    (["sim-arm", "-i", "virtual", "-c", "t", "--duration", "0.1", "--seed", "-5"], "--seed must be >= 0"),
    (["listen", "-i", "virtual", "-c", "t", "--duration", "0.1", "--joint-timeout", "-1"],
     "--joint-timeout must be > 0"),
    (["analyze", str(ROOT / "logs" / "paper.mcap"), "--start", "nan"], "--start must be a finite time"),
    (["analyze", str(ROOT / "logs"), "--observer", "fto"], "is a folder, not a file"),
    (["analyze", str(ROOT / "logs" / "paper.mcap"), "--observer", "fto,,gmo"], "an empty name"),
])
def test_bad_options_are_one_line(argv: list[str], message: str, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = run([*argv, *(["--out", str(tmp_path / "o")] if argv[0] in ("reproduce", "analyze") else [])], capsys)
    assert rc == 2 and message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_outputs_in_the_way_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    rc, err = run(["reproduce", "--seeds", "1", "--out", str(blocker / "sub")], capsys)
    assert rc == 2 and "--out" in err and "Traceback" not in err
    rc, err = run(["listen", "-i", "virtual", "-c", "t", "--duration", "0.1", "--record", str(tmp_path)], capsys)
    assert rc == 2 and "is a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_a_urdf_that_is_not_text(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "robot.urdf"
    bad.write_bytes(bytes(range(256)) * 4)
    rc, err = run(["analyze", str(ROOT / "logs" / "paper.csv"), "--urdf", str(bad), "--out", str(tmp_path / "o")],
                  capsys)
    assert rc == 2 and "not a URDF" in err


def test_reanalysing_an_overlay_replaces_its_estimates(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    assert main(["analyze", str(ROOT / "logs" / "collision.mcap"), "--no-plots", "--out", str(tmp_path / "a")]) == 0
    first = tmp_path / "a" / "collision" / "overlay.mcap"
    assert main(["analyze", str(first), "--no-plots", "--out", str(tmp_path / "b")]) == 0
    with open(tmp_path / "b" / "overlay" / "overlay.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["/fto/FTO/tau_ext"] == counts["/joint_states"] == 4001
    names = [m.name for m in summary.metadata_indexes]
    assert names.count("fto_observers") == 1


def test_a_lead_in_that_is_not_quiet_is_warned_about(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["analyze", str(ROOT / "logs" / "paper.mcap"), "--start", "1", "--end", "3", "--no-plots",
               "--no-overlay", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "lead-in is not quiet" in out


def test_info_goes_on_after_a_bad_log(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["info", "/no/such.mcap", str(ROOT / "logs" / "paper.csv")])
    captured = capsys.readouterr()
    assert rc == 2 and "no such file" in captured.err and "paper.csv" in captured.out


@pytest.mark.parametrize("argv,usage,message", [
    (["analize"], "usage: fto-fmi [", "invalid choice: 'analize'"),
    (["sim-arm", "--scenaro", "paper"], "usage: fto-fmi sim-arm", "(did you mean: --scenaro → --scenario?)"),
    (["reproduce", "--bogus"], "usage: fto-fmi reproduce", "unrecognized arguments: --bogus\n"),
])
def test_misspelt_commands_and_options_get_the_subcommands_usage_and_a_guess(
        argv: list[str], usage: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.startswith(usage) and message in err
    if argv == ["analize"]:
        assert err.rstrip().endswith("did you mean 'analyze'?")


@pytest.mark.parametrize("argv,message", [
    (["analyze", "logs/paper.csv", "--observer", "ft", "--out", "{tmp}"],
     "unknown observer 'ft' (did you mean 'FTO'?)"),
    (["analyze", "logs/paper.csv", "--robot", "pand", "--out", "{tmp}"],
     "unknown robot 'pand' (did you mean 'panda'?)"),
])
def test_misspelt_names_get_a_guess(argv: list[str], message: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    root = Path(__file__).resolve().parents[1]
    argv = [str(root / a) if a.startswith("logs/") else a.replace("{tmp}", str(tmp_path / "out")) for a in argv]
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_misspelt_scenario_gets_a_guess_from_the_library_too() -> None:
    # the CLI's --scenario lists its choices (argparse's guess, tested in test_cli_options); the library says it
    from fto_fmi.errors import ParameterError
    from fto_fmi.sim.scenarios import get_scenario

    with pytest.raises(ParameterError, match=r"unknown scenario 'colision' \(did you mean 'collision'\?\)"):
        get_scenario("colision")


def test_json_and_quiet_results(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--json``: the result as one JSON line on stdout (no NaN, the files written listed); ``--quiet``:
    nothing on stdout; both at once: refused."""
    import json

    argv = ["reproduce", "--seeds", "1", "--observers", "FTO", "--plot-format", "svg"]
    assert main([*argv, "--json", "-o", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert len(out.splitlines()) == 1
    result = json.loads(out)
    assert [r["observer"] for r in result["rows"]] == ["FTO"] and result["seeds"] == 1
    assert result["files"][-1].endswith("fig4_errors.svg") and all(Path(f).exists() for f in result["files"])
    assert main([*argv, "--quiet", "-o", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().out == "" and (tmp_path / "b" / "table.json").exists()
    with pytest.raises(SystemExit):
        main([*argv, "--quiet", "--json", "-o", str(tmp_path / "c")])
    assert "not allowed with argument" in capsys.readouterr().err


def test_info_quiet_is_a_readability_check(capsys: pytest.CaptureFixture[str]) -> None:
    root = Path(__file__).resolve().parents[1]
    assert main(["info", "--quiet", str(root / "logs" / "paper.csv"), str(root / "logs" / "collision.log")]) == 0
    assert capsys.readouterr().out == ""
    assert main(["info", "-q", str(root / "logs" / "paper.csv"), str(root / "logs" / "nonesuch.mcap")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "nonesuch.mcap" in captured.err


def test_a_reader_that_leaves_the_pipe_is_no_error() -> None:
    """``fto-fmi info --json … | head -c 100``: no "Broken pipe" error line, exit 141 (128 + SIGPIPE)."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    # ≥ 100 kB of output: more than the pipe and stdout buffers hold, so a write fails after the reader left
    cmd = [sys.executable, "-c", "import sys; from fto_fmi.cli import main; sys.exit(main())", "info", "--json",
           *[str(root / "logs" / "paper.mcap")] * 150]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.read(10)
    proc.stdout.close()  # the reader leaves after 10 bytes
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and "Broken pipe" not in err and "Traceback" not in err, err


def test_observers_has_one_name_everywhere_and_out_a_default(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    """``--observers`` for analyze, listen, reproduce and tune (``--observer`` kept as an alias); analyze's
    ``-o`` defaults to out/analyze in the current folder."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    for name in ("analyze", "listen", "reproduce", "tune"):
        assert "--observers" in sub[name].format_help(), name
    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(tmp_path)
    assert main(["analyze", str(root / "logs" / "paper.csv"), "--observer", "fto", "--no-plots",
                 "--no-overlay"]) == 0
    assert (tmp_path / "out" / "analyze" / "paper" / "summary.json").exists()
    assert "FTO" in capsys.readouterr().out
