"""``mocapnav log identify LOG``: the AR.Drone's command delay, tilt and climb time constants
and horizontal drag, fitted from one flight log, as the config block to paste.

What the log holds (docs/flight-log.md): ``/link/tx``, every AT datagram sent with its time,
``/command``, what each carried (the PCMD's tilt and climb fractions), ``/vehicle/sample``,
the drone's navdata attitude (roll + right side down, pitch + nose down) and ``/estimate``,
the filtered state (world frame ENU, velocity m/s). The model fitted is the one the latency
compensation predicts with (core/latency.py, docs/simulator.md "The model")::

    tilt(t)' = (tilt_ref(t - d) - tilt(t)) / tau_tilt     tilt_ref = -u tilt_max (pitch, roll)
    v_xy'    = R(yaw) g tan(tilt) - drag v_xy              (world; the wind is the residual)
    vz'      = (vz_ref(t - d) - vz) / tau_vz               vz_ref = u_gaz vz_max

1. ``d`` and ``tau_tilt``: least squares of the navdata tilt against the commanded tilt
   delayed by ``d`` and passed through the first-order response (a grid over ``d`` in 5 ms
   steps and ``tau`` on a log scale, refined around the best), on the stretches the drone
   flew PCMDs (not its own hover, take-off or landing);
2. ``drag``: least squares over 0.5 s windows of ``dv = int(a_tilt) dt - drag int(v) dt``,
   ``a_tilt`` from the fitted tilt model and the estimate's yaw;
3. ``tau_vz``: least squares over the same windows of ``dvz = int(vz_ref(t - d) - vz) dt /
   tau_vz``.

Goodness of fit: R^2 of each (1 - residual / variance of what is fitted). The limits the PCMD
fractions scale with (``velocity_loop.tilt_max_rad``, ``vz_max_mps``) come from the config
the log carries.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mocapnav.core.tilt import G_MPS2, TiltParams, ardrone_inputs
from mocapnav.core.types import LinkAction, LinkCommand, VelocityCommand

GRID_S = 0.005              # the fit's time grid
DELAYS_S = np.arange(0.0, 0.3001, 0.005)
# A command and the PCMD that carries it are logged at the same instant (the AR.Drone link
# runs the control step right before its cycle's send), but the two times come by different
# roads (the log's record time, the wire's own): up to this apart, a command is the send's.
SAME_INSTANT_S = 1e-6
LAGS_S = np.arange(0.0, 0.1001, 0.005)   # the estimate's velocity lag, searched
WINDOW_S = 0.5              # the drag and climb regressions' windows
SETTLE_S = 0.5              # after a non-PCMD command, this long is not the model's
MIN_FLY_S = 3.0             # at least this much PCMD flight to fit anything


class IdentifyError(ValueError):
    """The log cannot be identified from (no PCMD flight, no attitude, too short)."""


@dataclass(frozen=True)
class Identified:
    """The fitted constants and their goodness of fit."""

    command_delay_s: float
    tau_tilt_s: float
    tau_vz_s: float
    drag_per_s: float
    r2_tilt: float
    r2_horizontal: float
    r2_climb: float
    samples: int              # attitude samples the tilt fit used
    flown_s: float            # seconds of PCMD flight
    estimate_lag_s: float     # how far the estimate's velocity lags (fitted, >= 0)

    def config_block(self) -> str:
        """The YAML to paste into a config (the keys the compensation and the EKF read)."""
        return (f"latency:\n"
                f"  command_delay_s: {self.command_delay_s:.3f}\n"
                f"  tau_tilt_s: {self.tau_tilt_s:.3f}\n"
                f"  tau_vz_s: {self.tau_vz_s:.3f}\n"
                f"velocity_loop:\n"
                f"  drag_per_s: {self.drag_per_s:.3f}\n"
                f"estimator:\n"
                f"  ekf:\n"
                f"    drag_per_s: {self.drag_per_s:.3f}\n")

    def fit_line(self) -> str:
        return (f"# fit: R^2 tilt {self.r2_tilt:.3f} ({self.samples} attitude samples), "
                f"horizontal {self.r2_horizontal:.3f}, climb {self.r2_climb:.3f}; "
                f"{self.flown_s:.1f} s of PCMD flight, "
                f"estimate lag {self.estimate_lag_s * 1e3:.0f} ms")


@dataclass
class _Series:
    """The log's signals (times on the daemon's clock, s)."""

    t_cmd: np.ndarray         # PCMD send times
    fly: np.ndarray           # whether each was a progressive (tilt) command
    fwd_ref: np.ndarray       # commanded forward tilt (rad, + nose down)
    left_ref: np.ndarray      # commanded left tilt (rad, + left side down)
    vz_ref: np.ndarray        # commanded climb rate (m/s)
    t_att: np.ndarray
    fwd: np.ndarray           # navdata pitch (+ nose down), rad
    left: np.ndarray          # navdata -roll (+ left side down), rad
    t_est: np.ndarray
    v_w: np.ndarray           # (n, 3) m/s
    yaw: np.ndarray           # rad


def read_series(path: Path, tilt: TiltParams) -> _Series:
    """The PCMDs, the attitude and the estimates of the log at ``path``. The PCMD each AT
    datagram carried is the one the link built from the newest ``/command`` before it
    (:func:`~mocapnav.core.tilt.ardrone_inputs`, as the link's session does)."""
    from mocapnav.flightlog.reader import read_log

    commands: list[tuple[float, LinkCommand]] = []
    sends: list[float] = []
    att: list[tuple[float, float, float]] = []
    est: list[tuple[float, float, float, float, float]] = []
    for r in read_log(path):
        p = r.payload
        if r.channel == "/link/tx" and p.get("protocol") == "ardrone":
            sends.append(float(p.get("t_wire_s", r.t_s)))
        elif r.channel == "/command":
            c = _command_of(p)
            if c is not None:
                commands.append((r.t_s, c))
        elif r.channel == "/vehicle/sample":
            rpy = p.get("roll_pitch_yaw_rad")
            if isinstance(rpy, list) and len(rpy) == 3 and None not in rpy:
                att.append((float(p.get("t_rx_s") or r.t_s), float(rpy[1]), -float(rpy[0])))
        elif r.channel == "/estimate" and not p.get("coasting", False):
            v = p.get("v_w_mps")
            if isinstance(v, list) and len(v) == 3 and None not in v:
                est.append((r.t_s, float(v[0]), float(v[1]), float(v[2]),
                            float(p.get("yaw_w_rad", 0.0))))
    if not sends or not commands:
        raise IdentifyError("no AR.Drone PCMD in the log (/link/tx and /command of an AR.Drone "
                            "flight flown with the wire codecs are needed)")
    if not att:
        raise IdentifyError("no /vehicle/sample with an attitude")
    if len(est) < 10:
        raise IdentifyError("fewer than 10 /estimate records")
    commands.sort(key=lambda tc: tc[0])
    t_commands = [t for t, _ in commands]
    cmd = []
    for t in sorted(sends):
        i = bisect.bisect_right(t_commands, t + SAME_INSTANT_S) - 1
        if i < 0:
            continue
        u = ardrone_inputs(commands[i][1], tilt).tilt
        cmd.append((t, not u.hover, -u.pitch_cmd_norm * tilt.tilt_max_rad,
                    -u.roll_cmd_norm * tilt.tilt_max_rad, u.gaz_cmd_norm * tilt.vz_max_mps))
    if not cmd:
        raise IdentifyError("no AT datagram after the first /command")
    c, a, e = np.array(cmd, dtype=float), np.array(att), np.array(est)
    return _Series(c[:, 0], c[:, 1] > 0.5, c[:, 2], c[:, 3], c[:, 4], a[:, 0], a[:, 1], a[:, 2],
                   e[:, 0], e[:, 1:4], e[:, 4])


def _command_of(p: dict) -> LinkCommand | None:
    """A ``/command`` payload as the LinkCommand it logged (None: not one)."""
    try:
        action = LinkAction(p["action"])
        vx, vy, vz = (float(c) for c in p["v_b_mps"])
        est = p.get("v_b_est_mps")
        v_est = None if est is None else tuple(float(c) for c in est)
        return LinkCommand(action, VelocityCommand((vx, vy, vz), float(p["yaw_rate_radps"])),
                           v_est, float(p.get("yaw_w_rad", 0.0)))  # type: ignore[arg-type]
    except (KeyError, TypeError, ValueError):
        return None


def _held(t_cmd: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The command in effect at each ``t`` (zero-order hold; the first before any)."""
    i = np.clip(np.searchsorted(t_cmd, t, side="right") - 1, 0, len(t_cmd) - 1)
    return values[i]


def _first_order(ref: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
    """Exact first-order response to ``ref`` held over steps of ``h``, one row per ``tau``,
    starting at ``ref[0]``."""
    from scipy.signal import lfilter

    out = np.empty((len(tau), len(ref)))
    for k, tk in enumerate(tau):
        e = math.exp(-h / tk)
        y, _ = lfilter([1.0 - e], [1.0, -e], ref, zi=[e * ref[0]])
        out[k] = y
    return out


def _r2(resid: np.ndarray, y: np.ndarray) -> float:
    var = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum(resid ** 2)) / var if var > 0.0 else 0.0


def identify(series: _Series) -> Identified:
    """Fit the model (module doc) to ``series``."""
    s = series
    t0, t1 = s.t_cmd[0], s.t_cmd[-1]
    grid = np.arange(t0, t1, GRID_S)
    fly_grid = _held(s.t_cmd, s.fly.astype(float), grid) > 0.5
    # the model holds SETTLE_S after the last non-PCMD command (the drone's own loops before)
    last_other = np.maximum.accumulate(np.where(~fly_grid, grid, -np.inf))
    flown_s = float(np.count_nonzero(fly_grid)) * GRID_S
    if flown_s < MIN_FLY_S:
        raise IdentifyError(f"only {flown_s:.1f} s of PCMD flight (at least {MIN_FLY_S:g} s "
                            f"needed)")
    taus = np.geomspace(0.02, 1.0, 40)
    best = (math.inf, 0.0, 0.0)
    att_sel = (s.t_att > t0) & (s.t_att < t1)
    t_att = s.t_att[att_sel]
    meas = np.concatenate([s.fwd[att_sel], s.left[att_sel]])
    delays = DELAYS_S
    for _ in range(2):                  # a coarse grid, then a fine one around its best
        for d in delays:
            ok = np.interp(t_att, grid, (grid - last_other > SETTLE_S + d).astype(float)) > 0.999
            if np.count_nonzero(ok) < 10:
                continue
            refs = [_held(s.t_cmd, r, grid - d) for r in (s.fwd_ref, s.left_ref)]
            sims = [_first_order(r, taus, GRID_S) for r in refs]
            for k, tau in enumerate(taus):
                pred = np.concatenate([np.interp(t_att, grid, sim[k]) for sim in sims])
                m2 = np.concatenate([ok, ok])
                sse = float(np.sum((pred[m2] - meas[m2]) ** 2)) / np.count_nonzero(m2)
                if sse < best[0]:
                    best = (sse, float(d), float(tau))
        taus = np.geomspace(best[2] / 1.3, best[2] * 1.3, 25)
        delays = np.clip(np.arange(best[1] - 0.005, best[1] + 0.0051, 0.001), 0.0, None)
    _, d, tau_tilt = best
    ok = np.interp(t_att, grid, (grid - last_other > SETTLE_S + d).astype(float)) > 0.999
    refs = [_held(s.t_cmd, r, grid - d) for r in (s.fwd_ref, s.left_ref)]
    model_tilt = [_first_order(r, np.array([tau_tilt]), GRID_S)[0] for r in refs]
    pred = np.concatenate([np.interp(t_att[ok], grid, m) for m in model_tilt])
    y = np.concatenate([s.fwd[att_sel][ok], s.left[att_sel][ok]])
    r2_tilt = _r2(pred - y, y)
    # drag and the climb: windows of WINDOW_S inside the modelled stretches
    usable = grid - last_other > SETTLE_S + d
    fits = [_regress(s, grid, usable, d, model_tilt, lag) for lag in LAGS_S]
    best_fit = max(fits, key=lambda f: f[1])
    drag, r2_h, inv_tau, r2_c, lag = best_fit
    if not inv_tau > 0.0:
        raise IdentifyError("the climb rate does not follow the commanded one (no climb in "
                            "the log?)")
    return Identified(d, tau_tilt, 1.0 / inv_tau, drag, r2_tilt, r2_h, r2_c,
                      int(np.count_nonzero(ok)), flown_s, lag)


def _regress(s: _Series, grid: np.ndarray, usable: np.ndarray, d: float,
             model_tilt: list[np.ndarray], lag: float
             ) -> tuple[float, float, float, float, float]:
    """The drag and climb regressions with the estimate read ``lag`` later (its filter's
    lag): (drag, R^2, 1 / tau_vz, R^2, lag)."""
    v = np.column_stack([np.interp(grid + lag, s.t_est, s.v_w[:, k]) for k in range(3)])
    yaw = np.interp(grid, s.t_est, np.unwrap(s.yaw))
    afx, afy = G_MPS2 * np.tan(model_tilt[0]), G_MPS2 * np.tan(model_tilt[1])
    ax = np.cos(yaw) * afx - np.sin(yaw) * afy
    ay = np.sin(yaw) * afx + np.cos(yaw) * afy
    vz_ref = _held(s.t_cmd, s.vz_ref, grid - d)
    n = int(round(WINDOW_S / GRID_S))
    dv, ia, iv, dvz, ivz = [], [], [], [], []
    for i in range(0, len(grid) - n, n):
        if not usable[i:i + n + 1].all():
            continue
        sl = slice(i, i + n)
        for a, k in ((ax, 0), (ay, 1)):
            dv.append(v[i + n, k] - v[i, k])
            ia.append(float(np.sum(a[sl])) * GRID_S)
            iv.append(float(np.sum(v[sl, k])) * GRID_S)
        dvz.append(v[i + n, 2] - v[i, 2])
        ivz.append(float(np.sum(vz_ref[sl] - v[sl, 2])) * GRID_S)
    if len(dvz) < 4:
        raise IdentifyError("too few stretches of PCMD flight to fit the drag and the climb")
    dv_a, ia_a, iv_a = np.array(dv), np.array(ia), np.array(iv)
    drag = float(np.sum((ia_a - dv_a) * iv_a) / np.sum(iv_a * iv_a))   # dv = ia - drag iv
    r2_h = _r2(ia_a - drag * iv_a - dv_a, dv_a)
    dvz_a, ivz_a = np.array(dvz), np.array(ivz)
    inv_tau = float(np.sum(dvz_a * ivz_a) / np.sum(ivz_a * ivz_a))     # dvz = ivz / tau_vz
    r2_c = _r2(inv_tau * ivz_a - dvz_a, dvz_a)
    return drag, r2_h, inv_tau, r2_c, lag


def identify_log(path: Path, tilt: TiltParams | None = None) -> Identified:
    """Identify from the log at ``path``; ``tilt`` the limits the PCMDs scale with (None: the
    config the log carries, else the defaults). IdentifyError, or the reader's errors, on a
    log that cannot be read or fitted."""
    if tilt is None:
        tilt = _logged_tilt(path)
    return identify(read_series(path, tilt))


def _logged_tilt(path: Path) -> TiltParams:
    """The ``velocity_loop`` the log flew with (the defaults when it carries no config)."""
    from mocapnav.flightlog.reader import LogReadError, logged_run

    try:
        return logged_run(path).config.velocity_loop
    except LogReadError:
        return TiltParams()


def identify_cli(path: Path) -> int:
    """``mocapnav log identify LOG``: the block and the fit line on stdout, 0; a log that
    cannot be read or fitted is bad input (ConfigError: exit 2, one line)."""
    from mocapnav.errors import ConfigError, MocapnavError

    if not path.is_file():
        raise ConfigError(f"log identify: {path}: no such file")
    try:
        result = identify_log(path)
    except IdentifyError as e:
        raise ConfigError(f"log identify: {path}: {e}") from None
    except (MocapnavError, OSError) as e:      # the reader's: they name the file
        raise ConfigError(f"log identify: {e}") from None
    print(result.config_block(), end="")
    print(result.fit_line())
    return 0
