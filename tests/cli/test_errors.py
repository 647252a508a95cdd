"""The CLI's one error boundary: bad input is refused before any work with one line and exit 2,
a failed run names what failed with exit 1, and no traceback reaches the user."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from mocapnav.cli import _default_log_path, main
from mocapnav.mission import Mission

from helpers import free_udp_port

ROOT = Path(__file__).resolve().parents[2]
HOVER = str(ROOT / "missions" / "hover.yaml")


def _short(tmp_path: Path) -> str:
    m = tmp_path / "short.yaml"
    m.write_text("name: short\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, hold_s: 2}\n",
                 encoding="utf-8")
    return str(m)


@pytest.mark.parametrize(("args", "message"), [
    # a lab link with the built-in mocap, and the other way round
    (["--link", "ardrone://127.0.0.1"], "--mocap natnet means the built-in simulator"),
    (["--mocap", "natnet://127.0.0.1"], "--link ardrone means the built-in simulator"),
    # addresses that cannot be reached are refused, not crashed on
    (["--mocap", "natnet://999.1.1.1", "--link", "ardrone://127.0.0.1"],
     "--mocap: cannot resolve host '999.1.1.1'"),
    (["--mocap", "natnet://nosuchhost.invalid", "--link", "ardrone://127.0.0.1"],
     "cannot resolve host 'nosuchhost.invalid'"),
    (["--mocap", "natnet://127.0.0.1", "--link", "ardrone://999.1.1.1"],
     "--link: cannot resolve host"),
    (["--mocap", "natnet://127.0.0.1", "--link", "ardrone://[::1]"], "IPv4 only"),
    (["--mocap", "natnet://::1", "--link", "ardrone://127.0.0.1"], "IPv6 host in brackets"),
    (["--mocap", "natnet://127.0.0.1", "--link", "ardrone://127.0.0.1:5556?at=1"],
     "unknown option 'at=1' (expected ?navdata_port=PORT)"),
    (["--mocap", "natnet://127.0.0.1", "--link", "ardrone://127.0.0.1:1"],
     "no navdata port below AT port 1"),
    (["--mocap", "natnet://127.0.0.1?data_port=70000", "--link", "ardrone://127.0.0.1"],
     "data_port: expected a port in 1..65535"),
    (["--mocap", "natnet://h:99999", "--link", "ardrone://127.0.0.1"], "1..65535"),
    (["--mocap", "vrpn://d@udp://h", "--link", "ardrone://127.0.0.1"], "TCP only"),
    (["--mocap", "carrier-pigeon://h"], "--mocap: expected one of natnet, vrpn"),
    (["--link", "mavlink://serial:/dev/mocapnav-no-such-tty"], "no such serial device"),
    (["--link", "mavlink://udp:127.0.0.1:14550"], "udp: is ambiguous"),
    (["--link", "mavlink://127.0.0.1?flavour=apm"], "flavour must be px4 or ardupilot"),
    (["--link", "mavlink://127.0.0.1?flavour=px4&flavour=ardupilot"], "the flavour is given twice"),
    (["--link", "mavlink://serial:/proc/version"], "/proc/version is not a serial device"),
    (["--mocap", "motive-csv:/nonexistent/take.csv", "--link", "ardrone://127.0.0.1"],
     "/nonexistent/take.csv: file not found"),
    # outputs that could not be written are refused before the flight, not after it
    (["--log", "/"], "--log: / is a directory"),
    (["--summary-json", "/nonexistent/folder/s.json"], "--summary-json: folder"),
    (["--seed", "-1"], "--seed"),
])
def test_bad_arguments_exit_2_before_any_work(args: list[str], message: str, capsys) -> None:
    assert main(["fly", HOVER, "--headless", "--fast", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mocapnav: error: ") and message in err, err
    assert "Traceback" not in err


def test_a_hostname_resolves(tmp_path: Path, capsys) -> None:
    """``localhost`` is resolved (the NatNet adapter once refused anything but IPv4
    literals): with nothing answering the flight ends for want of a pose, not a crash. The
    mocap port is a silent socket of this test's and the AR.Drone ports are free ones, not
    the standard ones a ``mocapnav sim`` beside the suite serves."""
    import socket

    summary = tmp_path / "s.json"
    at, navdata = free_udp_port(), free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        code = main(["fly", _short(tmp_path), "--headless", "--no-log", "--mocap",
                     f"natnet://localhost:{port}", "--link",
                     f"ardrone://localhost:{at}?navdata_port={navdata}",
                     "--summary-json", str(summary), "--config", str(_fast_timeouts(tmp_path))])
    assert code == 1
    s = json.loads(summary.read_text())
    assert s["reason"] == "no_pose"
    assert s["error"].startswith(f"no pose of rigid body 'drone' in 0.5 s: no frames from "
                                 f"127.0.0.1:{port}")
    assert "Traceback" not in capsys.readouterr().err


def _fast_timeouts(tmp_path: Path) -> Path:
    cfg = tmp_path / "fast.yaml"
    cfg.write_text("navigator: {first_pose_timeout_s: 0.5}\n", encoding="utf-8")
    return cfg


def test_a_failing_task_lands_and_is_named(tmp_path: Path, monkeypatch, capsys) -> None:
    """An exception in a flight task (here the mocap source, 3 s into the flight) ends the
    flight landed, with reason task_failed, the task and the error named, exit 1."""
    from mocapnav.adapters.natnet import NatNetSource

    real_run = NatNetSource.run

    async def failing_run(self, out) -> None:
        try:
            async with asyncio.timeout(3.0):
                await real_run(self, out)
        except TimeoutError:
            raise RuntimeError("the receiver broke") from None

    monkeypatch.setattr(NatNetSource, "run", failing_run)
    summary = tmp_path / "s.json"
    code = main(["fly", _short(tmp_path), "--headless", "--fast", "--no-log",
                 "--summary-json", str(summary)])
    err = capsys.readouterr().err
    assert code == 1
    assert "mocapnav: error: flight task 'mocap' failed: RuntimeError: the receiver broke" in err
    assert "Traceback" not in err
    s = json.loads(summary.read_text())
    assert s["reason"] == "task_failed" and s["final_state"] == "landed"
    assert "the receiver broke" in s["error"]


def test_an_unexpected_error_is_one_line_unless_debug(monkeypatch, capsys) -> None:
    import mocapnav.cli as cli

    def broken(args):
        raise ExceptionGroup("tasks", [ZeroDivisionError("division by zero")])

    monkeypatch.setattr(cli, "_cmd_check", broken)
    assert main(["check", HOVER]) == 1
    err = capsys.readouterr().err
    assert err == ("mocapnav: error: internal error: ZeroDivisionError: division by zero "
                   "(run with --debug for the traceback)\n")
    assert main(["--debug", "check", HOVER]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_a_config_error_inside_a_task_group_is_bad_input(monkeypatch, capsys) -> None:
    import mocapnav.cli as cli
    from mocapnav.errors import ConfigError

    def broken(args):
        raise ExceptionGroup("tasks", [ConfigError("x.yaml: a: expected a number")])

    monkeypatch.setattr(cli, "_cmd_check", broken)
    assert main(["check", HOVER]) == 2
    assert capsys.readouterr().err == "mocapnav: error: x.yaml: a: expected a number\n"


@pytest.mark.parametrize(("name", "expected"), [
    ("square_xy", "square_xy"),
    ("../../../../x", "x"),
    ("a/b/c", "a_b_c"),
    ("..", "flight"),
    ("", "flight"),
    ("x" * 300, "x" * 64),
])
def test_default_log_names_stay_inside_logs(name: str, expected: str) -> None:
    p = _default_log_path(Mission.hover(name=name))
    assert p.parent == Path("logs")
    assert p.name.startswith(expected + "-") and p.name.endswith(".mcap")
    assert "/" not in p.name and not p.name.startswith(".")


@pytest.mark.parametrize("command", [["sim"], ["experiments", "--no-log"],
                                     ["fly", HOVER, "--fast", "--headless"]])
def test_every_seed_flag_is_checked(command: list[str], capsys) -> None:
    assert main([*command, "--seed", "-1"]) == 2
    assert "--seed: expected an integer from 0 to 4294967295" in capsys.readouterr().err


@pytest.mark.parametrize("args", [["--summary-json", "/nonexistent/folder/s.json"],
                                  ["--link", "ardrone://127.0.0.1"]])
def test_a_refused_flight_leaves_no_logs_folder(args: list[str], tmp_path: Path, monkeypatch,
                                                capsys) -> None:
    """Refused before the flight (by the CLI, or by the assembly's wiring check): the default
    log's folder is not made, only checked."""
    monkeypatch.chdir(tmp_path)
    assert main(["fly", HOVER, "--headless", "--fast", *args]) == 2
    assert "mocapnav: error: " in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


def test_a_flight_makes_its_default_logs_folder(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["fly", HOVER, "--headless", "--fast"]) == 0
    logs = list((tmp_path / "logs").iterdir())
    assert len(logs) == 1 and logs[0].name.startswith("hover-") and logs[0].suffix == ".mcap"


LOG = ROOT / "tests" / "data" / "replay_hover.mcap"


@pytest.mark.parametrize("command", [["replay"], ["log", "export"], ["log", "plot"]])
@pytest.mark.parametrize(("content", "words"), [
    (None, "file not found"),
    (b"not an mcap file", "not an MCAP file"),
])
def test_a_log_that_is_missing_or_not_mcap_is_bad_input(tmp_path: Path, capsys, command,
                                                        content, words) -> None:
    """A log given to read is input: missing or not MCAP is exit 2, like a bad mission."""
    path = tmp_path / "flight.mcap"
    if content is not None:
        path.write_bytes(content)
    extra = {"export": ["--csv", str(tmp_path / "csv")],
             "plot": ["--out", str(tmp_path / "f.png")]}.get(command[-1], [])
    assert main([*command, str(path), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: {path}: {words}"), err
    assert "Traceback" not in err


def test_a_figure_that_cannot_be_written_names_out(tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker / "f.png"
    assert main(["log", "plot", str(LOG), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: --out {out}: cannot write the figure"), err


@pytest.mark.parametrize(("given", "written"), [
    ("fig", "fig.png"), ("fig.", "fig.png"), ("fig.svg", "fig.svg"), ("fig.PNG", "fig.PNG")])
def test_log_plot_prints_the_path_it_wrote(tmp_path: Path, capsys, given: str,
                                           written: str) -> None:
    """``--out fig`` is written as ``fig.png`` (matplotlib adds the suffix), and that is the
    path printed (it printed ``fig``, a file that does not exist)."""
    pytest.importorskip("matplotlib")
    assert main(["log", "plot", str(LOG), "--out", str(tmp_path / given)]) == 0
    assert capsys.readouterr().out == f"{tmp_path / written}\n"
    assert [p.name for p in tmp_path.iterdir()] == [written]


def test_log_plot_refuses_a_suffix_it_cannot_write(tmp_path: Path, capsys) -> None:
    """A suffix that names no format is bad input, before the log is read (it was matplotlib's
    ValueError after the figure was drawn: an internal error, exit 1)."""
    pytest.importorskip("matplotlib")
    out = tmp_path / "fig.v2"
    assert main(["log", "plot", str(LOG), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: --out {out}: cannot write a figure as .v2 "
                          f"(expected one of "), err
    assert ".png" in err and not out.exists()


@pytest.mark.parametrize("command", ["check", "fly", "sim"])
def test_a_signing_key_file_that_holds_no_key_is_bad_input(command: str, tmp_path: Path,
                                                           capsys) -> None:
    """link.mavlink.signing_key_file (and sim's --mavlink-signing-key-file) is read before any
    work: the file, what it holds and what was expected are named, exit 2."""
    key = tmp_path / "short.key"
    key.write_text("abcd\n")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"link: {{mavlink: {{signing_key_file: {key}}}}}\n")
    mission = str(Path(__file__).resolve().parents[2] / "missions" / "hover.yaml")
    argv = {"check": ["check", mission, "--config", str(cfg)],
            "fly": ["fly", mission, "--config", str(cfg), "--headless", "--no-log",
                    "--link", "mavlink://udpout:127.0.0.1:9"],
            "sim": ["sim", "--link", "mavlink", "--mavlink-signing-key-file", str(key)]}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{key}: expected a 32-byte MAVLink signing key (32 raw bytes or 64 hex digits), " \
           f"got 5 bytes" in err, err
    assert ("--mavlink-signing-key-file" if command == "sim"
            else "link.mavlink.signing_key_file") in err
