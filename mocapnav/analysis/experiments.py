"""The thesis's experiments, flown in the simulator and judged with measured pass criteria.

``mocapnav experiments [--out DIR] [--only NAME...] [--seed N]`` flies every mission of
``missions/thesis/`` on the simulated clock, measures it against the simulator's ground truth
and writes ``DIR/report.md``, ``DIR/metrics.json`` and (with matplotlib) one PNG per experiment.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocapnav.analysis import plots
from mocapnav.analysis.metrics import (
    lateral_velocity_mps,
    oscillation,
    path_efficiency,
    path_lengths,
    rms,
    truth_arrays,
)
from mocapnav.config import Config
from mocapnav.core.avoidance import ACTIVE_WEIGHT
from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.supervisor import EventKind, Phase
from mocapnav.mission import Mission, load_mission
from mocapnav.runtime.flight import Snapshot
from mocapnav.runtime.assembly import FlightResult, fly_simulated

SETTLE_S = 10.0           # hover: judged from this long after the mission starts
HOVER_RMS_M = 0.02
HOVER_MAX_M = 0.05
HOVER_YAW_RAD = 0.05
OVERSHOOT_M = 0.3
YAW_STEP_RAD = 0.2
YAW_360_POS_M = 0.1
OCCLUSION_END_M = 0.05
OCCLUSION_PATH_M = 0.3
CLEARANCE_M = 0.15
# (path efficiency at most, oscillation at most 1/s): the 64-seed distributions' worst with a
# margin, docs/experiments.md "Smoothness" has the numbers and the command
SMOOTHNESS: dict[str, tuple[float, float]] = {
    "obstacle_in_path": (1.4, 0.3),
    "moving_obstacle": (2.2, 0.8),
}
EFFICIENCY = "path efficiency (flown / shortest)"
OSCILLATION = "oscillation (lateral sign changes / s repelled)"


@dataclass
class Check:
    metric: str
    threshold: str
    measured: float | int | bool | None
    passed: bool

    def row(self, name: str) -> str:
        m = self.measured
        shown = f"{m:.4f}" if isinstance(m, float) else str(m)
        return f"| {name} | {self.metric} | {self.threshold} | {shown} | " \
               f"{'pass' if self.passed else '**FAIL**'} |"


@dataclass
class Recorder:
    """Estimates and phases per control step (fed by the flight's snapshots)."""

    t_s: list[float] = field(default_factory=list)
    p_w_m: list[tuple[float, float, float]] = field(default_factory=list)
    yaw_w_rad: list[float] = field(default_factory=list)
    coasting: list[bool] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    wp_index: list[int] = field(default_factory=list)
    goal_xy_w_m: list[tuple[float, float]] = field(default_factory=list)   # the setpoint's
    repelled: list[bool] = field(default_factory=list)   # the field's weight >= ACTIVE_WEIGHT

    def __call__(self, snap: Snapshot) -> None:
        e = snap.estimate
        if e is None or (self.t_s and self.t_s[-1] == e.t_s):
            return
        self.t_s.append(e.t_s)
        self.p_w_m.append(e.p_w_m)
        self.yaw_w_rad.append(e.yaw_w_rad)
        self.coasting.append(e.coasting)
        self.phase.append(snap.phase.value)
        self.wp_index.append(snap.waypoint_index)
        sp = snap.setpoint
        self.goal_xy_w_m.append((sp.p_w_m[0], sp.p_w_m[1]) if sp is not None else
                                (math.nan, math.nan))
        av = snap.avoidance
        self.repelled.append(av is not None and av.weight >= ACTIVE_WEIGHT)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"t_s": np.array(self.t_s), "p_w_m": np.array(self.p_w_m).reshape(-1, 3),
                "yaw_w_rad": np.array(self.yaw_w_rad), "coasting": np.array(self.coasting),
                "phase": np.array(self.phase), "wp_index": np.array(self.wp_index),
                "goal_xy_w_m": np.array(self.goal_xy_w_m).reshape(-1, 2),
                "repelled": np.array(self.repelled, dtype=bool)}


