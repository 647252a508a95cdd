"""Old and new side by side: ``--fast`` flights, ``--help`` and ``check``, in one run.

The baseline is a commit of this repository (``--baseline``, dc771ae by default: the code
before the speed work of issue 15). It is checked out into a temporary git worktree
(``git worktree add --detach``) that is removed again at the end, and both trees are run with
this interpreter as the user runs them, in a fresh process each time::

    python -m mocapnav fly MISSION --fast --headless --no-log --seed S
    python -m mocapnav --help
    python -m mocapnav check MISSION

Every (mission, seed) is flown by both trees, interleaved (old, new, old, new, ...) and
``--repeat`` times, so that a change in the machine's load hits both alike. Per case the
median wall time of each tree is taken, and the ratio old / new printed (above 1: the new
code is faster); the overall ratio is the sum of the old medians over the sum of the new ones.
The CPU time of each child (user + system, from ``os.wait4``) is printed beside the wall time:
on a loaded machine it is the steadier of the two. A run that exits non-zero is reported and
makes the script exit 1; the figures are printed, never judged against a threshold.

Run from the repository root::

    python bench/speed.py [--missions a.yaml,b.yaml] [--seeds 0,1] [--repeat 3] [--json PATH]
    python bench/speed.py --no-baseline --smoke   # one short flight of this tree only (CI)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BASELINE = "dc771ae"
MISSIONS = ("missions/hover.yaml", "missions/square_xy.yaml", "missions/obstacle_in_path.yaml",
            "missions/thesis/yaw_360.yaml")
SEEDS = (0, 1)
START_UP_REPEAT = 9


@dataclass
class Sample:
    wall_s: float
    cpu_s: float
    rc: int


@dataclass
class Case:
    name: str
    argv: list[str]
    runs: dict[str, list[Sample]] = field(default_factory=dict)

    def median(self, tree: str, what: str = "wall_s") -> float:
        return statistics.median(getattr(s, what) for s in self.runs[tree])

    def failed(self) -> list[str]:
        return [f"{tree} exit {s.rc}" for tree, ss in self.runs.items() for s in ss if s.rc]


def run_once(tree: Path, argv: list[str]) -> Sample:
    """One ``python -m mocapnav ARGV`` in TREE, its output discarded; wall and CPU time."""
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "mocapnav", *argv], cwd=tree, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return Sample(wall, usage.ru_utime + usage.ru_stime, proc.returncode)


def warm(tree: Path, argv: list[str]) -> None:
    """Compile the tree's modules once, so that no timed run compiles them (the timed runs
    write no .pyc: a tree without them would be compiled from source in every run, the old
    one, fresh from git, more than the new). Done whatever PYTHONDONTWRITEBYTECODE or
    ``python -B`` say for this process (they made a fresh baseline pay ~0.1 s of compiling per
    run); only ``--smoke`` (the CI run) skips it and writes nothing into the tree. Then one
    untimed run of ARGV (a flight) with writing allowed, as a user's first run: a tree that
    keeps its dataclasses' compiled code beside its .pyc files (mocapnav/dataclass_code.py)
    writes it then."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "mocapnav")],
                   check=False, stdout=subprocess.DEVNULL, env=env)
    subprocess.run([sys.executable, "-m", "mocapnav", *argv], cwd=tree,
                   env=dict(env, PYTHONPATH=str(tree)), check=False,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


class Baseline:
    """The baseline commit in a temporary detached worktree; removed on exit."""

    def __init__(self, commit: str) -> None:
        self.commit = commit
        self.tmp = Path(tempfile.mkdtemp(prefix="mocapnav-baseline-"))
        self.path = self.tmp / "tree"

    def __enter__(self) -> Path:
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(self.path),
                        self.commit], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE)
        return self.path

    def __exit__(self, *exc) -> None:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(self.path)],
                       check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        shutil.rmtree(self.tmp, ignore_errors=True)
        subprocess.run(["git", "-C", str(REPO), "worktree", "prune"], check=False)


def measure(cases: list[Case], trees: dict[str, Path], repeat: int, progress: bool) -> None:
    for case in cases:
        case.runs = {name: [] for name in trees}
        for r in range(repeat):
            for name, tree in trees.items():
                s = run_once(tree, case.argv)
                case.runs[name].append(s)
                if progress:
                    print(f"  {case.name:<40} {name:<4} #{r + 1}: {s.wall_s:6.2f} s wall, "
                          f"{s.cpu_s:6.2f} s cpu" + (f", exit {s.rc}" if s.rc else ""),
                          file=sys.stderr, flush=True)


