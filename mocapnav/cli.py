"""mocapnav: fly a drone indoors from motion capture, in the built-in simulator or in a lab.

``main(argv) -> exit code``, with one error boundary: an expected failure prints
``mocapnav: error: ...`` on stderr, never a traceback (``--debug`` shows it).

Exit codes: 0 success; 1 the mission or the run failed; 2 bad config, mission or arguments
(refused before anything runs); 130 interrupted by SIGINT (Ctrl-C; the drone is landed first, a
second Ctrl-C stops its motors); 143 terminated by SIGTERM (landed first, as for Ctrl-C); 141
stdout's reader closed it early (``mocapnav sim | head``: quietly, as Unix tools stop on SIGPIPE).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shlex
import stat
import sys
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from mocapnav import __version__
from mocapnav.aio.tasks import leaves as task_leaves
from mocapnav.errors import ConfigError, MocapnavError
from mocapnav.runtime import start_up
from mocapnav.runtime.protocols import PROTOCOLS, configured, parse, simulated

# Each command imports what it needs when it runs (the config, the mission, asyncio, the
# runtime): --help and check start without numpy, asyncio, the codecs or the simulator.
if TYPE_CHECKING:
    from collections.abc import Callable

    from mocapnav.config import Config
    from mocapnav.mission import Mission


def _columns() -> int:
    """The terminal's width as ``shutil.get_terminal_size()`` finds it: ``COLUMNS``, else
    stdout's terminal, else 80."""
    try:
        columns = int(os.environ["COLUMNS"])
    except (KeyError, ValueError):
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns or 80


class _Formatter(argparse.HelpFormatter):
    """argparse's layout and width, without the ``import shutil`` (and with it bz2 and lzma)
    that argparse's own formatter does for every argument added: 3 ms of each start."""

    def __init__(self, prog: str, indent_increment: int = 2, max_help_position: int = 24,
                 width: int | None = None) -> None:
        super().__init__(prog, indent_increment, max_help_position,
                         _columns() - 2 if width is None else width)


