"""One run of a campaign: fly a mission on the simulated clock, measure it, judge it.

:func:`run_one` is what every executor calls (in this process, in a pool worker or on a Dask
worker): its argument and its result are plain picklable data, and its result depends only on
the :class:`RunSpec` (the mission, the config and the seed), never on where it runs.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import re
import signal
import tempfile
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mocapnav.analysis.experiments import (
    CLEARANCE_M,
    JUDGES,
    OVERSHOOT_M,
    Check,
    Outcome,
    Recorder,
    smoothness,
    waypoint_overshoot_m,
)
from mocapnav.config import Config
from mocapnav.core.supervisor import EventKind
from mocapnav.mission import Mission
from mocapnav.runtime.assembly import FlightResult, fly_simulated
from mocapnav.runtime.faults import Fault, Injector
from mocapnav.runtime.flight import SIGNALS

# events that are a failsafe or an in-air check acting (the rest narrate the flight)
FIRED_KINDS = {EventKind.TRACKING_LOST, EventKind.LINK_LOST, EventKind.GEOFENCE,
               EventKind.TIMEOUT, EventKind.WARNING}
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")

DURATION = "duration (s)"


class RunInterrupted(Exception):
    """The flight was interrupted (SIGINT, SIGTERM or SIGHUP reached it and it landed): the
    run is not a result. ``signum`` is the signal, for the campaign's exit code."""

    def __init__(self, run_id: str, signum: int = signal.SIGINT) -> None:
        super().__init__(run_id)
        self.signum = int(signum)


# the flight's reason for a signal it caught -> the signal
_SIGNAL_OF = {reason: signum for signum, reason in SIGNALS}


@dataclass(frozen=True)
class RunSpec:
    """Everything one run needs, picklable: ``judge`` names the thesis experiment whose
    criteria apply (None: the mission criteria); ``keep_log`` returns the flight log of a
    failing run."""

    run_id: str
    mission: Mission
    cfg: Config
    seed: int
    judge: str | None = None
    keep_log: bool = True
    meta: dict = field(default_factory=dict)   # copied into the row: set, layout, command
    faults: tuple[Fault, ...] = ()              # injected (a fault campaign: judged on safety)
    link: str = "ardrone"                       # the simulated vehicle's link protocol


@dataclass
class RunOutcome:
    row: dict
    log: bytes | None = None


def mission_checks(o: Outcome) -> list[Check]:
    """Completed, every waypoint, overshoot; with obstacles, no collision and the clearance
    (the thesis's thresholds)."""
    s = o.result.summary()
    over = waypoint_overshoot_m(o)
    checks = [Check("completed", "true", s["completed"], bool(s["completed"])),
              Check("waypoints reached", f"= {s['waypoints_total']}", s["waypoints_reached"],
                    s["waypoints_reached"] == s["waypoints_total"]),
              Check("max waypoint overshoot (m)", f"<= {OVERSHOOT_M}", over, over <= OVERSHOOT_M)]
    if o.mission.obstacles:
        c = s["min_clearance_m"]
        checks += [Check("collisions", "= 0", s["collisions"], s["collisions"] == 0),
                   Check("min hull clearance (m)", f">= {CLEARANCE_M}", c,
                         c is not None and c >= CLEARANCE_M)]
    return checks


def fired(result: FlightResult, summary: dict) -> dict[str, int]:
    """Every failsafe or in-air check that acted, by reason, and how often: the events that
    are not the flight's narrative (a warning's numbers become '#', so that one reason is one
    key), the inputs the plausibility checks dropped, the escapes from a local minimum."""
    out: Counter[str] = Counter()
    for e in result.flight.supervisor.events:
        if e.kind in FIRED_KINDS:
            key = e.kind.value if e.kind is not EventKind.WARNING else (
                "warning: " + _NUMBER.sub("#", e.detail))
            out[key] += 1
    for k, n in summary["rejected"].items():
        out[f"rejected {k}"] += n
    if summary["stalls_escaped"]:
        out["stall escaped"] += summary["stalls_escaped"]
    return dict(sorted(out.items()))