def table(title: str, cases: list[Case], trees: list[str], unit: str) -> list[str]:
    k = 1000.0 if unit == "ms" else 1.0
    both = len(trees) == 2
    head = f"{title:<40}" + "".join(f" {t + ' wall ' + unit:>13} {t + ' cpu ' + unit:>12}"
                                    for t in trees)
    if both:
        head += f" {'old/new wall':>12} {'old/new cpu':>11}"
    lines = [head, "-" * len(head)]
    for c in cases:
        row = f"{c.name:<40}" + "".join(f" {c.median(t) * k:>13.2f}"
                                        f" {c.median(t, 'cpu_s') * k:>12.2f}"
                                        for t in trees)
        if both:
            row += (f" {c.median('old') / c.median('new'):>11.2f}x"
                    f" {c.median('old', 'cpu_s') / c.median('new', 'cpu_s'):>10.2f}x")
        lines.append(row)
    if both and len(cases) > 1:
        tot = {t: (sum(c.median(t) for c in cases), sum(c.median(t, "cpu_s") for c in cases))
               for t in trees}
        lines.append(f"{'all (sum of medians)':<40}" + "".join(
            f" {tot[t][0] * k:>13.2f} {tot[t][1] * k:>12.2f}" for t in trees)
            + f" {tot['old'][0] / tot['new'][0]:>11.2f}x {tot['old'][1] / tot['new'][1]:>10.2f}x")
    return lines


def as_json(cases: list[Case]) -> list[dict]:
    return [{"name": c.name, "argv": c.argv,
             "runs": {t: [vars(s) for s in ss] for t, ss in c.runs.items()}} for c in cases]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default=BASELINE, help="the old commit (default %(default)s)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="time this tree only (no worktree, no ratios)")
    ap.add_argument("--missions", default=",".join(MISSIONS),
                    help="comma-separated mission files, relative to the repository root")
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)), help="comma-separated seeds")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each flight per tree")
    ap.add_argument("--startup-repeat", type=int, default=START_UP_REPEAT,
                    help="runs of --help and of check per tree")
    ap.add_argument("--smoke", action="store_true",
                    help="a tiny run that only proves the script works (CI): the hover "
                         "mission, one seed, one repeat of everything")
    ap.add_argument("--start-up-only", action="store_true", help="no flights: --help and check")
    ap.add_argument("--quiet", action="store_true", help="no per-run progress on stderr")
    ap.add_argument("--json", metavar="PATH", help="also write every sample as JSON")
    args = ap.parse_args(argv)
    if args.smoke:
        args.missions, args.seeds, args.repeat, args.startup_repeat = (
            "missions/hover.yaml", "0", 1, 1)
    missions = [m for m in args.missions.split(",") if m]
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        ap.error("--seeds: comma-separated integers")
    if args.repeat < 1 or args.startup_repeat < 1 or not missions or not seeds:
        ap.error("need --repeat >= 1, --startup-repeat >= 1, a mission and a seed")
    for m in missions:
        if not (REPO / m).is_file():
            ap.error(f"--missions: {m}: not found in {REPO.name}/")

    flights = [Case(f"{Path(m).stem} seed {s}",
                    ["fly", m, "--fast", "--headless", "--no-log", "--seed", str(s)])
               for m in missions for s in seeds]
    start_up = [Case("--help", ["--help"]), Case(f"check {Path(missions[0]).name}",
                                                  ["check", missions[0]])]

    def run(trees: dict[str, Path]) -> None:
        for tree in trees.values():
            if not args.smoke:
                warm(tree, flights[0].argv)
        measure(start_up, trees, args.startup_repeat, not args.quiet)
        if not args.start_up_only:
            measure(flights, trees, args.repeat, not args.quiet)

    t0 = time.perf_counter()
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=False).stdout.strip()
    if args.no_baseline:
        trees = {"new": REPO}
        run(trees)
    else:
        with Baseline(args.baseline) as old:
            trees = {"old": old, "new": REPO}
            run(trees)
    names = list(trees)
    load = os.getloadavg()[0]
    old_name = "none" if args.no_baseline else args.baseline
    print(f"mocapnav speed: old = {old_name}, new = this tree (HEAD {head or '?'}); "
          f"python {platform.python_version()}, "
          f"{os.cpu_count()} cpus, load {load:.2f}; medians of {args.repeat} flights and "
          f"{args.startup_repeat} start-ups per tree, interleaved; "
          f"{time.perf_counter() - t0:.0f} s in all")
    print()
    for line in table("start-up", start_up, names, "ms"):
        print(line)
    if args.start_up_only:
        flights = []
    else:
        print()
        for line in table("fly --fast --headless --no-log", flights, names, "s"):
            print(line)
    failed = [f"{c.name}: {', '.join(c.failed())}" for c in start_up + flights if c.failed()]
    if failed:
        print()
        print("runs that failed: " + "; ".join(failed))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"baseline": args.baseline, "head": head, "cpus": os.cpu_count(),
                       "loadavg_1m_end": load, "start_up": as_json(start_up),
                       "flights": as_json(flights)}, f, indent=1)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
