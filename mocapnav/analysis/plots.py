"""Figures in the thesis's style (matplotlib is optional: ``pip install mocapnav[plot]``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mocapnav.mission import Mission


def available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def panel_kind(name: str, m: Mission, extra: dict) -> str | None:
    """Which second panel a flight gets: hover histograms, yaw over time, the occlusion."""
    if "hover_err_w_m" in extra:
        return "hover"
    if "gap" in extra:
        return "occlusion"
    yaws = [w.yaw_w_rad for w in m.waypoints if w.yaw_w_rad is not None]
    if name.startswith("yaw") or (len(yaws) > 2 and max(yaws) - min(yaws) > np.pi):
        return "yaw"
    return None


def _is_vertical(m: Mission) -> bool:
    """A path in a vertical plane (x constant, z varying) is drawn from the side."""
    p = np.array([w.p_w_m for w in m.waypoints])
    return bool(np.ptp(p[:, 0]) < 1e-6 and np.ptp(p[:, 2]) > 0.1)


def _box(ax, ob, t: float, **kw) -> None:
    c, s = np.cos(ob.yaw_w_rad), np.sin(ob.yaw_w_rad)
    hx, hy = ob.size_m[0] / 2, ob.size_m[1] / 2
    pts = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    pos = ob.position(t)
    xy = pts @ np.array([[c, s], [-s, c]]) + np.array(pos)
    ax.fill(xy[:, 0], xy[:, 1], **kw)


def coast_spans(t_s: np.ndarray, coasting: np.ndarray) -> list[tuple[float, float]]:
    """(first, last) time of each run of consecutive coasted estimates (s), in order."""
    c = np.asarray(coasting, dtype=bool)
    if not c.any():
        return []
    edges = np.diff(np.concatenate(([False], c, [False])).astype(np.int8))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t_s[a]), float(t_s[b])) for a, b in zip(starts, ends)]


def figure(name: str, m: Mission, tr: dict[str, np.ndarray], rec: dict[str, np.ndarray],
           extra: dict, truth: bool = True):
    """One experiment figure (a matplotlib Figure). ``tr``: the flown path (t_s, p_w_m,
    yaw_w_rad, occluded): the simulator's ground truth, or with ``truth`` False the estimate
    itself (a lab flight), labelled so; ``rec``: the estimates (t_s, p_w_m, yaw_w_rad,
    coasting); ``extra``: hover errors (``hover_err_w_m``, ``hover_yaw_err_rad``) or the
    occlusion ``gap`` (t0, t1). Metres and degrees never share an axis."""
    import matplotlib.pyplot as plt

    kind = panel_kind(name, m, extra)
    panels = 1 + {None: 0, "hover": 2}.get(kind, 1)
    fig, axes = plt.subplots(1, panels, figsize=(6 * panels, 5.5), squeeze=False)
    ax = axes[0][0]
    side = _is_vertical(m)
    i, j = (1, 2) if side else (0, 1)
    labels = ("y (m)", "z (m)") if side else ("x (m)", "y (m)")
    wps = np.array([m.start_p_w_m] + [w.p_w_m for w in m.waypoints])
    ax.plot(wps[:, i], wps[:, j], "k--", lw=1, label="desired path")
    ax.plot(tr["p_w_m"][:, i], tr["p_w_m"][:, j], "b-", lw=1.2,
            label="flown (truth)" if truth else "flown (estimate)")
    occ = tr["occluded"]
    if occ.any():
        ax.plot(np.where(occ, tr["p_w_m"][:, i], np.nan), np.where(occ, tr["p_w_m"][:, j], np.nan),
                "r-", lw=3, alpha=0.6, label="occluded" if truth else "coasted")
    if not side:
        t_end = tr["t_s"][-1]
        for spec in m.obstacles:
            if spec.speed_mps > 0:
                ts = np.linspace(0, t_end, 200)
                track = np.array([spec.position(t) for t in ts])
                ax.plot(track[:, 0], track[:, 1], "-", color="orange", lw=0.8)
                for t in np.linspace(0, t_end, 6):
                    _box(ax, spec, t, color="orange", alpha=0.25)
            else:
                _box(ax, spec, 0.0, color="grey", alpha=0.6)
    ax.plot(tr["p_w_m"][0, i], tr["p_w_m"][0, j], "go", ms=8, label="start")
    ax.plot(tr["p_w_m"][-1, i], tr["p_w_m"][-1, j], "rs", ms=8, label="end")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{name}: {'side' if side else 'top-down'} view")
    more = list(axes[0][1:])
    if kind == "hover":
        ax2, ax3 = more
        err = extra["hover_err_w_m"]
        bins = np.linspace(-0.1, 0.1, 41)
        for k, lab in enumerate("xyz"):
            ax2.hist(err[:, k], bins=bins, alpha=0.5, label=f"{lab} error")
        ax2.set_xlabel("position error (m)")
        ax2.set_title("hover position error" + ("" if truth else " (estimate)"))
        yaw_deg = np.degrees(extra["hover_yaw_err_rad"])
        lim_deg = max(0.5, 1.1 * float(np.max(np.abs(yaw_deg), initial=0.0)))
        ax3.hist(yaw_deg, bins=np.linspace(-lim_deg, lim_deg, 41), alpha=0.5, color="purple",
                 label="yaw error")
        ax3.set_xlabel("yaw error (deg)")
        ax3.set_title("hover yaw error" + ("" if truth else " (estimate)"))
    elif kind == "yaw":
        ax2 = more[0]
        ax2.plot(rec["t_s"], np.degrees(rec["yaw_w_rad"]), "b.", ms=2, label="yaw estimate")
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("yaw (deg)")
        ax2.set_title("yaw over time (wraps at +-180 deg)")
    elif kind == "occlusion":
        ax2 = more[0]
        spans = (coast_spans(rec["t_s"], rec["coasting"]) if "coasting" in rec
                 else []) or [extra["gap"]]
        t0, t1 = spans[0][0], spans[-1][1]
        sel = (rec["t_s"] >= t0 - 1.0) & (rec["t_s"] <= t1 + 1.0)
        if truth:
            tsel = (tr["t_s"] >= t0 - 1.0) & (tr["t_s"] <= t1 + 1.0)
            ax2.plot(tr["t_s"][tsel], tr["p_w_m"][tsel, 1], "k-", label="truth y")
        ax2.plot(rec["t_s"][sel], rec["p_w_m"][sel, 1], "b.", ms=2, label="estimate y")
        for k, (a, b) in enumerate(spans):   # one band per run of coasted estimates
            ax2.axvspan(a, b, color="r", alpha=0.15,
                        label="coasted (prediction)" if k == 0 else None)
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("y (m)")
        ax2.set_title("prediction across the occlusion" if len(spans) == 1
                      else f"prediction across {len(spans)} coasts")
    for a in more:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    return fig


def draw(name: str, m: Mission, tr: dict[str, np.ndarray], rec: dict[str, np.ndarray],
         extra: dict, path: Path, truth: bool = True) -> None:
    """:func:`figure`, written to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = figure(name, m, tr, rec, extra, truth)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_log(log_path: Path, out: Path | None = None) -> Path:
    """The experiment figure of a flight log: the mission comes from the log's header, the
    flown path from ``/truth`` (simulated flights) or else from ``/estimate``."""
    from mocapnav.errors import ConfigError, MocapnavError

    if not available():
        raise MocapnavError("mocapnav log plot needs matplotlib: pip install mocapnav[plot]")
    import matplotlib

    matplotlib.use("Agg")
    out = figure_path(out or Path(log_path).with_suffix(".png"))   # refused before any work
    mission, tr, rec_a, extra, truth = log_arrays(log_path)
    try:
        draw(mission.name, mission, tr, rec_a, extra, out, truth=truth)
    except OSError as e:   # a folder that does not exist, a read-only place: bad input
        raise ConfigError(f"--out {out}: cannot write the figure: "
                          f"{e.strerror or e}") from None
    return out


