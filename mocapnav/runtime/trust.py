"""Is the mocap stream to be trusted, judged on every frame the flight reads: the pure checks
of core/consistency.py (frame order, re-anchoring), core/stream_rate.py (declared against
observed rate) and core/stream_clock.py (the frames' own time stamps) fed from the source,
and core/agreement.py (the mocap's motion against the vehicle's own velocity, and its position
where the link reports one: MAVLink) fed from the estimates and the link's status. A finding
is a ``mocap_conflict`` sentence for the flight to land on; a frame whose stamp went back or
jumped is refused and counted (``pose:clock``); a re-anchoring is a warning in the event log,
never silent; while the mocap is in doubt the geofence is judged on the dead-reckoned
position too (docs/safety.md, "Forged mocap frames")."""

from __future__ import annotations

import dataclasses
from collections import Counter

from mocapnav.config import Config
from mocapnav.core.agreement import MotionAgreement
from mocapnav.core.consistency import MocapConsistency
from mocapnav.core.events import Event, EventKind
from mocapnav.core.geofence import Geofence
from mocapnav.core.stream_clock import SourceClock
from mocapnav.core.stream_rate import FrameRateWatch
from mocapnav.core.supervisor import ExitReason, Phase, Supervisor
from mocapnav.core.types import Estimate, MocapFrame
from mocapnav.interfaces import MocapSource, VehicleStatus

JUDGED = (Phase.MISSION, Phase.HOLD)   # the motion is compared here (not climbing, landing)
BACKLOG_DELAY_S = 0.3    # no frame read for this long, then one this late: the daemon stalled
BACKLOG_MEMORY_S = 1.0   # a re-anchor within this long after such a stall is the stall's
IN_AIR = (Phase.TAKEOFF, Phase.MISSION, Phase.HOLD)   # where a re-anchored pose is a conflict
RETIME_DELAY_S = 0.01    # a frame this much later than its stamp says: timed by its stamp
# motion()'s reasons, read once a frame: an Enum member read through its class costs about
# 100 ns on Python 3.11 (5 ns as a module's name)
_MOCAP_CONFLICT = ExitReason.MOCAP_CONFLICT
_GEOFENCE_BREACH = ExitReason.GEOFENCE_BREACH


