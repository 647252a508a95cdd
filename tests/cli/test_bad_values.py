"""What a user can type wrong, found by trying every subcommand with bad values: each gives
one ``mocapnav: error:`` line and exit 2 before any work, never a traceback (the rest of the
hunt already did: tests/cli/test_errors.py and the commands' own tests)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocapnav.cli import main

ROOT = Path(__file__).resolve().parents[2]
HOVER = str(ROOT / "missions" / "hover.yaml")
HOP = str(ROOT / "tests" / "campaign" / "hop.yaml")     # about 6 s of flight


def _refused(capsys, message: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("mocapnav")]
    assert lines == [f"mocapnav: error: {lines[0][len('mocapnav: error: '):]}"], err
    assert message in lines[0] and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(("argv", "message"), [
    # argparse's own errors said 'mocapnav fly: error: ...'
    (["fly", HOVER, "--fast", "--headless", "--seed", "abc"], "invalid int value: 'abc'"),
    (["fly", HOVER, "--fast", "--headless", "--seed", "1e3"], "invalid int value: '1e3'"),
    (["campaign", HOVER, "--out", "c", "--layouts", "abc"], "invalid int value: 'abc'"),
    (["listen", "--mocap", "natnet://127.0.0.1", "--timeout-s", "abc"],
     "invalid float value: 'abc'"),
    (["log", "export", "x.mcap"], "required: --csv"),
    # an empty path is the current folder: a campaign wrote its files there
    (["campaign", HOVER, "--out", "", "--seeds", "0"], "--out: expected a path, got an empty"),
    (["experiments", "--out", "", "--only", "hover_60s"], "--out: expected a path"),
    (["log", "export", "x.mcap", "--csv", ""], "--csv: expected a path"),
    # an empty seed list flew the default seeds 0-7
    (["campaign", HOVER, "--out", "c", "--seeds", ""], "--seeds: expected seeds such as"),
    # NatNet is IPv4 only: an IPv6 host was an 'internal error: ValueError' (exit 1)
    (["fly", HOVER, "--headless", "--mocap", "natnet://[::1]", "--link", "ardrone://127.0.0.1"],
     "--mocap: natnet speaks IPv4 only"),
    (["listen", "--mocap", "natnet://[::1]:1510", "--timeout-s", "1"],
     "--mocap: natnet speaks IPv4 only"),
    # the simulator served NatNet and AR.Drone on ::1 and printed a fly command that fly refused
    (["sim", "--host", "::1", "--ports", "auto"], "--host: natnet speaks IPv4 only"),
    (["sim", "--host", "::1", "--mocap", "vrpn", "--ports", "auto"],
     "--host: ardrone speaks IPv4 only"),
])
def test_bad_values_exit_2_with_one_error_line(argv: list[str], message: str, tmp_path: Path,
                                               monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    _refused(capsys, message)
    assert not (tmp_path / "campaign.json").exists() and not (tmp_path / "c").exists()


def test_experiments_out_on_a_file_is_refused_before_any_flight(tmp_path: Path, monkeypatch,
                                                                 capsys) -> None:
    """It was a bare OSError, exit 1 ('mocapnav: error: [Errno 17] File exists: ...')."""
    (tmp_path / "f").write_text("", encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    assert main(["experiments", "--out", "f", "--only", "hover_60s", "--no-log",
                 "--missions", str(ROOT / "missions" / "thesis")]) == 2
    _refused(capsys, "--out: f: cannot make the folder (File exists)")


def test_log_plot_out_on_a_folder_is_refused(tmp_path: Path, monkeypatch, capsys) -> None:
    """It read the log, drew the figure and wrote it to FOLDER.png, printing FOLDER."""
    (tmp_path / "d").mkdir()
    monkeypatch.chdir(tmp_path)
    assert main(["log", "plot", "nosuch.mcap", "--out", "d"]) == 2
    _refused(capsys, "--out: d is a directory, expected a file path")
    assert not (tmp_path / "d.png").exists()


@pytest.mark.parametrize("command", ["fly", "listen"])
def test_a_malformed_motive_take_is_bad_input(command: str, tmp_path: Path, capsys) -> None:
    """The take is parsed when the source is made, before the flight; its MotiveCsvError was
    exit 1 (a failed run), not 2 (bad input) as a missing take is."""
    take = tmp_path / "take.csv"
    take.write_text("Format Version,1.23\ngarbage\n", encoding="utf-8")
    argv = {"fly": ["fly", HOVER, "--headless", "--no-log", "--mocap", f"motive-csv:{take}",
                    "--link", "ardrone://127.0.0.1"],
            "listen": ["listen", "--mocap", f"motive-csv:{take}", "--timeout-s", "1"]}[command]
    assert main(argv) == 2
    _refused(capsys, f"--mocap: {take}:1: expected 'Export Frame Rate' or 'Capture Frame Rate'")


@pytest.mark.parametrize("debug", [False, True])
def test_a_failed_task_shows_its_traceback_only_with_debug(debug: bool, monkeypatch,
                                                          capsys) -> None:
    """A flight task that raised is the flight's failure (it lands, exit 1, one error line);
    --debug ('show the traceback of an unexpected error') showed none for it: the flight had
    caught it. Now --debug prints it, and without --debug none reaches the user."""
    from mocapnav.core.tracks import ObstacleTracks

    def fails(self, now_s):  # type: ignore[no-untyped-def]
        raise ZeroDivisionError("injected")

    monkeypatch.setattr(ObstacleTracks, "obstacles", fails)
    argv = ["fly", HOVER, "--fast", "--headless", "--no-log"]
    assert main(["--debug", *argv] if debug else argv) == 1
    err = capsys.readouterr().err
    assert ("mocapnav: error: flight task 'control' failed: ZeroDivisionError: injected"
            in err), err
    assert ("Traceback" in err and "in fails" in err) == debug, err


def test_a_log_cut_short_is_said_by_export_and_replay(tmp_path: Path, capsys) -> None:
    """A log the writer never closed (a crash; a copy of one still being written) is read as
    far as its last complete record, by design; export wrote the CSVs of that part and replay
    said only 'diverges' (it flies on past the log's end), neither saying the log was cut."""
    log = tmp_path / "f.mcap"
    assert main(["fly", HOP, "--fast", "--headless", "--log", str(log)]) == 0
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:log.stat().st_size // 2])
    capsys.readouterr()
    assert main(["log", "export", str(cut), "--csv", str(tmp_path / "csv")]) == 0
    err = capsys.readouterr().err
    assert f"mocapnav: warning: {cut} was not closed by its writer (cut at byte " in err, err
    assert main(["replay", str(cut)]) == 1
    out, err = capsys.readouterr()
    assert "replay diverges" in out and f"{cut} was not closed by its writer" in err, err
    assert main(["log", "export", str(log), "--csv", str(tmp_path / "csv2")]) == 0
    assert "warning" not in capsys.readouterr().err             # a closed log: no word
