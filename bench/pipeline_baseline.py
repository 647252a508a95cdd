"""``bench/pipeline.py --baseline COMMIT``: the core's per-frame cost, an old commit beside this
tree, in one run.

The common per-frame call of both trees is what ``bench/pipeline.py`` times as "core via
Supervisor.step": the estimator's measurement, ``Supervisor.step`` (navigator, controller,
obstacle field and, where the tree has it, the watchdog envelope) and the tilt mapping, over
the bench's seeded 120 Hz circle with 0, 5 and 50 boxes. Each tree is timed by its own
``bench/pipeline.py`` (``make_scenario``, ``run_supervisor_core``) in a fresh process, so each
runs its own code on its own scenario; a digest of the scenario's poses and boxes is printed
for each tree: the same digest, the same inputs. The baseline is checked out into a temporary
git worktree (bench/speed.py's ``Baseline``) that is removed at the end. The trees alternate
(old, new, old, new, ...) ``--repeat`` times, one warm-up loop before each timed one, the
garbage collector off while timing; the median per tree is reported (``--stat min``: the
fastest run, which a load spike cannot slow) and the ratio new / old (below 1: this tree is
faster). Both are also timed on a flight's own poses (this tree's
``flown_poses``: its supervisor with the envelope flying the simulator's AR.Drone model,
written to a temporary file that both children read), where the drone follows the
commands, and as an AR.Drone flight runs it, on the poses of a flight flown that way
(``flown_poses(..., every=4)``, the same file): the estimator every 120 Hz frame, the
supervisor (with the envelope) at the link's 30 Hz cycle, every 4th frame, in a tree that
has the link's cycle steps (runtime/cycle_steps.py), else every frame (its own per-frame
cost, with the envelope where it has one), reported per mocap frame. Where the tree judges
the in-air heading check by the vehicle's response (4e3ff28 on), that check alone is timed
too, on a hover's estimates and commands (this tree's ``hover_pairs``, in the same file): the
window a hover never closes. Printed, never judged
against a threshold: on a shared machine only the ratios of one run mean anything.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from speed import REPO, Baseline

# run in the tree's root with the tree on sys.path: its own bench/pipeline.py and mocapnav
CHILD = r"""
import gc, hashlib, inspect, json, os, sys, time
sys.path.insert(0, "bench")
import pipeline as P
from mocapnav.config import Config
import dataclasses
frames, seed, counts, flown_path = json.loads(sys.argv[1])
cfg = Config()
sc = P.make_scenario(frames, counts, seed, cfg)
with open(flown_path, encoding="utf-8") as f:
    doc = json.load(f)
flown = {int(n): [tuple(p) for p in poses] for n, poses in doc.items() if n.isdigit()}
flown30 = {int(n.split()[1]): [tuple(p) for p in poses] for n, poses in doc.items()
           if n.startswith("cycle ")}
boxes = [[(o.c_w_m, o.size_m, o.yaw_w_rad) for o in sc.obstacles[n]] for n in counts]
digest = hashlib.sha256(repr((sc.t_s, sc.z, boxes)).encode()).hexdigest()[:12]
has_env = "with_envelope" in inspect.signature(P.run_supervisor_core).parameters
def timed_us(scenario, obstacles, kw):
    P.run_supervisor_core(scenario, cfg, obstacles, **kw)        # warm-up
    gc.collect()
    gc.disable()
    try:
        ns, k = P.run_supervisor_core(scenario, cfg, obstacles, **kw)
    finally:
        gc.enable()
    return ns / k / 1000.0
cycles = os.path.exists("mocapnav/runtime/cycle_steps.py")   # the AR.Drone link's cycle steps
def cycle_once(scenario, obstacles, every=4):
    # as an AR.Drone flight of this tree runs it: the estimator every frame, the supervisor
    # (with the envelope) and the tilt mapping on every 4th frame's estimate; us per frame
    est = P._estimator_after_first(scenario, cfg.estimator.params())
    sup = P.supervisor_in_mission(scenario, cfg, est, obstacles, **env_kw)
    meas, step, tp, mode = est.measurement, sup.step, cfg.velocity_loop, P.DroneMode.FLYING
    k = 0
    t0 = time.perf_counter_ns()
    for t, z in zip(scenario.t_s[1:], scenario.z[1:]):
        e = meas(t, z)
        k += 1
        if k == every:
            k = 0
            lc = step(t, e, mode, obstacles).command
            P.velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, tp)
    return (time.perf_counter_ns() - t0) / (len(scenario.t_s) - 1) / 1000.0