class MocapTrust:
    """The checks on ``source``'s stream of the drone's body (``cfg.drone.rigid_body``) at the
    configured rate (``mocap.expected_rate_hz``; 0: the server's declared rate, else the one
    measured); refusals counted in ``rejected``, warnings appended to ``supervisor``'s events
    and its phase read (what is judged when)."""

    def __init__(self, source: MocapSource, cfg: Config, rejected: Counter[str],
                 supervisor: Supervisor) -> None:
        self.source, self.body = source, cfg.drone.rigid_body
        self.rejected, self.supervisor = rejected, supervisor
        self.reset_after = cfg.estimator.reset_after_rejections
        self.order = MocapConsistency()
        self.rate = FrameRateWatch()
        self.rate.declare(cfg.mocap.expected_rate_hz)
        self.clock = SourceClock()
        self.refused = False    # the last frame's stamp went back or jumped: not to be fused
        self.timed: MocapFrame | None = None   # the last frame, at its capture time (frame)
        self.retimed = 0        # frames read late, timed by their own stamps
        self.agreement = MotionAgreement()
        self.fence = Geofence(cfg.geofence) if cfg.geofence.enabled else None
        self._seen: tuple[Estimate | None, float | None] = (None, None)
        self._backlog_s: float | None = None   # when a frame last arrived as a backlog's
        self._now_s = 0.0                        # when the last frame was read
        self._read_s = float("inf")              # ... and the drone's last stamped one

    def frame(self, raw: MocapFrame, now_s: float) -> str | None:
        """One frame as the source delivered it, read at ``now_s`` (the daemon's clock): the
        conflict it shows, or None. Sets :attr:`refused` and :attr:`timed`: the frame, or,
        its stamp accepted and its source's capture time more than ``RETIME_DELAY_S`` later
        than the one its stamp says (a backlog read after the daemon's own stall), the frame
        at its stamp's capture time (core/stream_clock.py), so the estimator sees old frames
        at their real times, not a jump."""
        self._now_s = now_s
        self.timed = raw
        source, rate_watch, t_s, t_source_s = self.source, self.rate, raw.t_s, raw.t_source_s
        rate_watch.declare(getattr(source, "declared_rate_hz", None))
        order = self.order.frame(t_s, raw.frame_number)
        rate = rate_watch.sample(now_s, source.stats.frames)
        self.refused, clock = False, None
        # the drone's own stamps (a VRPN frame is one body's report, on that body's clock)
        if t_source_s is not None and raw.body(self.body) is not None:
            stamps = self.clock
            verdict = stamps.frame(now_s, t_source_s, t_s)
            t = None if verdict.refused else stamps.capture_s(t_source_s)
            if t is not None and t_s - t > RETIME_DELAY_S:
                self.timed = dataclasses.replace(raw, t_s=t)
                self.retimed += 1
            # the daemon's own stall: it read nothing for a while, and what it reads now is
            # late, its stamps forward (a forger's go back or jump; an occlusion's are on time)
            clean = not verdict.refused or (verdict.why or "").startswith("arrived")
            if (clean and stamps.delay_s > BACKLOG_DELAY_S
                    and now_s - self._read_s > BACKLOG_DELAY_S):
                self._backlog_s = now_s
            self._read_s = now_s
            if verdict.refused:
                self.refused, clock = True, verdict.conflict
                stale = verdict.why is not None and verdict.why.startswith("arrived")
                self.rejected["pose:stale" if stale else "pose:clock"] += 1
            if verdict.note is not None:
                self.supervisor.events.append(Event(raw.t_s, EventKind.WARNING, verdict.note))
        return order or rate or clock

    def reanchored(self) -> tuple[str, bool]:
        """The estimator started over at a pose its last ``reset_after_rejections`` poses
        disagreed with: what to say, and whether to land (in the air: a conflict; on the
        ground a warning, never silent)."""
        in_air = self.supervisor.phase in IN_AIR
        backlog = self._backlog_s
        if in_air and backlog is not None:
            if self._now_s - backlog <= BACKLOG_MEMORY_S:
                # the refused poses were frames the daemon read late, after its own stall (a
                # frozen process, a loaded machine): their capture times were lost, not the
                # stream's trust; the filter restarts at the pose, and says so
                return (f"mocap: the drone's pose was re-anchored after {self.reset_after} "
                        f"frames that arrived late (the daemon stalled): the filter restarted "
                        f"at the mocap's pose"), False
        return self.order.reanchored(self.reset_after, in_air), in_air

    def motion(self, t_s: float, est: Estimate | None,
               status: VehicleStatus) -> tuple[float, ExitReason, str | None]:
        """The mocap's motion against the vehicle's own (core/agreement.py) at ``t_s``, in the
        mission and the hold: a ``mocap_conflict`` when they part for good; while they part,
        a ``geofence_breach`` when the dead-reckoned position is past a wall."""
        agree = self.agreement
        if self.supervisor.phase not in JUDGED:
            agree.reset()
            return t_s, _MOCAP_CONFLICT, None
        last_est, last_t_v = self._seen
        if est is not None and est is not last_est and not est.coasting:
            agree.fix(est.t_s, est.p_w_m, est.yaw_w_rad)
        if status.v_b_mps is not None and status.t_v_b_s not in (None, last_t_v):
            agree.vehicle(status.t_v_b_s, status.v_b_mps, status.p_w_m)
        self._seen = (est, status.t_v_b_s)
        if (problem := agree.judge(t_s)) is not None:
            return t_s, _MOCAP_CONFLICT, problem
        dr = agree.dead_reckoned(t_s)
        if dr is None or est is None or self.fence is None:
            return t_s, _GEOFENCE_BREACH, None
        p = (dr[0], dr[1], est.p_w_m[2])
        if not self.fence.breached(p):
            return t_s, _GEOFENCE_BREACH, None
        return t_s, _GEOFENCE_BREACH, (
            f"geofence breach of the dead-reckoned position: the mocap is in doubt (it "
            f"disagrees with the vehicle's own motion) and {self.fence.crossing(p)}")