@dataclass
class Outcome:
    name: str
    mission: Mission
    result: FlightResult
    rec: Recorder
    checks: list[Check]
    extra: dict

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


def smoothness(o: Outcome) -> dict:
    """Path efficiency and oscillation of the mission phase (ground truth, at the control
    steps; analysis/metrics.py), kept in ``o.extra["smoothness"]``."""
    if "smoothness" in o.extra:
        return o.extra["smoothness"]
    s = o.result.summary()
    flown, shortest = path_lengths(o.result, o.mission, o.result.flight.cfg, o.rec)
    eff = path_efficiency(flown, shortest) if s["completed"] else None
    rate, changes, held = 0.0, 0, 0.0
    rec = o.rec.arrays()
    fly = rec["phase"] == "mission"
    if o.result.sim is not None and fly.sum() >= 2:
        tr = truth_arrays(o.result.sim)
        t = rec["t_s"][fly]
        p = np.stack([np.interp(t, tr["t_s"], tr["p_w_m"][:, k]) for k in (0, 1)], axis=1)
        lat = lateral_velocity_mps(t, p, rec["goal_xy_w_m"][fly])
        rate, changes, held = oscillation(t, lat, rec["repelled"][fly])
    o.extra["smoothness"] = {"flown_m": flown, "shortest_m": shortest, "path_efficiency": eff,
                             "oscillation_hz": rate, "oscillation_changes": changes,
                             "repelled_s": held}
    return o.extra["smoothness"]


def smoothness_checks(m: dict, eff_max: float, osc_max: float) -> list[Check]:
    """The two criteria on the measures ``m`` (:func:`smoothness`'s dict): an unknown path
    efficiency (the flight did not complete) fails."""
    eff, osc = m["path_efficiency"], m["oscillation_hz"]
    return [Check(EFFICIENCY, f"<= {eff_max:g}", eff, eff is not None and eff <= eff_max),
            Check(OSCILLATION, f"<= {osc_max:g}", osc, osc <= osc_max)]


def _interp(t: np.ndarray, x: np.ndarray, at: float) -> np.ndarray:
    return np.array([np.interp(at, t, x[:, k]) for k in range(x.shape[1])])


def _mission_checks(o: Outcome) -> list[Check]:
    s = o.result.summary()
    checks = [Check("completed", "true", s["completed"], bool(s["completed"])),
              Check("waypoints reached", f"= {s['waypoints_total']}", s["waypoints_reached"],
                    s["waypoints_reached"] == s["waypoints_total"])]
    over = waypoint_overshoot_m(o)
    checks.append(Check("max waypoint overshoot (m)", f"<= {OVERSHOOT_M}", over,
                        over <= OVERSHOOT_M))
    return checks


def waypoint_overshoot_m(o: Outcome) -> float:
    """Largest distance the drone went past a waypoint along its leg's direction, between first
    entering the waypoint's tolerance while flying to it and moving on (ground truth). A
    waypoint where the drone passed earlier (square_yz ends where it began: the take-off's
    climb crossed it) counts only from when it became the one flown to."""
    tr = truth_arrays(o.result.sim)
    rec = o.rec.arrays()
    wps = [w.p_w_m for w in o.mission.waypoints]
    start = o.mission.start_p_w_m
    worst = 0.0
    tol = o.mission.tolerance.position_m
    for i, wp in enumerate(wps):
        prev = wps[i - 1] if i else (start[0], start[1], wp[2])
        leg = np.subtract(wp, prev)
        n = np.linalg.norm(leg)
        if n < 1e-6:
            continue
        u = leg / n
        t_on = rec["t_s"][rec["wp_index"] == i]
        if t_on.size == 0:
            continue
        t_end = t_on[-1]
        err = tr["p_w_m"] - np.array(wp)
        inside = (np.all(np.abs(err) < tol, axis=1) & (tr["t_s"] >= t_on[0])
                  & (tr["t_s"] <= t_end))
        if not inside.any():
            continue
        t_first = tr["t_s"][np.argmax(inside)]
        sel = (tr["t_s"] >= t_first) & (tr["t_s"] <= t_end)
        worst = max(worst, float(np.max(err[sel] @ u, initial=0.0)))
    return worst


