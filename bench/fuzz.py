"""Fuzz every decoder and reader at length: the targets and mutators of tests/fuzz, 10^6 inputs
each by default.

The targets (``tests/fuzz/targets.py``): NatNet ``decode``; VRPN stream framing and the
connection (``VrpnClient``/``VrpnConnection.feed``) and its UDP datagrams (and the connect
request); AR.Drone navdata ``decode_navdata`` and ``AtDecoder.feed``; the MAVLink receive path
(``MavlinkEndpoint.feed`` on a stream, ``DatagramParser.feed`` per datagram); Motive CSV
``parse_take_bytes``; the flight-log reader (``read_log``, ``export_csv``, ``log_header``);
what ``mocapnav replay`` reads from a log (the header's meta, the records split per peer);
``load_mission`` and ``load_config``. The seeds are the captured fixtures in tests/fixtures,
excerpts of tests/data/replay_hover.mcap, the repository's missions and configs, and valid
encodings made with the codecs' own encoders (``tests/fuzz/formats.py``). The mutators
(``tests/fuzz/mutate.py``): bit flips, byte insert/replace/delete/duplicate, truncation,
splicing two seeds, extreme values in known length and count fields, NaN/inf in float fields,
and per format: CRCs and checksums repaired, JSON values swapped for other types, odd text,
NaN or deep nesting, flow collections nested in YAML.

Each input must (1) raise nothing but the target's documented error, (2) take at most 10 ms
(``time.perf_counter`` around the call only; an input over it is run once more at the end of
its target's run, and counts only if it is over again, in CPU time too: ``reruns`` says how
many were), (3) decode to well-formed values. The CI slice (``tests/fuzz/test_fuzz.py``,
about 10^4 inputs over all targets) is the start of exactly these streams: the same seed
gives the same inputs.

Printed per target: inputs, inputs per second (of time inside the target's calls), how many
were accepted and rejected, the slowest input, failures, and the known defects of files the
suite does not own that it counted instead (``targets.KNOWN``, each pinned by a strict xfail).
The first failing input of a target is written to ``--failures DIR`` (``TARGET-caseN.bin`` and
a ``.txt`` saying what went wrong); ``--replay FILE --only TARGET`` runs one saved input again.
Also timed: Motive CSV header parses of 2 000 and 16 000 rigid bodies, whose cost must grow
linearly (it was quadratic: 10 000 bodies took 4 s); an exponent over 1.5 counts as a failure.
Exit status 1 on any failure.

Run from the repository root (10^6 inputs take from half a minute for a binary codec to an
hour for the mission loader; ``--inputs 20000`` takes about five minutes)::

    python bench/fuzz.py [--inputs N] [--only NAME[,NAME]] [--seed S] [--failures DIR]
    python bench/fuzz.py --replay fuzz-failures/natnet-case17.bin --only natnet [--kind 3.0]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests" / "fuzz"))

import mutate as M  # noqa: E402
import targets as T  # noqa: E402

from mocapnav.codecs.motive_csv import parse_take  # noqa: E402

SCALING_BODIES = (2_000, 16_000)
MAX_EXPONENT = 1.5      # linear is 1.0, the old header parse was 2


def take_with_bodies(n: int) -> str:
    """A Motive CSV take of ``n`` rigid bodies (8 columns each) and one frame."""
    head = ("Format Version,1.23,Take Name,wide,Export Frame Rate,120.000000,Rotation Type,"
            "Quaternion,Length Units,Meters,Coordinate Space,Global\n\n")
    rows = [",Type" + ",Rigid Body" * (8 * n),
            ",Name" + "".join(f",b{i}" * 8 for i in range(n)),
            ",ID" + "".join(f",{i}" * 8 for i in range(n)),
            ",," + ("Rotation," * 4 + "Position," * 3 + "Mean Marker Error,") * n,
            "Frame,Time (Seconds)" + ",X,Y,Z,W,X,Y,Z," * n,
            "0,0.000000" + ",0,0,0,1,0.1,1.0,0.2,0.0001" * n]
    return head + "\n".join(rows) + "\n"


def header_scaling(repeat: int = 3) -> tuple[list[tuple[int, float]], float]:
    """(bodies, best seconds) per size, and the fitted exponent of cost ~ bodies^k."""
    out = []
    for n in SCALING_BODIES:
        text = take_with_bodies(n)
        best = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            take = parse_take(text, "wide.csv")
            best = min(best, time.perf_counter() - t0)
        assert len(take.rigid_bodies) == n
        out.append((n, best))
    (n0, t0), (n1, t1) = out
    return out, math.log(t1 / t0) / math.log(n1 / n0)


def save_failure(f: T.Failure, kind: str, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{f.target}-case{f.case}.bin"
    path.write_bytes(f.data)
    path.with_suffix(".txt").write_text(
        f"{f}\nseed kind: {kind!r}\n"
        f"again: python bench/fuzz.py --replay {path} --only {f.target} --kind '{kind}'\n",
        encoding="utf-8")
    return path


def run_targets(targets: list[T.Target], inputs: int, seed: int, failures_dir: Path,
                budget_s: float) -> int:
    head = (f"{'target':<17} {'inputs':>9} {'inputs/s':>9} {'accepted':>9} {'rejected':>9} "
            f"{'slowest':>9} {'reruns':>7} {'failures':>9} {'known':>6}")
    print(head)
    print("-" * len(head))
    failed = 0
    with T.scratch() as tmp:
        for target in targets:
            t0 = time.perf_counter()
            report = T.fuzz(target, inputs, Path(tmp) / target.name, seed, budget_s, keep=1)
            wall = time.perf_counter() - t0
            n = max(report.cases, 1)
            print(f"{target.name:<17} {report.cases:>9,} {report.inputs_per_s:>9,.0f} "
                  f"{100 * report.accepted / n:>8.1f}% {100 * report.rejected / n:>8.1f}% "
                  f"{report.slowest_s * 1e3:>7.2f}ms {report.reruns:>7,} "
                  f"{report.n_failures:>9,} {sum(report.known.values()):>6,}   ({wall:.0f} s)",
                  flush=True)
            if report.contended:
                print(f"    {report.contended} of the reruns over the budget in wall time "
                      "only (within it in CPU time: the machine was busy)")
            for summary, count in report.known.items():
                print(f"    known ({count}): {summary}")
            if report.failures:
                f = report.failures[0]
                kind = next((s.kind for s in target.corpus() if s.name == f.seed), "")
                print(f"    first failure: {f}\n    input written to "
                      f"{save_failure(f, kind, failures_dir)}")
            failed += report.n_failures
    return failed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--inputs", type=int, default=M.BENCH_INPUTS,
                    help=f"inputs per target ({M.BENCH_INPUTS:,})")
    ap.add_argument("--only", help="comma-separated targets: " + ", ".join(T.BY_NAME))
    ap.add_argument("--seed", type=int, default=M.SEED, help=f"stream seed ({M.SEED})")
    ap.add_argument("--failures", type=Path, default=Path("fuzz-failures"),
                    help="folder for the first failing input of each target (fuzz-failures)")
    ap.add_argument("--budget-ms", type=float, default=M.BUDGET_S * 1e3,
                    help=f"time budget per input ({M.BUDGET_S * 1e3:g} ms)")
    ap.add_argument("--replay", type=Path, metavar="FILE",
                    help="run one saved input of the --only target again and say what it does")
    ap.add_argument("--kind", default="",
                    help="with --replay: the seed's kind (a NatNet version such as 3.0, 'lob')")
    args = ap.parse_args(argv)
    names = [n for n in (args.only or "").split(",") if n] or list(T.BY_NAME)
    unknown = [n for n in names if n not in T.BY_NAME]
    if unknown or args.inputs < 1 or args.budget_ms <= 0:
        ap.error(f"unknown target {unknown[0]!r}" if unknown else
                 "need --inputs >= 1 and --budget-ms > 0")

    if args.replay is not None:
        if len(names) != 1:
            ap.error("--replay needs exactly one --only target")
        o = T.replay_input(T.BY_NAME[names[0]], args.replay.read_bytes(), args.kind)
        verdict = o.problem or ("accepted" if o.accepted else "rejected (its own error)")
        print(f"{names[0]}: {verdict} in {o.seconds * 1e3:.2f} ms {o.detail} {o.where}")
        return 1 if o.problem and T.known(names[0], o.problem, f"{o.detail} @ {o.where}") \
            is None else 0

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    print(f"fuzz: {args.inputs:,} inputs per target, seed {args.seed}, budget "
          f"{args.budget_ms:g} ms  (python {platform.python_version()}, {os.cpu_count()} cpus, "
          f"load {load:.2f})")
    failed = run_targets([T.BY_NAME[n] for n in names], args.inputs, args.seed,
                         args.failures, args.budget_ms / 1e3)
    if "motive-csv" in names:
        sizes, k = header_scaling()
        times = ", ".join(f"{n:,} bodies {t * 1e3:.0f} ms" for n, t in sizes)
        ok = k <= MAX_EXPONENT
        print(f"Motive CSV header: {times}: cost ~ bodies^{k:.2f} "
              f"({'met' if ok else 'NOT met'}: at most ^{MAX_EXPONENT:g})")
        failed += not ok
    print(f"{failed:,} failures" if failed else "no failures")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