def _path(text: str) -> Path:
    """A ``type=Path`` argument (registered for every parser): an empty one is refused, not
    ``Path("")``, the current folder (``--out "$DIR"`` with DIR unset would write there)."""
    if not text:
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    return Path(text)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose subcommands' parsers format with :class:`_Formatter` too, whose
    usage errors (a subcommand's too: argparse's own say ``mocapnav fly: error:``) end in one
    ``mocapnav: error: ...`` line, and whose ``type=Path`` arguments go through :func:`_path`."""

    def __init__(self, *args, formatter_class: type = _Formatter, **kwargs) -> None:
        super().__init__(*args, formatter_class=formatter_class, **kwargs)
        self.register("type", Path, _path)

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(2, f"mocapnav: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="mocapnav", description=__doc__.splitlines()[0],
        epilog="Quick start: mocapnav fly missions/square_xy.yaml (the built-in simulator). "
               "Lab: mocapnav fly MISSION --mocap natnet://HOST --link ardrone://HOST. "
               "Exit codes: 0 ok, 1 the run failed, 2 bad input, 130 Ctrl-C, 143 SIGTERM.")
    p.add_argument("--version", action="version", version=f"mocapnav {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="show the traceback of an unexpected error")
    sub = p.add_subparsers(dest="command", required=True)

    fly = sub.add_parser("fly", help="fly a mission (by default in the built-in simulator)")
    fly.add_argument("mission", type=Path, help="mission YAML or navigation list (.txt)")
    fly.add_argument("--config", type=Path, help="YAML overriding configs/default.yaml")
    fly.add_argument("--fast", action="store_true",
                     help="simulated clock, as fast as the machine allows")
    fly.add_argument("--headless", action="store_true", help="no live dashboard")
    fly.add_argument("--seed", type=int, help="simulator seed (default: mission, then config)")
    fly.add_argument("--summary-json", type=Path, help="write the flight summary here")
    fly.add_argument("--mocap", default="natnet", metavar="URL",
                     help="natnet | vrpn (built-in simulator) | natnet://HOST | "
                          "vrpn://NAME@tcp://HOST:PORT  (default: natnet)")
    fly.add_argument("--link", default="ardrone", metavar="URL",
                     help="ardrone | mavlink (built-in simulator) | ardrone://HOST | "
                          "mavlink://udpout:HOST:PORT  (default: ardrone)")
    fly.add_argument("--joystick", type=Path, metavar="DEVICE",
                     help="the pilot's joystick, e.g. /dev/input/js0 (default: operator.joystick "
                          "in the config); button 1 manual, 3 autonomous, 2 emergency stop")
    fly.add_argument("--log", type=Path, help="flight log (MCAP); default logs/MISSION-TIME.mcap")
    fly.add_argument("--no-log", action="store_true", help="do not write a flight log")

    sim = sub.add_parser(
        "sim", help="run the simulator alone, as a peer on the standard ports",
        description="Serve the simulated mocap and vehicle on their standard ports (NatNet 1510, "
                    "VRPN 3883, AR.Drone 5556/5554, MAVLink 14580; a MAVLink vehicle also "
                    "streams to 14540 and 14550 as PX4 SITL does), or on other ports "
                    "(--ports auto, --port-base), for a mocapnav fly in another terminal or a "
                    "ground station. It prints the ports and the fly command that flies it. "
                    "Ctrl-C stops it.")
    sim.add_argument("--mission", type=Path,
                     help="the mission whose start pose, obstacles, occlusions and wind to "
                          "simulate (default: a hover at the origin)")
    sim.add_argument("--mocap", choices=simulated("mocap"), default="natnet",
                     help="the mocap protocol to serve (default: natnet)")
    sim.add_argument("--link", choices=simulated("link"), default="ardrone",
                     help="the vehicle to simulate: ardrone (AT/navdata) or mavlink (a PX4 or "
                          "ArduCopter autopilot, see --flavour)")
    sim.add_argument("--flavour", choices=("px4", "ardupilot"),
                     help="with --link mavlink: the autopilot to simulate (default: "
                          "link.mavlink.flavour of the config, px4)")
    sim.add_argument("--mavlink-signing-key-file", type=Path, metavar="FILE",
                     help="with --link mavlink: the vehicle signs its messages and accepts "
                          "only signed ones, with the 32-byte key in FILE (64 hex digits or "
                          "raw), as PX4 and ArduPilot do once given a key (default: "
                          "link.mavlink.signing_key_file of the config, else unsigned)")
    sim.add_argument("--vision", action="store_true",
                     help="with --link mavlink: the autopilot fuses its own true position as "
                          "external vision (a mocap bridge built in), so MAVSDK or QGroundControl "
                          "alone can arm and fly it, as PX4 SITL flies on its simulated GPS")
    sim.add_argument("--host", default="127.0.0.1",
                     help="address to bind (default: 127.0.0.1, loopback only)")
    sim.add_argument("--ports", choices=("standard", "auto"), default="standard",
                     help="standard (default): the ports above; auto: every port chosen by the "
                          "system (free ports, printed with the fly command; a MAVLink vehicle "
                          "then streams to nobody unprompted)")
    sim.add_argument("--port-base", metavar="N",
                     help="every port at a fixed offset from N: NatNet command N (N+1 left for "
                          "its data port), AR.Drone navdata N+2 and AT N+4, VRPN N+3, MAVLink "
                          "N+5, streaming to N+6 and N+7 (as 14540 and 14550)")
    sim.add_argument("--ports-json", type=Path, metavar="FILE",
                     help="once bound, write the ports, the URLs and the fly command to FILE "
                          "as JSON (for scripts and tests)")
    sim.add_argument("--seed", type=int,
                     help="random seed of the noise, wind and occlusions (default: the "
                          "mission's seed, else sim.seed of the config)")
    sim.add_argument("--config", type=Path,
                     help="a config file overriding configs/default.yaml (the sim: section "
                          "sets the vehicle, mocap and wind models)")

    lis = sub.add_parser("listen", help="print the rigid-body poses a mocap system streams")
    lis.add_argument("--mocap", required=True, metavar="URL",
                     help="natnet://HOST | vrpn://NAME@tcp://HOST:PORT | motive-csv:PATH")
    lis.add_argument("--bodies", help="comma-separated rigid-body names (default: all; VRPN "
                                      "needs names)")
    lis.add_argument("--json", action="store_true", help="one JSON object per line")
    lis.add_argument("--count", type=int, help="stop after this many frames")
    lis.add_argument("--timeout-s", type=float, default=10.0, metavar="S",
                     help="give up (exit 1) after this long without a frame (default: 10)")
    lis.add_argument("--config", type=Path, help="YAML overriding configs/default.yaml")

    rep = sub.add_parser("replay", help="replay a flight log's inputs and compare the commands")
    rep.add_argument("log", type=Path)
    rep.add_argument("--config", type=Path,
                     help="fly the replay with this config instead of the logged one")

    log = sub.add_parser("log", help="flight logs: export, plot, identify")
    logsub = log.add_subparsers(dest="log_command", required=True)
    exp_ = logsub.add_parser("export", help="one CSV per channel")
    exp_.add_argument("log", type=Path)
    exp_.add_argument("--csv", type=Path, required=True, metavar="DIR")
    plot = logsub.add_parser("plot", help="the experiment figures from a log")
    plot.add_argument("log", type=Path)
    plot.add_argument("--out", type=Path, help="figure path, .png added if it has no "
                      "suffix (default: next to the log)")
    ident = logsub.add_parser("identify", help="fit the AR.Drone's command delay, drag and time "
                              "constants from a log; print the config block to paste")
    ident.add_argument("log", type=Path)

    joy = sub.add_parser("joystick", help="test the pilot's joystick mapping without flying")
    joy.add_argument("device", type=Path, nargs="?", help="e.g. /dev/input/js0 (default: "
                     "operator.joystick in the config)")
    joy.add_argument("--show", action="store_true",
                     help="print each event and what it maps to (the default)")
    joy.add_argument("--count", type=int, help="stop after this many events")
    joy.add_argument("--config", type=Path, help="YAML overriding configs/default.yaml")

    chk = sub.add_parser("check", help="validate a mission and config without flying")
    chk.add_argument("mission", type=Path)
    chk.add_argument("--config", type=Path, help="YAML overriding configs/default.yaml")

    exp = sub.add_parser("experiments", help="fly the thesis's experiments and report")
    exp.add_argument("--out", type=Path, default=Path("report"), help="output directory")
    exp.add_argument("--only", nargs="+", metavar="NAME", help="run only these experiments")
    exp.add_argument("--seed", type=int, default=0,
                     help="simulator seed of every experiment (default: 0)")
    exp.add_argument("--missions", type=Path,
                     help="directory of the experiment missions (default: missions/thesis of "
                          "the current folder, else of the repository mocapnav runs from)")
    exp.add_argument("--config", type=Path, help="YAML overriding configs/default.yaml")
    exp.add_argument("--no-log", action="store_true", help="no flight logs (OUT/logs/*.mcap)")
    _campaign_parser(sub)
    return p


def _campaign_parser(sub) -> None:
    cam = sub.add_parser(
        "campaign", help="fly a mission or the thesis suite over many seeds, layouts and "
                         "config overrides; pass rates and distributions",
        description="Fly MISSION (or --thesis) on the simulated clock once per seed, override "
                    "set and generated layout, and write DIR/campaign.json, DIR/campaign.md, "
                    "distribution PNGs and the failing runs' flight logs (docs/campaigns.md). "
                    "Exit 0 when every run was flown (failing runs are results), 1 when a run "
                    "crashed, 2 for bad input, 130 on Ctrl-C (the finished runs are written, "
                    "marked incomplete).")
    cam.add_argument("mission", type=Path, nargs="?", help="the mission file to fly")
    cam.add_argument("--thesis", action="store_true",
                     help="fly the thesis suite (--missions) with its own criteria")
    cam.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    cam.add_argument("--seeds", metavar="LIST",
                     help="simulator seeds: 0-63, 7, 0,3,5-9 (default: 0-7; with --layouts 0)")
    cam.add_argument("--set", action="append", default=[], dest="sets",
                     metavar="KEY=V1,V2,...",
                     help="config override values (repeatable: the cartesian product), e.g. "
                          "controller.x.kp_per_s=1.0,1.5,2.0")
    cam.add_argument("--config", type=Path, help="YAML overriding configs/default.yaml")
    cam.add_argument("--link", default="ardrone", metavar="PROTOCOL",
                     help="the simulated vehicle's link: ardrone (default) or mavlink (a "
                          "simulated PX4; link.mavlink.flavour ardupilot: an ArduCopter)")
    cam.add_argument("--jobs", type=int, help="local processes (default: the local cores)")
    cam.add_argument("--executor", default="local", metavar="URL",
                     help="local (default) or dask://HOST[:PORT] (a Dask scheduler; pip "
                          "install 'mocapnav[cluster]')")
    cam.add_argument("--quiet", action="store_true", help="no progress on stderr")
    cam.add_argument("--no-logs", action="store_true", help="keep no flight log of failing runs")
    cam.add_argument("--no-plots", action="store_true", help="write no PNGs")
    cam.add_argument("--missions", type=Path, metavar="DIR",
                     help="with --thesis: the suite's directory (default: missions/thesis of "
                          "the current folder, else of the repository mocapnav runs from)")
    cam.add_argument("--only", nargs="+", metavar="NAME", help="with --thesis: these only")
    flt = cam.add_argument_group("fault campaigns (each run judged on its safety)")
    flt.add_argument("--faults", metavar="N|KIND,...",
                     help="N faults of random kinds per run, or one of each kind named: "
                          "outage, reset, mocap_loss, forgery, signal")
    flt.add_argument("--fault-seed", type=int, default=0, help="seed of the faults (0)")
    for name, default, what in (("window-s", "1-15", "when: simulated s from the start"),
                                ("outage-s", "0.2-12", "a link outage's length, s"),
                                ("reset-s", "1.5-6", "a reset's boot (silent) time, s"),
                                ("mocap-loss-s", "0.1-5", "a mocap loss's length, s"),
                                ("forgery-s", "0.5-6", "a forgery's length, s"),
                                ("forgery-offset-m", "0.5-2.5", "the forged body's shift, m")):
        flt.add_argument(f"--fault-{name}", default=default, metavar="A-B",
                         help=f"{what} ({default})")
    lay = cam.add_argument_group("generated layouts (around MISSION's path)")
    lay.add_argument("--layouts", type=int, metavar="N", help="fly N random obstacle layouts")
    lay.add_argument("--layout-seed", type=int, default=0, help="seed of the family (default 0)")
    lay.add_argument("--boxes", default="2-5", metavar="A-B", help="boxes per layout (2-5)")
    lay.add_argument("--box-size-m", default="0.4", metavar="A-B",
                     help="side of a (square) box, metres (0.4)")
    lay.add_argument("--box-yaw-deg", default="0-90", metavar="A-B", help="box yaw (0-90)")
    lay.add_argument("--near-m", type=float, default=0.8,
                     help="box centres within this of the path, metres (0.8)")
    lay.add_argument("--walkers", type=float, default=0.6, metavar="P",
                     help="probability of a walker crossing the path (0.6)")
    lay.add_argument("--walker-speed-mps", default="0.2-0.4", metavar="A-B",
                     help="the walker's speed (0.2-0.4)")
    lay.add_argument("--walker-reach-m", type=float, default=1.2,
                     help="the walker goes this far either side of the path (1.2)")
    lay.add_argument("--yaw-change-deg", default="0", metavar="A-B",
                     help="a new heading at each waypoint after the first, turned by this "
                          "either way (default 0: the mission's headings)")
    lay.add_argument("--keepout-m", type=float, default=0.6,
                     help="nothing within this of the start or a waypoint, metres (0.6)")
    lay.add_argument("--family", default="crowded",
                     choices=("crowded", "two_walkers", "stopping_walker", "narrow_gap"),
                     help="what a layout holds (crowded; docs/campaigns.md)")
    lay.add_argument("--gap-m", default="0.9-1.2", metavar="A-B",
                     help="narrow_gap: the gaps between the wall's boxes, metres (0.9-1.2)")


def _load(args: argparse.Namespace) -> tuple[Config, Mission]:
    from mocapnav.config import load_config
    from mocapnav.mission import load_mission

    cfg = load_config(args.config)
    return cfg, load_mission(args.mission, cfg)


def _cmd_check(args: argparse.Namespace) -> int:
    cfg, mission = _load(args)
    _check_joystick(None, cfg, args.config)
    signing_key(cfg, args.config)
    # runtime.flight.mission_timeout_s, without importing the flight (asyncio, the log writer)
    timeout_s = (mission.timeout_s if mission.timeout_s is not None
                 else mission.default_timeout_s(cfg))
    print(f"{args.mission}: ok: mission {mission.name!r}, {len(mission.waypoints)} waypoints, "
          f"{len(mission.obstacles)} obstacles, on_finish {mission.on_finish.value}, "
          f"timeout {timeout_s:.0f} s")
    return 0


def _default_log_path(mission: Mission) -> Path:
    """``logs/NAME-TIME.mcap``, the mission's name reduced to a file name inside ``logs/``."""
    import datetime

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", mission.name).strip("._")[:64] or "flight"
    return Path("logs") / f"{name}-{stamp}.mcap"


