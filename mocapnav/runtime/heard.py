"""What the mocap carried while no pose of the drone arrived: the dashboard's line while the
flight waits, and the ``no_pose`` problem when it gives up (who was heard, what to check)."""

from __future__ import annotations

from collections import Counter

from mocapnav.core.types import MocapFrame
from mocapnav.interfaces import MocapSource


class HeardBodies:
    """The bodies named by ``source``'s frames before the first estimate, against ``name``
    (``drone.rigid_body``); ``rejected`` the flight's counts of dropped inputs (``pose:...``);
    ``first_pose_s`` how long the flight waits for a pose."""

    def __init__(self, name: str, source: MocapSource, rejected: Counter[str],
                 first_pose_s: float) -> None:
        self.name, self.source, self.rejected = name, source, rejected
        self.first_pose_s = first_pose_s
        self.names: set[str] = set()
        self.drone_frames = 0     # frames that named the drone's body (tracked or not)

    def note(self, frame: MocapFrame) -> None:
        """One raw frame (before the plausibility gate) while no estimate has come."""
        self.names.update(b.name for b in frame.bodies)
        self.drone_frames += frame.body(self.name) is not None

    def so_far(self) -> str:
        """What the mocap carried while no pose of the drone arrived (the dashboard's line)."""
        frames = self.source.stats.frames
        where = mocap_where(self.source)
        names = self._names_heard()
        want = f"waiting for rigid body {self.name!r}"
        if not frames:
            return f"{want}: no frames from {where} yet"
        return (f"{want}: {frames} frames from {where}, bodies "
                + (", ".join(map(repr, names)) if names else "none"))

    def no_pose_problem(self) -> str:
        """Why the flight ended without a pose: what was heard from whom, against the body
        expected (``drone.rigid_body``), and what to check."""
        src = self.source
        frames = src.stats.frames
        where = mocap_where(src)
        head = f"no pose of rigid body {self.name!r} in {self.first_pose_s:.1f} s"
        if not frames:
            answered = getattr(src, "server_info", None) is not None
            return (f"{head}: no frames from {where} "
                    + ("(the server answered but streamed no frames: is it streaming?)"
                       if answered else "(no answer: is the mocap system running and "
                       "streaming to this machine, and does the firewall let it in?)"))
        if self.drone_frames:
            pose = {k: v for k, v in self.rejected.items() if k.startswith("pose:")}
            why = (f"{sum(pose.values())} poses were dropped ({', '.join(sorted(pose))})"
                   if pose else "never tracked (is it in the cameras' view?)")
            return f"{head}: {frames} frames from {where} carried it, but {why}"
        names = self._names_heard()
        if not names:
            return (f"{head}: {frames} frames from {where} carried no rigid bodies (are rigid "
                    f"bodies enabled in the server's streaming settings?)")
        return (f"{head}: {frames} frames from {where} carried bodies "
                f"{', '.join(map(repr, names))}; set drone.rigid_body to the drone's name")

    def _names_heard(self) -> list[str]:
        """The bodies the mocap named: in frames, and every body a NatNet server described
        (its adapter passes on only the bodies asked for)."""
        described = getattr(self.source, "body_ids", None) or {}
        return sorted(self.names | set(described))


def mocap_where(source: MocapSource) -> str:
    """The mocap server (``HOST:PORT``) or recording a source reads, for a message."""
    server = getattr(source, "server", None)
    if isinstance(server, tuple) and len(server) == 2:
        return f"{server[0]}:{server[1]}"
    path = getattr(source, "path", None)
    return str(path) if path is not None else source.name