env_kw = {"with_envelope": True} if has_env else {}
us = {}
for n in counts:
    for env in ((False, True) if has_env else (False,)):
        kw = {"with_envelope": True} if env else {}
        tag = f"{n}{'+envelope' if env else ''}"
        us[tag] = timed_us(sc, sc.obstacles[n], kw)
        us["flown " + tag] = timed_us(dataclasses.replace(sc, z=flown[n]), sc.obstacles[n], kw)
    # an AR.Drone flight's cost per mocap frame: a tree without the link's cycle steps every
    # frame (its own per-frame cost, with the envelope where it has one)
    sc_c = dataclasses.replace(sc, z=flown30[n])      # a flight flown at the 30 Hz cycle
    if cycles:
        cycle_once(sc_c, sc.obstacles[n])                        # warm-up
        gc.collect()
        gc.disable()
        try:
            us[f"ardrone flown {n}"] = cycle_once(sc_c, sc.obstacles[n])
        finally:
            gc.enable()
    else:
        us[f"ardrone flown {n}"] = timed_us(sc_c, sc.obstacles[n], env_kw)
us["cycles"] = float(cycles)
try:   # the heading check alone, where the tree judges it by the vehicle's response
    from mocapnav.core.preflight import PreflightParams
    from mocapnav.core.preflight_checks import PreflightChecks
    from mocapnav.core.response import for_link as response_for
    from mocapnav.core.types import Estimate, LinkAction, LinkCommand, VelocityCommand
    judged = "response" in inspect.signature(PreflightChecks.heading_problem).parameters
except ImportError:
    judged = False
if judged:
    pairs = [(Estimate(t_s=t, p_w_m=tuple(p), yaw_w_rad=y, v_w_mps=tuple(v), yaw_rate_radps=r,
                       var_p_m2=(1e-6,) * 3, var_yaw_rad2=1e-6, var_v_m2ps2=(1e-4,) * 3,
                       var_yaw_rate_rad2ps2=1e-4, coasting=False, t_pose_s=t),
              LinkCommand(LinkAction.FLY, VelocityCommand(tuple(tw), tr),
                          None if vb is None else tuple(vb), ly))
             for t, p, y, v, r, tw, tr, vb, ly in doc["hover"]]
    resp = response_for("ardrone", None, cfg.velocity_loop, cfg.sim.vehicle)
    def heading_once():
        judge = PreflightChecks(PreflightParams(), 5.0).heading_problem
        t0 = time.perf_counter_ns()
        for e, lc in pairs:
            judge(e, lc, steered=False, rearm=False, response=resp)
        return (time.perf_counter_ns() - t0) / len(pairs) / 1000.0
    heading_once()
    gc.collect()
    gc.disable()
    try:
        us["heading hover"] = heading_once()
    finally:
        gc.enable()
