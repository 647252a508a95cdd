"""Command line: ``mocapnav fly | check``. ``main(argv) -> exit code``; one error boundary.

Exit codes: 0 success, 1 mission failed or runtime error, 2 bad config/mission/arguments,
130 interrupted (Ctrl-C; the drone is landed first).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mocapnav import __version__
from mocapnav.config import Config, load_config
from mocapnav.errors import ConfigError, MocapnavError
from mocapnav.mission import Mission, load_mission


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mocapnav", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"mocapnav {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    fly = sub.add_parser("fly", help="fly a mission (by default in the built-in simulator)")
    fly.add_argument("mission", type=Path, help="mission YAML or navigation list (.txt)")
    fly.add_argument("--config", type=Path, help="YAML overriding configs/default.yaml")
    fly.add_argument("--fast", action="store_true",
                     help="simulated clock, as fast as the machine allows")
    fly.add_argument("--headless", action="store_true", help="no live dashboard")
    fly.add_argument("--seed", type=int, help="simulator seed (default: mission, then config)")
    fly.add_argument("--summary-json", type=Path, help="write the flight summary here")

    chk = sub.add_parser("check", help="validate a mission and config without flying")
    chk.add_argument("mission", type=Path)
    chk.add_argument("--config", type=Path)

    exp = sub.add_parser("experiments", help="fly the thesis's experiments and report")
    exp.add_argument("--out", type=Path, default=Path("report"), help="output directory")
    exp.add_argument("--only", nargs="+", metavar="NAME", help="run only these experiments")
    exp.add_argument("--seed", type=int, default=0)
    exp.add_argument("--missions", type=Path, default=Path("missions/thesis"),
                     help="directory of the experiment missions")
    exp.add_argument("--config", type=Path)
    return p


def _load(args: argparse.Namespace) -> tuple[Config, Mission]:
    cfg = load_config(args.config)
    return cfg, load_mission(args.mission, cfg)


def _cmd_check(args: argparse.Namespace) -> int:
    cfg, mission = _load(args)
    from mocapnav.runtime.flight import mission_timeout_s

    print(f"{args.mission}: ok: mission {mission.name!r}, {len(mission.waypoints)} waypoints, "
          f"{len(mission.obstacles)} obstacles, on_finish {mission.on_finish}, "
          f"timeout {mission_timeout_s(cfg, mission):.0f} s")
    return 0


def _cmd_fly(args: argparse.Namespace) -> int:
    cfg, mission = _load(args)
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed: expected an integer >= 0, got {args.seed}")
    from mocapnav.runtime.session import fly_simulated
    from mocapnav.ui.dashboard import Dashboard, print_summary

    dash = None if args.headless else Dashboard(mission)
    try:
        if dash is not None:
            dash.start()
        result = fly_simulated(cfg, mission, fast=args.fast, seed=args.seed,
                               on_snapshot=dash.update if dash else None)
    finally:
        if dash is not None:
            dash.stop()
    summary = result.summary()
    if args.summary_json:
        args.summary_json.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print_summary(summary)
    return result.exit_code


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: 2 on bad arguments, 0 on --help
        return int(e.code or 0)
    try:
        if args.command == "check":
            return _cmd_check(args)
        if args.command == "experiments":
            from mocapnav.experiments import run_all

            return run_all(args.missions, args.out, load_config(args.config), args.seed,
                           args.only)
        return _cmd_fly(args)
    except ConfigError as e:
        print(f"mocapnav: error: {e}", file=sys.stderr)
        return 2
    except MocapnavError as e:
        print(f"mocapnav: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mocapnav: interrupted", file=sys.stderr)
        return 130
