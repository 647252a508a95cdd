"""Mutation testing of the safety modules with mutmut 3 (docs/safety.md, "Mutation testing").

Not part of CI: a full run takes the better part of an hour on two loaded cores.

    python bench/mutation.py                       # every group, smallest first
    python bench/mutation.py --groups plausibility,failsafe --workdir /tmp/mocapnav-mut

The tree (the files git knows, as they are in the work tree) is copied to a directory outside
the repository (``--workdir``; a fresh temporary one by default) and mutmut runs there, so its
working copy (``mutants/``) never lands in the repository. The configuration is
``[tool.mutmut]`` in pyproject.toml: the safety modules to mutate and the fast unit tests that
may kill a mutant (tests/core, tests/operator, tests/runtime). Each group below is one mutmut run
over the mutant names of its functions, under ``nice -n 19``; after each group its counts are
printed (and added to ``--json``), so numbers arrive while the rest still runs. Giving the same
``--workdir`` again reuses mutmut's cached verdicts for unchanged functions.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# group -> mutmut mutant-name patterns (fnmatch; "xǁClassǁmethod" is mutmut's name for a method)
GROUPS: dict[str, list[str]] = {
    "plausibility": ["mocapnav.core.plausibility.*"],
    "failsafe": ["mocapnav.core.failsafe.*"],
    "signals": ["mocapnav.runtime.flight.xǁFlightǁinterrupt__mutmut_*",
                "mocapnav.runtime.flight.xǁFlightǁrun__mutmut_*",
                "mocapnav.runtime.assembly.xǁFlightResultǁexit_code__mutmut_*"],
    "gate": ["mocapnav.core.estimator.xǁGateǁ*"],
    "preflight": ["mocapnav.core.preflight.*", "mocapnav.core.preflight_checks.*",
                  "mocapnav.core.response.*"],
    "stream_rate": ["mocapnav.core.stream_rate.*"],
    "reset_watch": ["mocapnav.core.reset_watch.*"],
    "envelope": ["mocapnav.core.envelope.*", "mocapnav.core.stopping.*"],
    "geofence": ["mocapnav.core.geofence.*"],
    "pilot": ["mocapnav.core.pilot.*"],
    "supervisor": ["mocapnav.core.supervisor.*"],
}


# Survivors no test can kill: the mutated code behaves the same for every input the flight can
# give it (docs/safety.md, "Mutation testing", says why for each). Names hold for the source
# as it was measured; mutmut renumbers a function's mutants when the function changes.
EQUIVALENT: dict[str, str] = {
    "mocapnav.core.failsafe.xǁTrackingWatchǁblind_s__mutmut_10":
        "t_pose is None only when est is None (Estimate.t_s is a float), so 'or' and 'and' agree",
    "mocapnav.core.plausibility.x_pose_problem__mutmut_47":
        "abs(norm - 1.0) is exact near 1 and a multiple of 2^-53; 0.01 is not, so > and >= agree",
    "mocapnav.core.preflight.xǁHeadingCheckǁrearm__mutmut_1":
        "done = None instead of False: done is only ever read for its truth, and both are false",
    # the run of 2026-12-24 (second), on b3bc72c: rearm renumbered (the window's clear added)
    "mocapnav.core.preflight.xǁHeadingCheckǁrearm__mutmut_2":
        "done = None instead of False: done is only ever read for its truth, and both are false",
    "mocapnav.core.preflight.xǁHeadingCheckǁresponse_problem__mutmut_10":
        "done = None instead of False on a rearm: done is only ever read for its truth",
    "mocapnav.core.response.xǁResponseWindowǁadd__mutmut_16":
        "len(seen) >= 2 for > 2: with two states seen[1] is the one just added, at t_s, never "
        "<= t_s - span_s (span_s > 0), so nothing more is dropped",
    "mocapnav.core.response.xǁResponseWindowǁadd__mutmut_23":
        "len(sent) >= 2: the setpoint dropped ends at or before the stretch starts (dt <= 0 "
        "in sides) and the one left still starts at or before it",
    "mocapnav.core.response.xǁResponseWindowǁadd__mutmut_24":
        "len(sent) > 3: one more old setpoint kept, ending before the stretch: dt <= 0 in sides",
    "mocapnav.core.response.xǁResponseWindowǁadd__mutmut_25":
        "sent[2] for sent[1]: fewer old setpoints dropped, each ending before the stretch",
    "mocapnav.core.response.xǁResponseWindowǁadd__mutmut_27":
        "< for <=: a setpoint ending exactly where the stretch starts is kept, with dt = 0",
    "mocapnav.core.preflight.xǁClimbCheckǁproblem__mutmut_37":
        "the sign of d[axis] with <= 0 for < 0: the largest |d| is never 0 once moved > 0",
    "mocapnav.core.preflight.xǁClimbCheckǁ__init____mutmut_3":
        "done = None instead of False: done is only ever read for its truth, and both are false",
    "mocapnav.core.preflight.xǁHeadingCheckǁ__init____mutmut_9":
        "done = None instead of False: done is only ever read for its truth, and both are false",
    "mocapnav.core.preflight.xǁHeadingCheckǁ__init____mutmut_3":
        "_dir0_w's first value: read only while _start is set, and the two are set together",
    "mocapnav.core.preflight.xǁHeadingCheckǁ__init____mutmut_4":
        "_dir0_w's first value: read only while _start is set, and the two are set together",
    "mocapnav.core.preflight_checks.xǁPreflightChecksǁground__mutmut_49":
        "waited_for(.., None, ..) for armable: reached only not ready with the link up, i.e. "
        "armable False, and waited_for reads it as 'not vehicle_ready' (None and False agree)",
    "mocapnav.core.supervisor.xǁSupervisorǁvehicle_silent__mutmut_1":
        "link_gap = (phase is TAKEOFF) for |=: the watch is read only in TAKEOFF, entered once, "
        "and every call in it sets True",
    "mocapnav.core.supervisor.xǁSupervisorǁlink_failed__mutmut_1":
        "failed = (phase is TAKEOFF) for |=: the watch is read only in TAKEOFF, entered once, "
        "and every call in it sets True",
    "mocapnav.core.pilot.x__binding__mutmut_2":
        "every key of KEYS is its own lower case: the exact lookup finds nothing .lower() misses",
    "mocapnav.core.pilot.x__limit_xy__mutmut_7":
        "speed == v_max scales by v_max / speed == 1.0 exactly: the same values either way",
    "mocapnav.core.pilot.x_normalise_axis__mutmut_11":
        "an int16 axis value over 32767 is at most 1.0: min(2.0, .) and min(1.0, .) agree",
    "mocapnav.runtime.flight.xǁFlightǁrun__mutmut_36":
        "a task's asyncio name dropped (name=None): nothing reads the tasks' names",
    "mocapnav.runtime.flight.xǁFlightǁrun__mutmut_38":
        "a task's asyncio name dropped (no name=): nothing reads the tasks' names",
    "mocapnav.core.supervisor.xǁSupervisorǁ_end__mutmut_5":
        "a confirmed _end is only the ground gate's, where no reason is set yet: "
        "'self.reason or reason' is reason",
    "mocapnav.core.supervisor.xǁSupervisorǁ_hold__mutmut_13":
        "track=None for False: HOLD follows a FINISHED navigator, whose update returns at once",
    "mocapnav.core.supervisor.xǁSupervisorǁ_hold__mutmut_18":
        "track=True for False: HOLD follows a FINISHED navigator, whose update returns at once",
    "mocapnav.core.supervisor.xǁSupervisorǁstep__mutmut_3":
        "_done(None, ...) for t_s: _done reads only the mode",
    "mocapnav.core.supervisor.xǁSupervisorǁstep__mutmut_4":
        "_done(.., None, ..) for est: _done reads only the mode",
    "mocapnav.core.supervisor.xǁSupervisorǁstep__mutmut_6":
        "_done(.., None) for obstacles: _done reads only the mode",
    "mocapnav.core.supervisor.xǁSupervisorǁ_finish__mutmut_9":
        "'or True': every path to DONE sets a reason first, so reason.value it is",
    "mocapnav.core.supervisor.xǁSupervisorǁ_finish__mutmut_10":
        "'XXXX' for '': every path to DONE sets a reason first",
    "mocapnav.core.supervisor.xǁSupervisorǁ_landing__mutmut_15":
        "_end(t_s, None, .., unconfirmed=True): LANDING is entered only through _land, "
        "which sets a reason, and an unconfirmed end keeps it",
    "mocapnav.core.supervisor.xǁSupervisorǁ_landing__mutmut_13":
        "reason None for landing_timeout: the unconfirmed _end after it gives landing_timeout "
        "when no reason is set",
    "mocapnav.core.supervisor.xǁSupervisorǁ_mission__mutmut_3":
        "'or True': t_mission_s is set on entering MISSION, the only way into it",
    "mocapnav.core.supervisor.xǁSupervisorǁ_wait_pose__mutmut_2":
        "t_s + _t_phase_s: _t_phase_s is 0.0 through WAIT_POSE (never entered again)",
    "mocapnav.core.supervisor.xǁSupervisorǁoperator__mutmut_46":
        "manual = None for False: manual is only read for its truth",
    "mocapnav.core.supervisor.xǁSupervisorǁ_manual__mutmut_12":
        "route=None for False: the field only reads route for its truth",
}


# --verify: a mutant whose run of the new tests takes this long hangs (the unit tests take
# seconds; a mutated phase handler that never returns loops for ever): a kill, as mutmut counts
# a timeout
VERIFY_HANG_S = 300.0


def copy_tree(dest: Path) -> None:
    """The files git tracks or would track (not ignored), from the work tree, into ``dest``."""
    listed = subprocess.run(["git", "ls-files", "-z", "-co", "--exclude-standard"], cwd=ROOT,
                            check=True, capture_output=True).stdout.split(b"\0")
    for raw in listed:
        if not raw:
            continue
        src = ROOT / raw.decode()
        if src.is_file():
            target = dest / raw.decode()
            target.parent.mkdir(parents=True, exist_ok=True)
            if not target.exists() or target.read_bytes() != src.read_bytes():
                shutil.copy2(src, target)


def leave_out(workdir: Path, test_files: list[str]) -> None:
    """The copy's mutmut configuration with ``test_files`` not collected (``--ignore``): they
    neither kill a mutant nor count in its time. For the long flights that cover almost every
    function of the supervisor and the preflight without judging them (docs/safety.md)."""
    cfg = workdir / "pyproject.toml"
    key = "pytest_add_cli_args = ["
    text = cfg.read_text()
    if key not in text:
        raise SystemExit(f"mutation: error: no '{key}...]' in [tool.mutmut] to add --ignore to")
    extra = "".join(f'"--ignore={f}", ' for f in test_files)
    cfg.write_text(text.replace(key, key + extra, 1))


def verdicts(workdir: Path) -> dict[str, str]:
    """Every mutant mutmut has generated, by name, with its status ("killed", "survived", ...)."""
    from mutmut.stats import status_by_exit_code
    out: dict[str, str] = {}
    for meta in (workdir / "mutants").rglob("*.meta"):
        data = json.loads(meta.read_text())
        for name, code in data.get("exit_code_by_key", {}).items():
            out[name] = status_by_exit_code[code]
    return out


def matching(names: dict[str, str], patterns: list[str]) -> dict[str, str]:
    import fnmatch
    return {n: s for n, s in names.items() if any(fnmatch.fnmatch(n, p) for p in patterns)}


def run_group(workdir: Path, patterns: list[str], max_children: int) -> int:
    cmd = ["nice", "-n", "19", sys.executable, "-m", "mutmut", "run",
           "--max-children", str(max_children), *patterns]
    env = {k: v for k, v in __import__("os").environ.items() if k != "PYTHONPATH"}
    return subprocess.run(cmd, cwd=workdir, env=env, stdout=subprocess.DEVNULL).returncode


def verify(workdir: Path, test_files: list[Path], names: list[str]) -> dict[str, bool]:
    """Each of ``names`` run against ``test_files`` alone, as mutmut runs a mutant (the
    trampoline picks it from MUTANT_UNDER_TEST): True when the tests kill it. The files are
    copied beside mutmut's working copy, not into its tests/, so its cached verdicts stay."""
    import os
    mutants = workdir / "mutants"
    here = workdir / "verify"
    here.mkdir(exist_ok=True)
    for f in test_files:
        shutil.copy2(f, here / f.name)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(mutants)
    killed: dict[str, bool] = {}
    for name in ["", *names]:        # "" first: the unmutated code must pass
        files = [str(here / f.name) for f in test_files]
        try:
            rc = subprocess.run(["nice", "-n", "19", sys.executable, "-m", "pytest", "-x", "-q",
                                 "-n", "0", "-p", "no:cacheprovider", *files],
                                cwd=mutants, env={**env, "MUTANT_UNDER_TEST": name},
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                timeout=None if name == "" else VERIFY_HANG_S).returncode
        except subprocess.TimeoutExpired:   # a hang (the handler loop never returning): killed
            rc = -1
        if name == "":
            if rc != 0:
                raise SystemExit("mutation: error: the new tests fail on the unmutated code")
            continue
        killed[name] = rc != 0
    return killed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--groups", default=",".join(GROUPS),
                    help=f"comma-separated, in this order (default: {','.join(GROUPS)})")
    ap.add_argument("--workdir", type=Path, default=None,
                    help="where the copy and mutmut's mutants/ go (default: a new temporary dir)")
    ap.add_argument("--max-children", type=int, default=1, help="parallel mutants (default 1)")
    ap.add_argument("--json", type=Path, default=None, help="write the counts and survivors")
    ap.add_argument("--leave-out", default="", metavar="TEST_FILE[,TEST_FILE]",
                    help="test files (paths from the repository root) mutmut does not run; give "
                         "the same again with the same --workdir, or its verdicts are redone")
    ap.add_argument("--verify", type=Path, nargs="+", default=None, metavar="TEST_FILE",
                    help="no mutmut run: each recorded survivor of the groups against this "
                         "test file alone; prints the counts after it")
    args = ap.parse_args(argv)
    groups = [g.strip() for g in args.groups.split(",") if g.strip()]
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        print(f"mutation: error: unknown group(s) {', '.join(unknown)}; "
              f"known: {', '.join(GROUPS)}", file=sys.stderr)
        return 2
    try:
        import mutmut  # noqa: F401
    except ImportError:
        print("mutation: error: mutmut is not installed (pip install 'mutmut>=3')", file=sys.stderr)
        return 2
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="mocapnav-mutation-"))
    workdir = workdir.resolve()
    if workdir.is_relative_to(ROOT):
        print("mutation: error: --workdir must be outside the repository", file=sys.stderr)
        return 2
    workdir.mkdir(parents=True, exist_ok=True)
    copy_tree(workdir)
    left_out = [f.strip() for f in args.leave_out.split(",") if f.strip()]
    if left_out:
        missing = [f for f in left_out if not (ROOT / f).is_file()]
        if missing:
            print(f"mutation: error: no such test file: {', '.join(missing)}", file=sys.stderr)
            return 2
        leave_out(workdir, left_out)
    print(f"working copy: {workdir}  (mutmut {version()})")
    if args.verify is not None:
        return after(workdir, groups, args.verify, args.json)
    report: dict[str, dict] = {}
    print(f"{'group':<14}{'mutants':>8}{'killed':>8}{'survived':>9}{'timeout':>8}{'other':>7}"
          f"{'kill %':>8}{'s':>7}")
    for g in groups:
        t0 = time.monotonic()
        rc = run_group(workdir, GROUPS[g], args.max_children)
        got = matching(verdicts(workdir), GROUPS[g])
        c = Counter(got.values())
        other = len(got) - c["killed"] - c["survived"] - c["timeout"]
        rate = 100.0 * (c["killed"] + c["timeout"]) / len(got) if got else 0.0
        print(f"{g:<14}{len(got):>8}{c['killed']:>8}{c['survived']:>9}{c['timeout']:>8}"
              f"{other:>7}{rate:>7.1f}%{time.monotonic() - t0:>7.0f}"
              + ("" if rc == 0 else f"  (mutmut exit {rc})"), flush=True)
        report[g] = {"mutants": len(got), "counts": dict(c), "kill_rate_pct": round(rate, 1),
                     "survivors": sorted(n for n, s in got.items() if s != "killed"),
                     "mutmut_exit": rc}
        if args.json:
            args.json.write_text(json.dumps(report, indent=2))
    for g, r in report.items():
        for n in r["survivors"]:
            print(f"  {g}: {n}  ({matching(verdicts(workdir), [n]).get(n)})")
    print(f"inspect one: cd {workdir} && python -m mutmut show NAME")
    return 0