print(json.dumps({"digest": digest, "us": us}))
"""


def run_child(tree: Path, frames: int, seed: int, counts: list[int], flown: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    done = subprocess.run([sys.executable, "-c", CHILD,
                           json.dumps([frames, seed, counts, str(flown)])],
                          cwd=tree, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: exit {done.returncode}: {done.stderr.strip()[-400:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def flown_file(frames: int, seed: int, counts: list[int]) -> Path:
    """This tree's flight poses (pipeline.flown_poses) for each count, in a temporary JSON
    file: both trees time their Supervisor.step on the same poses."""
    import pipeline as P
    from mocapnav.config import Config

    cfg = Config()
    sc = P.make_scenario(frames, counts, seed, cfg)
    poses: dict[str, list] = {str(n): P.flown_poses(sc, cfg, sc.obstacles[n]) for n in counts}
    poses.update({f"cycle {n}": P.flown_poses(sc, cfg, sc.obstacles[n], P.CYCLE_FRAMES)
                  for n in counts})
    poses["hover"] = [(e.t_s, e.p_w_m, e.yaw_w_rad, e.v_w_mps, e.yaw_rate_radps,
                       lc.twist_b.v_b_mps, lc.twist_b.yaw_rate_radps, lc.v_b_est_mps,
                       lc.yaw_w_rad) for e, lc in P.hover_pairs(sc, cfg)]
    fd, name = tempfile.mkstemp(prefix="mocapnav-flown-", suffix=".json")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(poses, f)
    return Path(name)


def compare(commit: str, frames: int, repeat: int, seed: int, counts: list[int],
            json_path: str | None, stat: str = "median") -> int:
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=False).stdout.strip()
    samples: dict[str, dict[str, list[float]]] = {"old": {}, "new": {}}
    digests: dict[str, set[str]] = {"old": set(), "new": set()}
    load0 = os.getloadavg()[0]
    flown = flown_file(frames, seed, counts)
    try:
        with Baseline(commit) as old:
            trees = {"old": old, "new": REPO}
            for _ in range(repeat):
                for name, tree in trees.items():
                    got = run_child(tree, frames, seed, counts, flown)
                    digests[name].add(got["digest"])
                    for key, v in got["us"].items():
                        samples[name].setdefault(key, []).append(v)
    except (RuntimeError, subprocess.CalledProcessError) as exc:
        print(f"pipeline --baseline: {exc}", file=sys.stderr)
        return 1
    finally:
        flown.unlink(missing_ok=True)
    pick = min if stat == "min" else statistics.median   # min: a load spike only adds time
    med = {t: {k: pick(v) for k, v in s.items()} for t, s in samples.items()}
    same = digests["old"] == digests["new"]
    print(f"core per frame via Supervisor.step (+ estimator + tilt): old = {commit}, new = this "
          f"tree (HEAD {head or '?'}); python {platform.python_version()}, "
          f"{os.cpu_count()} cpus, load {load0:.2f} -> {os.getloadavg()[0]:.2f}")
    print(f"{frames} frames, seed {seed}, {stat} of {repeat} runs per tree, interleaved; "
          f"scenario digest old {','.join(sorted(digests['old']))}, new "
          f"{','.join(sorted(digests['new']))}: "
          f"{'the same inputs' if same else 'DIFFERENT inputs'}")
    print()
    head_row = f"{'obstacles':>9} {'old us':>9} {'new us':>9} {'new/old':>8}   " \
               f"{'new + envelope us':>17} {'(+env)/old':>10}"
    for title, pre in (("the bench's circle (the poses never follow the commands)", ""),
                       ("a flight's own poses (flown_poses, this tree's flight)", "flown ")):
        print(title)
        print(head_row)
        print("-" * len(head_row))
        for n in counts:
            o, nw = med["old"][f"{pre}{n}"], med["new"][f"{pre}{n}"]
            e = med["new"].get(f"{pre}{n}+envelope")
            eo = med["old"].get(f"{pre}{n}+envelope")
            tail = f"   {e:>17.2f} {e / o:>9.2f}x" if e is not None else ""
            if eo is not None and e is not None:
                tail += f"   old + envelope {eo:.2f} us: new/old {e / eo:.2f}x"
            print(f"{n:>9} {o:>9.2f} {nw:>9.2f} {nw / o:>7.2f}x{tail}")
        print()
    print("as an AR.Drone flight runs it, per 120 Hz mocap frame (the poses of a flight "
          "stepped at the 30 Hz cycle): the estimator every frame, Supervisor.step with the "
          "envelope + tilt at the link's 30 Hz cycle (every 4th frame) where the tree steps at "
          "the cycle, else every frame")
    steps = {t: ("30 Hz" if med[t].get("cycles") else "every frame") for t in med}
    row = f"{'obstacles':>9} {'old us':>9} {'new us':>9} {'new/old':>8}"
    print(f"   old steps {steps['old']}, new steps {steps['new']}")
    print(row)
    print("-" * len(row))
    for n in counts:
        o, nw = med["old"][f"ardrone flown {n}"], med["new"][f"ardrone flown {n}"]
        print(f"{n:>9} {o:>9.2f} {nw:>9.2f} {nw / o:>7.2f}x")
    print()
    if "heading hover" in med["new"]:
        o = med["old"].get("heading hover")
        print("the heading check alone (PreflightChecks.heading_problem with the AR.Drone's "
              "response), a hover (pipeline.hover_pairs)")
        print(f"   old {'-' if o is None else f'{o:.2f}'} us, new "
              f"{med['new']['heading hover']:.2f} us"
              + ("" if o is None else f", new/old {med['new']['heading hover'] / o:.2f}x"))
        print()
    if json_path:
        with open(json_path, "w", encoding="utf-8") as f:
            json.dump({"baseline": commit, "head": head, "frames": frames, "seed": seed,
                       "repeat": repeat, "digests": {k: sorted(v) for k, v in digests.items()},
                       "samples_us": samples, "median_us": med}, f, indent=1)
            f.write("\n")
    return 0
