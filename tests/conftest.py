"""The suite's shared setup: tests/helpers.py importable as ``helpers`` from every test file,
and a session-end check that no test left a file in the repository (flight logs, reports and
summaries belong in ``tmp_path``). Under pytest-xdist the check runs once, in the controlling
process, before the first worker starts and after the last one ends: a worker's own session
ends while the others still run, so it could not tell their tests' files from its own."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from helpers import ROOT, repository_files  # noqa: E402

BEFORE = pytest.StashKey[set[str]]()


def _is_xdist_worker(config: pytest.Config) -> bool:
    return hasattr(config, "workerinput")


def pytest_sessionstart(session: pytest.Session) -> None:
    if _is_xdist_worker(session.config):
        return
    session.config.stash[BEFORE] = repository_files(folders=True)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """For pytest-xdist's ``--dist loadgroup`` (pyproject addopts): the tests of a file that
    share a module-scoped fixture of that file (a 200-flight fault campaign, a campaign, a
    flight) form one group, run by one worker, so the fixture is built once, not once per
    worker that gets one of them. In a worker, the tests are also spread (``_spread``)."""
    if _is_xdist_worker(config):
        _spread(items)
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        module = item.nodeid.split("::")[0]
        if any(d.scope == "module" and d.baseid == module
               for defs in info.name2fixturedefs.values() for d in defs):
            item.add_marker(pytest.mark.xdist_group(module))


def _spread(items: list[pytest.Item]) -> None:
    """Each file's tests spread evenly over the whole run, in their order within the file.

    The workers take the tests in this order (after the groups). In file order, the files
    that fly on the wall clock (tests/integration: two processes, real sockets, waiting on
    each other) came one after another, so that all four workers slept at once for over a
    minute while the two cores idled; spread out, a sleeping worker is mostly beside working
    ones. The same order in every worker (xdist requires it); ``pytest -n 0`` keeps file
    order."""
    files: dict[str, list[pytest.Item]] = {}
    for item in items:
        files.setdefault(item.nodeid.split("::")[0], []).append(item)
    keyed = [(i / len(tests), f, i, item) for f, tests in enumerate(files.values())
             for i, item in enumerate(tests)]
    keyed.sort(key=lambda k: k[:3])
    items[:] = [k[3] for k in keyed]


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    before = session.config.stash.get(BEFORE, None)
    if before is None:
        return
    created = sorted(repository_files(folders=True) - before)
    if not created:
        return
    shown = "\n  ".join(created[:20]) + ("\n  ..." if len(created) > 20 else "")
    message = (f"the tests created {len(created)} file(s) or folder(s) in the repository {ROOT} "
               f"(write them under tmp_path):\n  {shown}")
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.ensure_newline()
        reporter.write_sep("=", "files left in the repository", red=True)
        reporter.write_line(message, red=True)
    else:
        print(message, file=sys.stderr)
    session.exitstatus = pytest.ExitCode.TESTS_FAILED
