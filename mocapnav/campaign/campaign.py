"""A campaign: which runs (a mission or the thesis suite, generated layouts, seeds, override
sets), flown by an executor, reported in one directory.

:func:`plan` checks everything first (missions, every override set, the layouts), so that a
bad key or value is refused before anything flies; :func:`run_campaign` flies the plan and
writes the report, also when Ctrl-C cut it short (marked incomplete).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from mocapnav.analysis.experiments import JUDGES
from mocapnav.campaign import executors, report
from mocapnav.campaign.families import draws_walkers, generate
from mocapnav.campaign.faults import FaultOptions, draw
from mocapnav.campaign.layouts import LayoutOptions, document, write
from mocapnav.campaign.overrides import OverrideSet, parse_sets
from mocapnav.campaign.ranges import format_seeds
from mocapnav.campaign.runner import RunOutcome, RunSpec
from mocapnav.config import Config, load_config, read_yaml
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission

SIMULATED_LINKS = ("ardrone", "mavlink")
"""``--link``: the simulated vehicle's protocols a campaign can fly (the flavour of a MAVLink
vehicle is ``link.mavlink.flavour``: px4 or ardupilot)."""

PLOT_NOTE = "Distribution plots need matplotlib: `pip install 'mocapnav[plot]'`."


@dataclass(frozen=True)
class Campaign:
    """What to fly: ``mission`` (a file), or ``thesis`` (the suite's directory, ``only`` some
    of its experiments by name); ``layouts``: a generated family around the mission; ``sets``:
    ``--set`` options (their cartesian product) over the ``config`` file (None: defaults)."""

    out: Path
    mission: Path | None = None
    thesis: Path | None = None
    only: tuple[str, ...] = ()
    seeds: tuple[int, ...] = (0,)
    sets: tuple[str, ...] = ()
    config: Path | None = None
    layouts: LayoutOptions | None = None
    keep_logs: bool = True
    faults: FaultOptions | None = None   # a fault campaign: each run judged on its safety
    link: str = "ardrone"                # the simulated vehicle's link (ardrone, mavlink)


@dataclass
class Plan:
    specs: list[RunSpec]
    definition: dict


@dataclass
class CampaignResult:
    doc: dict
    out: Path
    pngs: list[Path] = field(default_factory=list)
    stopped_by: int | None = None   # the signal that cut it short (SIGINT, SIGTERM, SIGHUP)

    @property
    def complete(self) -> bool:
        return bool(self.doc["complete"])

    @property
    def errors(self) -> int:
        """Runs that crashed (not flights that failed: those are results)."""
        return sum(1 for r in self.doc["runs"] if r["reason"] == "error")


def _w(n: int) -> int:
    return len(str(max(n, 0)))


def _entries(c: Campaign, base) -> list[tuple[str, str, Path, str | None, bool]]:
    """(group, key, path, judge, generated) per mission to fly, in order."""
    if (c.thesis is None) == (c.mission is None):
        raise ConfigError("campaign: expected a MISSION or --thesis (one of the two)")
    if c.thesis is not None:
        if c.layouts is not None:
            raise ConfigError("--layouts: generated layouts go around one MISSION, not "
                              "--thesis")
        names = list(c.only) or list(JUDGES)
        missing = [n for n in names if not (c.thesis / f"{n}.yaml").is_file()]
        if missing:
            raise ConfigError(f"--only: no mission {', '.join(missing)} in {c.thesis} "
                              f"(expected some of: {', '.join(JUDGES)})")
        return [(n, n, c.thesis / f"{n}.yaml", n, False) for n in names]
    if c.only:
        raise ConfigError("--only: names experiments of --thesis")
    key = c.mission.stem
    judge = key if key in JUDGES else None
    if c.layouts is None:
        load_mission(c.mission, base)
        return [(key, key, c.mission, judge, False)]
    opts = c.layouts
    mission = load_mission(c.mission, base)
    w = max(3, _w(opts.count - 1))
    out = []
    for i in range(opts.count):
        name = f"layout_{i:0{w}d}"
        path = c.out / "layouts" / f"{name}.yaml"
        lay = generate(mission, base, opts, i)
        write(path, document(mission, lay, f"{mission.name}-{name}"),
              f"layout {i} of {opts.count} around {c.mission.as_posix()} (layout seed "
              f"{opts.seed}), written by mocapnav campaign: fly it alone with "
              f"mocapnav fly {path.as_posix()} --fast --seed S")
        out.append((key, name, path, None, True))
    return out


def _clear(out: Path) -> None:
    """Remove what an earlier campaign wrote into ``out`` (its files only)."""
    for sub, pattern in (("logs", "*.mcap"), ("plots", "*.png"), ("layouts", "layout_*.yaml"),
                         ("configs", "set_*.yaml")):
        d = out / sub
        if d.is_dir():
            for p in d.glob(pattern):
                p.unlink()


def _merged(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _check_walker_speed(opts: LayoutOptions, cfgs: list[Config],
                        sets: tuple[OverrideSet, ...]) -> None:
    """A walker may be no faster than the drone flees (the mission rule of
    ``avoidance.out_max_mps``, in every override set): said of ``--walker-speed-mps`` before a
    layout is drawn, rather than of a generated file."""
    if not draws_walkers(opts):
        return
    k = min(range(len(cfgs)), key=lambda i: cfgs[i].avoidance.out_max_mps)
    fastest = cfgs[k].avoidance.out_max_mps
    if opts.walker_speed_mps[1] > fastest:
        raise ConfigError(f"--walker-speed-mps: expected at most {fastest:g} m/s, the fastest "
                          f"the drone flees (avoidance.out_max_mps"
                          + (f" with --set {sets[k].label()}" if sets else "")
                          + f"), got {opts.walker_speed_mps[1]:g}")


def plan(c: Campaign) -> Plan:
    """Every run of ``c``, checked (ConfigError before anything flies); writes the generated
    layouts (``out/layouts/layout_NNN.yaml``) and each override set's config
    (``out/configs/set_N.yaml``: the config file with the set's keys)."""
    if not c.seeds:
        raise ConfigError("--seeds: expected at least one seed")
    if c.link not in SIMULATED_LINKS:
        raise ConfigError(f"--link: expected one of {', '.join(SIMULATED_LINKS)}, got "
                          f"{c.link!r}")
    base = load_config(c.config)
    sets: tuple[OverrideSet, ...] = parse_sets(list(c.sets), base)
    cfgs = [s.apply(base) for s in sets] or [base]
    if c.layouts is not None:   # before the folder is cleared of an earlier campaign
        _check_walker_speed(c.layouts, cfgs, sets)
    try:
        c.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"--out: {c.out}: cannot make the folder ({e.strerror})") from None
    _clear(c.out)
    entries = _entries(c, base)
    set_files: list[Path | None] = [c.config]
    if sets:
        import yaml

        user = (read_yaml(c.config) or {}) if c.config is not None else {}
        (c.out / "configs").mkdir(exist_ok=True)
        ws = _w(len(sets) - 1)
        set_files = []
        for k, s in enumerate(sets):
            p = c.out / "configs" / f"set_{k:0{ws}d}.yaml"
            p.write_text(f"# --set {s.label()}" + (f" over {c.config.as_posix()}" if c.config
                                                     else "") + "\n"
                         + yaml.safe_dump(_merged(user, s.nested()), sort_keys=False),
                         encoding="utf-8")
            set_files.append(p)
    wseed = _w(max(c.seeds))
    specs = []
    for group, key, path, judge, generated in entries:
        for k, cfg in enumerate(cfgs):
            try:
                mission = load_mission(path, cfg)
            except ConfigError as e:
                if not generated:
                    raise
                raise ConfigError(f"--layouts: the generated {key} cannot be flown"
                                  + (f" with --set {sets[k].label()}" if sets else "")
                                  + f": {e}") from None
            for seed in c.seeds:
                rid = f"{key}-o{k:0{_w(len(cfgs) - 1)}d}" if sets else key
                rid += f"-s{seed:0{wseed}d}"
                cmd = f"mocapnav fly {_named(path, c.out)} --fast --seed {seed}"
                if c.link != "ardrone":
                    cmd += f" --link {c.link}"
                conf = set_files[k if sets else 0]
                faults: tuple = ()
                if c.faults is not None:   # fly it again: the campaign of this run alone
                    faults = draw(c.faults, f"{key}|{seed}")
                    cmd = (f"mocapnav campaign {_named(path, c.out)} --seeds {seed} --faults "
                           f"{c.faults.spec} --fault-seed {c.faults.seed}"
                           + _fault_ranges(c.faults) + " --out NEW_DIR")
                if conf is not None:
                    cmd += f" --config {_named(conf, c.out)}"
                meta = {"group": group, "set": k if sets else None,
                        "layout": path.relative_to(c.out).as_posix() if generated else None,
                        "command": cmd}
                specs.append(RunSpec(rid, mission, cfg, seed, judge, c.keep_logs, meta,
                                     faults, c.link))
    specs.sort(key=lambda s: s.run_id)
    if len({s.run_id for s in specs}) != len(specs):
        raise ConfigError("campaign: two runs share an id (two missions of the same name?)")
    what = (f"the thesis suite ({c.thesis.as_posix()}"
            + (f": {', '.join(c.only)})" if c.only else ")") if c.thesis is not None
            else c.mission.as_posix() + (f", {c.layouts.count} generated layouts"
                                         if c.layouts else ""))
    definition = {"what": what,
                  "mission": None if c.mission is None else c.mission.as_posix(),
                  "thesis": None if c.thesis is None else c.thesis.as_posix(),
                  "only": list(c.only), "seeds": format_seeds(c.seeds),
                  "config": None if c.config is None else c.config.as_posix(),
                  "sets": [{"label": s.label(), "values": s.as_dict()} for s in sets],
                  "layouts": None if c.layouts is None else c.layouts.as_dict()}
    if c.link != "ardrone":
        definition["link"] = c.link
    if c.faults is not None:
        definition["faults"] = c.faults.as_dict()
    return Plan(specs, definition)