def figure_path(out: Path) -> Path:
    """The file :func:`draw` writes for ``out``: ``out`` itself when its suffix names a format
    matplotlib writes (``.png``, ``.pdf``, ``.svg`` ...), ``out`` with ``.png`` added when it
    has none (as ``savefig`` adds it: ``--out fig`` writes ``fig.png``, so that is the path to
    print); ConfigError for any other suffix (``savefig`` raised ValueError on ``fig.v2``)."""
    import os

    from matplotlib.backend_bases import FigureCanvasBase

    from mocapnav.errors import ConfigError

    ext = os.path.splitext(out.name)[1][1:]   # savefig's own reading of a suffix
    if not ext:
        return out.with_name(out.name.rstrip(".") + ".png")
    formats = FigureCanvasBase.get_supported_filetypes()
    if ext.lower() not in formats:
        raise ConfigError(f"--out {out}: cannot write a figure as .{ext} (expected one of "
                          f"{', '.join('.' + f for f in sorted(formats))}, or no suffix for "
                          f".png)")
    return out


def log_arrays(log_path: Path) -> tuple[Mission, dict[str, np.ndarray], dict[str, np.ndarray],
                                        dict, bool]:
    """What :func:`figure` draws of a flight log: the mission, the flown path, the estimates,
    the extra panel's data, and whether the path is the ground truth (a simulated flight)
    or the estimate (a lab flight)."""
    from mocapnav.core.frames import wrap_to_pi
    from mocapnav.errors import MocapnavError
    from mocapnav.flightlog.reader import logged_run, read_log

    mission = logged_run(log_path).mission
    truth: dict[str, list] = {"t_s": [], "p_w_m": [], "yaw_w_rad": [], "occluded": []}
    est: dict[str, list] = {"t_s": [], "p_w_m": [], "yaw_w_rad": [], "coasting": []}
    phases: dict[str, float] = {}
    for rec in read_log(log_path):
        p = rec.payload
        if rec.channel == "/truth":
            truth["t_s"].append(rec.t_s)
            truth["p_w_m"].append(p["p_w_m"])
            truth["yaw_w_rad"].append(p["yaw_w_rad"])
            truth["occluded"].append(bool(p.get("occluded")))
        elif rec.channel == "/estimate":
            est["t_s"].append(rec.t_s)
            est["p_w_m"].append(p["p_w_m"])
            est["yaw_w_rad"].append(p["yaw_w_rad"])
            est["coasting"].append(bool(p.get("coasting")))
        elif rec.channel == "/event" and p["kind"].startswith("phase:"):
            phases.setdefault(p["kind"], rec.t_s)
    rec_a = {k: np.array(v) for k, v in est.items()}
    if not est["t_s"]:
        raise MocapnavError(f"{log_path}: the log has no estimates to draw")
    rec_a["p_w_m"] = rec_a["p_w_m"].reshape(-1, 3)
    if truth["t_s"]:
        tr = {k: np.array(v) for k, v in truth.items()}
        tr["p_w_m"] = tr["p_w_m"].reshape(-1, 3)
    else:   # a lab flight: the estimate is the best path there is
        tr = {"t_s": rec_a["t_s"], "p_w_m": rec_a["p_w_m"], "yaw_w_rad": rec_a["yaw_w_rad"],
              "occluded": rec_a["coasting"]}
    extra: dict = {}
    spans = coast_spans(rec_a["t_s"], rec_a["coasting"])
    if spans:
        extra["gap"] = (spans[0][0], spans[-1][1])
    elif len(mission.waypoints) == 1 and mission.waypoints[0].hold_s >= 10.0:
        wp = mission.waypoints[0]
        t0 = phases.get("phase:mission", 0.0) + 10.0
        t1 = phases.get("phase:landing", float(tr["t_s"][-1]))
        sel = (tr["t_s"] >= t0) & (tr["t_s"] <= t1)
        extra["hover_err_w_m"] = tr["p_w_m"][sel] - np.array(wp.p_w_m)
        extra["hover_yaw_err_rad"] = np.array([wrap_to_pi(y - (wp.yaw_w_rad or 0.0))
                                               for y in tr["yaw_w_rad"][sel]])
    return mission, tr, rec_a, extra, bool(truth["t_s"])
