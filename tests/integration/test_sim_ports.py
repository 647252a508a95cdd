"""Which ports ``mocapnav sim`` binds (standard, --ports auto, --port-base N), that every URL
form of ``fly`` can name them, the refusals of bad values, and the suite's own check that no
test leaves a file in the repository."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from helpers import TOOL_DIRS, free_port_base, repository_files
from mocapnav.aio.net import LOOPBACK, SocketNetwork
from mocapnav.cli import main
from mocapnav.config import Config
from mocapnav.errors import ConfigError
from mocapnav.mission import Mission
from mocapnav.runtime.assembly import auto_ports, based_ports, standard_ports
from mocapnav.runtime.protocols import PORT_BASE_SPAN, PROTOCOLS, Peer, parse
from mocapnav.runtime.standalone import serve_simulator


def test_the_standard_ports_are_the_labs() -> None:
    assert standard_ports() == {"natnet": {"command": 1510}, "vrpn": {"tcp": 3883},
                                "ardrone": {"at": 5556, "navdata": 5554},
                                "mavlink": {"udp": 14580, "api": 14540, "gcs": 14550}}
    # ... and the URLs mocapnav sim prints for them are the short forms
    assert PROTOCOLS["natnet"].url(Peer(LOOPBACK, {"command": 1510})) == "natnet://127.0.0.1"
    assert (PROTOCOLS["ardrone"].url(Peer(LOOPBACK, {"at": 5556, "navdata": 5554}))
            == "ardrone://127.0.0.1")


def test_auto_binds_every_port_at_run_time_and_streams_nowhere() -> None:
    ports = auto_ports()
    assert set(ports) == set(standard_ports())
    assert all(p == 0 for names in ports.values() for p in names.values())


@pytest.mark.parametrize("base", [1, 20000, 65535 - PORT_BASE_SPAN + 1])
def test_port_base_puts_each_port_at_its_offset(base: int) -> None:
    ports = based_ports(base)
    assert ports == {"natnet": {"command": base}, "ardrone": {"navdata": base + 2, "at": base + 4},
                     "vrpn": {"tcp": base + 3},
                     "mavlink": {"udp": base + 5, "api": base + 6, "gcs": base + 7}}
    flat = [p for names in ports.values() for p in names.values()]
    assert len(set(flat)) == len(flat) and base + 1 not in flat   # N+1: NatNet's data port
    assert all(base <= p < base + PORT_BASE_SPAN for p in flat)


@pytest.mark.parametrize("base", [0, -1, 65535 - PORT_BASE_SPAN + 2, 70000, True, 1.5])
def test_a_port_base_out_of_range_is_refused(base: object) -> None:
    with pytest.raises(ConfigError, match=r"--port-base: expected a port in 1\.\.65528"):
        based_ports(base)  # type: ignore[arg-type]


@pytest.mark.parametrize(("args", "message"), [
    (["--port-base", "0"], "--port-base: expected a port in 1..65528"),
    (["--port-base", "65529"], "--port-base: expected a port in 1..65528"),
    (["--port-base", "15x"], "--port-base: expected a port number, got '15x'"),
    (["--port-base", "-5"], "--port-base: expected a port number, got '-5'"),
    (["--port-base", "1510", "--ports", "auto"], "--port-base: not with --ports auto"),
    (["--ports-json", "/nonexistent/folder/p.json"], "--ports-json: folder /nonexistent"),
])
def test_bad_sim_port_arguments_exit_2_before_binding(args: list[str], message: str,
                                                      capsys) -> None:
    assert main(["sim", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mocapnav: error: ") and message in err, err
    assert "Traceback" not in err


def test_an_unknown_ports_mode_exits_2(capsys) -> None:
    assert main(["sim", "--ports", "random"]) == 2
    assert "invalid choice: 'random'" in capsys.readouterr().err


# every URL form of fly/listen names every port a simulator on other ports has
@pytest.mark.parametrize(("url", "role", "ports", "printed"), [
    ("natnet://127.0.0.1", "mocap", {"command": 1510}, "natnet://127.0.0.1"),
    ("natnet://127.0.0.1:41000", "mocap", {"command": 41000}, "natnet://127.0.0.1:41000"),
    ("natnet://10.0.0.5:1510?data_port=41001", "mocap", {"command": 1510, "data": 41001},
     "natnet://10.0.0.5?data_port=41001"),
    ("vrpn://drone@tcp://127.0.0.1:41003", "mocap", {"tcp": 41003}, None),
    ("ardrone://127.0.0.1:41004", "link", {"at": 41004, "navdata": 41002},
     "ardrone://127.0.0.1:41004"),
    ("ardrone://127.0.0.1:41004?navdata_port=50000", "link", {"at": 41004, "navdata": 50000},
     "ardrone://127.0.0.1:41004?navdata_port=50000"),
    ("ardrone://127.0.0.1:5556", "link", {"at": 5556, "navdata": 5554}, "ardrone://127.0.0.1"),
    ("mavlink://udpout:127.0.0.1:41005", "link", {"udp": 41005}, None),
    ("mavlink://udpin:127.0.0.1:41006", "link", {"udp": 41006}, None),
    ("mavlink://tcp:127.0.0.1:41007", "link", {"tcp": 41007}, None),
])
def test_every_url_form_names_its_ports(url: str, role: str, ports: dict[str, int],
                                        printed: str | None) -> None:
    choice = parse(url, role)  # type: ignore[arg-type]
    peer = choice.peer()
    assert {k: peer.ports[k] for k in ports} == ports
    if printed is not None:
        assert choice.row.url(peer) == printed          # type: ignore[misc]
        assert parse(printed, role).peer() == peer      # type: ignore[arg-type]


@pytest.mark.parametrize(("url", "message"), [
    ("ardrone://127.0.0.1:2", "no navdata port below AT port 2"),
    ("ardrone://127.0.0.1?navdata_port=", "navdata_port: expected a port in 1..65535"),
    ("ardrone://127.0.0.1?navdata_port=1&navdata_port=2", "navdata_port is given twice"),
    ("ardrone://127.0.0.1?at_port=1", "unknown option 'at_port=1'"),
    ("natnet://127.0.0.1?data_port=65536", "data_port: expected a port in 1..65535"),
    ("natnet://127.0.0.1?multicast=1", "unknown option 'multicast=1'"),
])
def test_bad_port_options_are_refused(url: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse(url, "mocap" if url.startswith("natnet") else "link")


@pytest.mark.parametrize(("mocap", "link"), [("natnet", "ardrone"), ("vrpn", "mavlink")])
def test_the_simulator_serves_the_ports_it_is_given(mocap: str, link: str) -> None:
    """In-process: auto ports come back bound and distinct; a base puts them at the offsets."""
    async def served(ports: dict) -> dict:
        ready: asyncio.Future = asyncio.get_running_loop().create_future()
        task = asyncio.create_task(serve_simulator(
            Config(), Mission.hover(name="sim"), 0, mocap, link, LOOPBACK, SocketNetwork(),
            ports=ports, on_ready=lambda peers: ready.set_result(peers)))
        try:
            async with asyncio.timeout(10.0):
                peers = await ready
        finally:
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
        return {name: dict(peer.ports) for name, peer in peers.items()}

    auto = asyncio.run(served(auto_ports()))
    flat = [p for names in auto.values() for p in names.values()]
    assert set(auto) == {mocap, link} and all(p > 0 for p in flat) and len(set(flat)) == len(flat)
    base = free_port_base()
    layout = based_ports(base)
    got = asyncio.run(served(layout))
    assert got == {name: {k: p for k, p in layout[name].items() if k in PROTOCOLS[name].ports}
                   for name in (mocap, link)}


def test_the_repository_check_sees_a_new_file_and_not_the_tools_caches(tmp_path: Path) -> None:
    (tmp_path / "README.md").write_text("x")
    before = repository_files(tmp_path)
    for tool in ("__pycache__", ".hypothesis", ".pytest_cache"):
        assert tool in TOOL_DIRS
        (tmp_path / "tests" / tool).mkdir(parents=True)
        (tmp_path / "tests" / tool / "cache").write_text("x")
    (tmp_path / "tests" / "m.pyc").write_text("x")
    assert repository_files(tmp_path) == before == {"README.md"}
    (tmp_path / "logs").mkdir()
    assert repository_files(tmp_path, folders=True) - repository_files(tmp_path) == {
        "tests/", "logs/"}
    (tmp_path / "logs" / "hover-20261223.mcap").write_bytes(b"\x89MCAP")
    assert repository_files(tmp_path) - before == {"logs/hover-20261223.mcap"}