def _named(path: Path, out: Path) -> str:
    """``path`` as a run's command in campaign.json names it: a file the campaign wrote (a
    layout, an override set) as ``DIR/...``, DIR standing for the campaign's folder, so that
    the same campaign writes the same bytes into any folder; the user's own files as given."""
    try:
        return "DIR/" + path.relative_to(out).as_posix()
    except ValueError:
        return path.as_posix()


def _fault_ranges(f: FaultOptions) -> str:
    """The fault options that differ from the defaults, as the CLI writes them."""
    d = FaultOptions()
    out = ""
    for name in ("window_s", "outage_s", "reset_s", "mocap_loss_s", "forgery_s",
                 "forgery_offset_m"):
        if getattr(f, name) != getattr(d, name):
            a, b = getattr(f, name)
            out += f" --fault-{name.replace('_', '-')} {a:g}-{b:g}"
    return out


class Progress(Protocol):
    def start(self, total: int) -> None: ...
    def advance(self, row: dict) -> None: ...
    def stop(self) -> None: ...


def run_campaign(c: Campaign, jobs: int | None = None, executor: str = "local",
                 progress: Progress | None = None, plot: bool = True) -> CampaignResult:
    """Plan and fly ``c``, then write ``out/campaign.json``, ``campaign.md``, the plots and
    the failing runs' flight logs (``out/logs/ID.mcap``). ``executor``: "local" (``jobs``
    processes, default the local cores; 1: in this process) or ``dask://HOST[:PORT]``.
    ``progress`` sees the number of runs, then each finished run's row. Ctrl-C, SIGTERM or
    SIGHUP: the finished runs are written, marked incomplete (``result.complete`` is False,
    ``result.stopped_by`` the signal)."""
    address = client = None
    if executor != "local":
        address = executors.dask_address(executor)
        executors.check_dask()
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs: expected an integer >= 1, got {jobs}")
    if address is not None:     # before the folder is cleared: a cluster down loses nothing
        client = executors.connect_dask(address)
    try:
        p = plan(c)
    except BaseException:
        if client is not None:
            client.close()
        raise
    rows: list[dict] = []

    def done(o: RunOutcome) -> None:
        row = o.row
        if o.log is not None:
            (c.out / "logs").mkdir(exist_ok=True)
            (c.out / "logs" / f"{row['id']}.mcap").write_bytes(o.log)
            row["log"] = f"logs/{row['id']}.mcap"
        rows.append(row)
        if progress is not None:
            progress.advance(row)

    stopped_by = None
    if progress is not None:
        progress.start(len(p.specs))
    try:
        n = min(jobs or executors.default_jobs(), len(p.specs))
        with executors.stopping_on_signals(address is not None or n > 1) as stop:
            if client is not None:
                executors.run_dask(p.specs, client, done)
            elif n <= 1:
                executors.run_serial(p.specs, done, stop)
            else:
                executors.run_pool(p.specs, n, done)
    except executors.Interrupted as exc:
        stopped_by = exc.signum
    finally:
        if progress is not None:
            progress.stop()
    result = write_report(c.out, p, rows, stopped_by is None, plot)
    result.stopped_by = stopped_by
    return result


def write_report(out: Path, p: Plan, rows: list[dict], complete: bool,
                 plot: bool = True) -> CampaignResult:
    doc = report.document(p.definition, rows, len(p.specs), complete)
    doc = report.clean(doc)
    pngs = report.draw(doc, out) if plot else []
    note = None if pngs or not plot else PLOT_NOTE
    (out / "campaign.json").write_text(report.json_text(doc), encoding="utf-8")
    (out / "campaign.md").write_text(report.markdown(doc, pngs, note), encoding="utf-8")
    return CampaignResult(doc, out, pngs)
