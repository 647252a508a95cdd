"""The watchdog envelope alone, an old commit's beside this tree's, in one process.

``bench/pipeline.py --baseline`` times whole trees in fresh processes, old and new
alternating; on a machine shared with other jobs two identical trees come out up to 1.5x of
each other there. This script measures only ``WatchdogEnvelope.bound`` (and ``passed``), so it
can put both in one process: COMMIT's ``core/envelope.py``, ``core/stopping.py`` and
``core/wind_observer.py`` (``git show``) are loaded as a separate package beside this tree's
(every other module is this tree's: the two must share those modules' interfaces). The calls
are recorded from this tree's ``Supervisor.step`` with the envelope over bench/pipeline.py's
scenarios (a flight's own poses with 0, 5 and 50 boxes, the circle with 5; and as an AR.Drone
flight runs it, ``run_ardrone_flight`` at the 30 Hz cycle, 5 and 50 boxes), both envelopes
replay them and must answer every call with the same bits (else exit 1, nothing timed); then
old and new alternate ``--repeat`` times per scenario, the garbage collector off, and the
fastest and the median run per envelope are printed with new / old. Printed, never judged.

    python bench/envelope_ab.py --baseline cb57819 [--frames N] [--repeat R]
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import importlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pipeline as P

from mocapnav.config import Config
from mocapnav.core import envelope as new_envelope
from mocapnav.core.geofence import Geofence

REPO = Path(__file__).resolve().parents[1]
MODULES = ("envelope", "stopping", "wind_observer")
SCENARIOS = (("a flight's poses", 0), ("a flight's poses", 5), ("a flight's poses", 50),
             ("the circle", 5), ("at the 30 Hz cycle", 5), ("at the 30 Hz cycle", 50))


def old_package(commit: str, into: Path):  # -> the old core.envelope module
    """COMMIT's envelope and the two modules it stands on, as the package ``oldcore``."""
    pkg = into / "oldcore"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    for name in MODULES:
        src = subprocess.run(["git", "-C", str(REPO), "show", f"{commit}:mocapnav/core/{name}.py"],
                             capture_output=True, text=True, check=True).stdout
        for other in MODULES:
            src = src.replace(f"from mocapnav.core.{other} import", f"from oldcore.{other} import")
        (pkg / f"{name}.py").write_text(src, encoding="utf-8")
    sys.path.insert(0, str(into))
    return importlib.import_module("oldcore.envelope")


def record(cfg: Config, frames: int, seed: int) -> dict[str, list]:
    """Every bound() and passed() this tree's supervisor makes over each scenario."""
    counts = sorted({n for _, n in SCENARIOS} | {0, 5})
    sc0 = P.make_scenario(frames, counts, seed, cfg)
    out: dict[str, list] = {}
    cls = new_envelope.WatchdogEnvelope
    bound, passed = cls.bound, cls.passed
    for label, n in SCENARIOS:
        cycle = label.startswith("at the 30 Hz")   # as an AR.Drone flight runs it
        sc = (P.with_poses(sc0, P.flown_poses(sc0, cfg, sc0.obstacles[n],
                                              P.CYCLE_FRAMES if cycle else 1))
              if label.startswith("a flight") or cycle else sc0)
        calls: list = []
        cls.bound = lambda self, e, lc, obs: (calls.append(("b", e, lc, list(obs))),  # type: ignore[method-assign]
                                              bound(self, e, lc, obs))[1]
        cls.passed = lambda self, e, lc: (calls.append(("p", e, lc, None)),  # type: ignore[method-assign]
                                          passed(self, e, lc))[1]
        try:
            if cycle:
                P.run_ardrone_flight(sc, cfg, sc.obstacles[n])
            else:
                P.run_supervisor_core(sc, cfg, sc.obstacles[n], with_envelope=True)
        finally:
            cls.bound, cls.passed = bound, passed   # type: ignore[method-assign]
        out[f"{label}, {n} boxes"] = calls
    return out


def envelope_of(mod, cfg: Config):
    return mod.for_link("ardrone", None, cfg.velocity_loop, cfg.sim.vehicle,
                        cfg.avoidance.hull_radius_m, Geofence(cfg.geofence))


def answers(mod, cfg: Config, calls: list) -> str:
    """A digest of every answer's bits (and whether it is the command itself, the count)."""
    env, dig = envelope_of(mod, cfg), hashlib.sha256()
    for kind, e, lc, obs in calls:
        if kind == "p":
            env.passed(e, lc)
            continue
        r = env.bound(e, lc, obs)
        tw = r.twist_b
        dig.update(repr((r.action, None if tw is None else
                         ([v.hex() for v in tw.v_b_mps], tw.yaw_rate_radps.hex()),
                         r is lc, env.bounded)).encode())
    return dig.hexdigest()


def timed_us(mod, cfg: Config, calls: list) -> float:
    env = envelope_of(mod, cfg)
    bound, passed = env.bound, env.passed
    gc.collect()
    gc.disable()
    try:
        t0 = time.perf_counter_ns()
        for kind, e, lc, obs in calls:
            if kind == "b":
                bound(e, lc, obs)
            else:
                passed(e, lc)
        return (time.perf_counter_ns() - t0) / len(calls) / 1000.0
    finally:
        gc.enable()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", required=True, metavar="COMMIT")
    ap.add_argument("--frames", type=int, default=2400, help="frames per scenario (2400)")
    ap.add_argument("--repeat", type=int, default=7, help="timed runs per envelope (7)")
    ap.add_argument("--seed", type=int, default=20261214)
    args = ap.parse_args(argv)
    if args.frames < 10 or args.repeat < 1:
        ap.error("need --frames >= 10 and --repeat >= 1")
    cfg = Config()
    with tempfile.TemporaryDirectory(prefix="mocapnav-envelope-") as tmp:
        try:
            old = old_package(args.baseline, Path(tmp))
        except subprocess.CalledProcessError as exc:
            print(f"envelope_ab: {args.baseline}: {exc.stderr.strip()}", file=sys.stderr)
            return 1
        runs = record(cfg, args.frames, args.seed)
        print(f"WatchdogEnvelope.bound per call: old = {args.baseline}, new = this tree; "
              f"{args.frames} frames, {args.repeat} runs each, alternating in one process")
        head = f"{'scenario':<28} {'calls':>6} {'old min':>8} {'new min':>8} {'new/old':>8} " \
               f"{'old med':>8} {'new med':>8} {'new/old':>8}"
        print(head)
        print("-" * len(head))
        for name, calls in runs.items():
            if answers(old, cfg, calls) != answers(new_envelope, cfg, calls):
                print(f"{name}: the two envelopes answer differently: not timed",
                      file=sys.stderr)
                return 1
            o: list[float] = []
            n: list[float] = []
            for _ in range(args.repeat):
                o.append(timed_us(old, cfg, calls))
                n.append(timed_us(new_envelope, cfg, calls))
            om, nm = statistics.median(o), statistics.median(n)
            print(f"{name:<28} {len(calls):>6} {min(o):>8.2f} {min(n):>8.2f} "
                  f"{min(n) / min(o):>7.2f}x {om:>8.2f} {nm:>8.2f} {nm / om:>7.2f}x")
        print("(the same answers, bit for bit, from both on every call)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
