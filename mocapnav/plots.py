"""Figures in the thesis's style (matplotlib is optional: ``pip install mocapnav[plot]``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mocapnav.runtime.session import truth_arrays

if TYPE_CHECKING:
    from mocapnav.experiments import Outcome


def available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def draw_all(outcomes: list[Outcome], out: Path) -> dict[str, Path]:
    """One PNG per experiment; {} without matplotlib."""
    if not available():
        return {}
    import matplotlib

    matplotlib.use("Agg")
    paths = {}
    for o in outcomes:
        p = out / f"{o.name}.png"
        draw(o, p)
        paths[o.name] = p
    return paths


def _box(ax, ob, t: float, **kw) -> None:
    c, s = np.cos(ob.yaw_w_rad), np.sin(ob.yaw_w_rad)
    hx, hy = ob.size_m[0] / 2, ob.size_m[1] / 2
    pts = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
    pos = ob.position(t)
    xy = pts @ np.array([[c, s], [-s, c]]) + np.array(pos)
    ax.fill(xy[:, 0], xy[:, 1], **kw)


def draw(o: Outcome, path: Path) -> None:
    import matplotlib.pyplot as plt

    tr = truth_arrays(o.result.sim)
    rec = o.rec.arrays()
    m = o.mission
    extra_panel = o.name in ("hover_60s", "yaw_360", "occlusion_2s")
    fig, axes = plt.subplots(1, 2 if extra_panel else 1, figsize=(12 if extra_panel else 6, 5.5))
    ax = axes[0] if extra_panel else axes
    side = o.name == "square_yz"
    i, j = (1, 2) if side else (0, 1)
    labels = ("y (m)", "z (m)") if side else ("x (m)", "y (m)")
    wps = np.array([m.start_p_w_m] + [w.p_w_m for w in m.waypoints])
    ax.plot(wps[:, i], wps[:, j], "k--", lw=1, label="desired path")
    ax.plot(tr["p_w_m"][:, i], tr["p_w_m"][:, j], "b-", lw=1.2, label="flown (truth)")
    occ = tr["occluded"]
    if occ.any():
        ax.plot(np.where(occ, tr["p_w_m"][:, i], np.nan), np.where(occ, tr["p_w_m"][:, j], np.nan),
                "r-", lw=3, alpha=0.6, label="occluded")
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
    ax.set_title(f"{o.name}: {'side' if side else 'top-down'} view")
    if extra_panel:
        ax2 = axes[1]
        if o.name == "hover_60s" and "hover_err_w_m" in o.extra:
            err = o.extra["hover_err_w_m"]
            bins = np.linspace(-0.1, 0.1, 41)
            for k, lab in enumerate("xyz"):
                ax2.hist(err[:, k], bins=bins, alpha=0.5, label=f"{lab} error (m)")
            ax2.hist(o.extra["hover_yaw_err_rad"], bins=bins, alpha=0.5, label="yaw error (rad)")
            ax2.set_xlabel("error")
            ax2.set_title("hover error histograms")
        elif o.name == "yaw_360":
            ax2.plot(rec["t_s"], np.degrees(rec["yaw_w_rad"]), "b.", ms=2, label="yaw estimate")
            ax2.set_xlabel("t (s)")
            ax2.set_ylabel("yaw (deg)")
            ax2.set_title("yaw over time (wraps at +-180 deg)")
        elif o.name == "occlusion_2s" and "gap" in o.extra:
            t0, t1 = o.extra["gap"]
            sel = (rec["t_s"] >= t0 - 1.0) & (rec["t_s"] <= t1 + 1.0)
            tsel = (tr["t_s"] >= t0 - 1.0) & (tr["t_s"] <= t1 + 1.0)
            ax2.plot(tr["t_s"][tsel], tr["p_w_m"][tsel, 1], "k-", label="truth y")
            ax2.plot(rec["t_s"][sel], rec["p_w_m"][sel, 1], "b.", ms=2, label="estimate y")
            ax2.axvspan(t0, t1, color="r", alpha=0.15, label="gap (prediction)")
            ax2.set_xlabel("t (s)")
            ax2.set_ylabel("y (m)")
            ax2.set_title("prediction across the occlusion")
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_log(log_path: Path, out: Path | None = None) -> Path:
    """A flight log's figure: top-down view of the flown path (truth when simulated, else the
    estimate), the setpoints, obstacle positions, occlusions (coasting stretches)."""
    from mocapnav.errors import MocapnavError
    from mocapnav.logtools import log_header, read_log

    if not available():
        raise MocapnavError("mocapnav log plot needs matplotlib: pip install mocapnav[plot]")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth, est, coast, sps, obst = [], [], [], [], {}
    for rec in read_log(log_path):
        p = rec.payload
        if rec.channel == "/truth":
            truth.append(p["p_w_m"])
        elif rec.channel == "/estimate":
            est.append(p["p_w_m"])
            coast.append(bool(p.get("coasting")))
        elif rec.channel == "/setpoint":
            sps.append(p["p_w_m"])
        elif rec.channel == "/mocap/frame":
            for b in p.get("bodies", []):
                obst.setdefault(b["name"], []).append(b["p_w_m"])
    header = log_header(log_path)
    drone = (header.get("config") or {}).get("drone", {}).get("rigid_body", "drone")
    fig, ax = plt.subplots(figsize=(6, 5.5))
    if sps:
        s = np.array(sps)
        ax.plot(s[:, 0], s[:, 1], "k--", lw=1, label="setpoints")
    if truth:
        t = np.array(truth)
        ax.plot(t[:, 0], t[:, 1], "b-", lw=1.2, label="flown (truth)")
    if est:
        e = np.array(est)
        c = np.array(coast)
        ax.plot(e[:, 0], e[:, 1], "c-", lw=0.8, alpha=0.7, label="estimate")
        if c.any():
            ax.plot(np.where(c, e[:, 0], np.nan), np.where(c, e[:, 1], np.nan), "r-", lw=3,
                    alpha=0.6, label="coasting (occluded)")
        ax.plot(e[0, 0], e[0, 1], "go", ms=8, label="start")
        ax.plot(e[-1, 0], e[-1, 1], "rs", ms=8, label="end")
    for name, pts in obst.items():
        if name == drone:
            continue
        q = np.array(pts)
        ax.plot(q[:, 0], q[:, 1], ".", color="orange", ms=2)
        ax.annotate(name, q[-1, :2])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(Path(log_path).name)
    out = out or Path(log_path).with_suffix(".png")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