def _hover(o: Outcome) -> list[Check]:
    tr = truth_arrays(o.result.sim)
    sup = o.result.flight.supervisor
    t0 = (sup.t_mission_s or 0.0) + SETTLE_S
    land = [e.t_s for e in sup.events if e.phase is Phase.LANDING]
    t1 = land[0] if land else tr["t_s"][-1]
    sel = (tr["t_s"] >= t0) & (tr["t_s"] <= t1)
    wp = o.mission.waypoints[0]
    err = tr["p_w_m"][sel] - np.array(wp.p_w_m)
    d = np.linalg.norm(err, axis=1)
    yaw_err = np.abs([wrap_to_pi(y - (wp.yaw_w_rad or 0.0)) for y in tr["yaw_w_rad"][sel]])
    o.extra["hover_err_w_m"] = err
    o.extra["hover_yaw_err_rad"] = np.array([wrap_to_pi(y - (wp.yaw_w_rad or 0.0))
                                             for y in tr["yaw_w_rad"][sel]])
    rms_m = rms(d)
    return [Check("completed", "true", o.result.summary()["completed"],
                  bool(o.result.summary()["completed"])),
            Check("RMS 3-D position error (m)", f"<= {HOVER_RMS_M}", rms_m, rms_m <= HOVER_RMS_M),
            Check("max 3-D position error (m)", f"<= {HOVER_MAX_M}", float(d.max()),
                  float(d.max()) <= HOVER_MAX_M),
            Check("max abs yaw error (rad)", f"<= {HOVER_YAW_RAD}", float(yaw_err.max()),
                  float(yaw_err.max()) <= HOVER_YAW_RAD)]


def _yaw_360(o: Outcome) -> list[Check]:
    checks = _mission_checks(o)
    rec = o.rec.arrays()
    fly = rec["phase"] == "mission"
    yaw = rec["yaw_w_rad"][fly]
    step = float(np.max(np.abs([wrap_to_pi(b - a) for a, b in zip(yaw, yaw[1:])]), initial=0.0))
    tr = truth_arrays(o.result.sim)
    sup = o.result.flight.supervisor
    reached0 = [e.t_s for e in sup.events if e.kind is EventKind.WAYPOINT_REACHED]
    land = [e.t_s for e in sup.events if e.phase is Phase.LANDING]
    sel = (tr["t_s"] >= reached0[0]) & (tr["t_s"] <= land[0]) if reached0 and land else \
        np.zeros(len(tr["t_s"]), bool)
    dev = float(np.max(np.linalg.norm(tr["p_w_m"][sel] - np.array(o.mission.waypoints[0].p_w_m),
                                      axis=1), initial=math.inf if not sel.any() else 0.0))
    turned = float(np.sum([wrap_to_pi(b - a) for a, b in zip(yaw, yaw[1:])]))
    o.extra["yaw_turned_rad"] = turned
    return checks + [
        Check("max yaw-estimate step (rad)", f"<= {YAW_STEP_RAD}", step, step <= YAW_STEP_RAD),
        Check("total turn (rad)", ">= 2 pi - 0.3", turned, turned >= 2 * math.pi - 0.3),
        Check("max position deviation (m)", f"<= {YAW_360_POS_M}", dev, dev <= YAW_360_POS_M)]


