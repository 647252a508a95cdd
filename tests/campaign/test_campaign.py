"""Campaigns flown end to end on the simulated clock: the same campaign.json whatever flies
it (this process, a pool of two, a Dask cluster), a generated layout flown again alone, a bad
override refused before anything flies, Ctrl-C keeping the finished runs."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mocapnav.campaign.runner import summary_digest
from mocapnav.cli import main

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SHORT = HERE / "short.yaml"


def _campaign(out: Path, *extra: str) -> int:
    return main(["campaign", str(SHORT), "--out", str(out), "--seeds", "0,5", "--quiet",
                 "--no-plots", *extra])


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    out = tmp_path_factory.mktemp("serial")
    assert _campaign(out, "--jobs", "1") == 0
    return (out / "campaign.json").read_bytes()


def test_serial_campaign_reports_every_run(serial: bytes) -> None:
    doc = json.loads(serial)
    assert doc["complete"] and doc["runs_planned"] == doc["runs_done"] == 2
    assert [r["id"] for r in doc["runs"]] == ["short-s0", "short-s5"]
    for r in doc["runs"]:
        assert r["completed"] and r["collisions"] == 0
        assert r["min_clearance_m"] > 0.15
        # the hop: 1 m in the plan from wherever the take-off ended; it ends (no hold) on
        # entering the 0.2 m tolerance, and the flown side is closed to the waypoint's centre
        # as the shortest side runs to it: no shorter than the shortest, up to its millimetres
        assert 0.995 <= r["path_efficiency"] < 1.5
        assert 0.8 <= r["shortest_m"] <= r["flown_m"] + 0.005
        assert r["command"].endswith(f"--fast --seed {r['seed']}")
    names = {c["metric"] for c in doc["criteria"]}
    assert {"completed", "collisions", "min hull clearance (m)", "duration (s)",
            "path efficiency (flown / shortest)", "max waypoint overshoot (m)"} <= names
    clear = next(c for c in doc["criteria"] if c["metric"] == "min hull clearance (m)")
    low = min(doc["runs"], key=lambda r: r["min_clearance_m"])
    assert clear["worst"] == {"run": low["id"], "value": low["min_clearance_m"]}
    assert clear["pass_rate"] == 1.0 and clear["p5"] <= clear["p50"] <= clear["p95"]
    assert "wall" not in serial.decode() and "elapsed" not in serial.decode()


def test_a_pool_of_two_writes_the_same_bytes(serial: bytes, tmp_path: Path) -> None:
    assert _campaign(tmp_path, "--jobs", "2") == 0
    assert (tmp_path / "campaign.json").read_bytes() == serial


def test_a_dask_cluster_writes_the_same_bytes(serial: bytes, tmp_path: Path) -> None:
    import distributed   # the test extra installs it (the cluster extra for users)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        assert _campaign(tmp_path, "--executor", address) == 0
    assert (tmp_path / "campaign.json").read_bytes() == serial


@pytest.mark.parametrize("url, said", [
    ("ray://head:6379", "--executor: expected dask://HOST[:PORT] (a Dask scheduler, port 8786 "
                        "by default) or local, got 'ray://head:6379'"),
    ("dask://host:0", "--executor: expected a port from 1 to 65535, got 0"),
    # a name that does not resolve (Dask's client said only "timed out", after 10 s)
    ("dask://no-such-host.invalid", "--executor: cannot resolve the scheduler's host "
                                    "'no-such-host.invalid' (Name or service not known)"),
])
def test_a_scheduler_that_cannot_be_is_refused_before_anything_flies(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        url: str, said: str) -> None:
    real = socket.getaddrinfo

    def resolver(host, *args, **kwargs):
        # the resolver's answer for the .invalid name (RFC 2606), given here: the tests send
        # nothing off the loopback, and a DNS query would
        if host == "no-such-host.invalid":
            raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
        return real(host, *args, **kwargs)

    monkeypatch.setattr(socket, "getaddrinfo", resolver)
    out = tmp_path / "c"
    assert _campaign(out, "--executor", url) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: {said}"), err
    assert "Traceback" not in err and not out.exists()


def test_no_scheduler_on_the_port_is_said_so(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """Nothing listens: after the client's timeout, why (it said only "timed out"); and
    before the folder is cleared, so an earlier campaign's results are still there."""
    out = tmp_path / "c"
    (out / "layouts").mkdir(parents=True)
    earlier = {out / "campaign.json": "{}\n", out / "layouts" / "layout_000.yaml": "name: x\n"}
    for path, text in earlier.items():
        path.write_text(text)
    with socket.socket() as s:      # a free port, closed again: refused
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert _campaign(out, "--executor", f"dask://127.0.0.1:{port}") == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: --executor: no Dask scheduler at "
                          f"tcp://127.0.0.1:{port}: cannot connect (connection refused); "
                          "start one with `dask scheduler`"), err
    assert {path: path.read_text() for path in earlier} == earlier