def _writable_file(path: Path, arg: str, create_parent: bool = False) -> None:
    """Refuse, before any work, an output path that cannot be written as a file.
    ``create_parent``: a missing folder is fine if it could be made (the flight log makes it
    when the flight starts, so a refused run leaves no empty folder behind)."""
    if path.is_dir():
        raise ConfigError(f"{arg}: {path} is a directory, expected a file path")
    parent = path.parent if str(path.parent) else Path(".")
    if create_parent and not parent.exists():
        nearest = next((p for p in parent.parents if p.exists()), Path("."))
        if not nearest.is_dir() or not os.access(nearest, os.W_OK | os.X_OK):
            raise ConfigError(f"{arg}: cannot create {parent}: {nearest} is not a writable "
                              f"folder")
        return
    if not parent.is_dir():
        raise ConfigError(f"{arg}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ConfigError(f"{arg}: {path} is not writable")


def signing_key(cfg: Config, config_path: Path | None) -> bytes | None:
    """``link.mavlink.signing_key_file``'s key (None: not set), ConfigError when it is not
    one."""
    name = cfg.link.mavlink.signing_key_file
    if not name:
        return None
    from mocapnav.config import read_signing_key

    return read_signing_key(Path(name), f"{config_path or 'config'}: "
                                         f"link.mavlink.signing_key_file")


def _check_joystick(device: Path | None, cfg: Config, config_path: Path | None) -> None:
    """Refuse, before any work, a pilot's joystick that cannot be one: ``--joystick`` when
    given, else ``operator.joystick`` of the config file."""
    if device is not None:
        where = "--joystick"
    elif cfg.operator.joystick:
        device, where = Path(cfg.operator.joystick), f"{config_path}: operator.joystick"
    else:
        return
    # only now: the operator package brings asyncio (check names no joystick in most runs)
    from mocapnav.operator.joystick import joystick_problem

    problem = joystick_problem(device)
    if problem is not None:
        raise ConfigError(f"{where}: {problem}")


def _choices(args: argparse.Namespace):
    """The --mocap and --link choices, hosts resolved and files checked (ConfigError)."""
    mocap = parse(args.mocap, "mocap").resolved()
    link = parse(args.link, "link").resolved()
    from mocapnav.core.checked import name_problem

    for c in (mocap, link):
        if c.device and (problem := name_problem(c.device)):   # vrpn://NAME@...: the body
            raise ConfigError(f"--{c.row.role}: the device name: {problem}")
        if c.path is not None and not c.path.is_file():
            raise ConfigError(f"--{c.row.role}: {c.path}: file not found")
        if c.serial is not None and not os.path.exists(c.serial):
            raise ConfigError(f"--{c.row.role}: {c.serial}: no such serial device (is the "
                              f"flight controller plugged in?)")
        if c.serial is not None and not stat.S_ISCHR(os.stat(c.serial).st_mode):
            raise ConfigError(f"--{c.row.role}: {c.serial} is not a serial device (expected "
                              f"e.g. /dev/ttyACM0 or /dev/ttyUSB0)")
    return mocap, link


def _cmd_fly(args: argparse.Namespace) -> int:
    cfg, mission = _load(args)
    from mocapnav.runtime.assembly import FlightOptions, fly
    from mocapnav.ui.summary import print_summary

    mocap, link = _choices(args)
    cfg = configured(link, cfg)
    log_path = None if args.no_log else (args.log or _default_log_path(mission))
    if log_path is not None:
        _writable_file(log_path, "--log", create_parent=args.log is None)
    if args.summary_json is not None:
        _writable_file(args.summary_json, "--summary-json")
    _check_joystick(args.joystick, cfg, args.config)
    signing_key(cfg, args.config)
    opts = FlightOptions(mocap, link, args.fast, args.seed, log_path, joystick=args.joystick,
                         keyboard=not args.headless and sys.stdin.isatty())
    dash = None
    if not args.headless:        # rich, the dashboard's library: only for the dashboard
        from mocapnav.ui.dashboard import Dashboard

        dash = Dashboard(mission, fence=cfg.geofence)
        dash.start()             # a stdout already gone: nothing flies (see _stdout_closed)
    try:
        result = fly(cfg, mission, opts, on_snapshot=dash.update if dash else None)
    finally:
        if dash is not None:
            _to_terminal(dash.stop)
    summary = result.summary()
    code = result.exit_code
    problems = [] if summary["error"] is None else [f"error: {summary['error']}"]
    if args.debug and result.flight.failure is not None:   # a task's: the flight caught it
        import traceback

        traceback.print_exception(result.flight.failure.error)
    if summary["log_complete"] is False:   # a warning: the flight itself went as reported
        problems.append(f"warning: the flight log {log_path} is incomplete: a write failed "
                        f"({result.flight.log.error}); it ends there")
    if args.summary_json:        # a full disk here cannot keep the summary from stdout
        import json

        try:
            args.summary_json.write_text(json.dumps(summary, indent=2) + "\n",
                                         encoding="utf-8")
        except OSError as e:
            problems.append(f"error: --summary-json: cannot write {args.summary_json}: "
                            f"{e.strerror or e}")
            code = code or 1

    def tell() -> None:
        print_summary(summary, columns=_columns())   # as it is: ":x:" stays ":x:"
        if log_path is not None:
            print(f"flight log: {log_path}")
        for problem in problems:
            print(f"mocapnav: {problem}", file=sys.stderr)

    _to_terminal(tell)
    return code


def _to_terminal(write: Callable[[], object]) -> None:
    """``write()`` to the terminal; a terminal that is gone (SIGHUP: it closed, the SSH session
    dropped, a reader of stdout closed) is not an error of the flight, which has landed and
    logged its summary: stdout and stderr go to the null device, so that the exit code stays
    the flight's (flushed here: buffered for a pipe, the text would fail at :func:`main`'s
    flush, exit 141)."""
    try:
        write()
        sys.stdout.flush()
    except OSError:
        null = os.open(os.devnull, os.O_WRONLY)
        for stream in (sys.stdout, sys.stderr):
            try:
                os.dup2(null, stream.fileno())
            except (OSError, ValueError):
                pass


def _cmd_sim(args: argparse.Namespace) -> int:
    import asyncio
    import json

    from mocapnav.config import load_config
    from mocapnav.mission import Mission, load_mission

    cfg = load_config(args.config)
    if args.flavour is not None:
        if args.link != "mavlink":
            raise ConfigError(f"--flavour: only with --link mavlink, not --link {args.link}")
        cfg = configured(parse(f"mavlink?flavour={args.flavour}", "link"), cfg)
    if args.vision and args.link != "mavlink":
        raise ConfigError(f"--vision: only with --link mavlink, not --link {args.link}")
    if args.mavlink_signing_key_file is not None:
        if args.link != "mavlink":
            raise ConfigError(f"--mavlink-signing-key-file: only with --link mavlink, not "
                              f"--link {args.link}")
        from mocapnav.config import read_signing_key

        read_signing_key(args.mavlink_signing_key_file, "--mavlink-signing-key-file")
        cfg = dataclasses.replace(cfg, link=dataclasses.replace(cfg.link, mavlink=(
            dataclasses.replace(cfg.link.mavlink,
                                signing_key_file=str(args.mavlink_signing_key_file)))))
    else:
        signing_key(cfg, args.config)
    ports = _sim_ports(args)
    for name in (args.mocap, args.link):   # served on it, but no fly could reach it
        if ":" in args.host and not PROTOCOLS[name].ipv6:
            raise ConfigError(f"--host: {name} speaks IPv4 only, got {args.host!r}")
    if args.ports_json is not None:
        _writable_file(args.ports_json, "--ports-json")
    mission = (load_mission(args.mission, cfg) if args.mission is not None
               else Mission.hover(name="sim"))
    seed = mission.seed_for(cfg, args.seed)
    from mocapnav.runtime.standalone import serve_simulator

    def ready(peers: dict) -> None:
        print(f"mocapnav sim: mission {mission.name!r}, seed {seed}", flush=True)
        streams = {name: [p for k, p in ports[name].items() if k in PROTOCOLS[name].streams_to
                          and p] for name in peers}
        for name, peer in peers.items():
            bound = ", ".join(f"{k} {v}" for k, v in peer.ports.items())
            also = (f"; streams to 127.0.0.1 ports {', '.join(map(str, streams[name]))}"
                    if streams[name] else "")
            print(f"mocapnav sim: {name} on {peer.host} ({bound}{also})", flush=True)
        urls = {name: PROTOCOLS[name].url(peer) for name, peer in peers.items()}
        if args.link == "mavlink" and cfg.link.mavlink.flavour != "px4":
            urls["mavlink"] += f"?flavour={cfg.link.mavlink.flavour}"
        command = (f"mocapnav fly {shlex.quote(str(args.mission or 'MISSION'))} --mocap "
                   f"{shlex.quote(urls[args.mocap])} --link {shlex.quote(urls[args.link])}")
        record = {"host": args.host, "mocap": urls[args.mocap], "link": urls[args.link],
                  "ports": {name: dict(peer.ports) for name, peer in peers.items()},
                  "streams_to": {name: s for name, s in streams.items() if s},
                  "fly": command}
        print(f"mocapnav sim: json {json.dumps(record)}", flush=True)   # for scripts
        if args.ports_json is not None:   # whole or not at all, for a reader polling for it
            tmp = args.ports_json.with_name(args.ports_json.name + ".tmp")
            tmp.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
            os.replace(tmp, args.ports_json)
        print(f"mocapnav sim: fly with: {command}", flush=True)

    asyncio.run(serve_simulator(cfg, mission, seed, args.mocap, args.link, args.host,
                                ports=ports, on_ready=ready, vision=args.vision))
    return 0


def _sim_ports(args: argparse.Namespace) -> dict[str, dict[str, int]]:
    """The ports ``mocapnav sim`` binds: standard, system-chosen (--ports auto) or from
    --port-base N (ConfigError for a bad N, or for both)."""
    from mocapnav.runtime.assembly import auto_ports, based_ports, standard_ports

    if args.port_base is None:
        return auto_ports() if args.ports == "auto" else standard_ports()
    if args.ports != "standard":
        raise ConfigError(f"--port-base: not with --ports {args.ports} (choose one)")
    text = args.port_base.strip()
    if not (text.isascii() and text.isdigit()):
        raise ConfigError(f"--port-base: expected a port number, got {args.port_base!r}")
    return based_ports(int(text))


def _cmd_listen(args: argparse.Namespace) -> int:
    import asyncio

    from mocapnav.config import load_config

    cfg = load_config(args.config)
    from mocapnav.runtime.standalone import listen

    choice = parse(args.mocap, "mocap")
    if not choice.builtin:
        choice = choice.resolved()
        if choice.path is not None and not choice.path.is_file():
            raise ConfigError(f"--mocap: {choice.path}: file not found")
    if choice.builtin:
        raise ConfigError("--mocap: listen needs a URL with a host (natnet://HOST, "
                          "vrpn://NAME@tcp://HOST:PORT) or motive-csv:PATH")
    if args.count is not None and args.count < 1:
        raise ConfigError(f"--count: expected an integer >= 1, got {args.count}")
    if not 0 < args.timeout_s < float("inf"):
        raise ConfigError(f"--timeout-s: expected a number of seconds > 0, got {args.timeout_s}")
    bodies = [b for b in (args.bodies or "").split(",") if b]
    if choice.protocol == "vrpn" and not bodies and not choice.device:
        raise ConfigError("--mocap: VRPN needs a device name (vrpn://NAME@tcp://HOST:PORT or "
                          "--bodies)")
    return asyncio.run(listen(cfg, choice, bodies or None, args.json, args.count,
                              timeout_s=args.timeout_s))


def _cmd_replay(args: argparse.Namespace) -> int:
    from mocapnav.runtime.replay import replay

    cfg = None
    if args.config is not None:
        from mocapnav.config import Config
        from mocapnav.flightlog.reader import logged_run
        from mocapnav.yaml_binding import Builder

        logged = logged_run(args.log).config
        cfg = Builder(str(args.config)).build(Config, _read_mapping(args.config), base=logged)
    r = replay(args.log, cfg)
    if r.identical:
        print(f"{args.log}: replay identical: {r.commands_replayed} commands")
        return 0
    print(f"{args.log}: replay diverges: {r.divergence} "
          f"({r.commands_recorded} recorded, {r.commands_replayed} replayed)")
    if (unclosed := _unclosed(args.log)) is not None:   # why a cut log's replay flies on
        print(f"mocapnav: warning: {unclosed}", file=sys.stderr)
    return 1


def _unclosed(path: Path) -> str | None:
    """What to say of a flight log the writer did not close (a crash, a power loss, a copy of
    a log still being written: the reader stops at its last complete record), None if it
    did."""
    from mocapnav.flightlog.reader import LogReader

    reader = LogReader(path)
    for _ in reader:
        pass
    if reader.finished:
        return None
    where = (f"cut at byte {reader.truncated_at}" if reader.truncated_at is not None
             else "empty" if path.stat().st_size == 0 else "it ends after a complete record")
    return (f"{path} was not closed by its writer ({where}: a crash, or a copy of a log still "
            f"being written): only the records before that were read")


def _read_mapping(path: Path) -> dict:
    from mocapnav.config import read_yaml

    data = read_yaml(path)
    return data if data is not None else {}


def _cmd_log(args: argparse.Namespace) -> int:
    from mocapnav.flightlog import reader as logtools

    if args.log_command == "export":
        paths = logtools.export_csv(args.log, args.csv)
        for p in paths:
            print(p)
        if (unclosed := _unclosed(args.log)) is not None:   # the CSVs end where it does
            print(f"mocapnav: warning: {unclosed}", file=sys.stderr)
        return 0
    if args.log_command == "identify":
        from mocapnav.analysis.identify import identify_cli

        return identify_cli(args.log)
    from mocapnav.analysis.plots import plot_log

    if args.out is not None and args.out.is_dir():   # it was written as FOLDER.png
        raise ConfigError(f"--out: {args.out} is a directory, expected a file path")
    out = plot_log(args.log, args.out)
    print(out)
    return 0


def _cmd_joystick(args: argparse.Namespace) -> int:
    import asyncio

    from mocapnav.config import load_config

    cfg = load_config(args.config)
    from mocapnav.core.pilot import help_lines
    from mocapnav.operator.joystick import joystick_problem
    from mocapnav.operator.show import show

    device = args.device or (Path(cfg.operator.joystick) if cfg.operator.joystick else None)
    if device is None:
        raise ConfigError("joystick: give a DEVICE (e.g. /dev/input/js0) or set "
                          "operator.joystick in the config")
    problem = joystick_problem(device)
    if problem is not None:
        where = ("joystick" if args.device is not None
                 else f"{args.config}: operator.joystick")
        raise ConfigError(f"{where}: {problem}")
    if args.count is not None and args.count < 1:
        raise ConfigError(f"--count: expected an integer >= 1, got {args.count}")
    mapping = cfg.operator.joystick_mapping
    for line in [*mapping.help_lines(), "keys in the dashboard:", *help_lines()]:
        print(line)
    return asyncio.run(show(device, mapping, count=args.count))


def _cmd_campaign(args: argparse.Namespace) -> int:
    from mocapnav.campaign import Campaign, LayoutOptions, parse_range, parse_seeds, run_campaign
    from mocapnav.campaign.progress import RunProgress
    from mocapnav.campaign.report import rich_table

    if args.thesis == (args.mission is not None):
        raise ConfigError("campaign: expected a MISSION or --thesis (one of the two)")
    layouts = None
    if args.layouts is not None:
        if args.layouts < 1:
            raise ConfigError(f"--layouts: expected an integer >= 1, got {args.layouts}")
        _check_seed(args.layout_seed, "--layout-seed")
        for name in ("near_m", "walker_reach_m", "keepout_m"):
            if not 0.0 <= getattr(args, name) <= 100.0:
                raise ConfigError(f"--{name.replace('_', '-')}: expected metres from 0 to "
                                  f"100, got {getattr(args, name)}")
        if not 0.0 <= args.walkers <= 1.0:
            raise ConfigError(f"--walkers: expected a probability from 0 to 1, got "
                              f"{args.walkers}")
        layouts = LayoutOptions(
            count=args.layouts, seed=args.layout_seed,
            boxes=parse_range(args.boxes, "--boxes", integer=True, hi_max=100),
            box_size_m=parse_range(args.box_size_m, "--box-size-m", lo_min=0.01, hi_max=10),
            box_yaw_deg=parse_range(args.box_yaw_deg, "--box-yaw-deg", hi_max=360),
            near_m=args.near_m, walkers=args.walkers,
            walker_speed_mps=parse_range(args.walker_speed_mps, "--walker-speed-mps",
                                         hi_max=20),
            walker_reach_m=args.walker_reach_m,
            yaw_change_deg=parse_range(args.yaw_change_deg, "--yaw-change-deg", hi_max=180),
            keepout_m=args.keepout_m, family=args.family,
            gap_m=parse_range(args.gap_m, "--gap-m", lo_min=0.01, hi_max=10))
    seeds = parse_seeds(args.seeds if args.seeds is not None else ("0" if layouts else "0-7"))
    faults = None
    if args.faults is not None:
        from mocapnav.campaign.faults import FaultOptions, parse_faults

        _check_seed(args.fault_seed, "--fault-seed")
        count, kinds = parse_faults(args.faults)
        faults = FaultOptions(count, kinds, args.fault_seed, **{
            name: parse_range(getattr(args, f"fault_{name}"), f"--fault-{name.replace('_', '-')}",
                              hi_max=600)
            for name in ("window_s", "outage_s", "reset_s", "mocap_loss_s", "forgery_s",
                         "forgery_offset_m")})
    c = Campaign(args.out, mission=args.mission,
                 thesis=_experiment_missions(args.missions) if args.thesis else None,
                 only=tuple(args.only or ()), seeds=seeds, sets=tuple(args.sets),
                 config=args.config, layouts=layouts, keep_logs=not args.no_logs,
                 faults=faults, link=args.link)
    progress = RunProgress(quiet=args.quiet)
    result = run_campaign(c, jobs=args.jobs, executor=args.executor, progress=progress,
                          plot=not args.no_plots)
    from mocapnav.ui.console import PipeConsole

    console = PipeConsole()
    console.print(rich_table(result.doc, console.width))
    d = result.doc
    print(f"campaign: {d['runs_done']} of {d['runs_planned']} runs, {d['runs_passed']} passed; "
          f"{args.out / 'campaign.md'}, {args.out / 'campaign.json'}")
    if not result.complete:
        import signal

        signum = result.stopped_by or signal.SIGINT
        print(f"mocapnav: interrupted by {signal.Signals(signum).name}: the finished runs are "
              f"written, marked incomplete", file=sys.stderr)
        return 128 + int(signum)
    return 1 if result.errors else 0


THESIS_MISSIONS = Path("missions") / "thesis"


def _experiment_missions(given: Path | None,
                         repo_root: Path = Path(__file__).resolve().parents[1]) -> Path:
    """``--missions``, else ``missions/thesis`` in the current folder, else in ``repo_root``
    (the clone mocapnav runs from); neither: say so (the missions are not in the package)."""
    if given is not None:
        if not given.is_dir():
            raise ConfigError(f"--missions: {given}: no such folder")
        return given
    repo = repo_root / THESIS_MISSIONS
    for candidate in (THESIS_MISSIONS, repo):
        if candidate.is_dir():
            return candidate
    raise ConfigError(f"experiments: the thesis's missions are not in {THESIS_MISSIONS} here nor "
                      f"in {repo}: run from the root of a mocapnav clone, or give --missions DIR "
                      f"(its missions/thesis folder)")


def _check_seed(seed: int | None, option: str = "--seed") -> None:
    """--seed obeys the rule of sim.seed in files (fly, sim and experiments alike)."""
    from mocapnav.core.checked import SEED_MAX

    if seed is not None and not 0 <= seed <= SEED_MAX:
        raise ConfigError(f"{option}: expected an integer from 0 to {SEED_MAX}, got {seed}")


def _run(args: argparse.Namespace) -> int:
    if getattr(args, "seed", None) is not None:
        _check_seed(args.seed)
    if args.command == "joystick":
        return _cmd_joystick(args)
    if args.command == "check":
        return _cmd_check(args)
    if args.command == "sim":
        return _cmd_sim(args)
    if args.command == "listen":
        return _cmd_listen(args)
    if args.command == "log":
        return _cmd_log(args)
    if args.command == "replay":
        return _cmd_replay(args)
    if args.command == "campaign":
        return _cmd_campaign(args)
    if args.command == "experiments":
        from mocapnav.analysis.experiments import run_all
        from mocapnav.config import load_config

        return run_all(_experiment_missions(args.missions), args.out,
                       load_config(args.config), args.seed, args.only,
                       flight_logs=not args.no_log)
    return _cmd_fly(args)


def _error(exc: BaseException, debug: bool) -> int:
    """The one line and exit code for ``exc`` (the first meaningful cause of a group)."""
    leaves = task_leaves(exc)
    leaf = next((e for e in leaves if isinstance(e, ConfigError)),
                next((e for e in leaves if isinstance(e, (MocapnavError, OSError))), leaves[0]))
    if isinstance(leaf, KeyboardInterrupt):
        print("mocapnav: interrupted", file=sys.stderr)
        return 130
    if debug:
        import traceback

        traceback.print_exception(exc)
    if isinstance(leaf, ConfigError):
        print(f"mocapnav: error: {leaf}", file=sys.stderr)
        return 2
    if isinstance(leaf, (MocapnavError, OSError)):   # a port in use, a file we cannot write
        print(f"mocapnav: error: {leaf}", file=sys.stderr)
        return 1
    hint = "" if debug else " (run with --debug for the traceback)"
    print(f"mocapnav: error: internal error: {type(leaf).__name__}: {leaf}{hint}",
          file=sys.stderr)
    return 1


def _warnings_to_stderr(debug: bool) -> None:
    """The links' and adapters' warnings ("no navdata from ...") reach the user as
    "mocapnav: ..." on stderr (a caller that set up logging keeps its own)."""
    import logging

    logging.basicConfig(format="mocapnav: %(message)s",
                        level=logging.DEBUG if debug else logging.WARNING)


def _one_blas_thread() -> None:
    """numpy's OpenBLAS starts a thread per core when numpy is imported, and the threads spin
    a while: about 80 ms of CPU on a 2-core machine, a tenth of a 66 s ``--fast`` hover's,
    for nothing: the daemon's matrices (the EKF's 12x12) are far below what OpenBLAS would
    share among threads. One thread unless the user's environment says otherwise (set before
    numpy is imported, which every command does lazily, and inherited by a campaign's local
    workers)."""
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


GC_PAUSED = ("fly", "check")
"""The commands that start up without the cyclic collector (runtime/start_up.py): ``check``
ends, ``fly`` turns it on again when the flight starts running; the others serve or loop
until stopped, with it."""


EXIT_STDOUT_CLOSED = 141
"""128 + SIGPIPE: the code a shell shows for a tool stopped by its reader's early close
(``yes | head``), which is what ``mocapnav ... | head`` now ends with, silently."""


def _stdout_reader_gone() -> bool:
    """Whether stdout is a pipe (or socket) whose reader has closed it: ``poll`` says POLLERR.
    False for a terminal, a file, or a stdout with no descriptor (captured in-process)."""
    import select

    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return False
    if not hasattr(select, "poll"):
        return False
    poll = select.poll()
    poll.register(fd, select.POLLOUT)
    return any(events & select.POLLERR for _, events in poll.poll(0))


def _stdout_closed(exc: BaseException) -> bool:
    """Whether ``exc`` is stdout's reader gone (``mocapnav sim | head``): a BrokenPipeError
    while stdout's reader is gone. A peer's (a MAVLink TCP link's EPIPE) with stdout still
    read is a failed run, reported as one."""
    if not any(isinstance(e, BrokenPipeError) for e in task_leaves(exc)):
        return False
    return _stdout_reader_gone()


def _quiet_stdout() -> int:
    """Stop as well-behaved Unix tools do when their reader goes (Python's docs, "Note on
    SIGPIPE"): no message, no traceback, stdout pointed at devnull so that the text still
    buffered for it is not an "Exception ignored" at exit; :data:`EXIT_STDOUT_CLOSED`."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    finally:
        os.close(devnull)
    return EXIT_STDOUT_CLOSED


def main(argv: list[str] | None = None) -> int:
    _one_blas_thread()
    start_up.pause()
    try:
        code = _main(argv)
        if sys.stdout is not None:   # here, not at exit: a reader gone would be a traceback
            sys.stdout.flush()
        return code
    except BrokenPipeError:          # that flush: stdout's reader is gone
        return _quiet_stdout()
    finally:
        start_up.resume()


def _main(argv: list[str] | None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: 2 on bad arguments, 0 on --help
        return int(e.code or 0)
    if args.command not in GC_PAUSED:
        start_up.resume()
    if args.command != "check":   # check opens no link: it starts without logging
        _warnings_to_stderr(args.debug)
    try:
        return _run(args)
    except (Exception, KeyboardInterrupt, BaseExceptionGroup) as e:  # the one error boundary
        if _stdout_closed(e):   # `mocapnav ... | head`: not an error, a reader that has enough
            return _quiet_stdout()
        return _error(e, args.debug)