def _occlusion(o: Outcome) -> list[Check]:
    checks = _mission_checks(o)
    rec = o.rec.arrays()
    tr = truth_arrays(o.result.sim)
    idx = np.flatnonzero(rec["coasting"])
    if idx.size == 0:
        return checks + [Check("coasted across the gap", "true", False, False)]
    last = idx[-1]
    truth_at = _interp(tr["t_s"], tr["p_w_m"], float(rec["t_s"][last]))
    err = float(np.linalg.norm(rec["p_w_m"][last] - truth_at))
    o.extra["gap"] = (float(rec["t_s"][idx[0]]), float(rec["t_s"][last]))
    sup = o.result.flight.supervisor
    # the mission's path, not the landing: the drone descends on its own optical-flow hover
    # (up to 15 cm of drift on seed 0, after the mission ended)
    land = [e.t_s for e in sup.events if e.phase is Phase.LANDING]
    fly = (tr["t_s"] >= (sup.t_mission_s or 0.0)) & (tr["t_s"] < (land[0] if land else np.inf))
    dev = float(np.max(np.abs(tr["p_w_m"][fly, 0]), initial=0.0))   # the path: the line x = 0
    # the legs alone: from when the first leg's waypoint became the one flown to. Before it
    # the drone holds the first waypoint, where the AR.Drone's own take-off (onboard, on its
    # biased optical flow, in the wind) has left it up to 0.2 m off the line
    on_leg = rec["t_s"][rec["wp_index"] >= 1]
    legs = fly & (tr["t_s"] >= (on_leg[0] if on_leg.size else np.inf))
    dev_legs = float(np.max(np.abs(tr["p_w_m"][legs, 0]), initial=math.inf if not legs.any()
                            else 0.0))
    return checks + [
        Check("estimate error at gap end (m)", f"<= {OCCLUSION_END_M}", err,
              err <= OCCLUSION_END_M),
        Check("max distance from the path (m)", f"<= {OCCLUSION_PATH_M}", dev,
              dev <= OCCLUSION_PATH_M),
        Check("max distance from the line on the legs (m)", f"<= {OCCLUSION_PATH_M}",
              dev_legs, dev_legs <= OCCLUSION_PATH_M)]


def _obstacles(o: Outcome) -> list[Check]:
    s = o.result.summary()
    c = s["min_clearance_m"]
    smooth = smoothness_checks(smoothness(o), *SMOOTHNESS[o.name]) if o.name in SMOOTHNESS else []
    return _mission_checks(o) + [
        Check("collisions", "= 0", s["collisions"], s["collisions"] == 0),
        Check("min hull clearance (m)", f">= {CLEARANCE_M}", c, c is not None and c >=
              CLEARANCE_M)] + smooth


JUDGES: dict[str, Callable[[Outcome], list[Check]]] = {
    "hover_60s": _hover,
    "single_axis": _mission_checks,
    "yaw_360": _yaw_360,
    "square_xy": _mission_checks,
    "square_yz": _mission_checks,
    "double_square": _mission_checks,
    "occlusion_2s": _occlusion,
    "obstacle_in_path": _obstacles,
    "obstacles_near_path": _obstacles,
    "moving_obstacle": _obstacles,
}


def run_experiment(path: Path, cfg: Config, seed: int, log_path: Path | None = None
                   ) -> Outcome:
    """Fly one experiment on the simulated clock, codecs in the loop (NatNet + AR.Drone)."""
    mission = load_mission(path, cfg)
    rec = Recorder()
    result = fly_simulated(cfg, mission, fast=True, seed=seed, on_snapshot=rec,
                           log_path=log_path)
    o = Outcome(path.stem, mission, result, rec, [], {})
    o.checks = JUDGES.get(path.stem, _mission_checks)(o)
    return o


