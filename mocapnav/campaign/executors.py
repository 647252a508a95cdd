"""Where the runs fly: this process, a pool of local processes, or a Dask cluster.

Every executor calls :func:`mocapnav.campaign.runner.run_one` on the same specs and hands each
outcome to ``on_done`` as it arrives (in any order: the report orders the runs by id). On
Ctrl-C, SIGTERM or SIGHUP (:func:`stopping_on_signals`) the runs in flight are stopped and
:class:`Interrupted` says which signal it was; the finished runs were handed on already.
"""

from __future__ import annotations

import multiprocessing
import os
import re
import signal
import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from mocapnav.campaign.runner import RunInterrupted, RunOutcome, RunSpec, run_one
from mocapnav.errors import ConfigError

DASK_PORT = 8786
_DASK_URL = re.compile(r"^dask://(?P<host>\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+)(?::(?P<port>\d+))?/?$")

OnDone = Callable[[RunOutcome], None]


class Interrupted(Exception):
    """Ctrl-C, SIGTERM or SIGHUP (``signum``): the runs that finished were handed to
    ``on_done``; the others were dropped."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


class StopSignal(KeyboardInterrupt):
    """SIGTERM or SIGHUP reached the campaign's process between flights (or its pool's
    parent): stop as for Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


# a background job (``mocapnav campaign ... &``) has SIGINT ignored by the shell: ``kill PID``
# (SIGTERM) or a closed terminal (SIGHUP) must stop it as cleanly as Ctrl-C does
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class SignalStop:
    """What :func:`stopping_on_signals` caught: ``signum`` (None: nothing yet)."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def check(self) -> None:
        """Between two runs: stop if a signal came meanwhile."""
        if self.signum is not None:
            raise Interrupted(self.signum)


@contextmanager
def stopping_on_signals(raise_at_once: bool) -> Iterator[SignalStop]:
    """While it lasts, SIGTERM and SIGHUP stop the campaign as Ctrl-C does; the handlers
    before are put back after. ``raise_at_once`` (a pool's or Dask's parent, which only waits
    for results): :class:`StopSignal` is raised in the main thread. Otherwise (runs flown in
    this process) the signal is noted for :meth:`SignalStop.check` between runs: raised at
    any instant it could cut through a flight's set-up or its event loop's teardown, and a
    flight running catches the signal itself meanwhile, lands and ends as terminated or
    hangup. Off the main thread: nothing is installed."""
    stop = SignalStop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def note(signum: int, _frame: object) -> None:
        stop.signum = signum
        if raise_at_once:
            raise StopSignal(signum)

    before = {s: signal.signal(s, note) for s in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)


def _interrupted(exc: BaseException) -> Interrupted:
    return Interrupted(getattr(exc, "signum", signal.SIGINT))


def default_jobs() -> int:
    """The local cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:   # not Linux
        return max(1, os.cpu_count() or 1)


def dask_address(url: str) -> str:
    """``dask://HOST[:PORT]`` (port 8786 by default, as ``dask scheduler``) -> the scheduler's
    ``tcp://HOST:PORT``; ConfigError for anything else."""
    m = _DASK_URL.match(url)
    if m is None:
        raise ConfigError(f"--executor: expected dask://HOST[:PORT] (a Dask scheduler, port "
                          f"{DASK_PORT} by default) or local, got {url!r}")
    port = int(m.group("port") or DASK_PORT)
    if not 0 < port < 65536:
        raise ConfigError(f"--executor: expected a port from 1 to 65535, got {port}")
    return f"tcp://{m.group('host')}:{port}"


def _host_port(address: str) -> tuple[str, int]:
    host, _, port = address.removeprefix("tcp://").rpartition(":")
    return host.strip("[]"), int(port)


def _resolve(address: str) -> None:
    """Refuse a scheduler (``tcp://HOST:PORT``) whose host name does not resolve, in those
    words (Dask's client retries it until its timeout and then says only that it timed
    out). No connection is made: the scheduler logs one that closes before its handshake."""
    host, port = _host_port(address)
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as e:
        raise ConfigError(f"--executor: cannot resolve the scheduler's host {host!r} "
                          f"({e.strerror})") from None