def test_a_generated_layout_flies_again_alone(tmp_path: Path) -> None:
    out = tmp_path / "c"
    assert main(["campaign", str(SHORT), "--out", str(out), "--layouts", "1", "--seeds", "3",
                 "--boxes", "1", "--box-size-m", "0.2", "--near-m", "0.6", "--keepout-m", "0.2",
                 "--walkers", "1",
                 "--quiet", "--no-plots", "--no-logs"]) == 0
    doc = json.loads((out / "campaign.json").read_text())
    (row,) = doc["runs"]
    layout = out / "layouts" / "layout_000.yaml"
    assert row["layout"] == "layouts/layout_000.yaml" and layout.is_file()
    assert row["command"] == "mocapnav fly DIR/layouts/layout_000.yaml --fast --seed 3"
    summary = tmp_path / "summary.json"
    main(["fly", str(layout), "--fast", "--seed", "3", "--headless", "--no-log",
          "--summary-json", str(summary)])
    s = json.loads(summary.read_text())
    assert summary_digest(s) == row["summary_sha256"]
    assert (s["completed"], s["reason"], s["collisions"], s["min_clearance_m"],
            s["duration_s"]) == (row["completed"], row["reason"], row["collisions"],
                                 row["min_clearance_m"], row["duration_s"])
    assert s["mission"] == "short-layout_000"


def test_a_campaign_with_layouts_and_sets_writes_the_same_bytes_into_any_folder(
        tmp_path: Path) -> None:
    """Its layouts and override sets are files in its folder: campaign.json names them by
    the folder (DIR/...), not by where it was."""
    docs = []
    for where in ("a", "b/deeper"):
        out = tmp_path / where
        assert main(["campaign", str(SHORT), "--out", str(out), "--layouts", "1", "--seeds",
                     "1", "--boxes", "1", "--walkers", "0", "--set", "avoidance.blend=0.5,0.65",
                     "--quiet", "--no-plots", "--no-logs"]) == 0
        docs.append((out / "campaign.json").read_bytes())
    assert docs[0] == docs[1]
    rows = json.loads(docs[0])["runs"]
    assert [r["command"] for r in rows] == [
        f"mocapnav fly DIR/layouts/layout_000.yaml --fast --seed 1 --config "
        f"DIR/configs/set_{k}.yaml" for k in (0, 1)]
    assert str(tmp_path) not in docs[0].decode()
    # and the command flies: DIR is the folder
    out = tmp_path / "a"
    summary = tmp_path / "s.json"
    argv = rows[1]["command"].replace("DIR", str(out)).split()[1:]
    assert main([*argv, "--headless", "--no-log", "--summary-json", str(summary)]) in (0, 1)
    assert summary_digest(json.loads(summary.read_text())) == rows[1]["summary_sha256"]