def run_all(mission_dir: Path, out: Path, cfg: Config, seed: int,
            only: Sequence[str] | None = None, log: Callable[[str], None] = print,
            flight_logs: bool = True) -> int:
    """Fly the experiments, write the report; 0 when every criterion passes. With
    ``flight_logs`` each flight's MCAP log goes to ``out/logs/NAME.mcap``."""
    names = list(only) if only else list(JUDGES)
    unknown = [n for n in names if not (mission_dir / f"{n}.yaml").exists()]
    if unknown:
        from mocapnav.errors import ConfigError
        if not only:     # the folder lacks experiments: not the user's --only
            raise ConfigError(f"--missions: {mission_dir} lacks the experiments' missions "
                              f"{', '.join(f'{n}.yaml' for n in unknown)}")
        raise ConfigError(f"--only: no mission {', '.join(unknown)} in {mission_dir} "
                          f"(expected one of: {', '.join(JUDGES)})")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:   # before anything flies, as campaign --out
        from mocapnav.errors import ConfigError
        raise ConfigError(f"--out: {out}: cannot make the folder ({e.strerror})") from None
    outcomes = []
    for n in names:
        lp = out / "logs" / f"{n}.mcap" if flight_logs else None
        o = run_experiment(mission_dir / f"{n}.yaml", cfg, seed, lp)
        outcomes.append(o)
        shown = "; ".join(
            f"{c.metric} {round(c.measured, 4) if isinstance(c.measured, float) else c.measured}"
            for c in o.checks)
        log(f"{n}: {'pass' if o.passed else 'FAIL'}  {shown}")
    pngs = draw_all(outcomes, out)
    write_report(outcomes, out, seed, pngs)
    return 0 if all(o.passed for o in outcomes) else 1


def write_report(outcomes: list[Outcome], out: Path, seed: int, pngs: dict[str, Path]) -> None:
    lines = ["# mocapnav experiments", "",
             f"The thesis's experiments flown in the built-in simulator (seed {seed}, default "
             "config, mocap noise and wind), judged against the simulator's ground truth.", "",
             "| experiment | metric | threshold | measured | result |",
             "|---|---|---|---|---|"]
    for o in outcomes:
        lines += [c.row(o.name) for c in o.checks]
    lines += ["", "Smoothness of every flight (judged where the table above has it): path "
              "efficiency (flown / shortest collision-free length, from the mission's start to "
              "the landing) and oscillation (sign changes of the lateral velocity per second "
              "while the obstacle field repels).", "",
              "| experiment | path efficiency | oscillation (1/s) | sign changes | repelled (s) |",
              "|---|---|---|---|---|"]
    for o in outcomes:
        m = smoothness(o)
        eff = "-" if m["path_efficiency"] is None else f"{m['path_efficiency']:.3f}"
        lines.append(f"| {o.name} | {eff} | {m['oscillation_hz']:.3f} | "
                     f"{m['oscillation_changes']} | {m['repelled_s']:.1f} |")
    lines.append("")
    for o in outcomes:
        if o.name in pngs:
            lines += [f"## {o.name}", "", f"![{o.name}]({pngs[o.name].name})", ""]
    if not pngs:
        lines += ["Plots need matplotlib: `pip install mocapnav[plot]`.", ""]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")
    metrics = {o.name: {"passed": o.passed,
                        "duration_s": o.result.summary()["duration_s"],
                        "smoothness": {k: v for k, v in smoothness(o).items()
                                       if k in ("path_efficiency", "oscillation_hz",
                                                "oscillation_changes", "repelled_s")},
                        "checks": [{"metric": c.metric, "threshold": c.threshold,
                                    "measured": c.measured, "passed": c.passed}
                                   for c in o.checks]}
               for o in outcomes}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")


def draw_all(outcomes: list[Outcome], out: Path) -> dict[str, Path]:
    """One PNG per experiment; {} without matplotlib."""
    if not plots.available():
        return {}
    import matplotlib

    matplotlib.use("Agg")
    paths = {}
    for o in outcomes:
        p = out / f"{o.name}.png"
        plots.draw(o.name, o.mission, truth_arrays(o.result.sim), o.rec.arrays(), o.extra, p)
        paths[o.name] = p
    return paths