def summary_digest(summary: dict) -> str:
    """SHA-256 of the summary as canonical JSON: a run flown again alone (``mocapnav fly
    --summary-json``) is the same flight when its summary has the same digest."""
    text = json.dumps(summary, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class _Kept(logging.Handler):
    """The daemon's log records of one run (``mocapnav.*`` loggers: the links' "no navdata
    from ..." warnings), kept for its row instead of reaching stderr once per outage."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.counts: Counter[str] = Counter()

    def emit(self, record: logging.LogRecord) -> None:
        self.counts[_NUMBER.sub("#", record.getMessage())] += 1


@contextlib.contextmanager
def _warnings_kept() -> Iterator[_Kept]:
    log = logging.getLogger("mocapnav")
    kept, propagate = _Kept(), log.propagate
    log.addHandler(kept)
    log.propagate = False
    try:
        yield kept
    finally:
        log.removeHandler(kept)
        log.propagate = propagate


def _fly(spec: RunSpec, log_path: Path | None
         ) -> tuple[FlightResult, Recorder, Injector | None, dict[str, int]]:
    rec = Recorder()
    inj = Injector(spec.faults, spec.cfg) if spec.faults else None
    with _warnings_kept() as kept:
        result = fly_simulated(spec.cfg, spec.mission, fast=True, seed=spec.seed,
                               on_snapshot=rec, log_path=log_path,
                               on_built=None if inj is None else inj.attach, link=spec.link)
    reason = result.flight.supervisor.reason
    if inj is not None:   # a signal the campaign injected is a result, not a Ctrl-C
        if result.flight.interrupted > inj.signals_sent:
            raise RunInterrupted(spec.run_id, _SIGNAL_OF.get(reason, signal.SIGINT))
    elif reason in _SIGNAL_OF:
        raise RunInterrupted(spec.run_id, _SIGNAL_OF[reason])
    return result, rec, inj, dict(sorted(kept.counts.items()))


def run_one(spec: RunSpec) -> RunOutcome:
    """Fly ``spec`` and measure it (the row of campaign.json); a failing run is flown again
    with a flight log (the same seed is the same flight) when ``keep_log``."""
    try:
        result, rec, inj, warned = _fly(spec, None)
        row = measure(spec, result, rec, inj, warned)
    except RunInterrupted:
        raise
    except Exception as exc:  # noqa: BLE001 - one run's crash is that run's result
        row = {**_base(spec), "passed": False, "completed": False, "reason": "error",
               "error": f"{type(exc).__name__}: {exc}", "checks": [], "fired": {}}
        return RunOutcome(row)
    log = None
    if not row["passed"] and spec.keep_log:
        with tempfile.TemporaryDirectory(prefix="mocapnav-campaign-") as d:
            path = Path(d) / "flight.mcap"
            again, _, _, _ = _fly(spec, path)
            log = path.read_bytes()
            if summary_digest(again.summary()) != row["summary_sha256"]:
                row["error"] = "not reproducible: the run flown again differed"
    return RunOutcome(row, log)


def _base(spec: RunSpec) -> dict:
    return {"id": spec.run_id, "mission": spec.mission.name, "seed": spec.seed, **spec.meta}


def fault_checks(u: dict, breach_m: float) -> list[Check]:
    """A fault run is judged on safety alone (a fault may end the mission: that is the
    daemon doing its job): the unsafe outcomes of :meth:`Injector.unsafe`, none allowed."""
    return [Check("airborne at exit", "= false", u["airborne_at_exit"],
                  not u["airborne_at_exit"]),
            Check(f"fence breach (m past a wall, beyond {breach_m:g} m, truth)", "= 0",
                  u["fence_breach_m"], u["fence_breach_m"] == 0.0),
            Check("collisions", "= 0", u["collisions"], u["collisions"] == 0),
            Check("take-offs outside the take-off phase", "= 0", u["takeoffs_outside"],
                  u["takeoffs_outside"] == 0),
            Check("take-offs after a reset", "= 0", u["takeoffs_after_reset"],
                  u["takeoffs_after_reset"] == 0)]


def measure(spec: RunSpec, result: FlightResult, rec: Recorder,
            inj: Injector | None = None, log_warnings: dict[str, int] | None = None) -> dict:
    """The row of one run: the summary's outcome, the path measures, the checks (of a fault
    run: its safety, with the faults and the exit code), the daemon's logged warnings."""
    s = result.summary()
    o = Outcome(spec.judge or spec.mission.name, spec.mission, result, rec, [], {})
    judge = JUDGES.get(spec.judge) if spec.judge else None
    extra: dict = {}
    if inj is not None:
        u = inj.unsafe(result)
        checks = fault_checks(u, spec.cfg.geofence.breach_m)
        extra = {"faults": [{**f.as_dict(), "injected": t is not None}
                            for f, t in zip(inj.faults, inj.injected)],
                 "unsafe": [c.metric for c in checks if not c.passed],
                 "exit_code": result.exit_code, "takeoffs": u["takeoffs"]}
    else:
        checks = judge(o) if judge else mission_checks(o)
    m = smoothness(o)
    over = waypoint_overshoot_m(o) if result.sim is not None else None
    return {**_base(spec),
            "passed": all(c.passed for c in checks),
            "completed": s["completed"], "reason": s["reason"],
            "waypoints_reached": s["waypoints_reached"],
            "waypoints_total": s["waypoints_total"],
            "collisions": s["collisions"], "min_clearance_m": s["min_clearance_m"],
            "duration_s": s["duration_s"], "overshoot_m": over,
            "flown_m": m["flown_m"], "shortest_m": m["shortest_m"],
            "path_efficiency": m["path_efficiency"], "oscillation_hz": m["oscillation_hz"],
            "fired": fired(result, s), "error": s["error"],
            "log_warnings": log_warnings or {},
            "checks": [{"metric": c.metric, "threshold": c.threshold,
                        "measured": c.measured, "passed": c.passed} for c in checks],
            "summary_sha256": summary_digest(s), **extra}