def _why_not(address: str, error: BaseException) -> str:
    """Why Dask's client could not reach ``address``: a plain connection says whether
    anything listens there."""
    try:
        with socket.create_connection(_host_port(address), timeout=3.0):
            pass
    except TimeoutError:
        return "cannot connect (timed out); start one with `dask scheduler`"
    except OSError as e:
        return (f"cannot connect ({(e.strerror or str(e)).lower()}); start one with "
                "`dask scheduler`")
    return f"the port answers, but not as a Dask scheduler ({error})"


def check_dask() -> None:
    """Refuse ``--executor dask://`` before any work when the extra is not installed."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ConfigError("--executor dask://: needs Dask's distributed scheduler client: "
                          "pip install 'mocapnav[cluster]'") from None


def run_serial(specs: Sequence[RunSpec], on_done: OnDone, stop: SignalStop | None = None
               ) -> None:
    """In this process, one after the other (a flight catches SIGINT itself: it lands and
    ends as interrupted, which stops the campaign here); ``stop``: SIGTERM or SIGHUP noted
    while a run was set up or torn down stops it after that run."""
    try:
        for spec in specs:
            on_done(run_one(spec))
            if stop is not None:
                stop.check()
    except (KeyboardInterrupt, RunInterrupted) as exc:
        raise _interrupted(exc) from None


def _worker_init() -> None:
    # a pool worker leaves Ctrl-C to the campaign: in a process group of its own, the
    # terminal's SIGINT reaches only the parent, which stops the pool
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_off_main(spec: RunSpec) -> RunOutcome:
    """``run_one`` in a thread of the pool worker, as on a Dask worker: a flight off the main
    thread leaves the signals alone (it catches SIGINT and SIGTERM to land only in the main
    thread), so the pool's SIGTERM on Ctrl-C ends the worker instead of landing its flight and
    leaving the worker waiting for work that never comes."""
    box: list = []

    def target() -> None:
        try:
            box.append(run_one(spec))
        except BaseException as exc:  # noqa: BLE001 - handed back to the pool below
            box.append(exc)

    t = threading.Thread(target=target, name=f"run {spec.run_id}", daemon=True)
    t.start()
    t.join()
    if isinstance(box[0], BaseException):
        raise box[0]
    return box[0]


def run_pool(specs: Sequence[RunSpec], jobs: int, on_done: OnDone) -> None:
    """``jobs`` local processes (spawned: nothing of this process's state is inherited)."""
    ctx = multiprocessing.get_context("spawn")
    pool = ctx.Pool(jobs, initializer=_worker_init, maxtasksperchild=None)
    try:
        for outcome in pool.imap_unordered(_run_off_main, specs, chunksize=1):
            on_done(outcome)
    except (KeyboardInterrupt, RunInterrupted) as exc:
        pool.terminate()
        pool.join()
        raise _interrupted(exc) from None
    except BaseException:
        pool.terminate()
        pool.join()
        raise
    pool.close()
    pool.join()


def connect_dask(address: str) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` (the default client, which
    :func:`run_dask` needs), connected before the campaign touches its folder; ConfigError
    saying why not."""
    from distributed import Client

    _resolve(address)
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError) as e:
        raise ConfigError(f"--executor: no Dask scheduler at {address}: "
                          f"{_why_not(address, e)}") from None


def run_dask(specs: Sequence[RunSpec], client: Any, on_done: OnDone) -> None:
    """On the Dask cluster of ``client`` (:func:`connect_dask`), closed at the end: one task
    per run (every worker needs ``pip install 'mocapnav[cluster]'`` of the same version)."""
    from distributed import as_completed

    futures = []
    try:
        # pure=False: a fresh key per task (two campaigns on one cluster never share results)
        futures = [client.submit(run_one, s, pure=False) for s in specs]
        for fut in as_completed(futures):
            on_done(fut.result())
    except (KeyboardInterrupt, RunInterrupted) as exc:
        client.cancel(futures)
        raise _interrupted(exc) from None
    finally:
        client.close()