def after(workdir: Path, groups: list[str], test_files: list[Path], json_path: Path | None
          ) -> int:
    """The kill counts once ``test_files`` join the suite: mutmut's verdicts, with each mutant
    it did not see killed run again against the new tests (equivalent ones named in
    EQUIVALENT). mutmut forgets a survivor's verdict when a test file it knows changes, so
    "survived" and "not checked" are both taken as not killed by the old suite."""
    print(f"{'group':<14}{'mutants':>8}{'killed':>8}{'by new':>8}{'equiv':>7}{'left':>6}"
          f"{'kill % before':>15}{'after':>7}")
    report: dict[str, dict] = {}
    for g in groups:
        got = matching(verdicts(workdir), GROUPS[g])
        survivors = sorted(n for n, s in got.items() if s in ("survived", "not checked"))
        killed = sum(1 for s in got.values() if s in ("killed", "timeout"))
        now = verify(workdir, test_files, survivors)
        new = [n for n in survivors if now[n]]
        equiv = [n for n in survivors if not now[n] and n in EQUIVALENT]
        left = [n for n in survivors if not now[n] and n not in EQUIVALENT]
        run = len(got)
        before = 100.0 * killed / run if run else 0.0
        after_pct = 100.0 * (killed + len(new)) / (run - len(equiv)) if run - len(equiv) else 0.0
        print(f"{g:<14}{len(got):>8}{killed:>8}{len(new):>8}{len(equiv):>7}{len(left):>6}"
              f"{before:>14.1f}%{after_pct:>6.1f}%", flush=True)
        report[g] = {"mutants": len(got), "killed": killed, "killed_by_new": new,
                     "equivalent": equiv, "left": left,
                     "kill_rate_before_pct": round(before, 1),
                     "kill_rate_after_pct": round(after_pct, 1)}
        if json_path:
            json_path.write_text(json.dumps(report, indent=2))
    for g, r in report.items():
        for n in r["left"]:
            print(f"  {g}: left alive: {n}")
    return 0


def version() -> str:
    from importlib.metadata import version as v
    return v("mutmut")


if __name__ == "__main__":
    sys.exit(main())
