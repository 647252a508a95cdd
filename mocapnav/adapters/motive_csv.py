"""A recorded Motive take (CSV export) replayed as a live mocap source.

The take is read and parsed once, when the source is made (a bad file fails before the flight
starts), through the sans-I/O :mod:`mocapnav.codecs.motive_csv`. :meth:`MotiveCsvSource.run`
then streams it at its recorded rate on the daemon's clock: frame ``k`` is delivered, and
stamped, at ``t_start + (t_k - t_0)`` where ``t_start`` is the clock when ``run`` began and
``t_k`` the take time of the frame. Times are taken relative to the first exported frame
because an export of a working range starts at that range's take time, not at zero.

Frames: ``up_axis`` "y" (Motive's default) turns the Y-up take into the Z-up world with
:mod:`mocapnav.core.frames`; "z" takes the export as Z-up already (an export with a Z-up axis
convention). Yaw is computed from the world-frame quaternion.

A rigid body that was not tracked in a frame is absent from that :class:`MocapFrame`, so the
estimator coasts across the gap exactly as it would live. The frame itself is still delivered
(possibly with no bodies): the estimator's coasting is driven by its own timeout either way.

At the end of the take the source stops (``run`` returns) and :attr:`MotiveCsvSource.finished`
is set; with ``loop=True`` it starts again one frame period after the last frame, with times and
frame numbers that keep increasing, and never finishes. A replay that falls behind the clock
(a stalled wall-clock process) skips the frames already overtaken by a later one instead of
delivering a burst; they are counted in :attr:`MotiveCsvSource.skipped`.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Sequence
from pathlib import Path

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.codecs.motive_csv import MotiveCsvError, RigidBodyPose, Take, parse_take_bytes
from mocapnav.core.frames import check_up_axis, mocap_to_world, yaw_from_quat_xyzw
from mocapnav.core.types import BodyPose, MocapFrame
from mocapnav.errors import LinkError
from mocapnav.interfaces import MocapSource


def world_pose(name: str, body_id: int, pose: RigidBodyPose, up_axis: str) -> BodyPose:
    """A take pose (native frame) as a world-frame :class:`BodyPose`, quaternion normalised."""
    p = pose.p_mc_m
    qx, qy, qz, qw = pose.q_mc_xyzw
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    q = (qx / n, qy / n, qz / n, qw / n)
    p, q = mocap_to_world(p, q, up_axis)
    return BodyPose(name, p, q, yaw_from_quat_xyzw(*q), tracking_valid=True, id=body_id)


class MotiveCsvSource(MocapSource):
    """Replays the Motive CSV take at ``path`` into the flight, on ``clock``.

    ``bodies``: the rigid-body names to stream (the drone and the obstacles), all of the take's
    when None; a name the take lacks is an error. ``up_axis`` as in the config's
    ``mocap.up_axis``. Raises :class:`MotiveCsvError` for a malformed take or a missing body,
    :class:`LinkError` when the file cannot be read, ValueError/TypeError for bad
    arguments."""

    name = "motive-csv"

    def __init__(self, path: Path, clock: Clock, bodies: Sequence[str] | None = None, *,
                 up_axis: str = "y", loop: bool = False) -> None:
        super().__init__()
        check_up_axis(up_axis)
        if isinstance(bodies, str):
            raise TypeError(f"bodies must be a sequence of names, got the string {bodies!r}")
        self.path = Path(path)
        self.clock = clock
        self.up_axis = up_axis
        self.loop = loop
        try:
            data = self.path.read_bytes()
        except OSError as e:
            raise LinkError(f"cannot read the Motive take {self.path}: "
                            f"{e.strerror or e}") from e
        self.take: Take = parse_take_bytes(data, str(self.path))
        self.bodies = self._select(bodies)
        self._script = self._prepare()
        self.finished = asyncio.Event()
        self.passes = 0       # complete plays of the take
        self.skipped = 0      # frames overtaken by the clock before they were delivered

    def _select(self, bodies: Sequence[str] | None) -> tuple[str, ...]:
        known = [b.name for b in self.take.rigid_bodies]
        if bodies is None:
            return tuple(known)
        wanted = tuple(dict.fromkeys(bodies))
        if not wanted:
            raise ValueError("bodies is empty: name at least one rigid body, or pass None")
        missing = [n for n in wanted if n not in known]
        if missing:
            raise MotiveCsvError(f"{self.path}: no rigid body named {missing[0]!r} in the "
                                 f"take; it has {', '.join(map(repr, known))}")
        return wanted

    def _prepare(self) -> list[tuple[float, int, tuple[BodyPose, ...]]]:
        """(seconds after the first frame, frame number, world poses of the tracked bodies)."""
        take = self.take
        picks = [(i, take.rigid_bodies[i]) for i in map(take.body_index, self.bodies)]
        t0 = take.frames[0].t_take_s
        script = []
        for f in take.frames:
            poses = tuple(world_pose(rb.name, rb.id, f.poses[i], self.up_axis)
                          for i, rb in picks if f.poses[i] is not None)
            script.append((f.t_take_s - t0, f.frame, poses))
        return script

    @property
    def period_s(self) -> float:
        """Length of one play of the take: first to last frame plus one frame period."""
        return self.take.duration_s + 1.0 / self.take.frame_rate_hz

    async def run(self, out: Mailbox[MocapFrame]) -> None:
        script = self._script
        first_frame = script[0][1]
        frame_span = script[-1][1] - first_frame + 1
        start_s = self.clock.now_s()
        n = len(script)
        while True:
            k = 0
            while k < n:
                dt_s, frame, poses = script[k]
                t_s = start_s + dt_s
                await self.clock.sleep_until(t_s)
                now_s = self.clock.now_s()
                if k + 1 < n and start_s + script[k + 1][0] <= now_s:
                    self.skipped += 1
                    k += 1
                    continue
                out.put(MocapFrame(t_s, frame + self.passes * frame_span, poses))
                self.stats.frames += 1
                k += 1
            self.passes += 1
            if not self.loop:
                self.finished.set()
                return
            start_s += self.period_s