@pytest.mark.parametrize("opt, key", [("controller.x.kp=1.0", "controller.x.kp"),
                                      ("controller.x.kp_per_s=1.0,-2", "controller.x.kp_per_s")])
def test_a_bad_override_is_refused_before_anything_flies(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], opt: str, key: str) -> None:
    out = tmp_path / "c"
    assert _campaign(out, "--set", "avoidance.blend=0.5,0.65", "--set", opt) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: --set {key}: ")
    assert "Traceback" not in err
    assert not (out / "campaign.json").exists() and not (out / "logs").exists()


def test_an_out_folder_that_cannot_be_made_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--out under a file: exit 2 naming --out, before anything flies (was an errno text,
    exit 1)."""
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    assert _campaign(blocker / "c") == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mocapnav: error: --out: {blocker / 'c'}: cannot make the folder")
    assert "Traceback" not in err


STOP_RUNS = 200


def _stop_midway(tmp_path: Path, signum: int, jobs: int, background: bool = False
                 ) -> tuple[int, str, Path]:
    """A real campaign of STOP_RUNS runs, ``signum`` sent once a run has finished (so many that
    a loaded machine, whose campaign process may be slow to print, cannot have flown them
    all by then): (exit code,
    stderr after the signal, the output folder). ``background``: started with SIGINT
    ignored, as a shell's ``&`` job is."""
    out = tmp_path / "c"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def ignore_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    def default_sigint() -> None:
        # a foreground job starts with SIGINT at its default, whatever this test process
        # has (a worker of the test run may hold it ignored: the child would inherit that)
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    p = subprocess.Popen([sys.executable, "-m", "mocapnav", "campaign", str(SHORT), "--out",
                          str(out), "--seeds", f"0-{STOP_RUNS - 1}", "--jobs", str(jobs),
                          "--no-plots"],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=ignore_sigint if background else default_sigint)
    try:
        assert p.stderr is not None
        deadline = time.monotonic() + 120
        line = ""
        while time.monotonic() < deadline and f"/{STOP_RUNS} " not in line:
            line = p.stderr.readline()
            assert line or p.poll() is None, "the campaign ended before a run finished"
        p.send_signal(signum)
        rest_err = p.stderr.read()
        rc = p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    return rc, rest_err, out


def _assert_kept_the_finished_runs(out: Path) -> None:
    doc = json.loads((out / "campaign.json").read_text())
    assert doc["complete"] is False and doc["runs_planned"] == STOP_RUNS
    assert 1 <= doc["runs_done"] < STOP_RUNS == doc["runs_planned"]
    assert all(r["reason"] not in ("interrupted", "terminated", "hangup") for r in doc["runs"])
    assert "incomplete" in (out / "campaign.md").read_text()


def test_ctrl_c_keeps_the_finished_runs(tmp_path: Path) -> None:
    """A real SIGINT to a campaign flying in a pool of two: exit 130, the finished runs
    written and the campaign marked incomplete."""
    rc, err, out = _stop_midway(tmp_path, signal.SIGINT, jobs=2)
    assert rc == 130, err
    assert "Traceback" not in err
    _assert_kept_the_finished_runs(out)


@pytest.mark.parametrize("jobs", [1, 2])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_background_campaign_stops_on_sigterm_or_sighup_and_keeps_the_finished_runs(
        tmp_path: Path, signum: int, jobs: int) -> None:
    """A campaign started in the background (SIGINT ignored, as a shell's ``&`` job) stopped
    with ``kill`` (SIGTERM) or by its terminal closing (SIGHUP), flying in this process or
    in a pool: exit 128 + the signal, the finished runs written and marked incomplete. Before,
    the signal's default action killed it and nothing was written."""
    rc, err, out = _stop_midway(tmp_path, signum, jobs=jobs, background=True)
    assert rc == 128 + int(signum), err
    assert "Traceback" not in err
    assert f"interrupted by {signal.Signals(signum).name}" in err
    _assert_kept_the_finished_runs(out)
