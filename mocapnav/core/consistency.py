"""Is the mocap stream one server's, pure: spoofing detected, not trusted.

NatNet carries no authentication and UDP cannot tell who sent a datagram: forged frames from
the server's own address and port reach the daemon like real ones. What a forger cannot hide
is that two streams interleave, or that the body jumps:

- **frame order**: a server numbers its frames upward. A frame whose number is not above the
  last one is out of order; one such step is a server that restarted (tolerated), more than
  ``max_out_of_order`` within ``window_s`` seconds is two streams interleaving.
- **teleport**: the estimator's outlier gate refuses poses that jump; after its
  ``reset_after_rejections`` refusals in a row it starts over at the new pose. In the air
  that re-anchoring is never silent: it is a conflict too.

Either finding is a ``mocap_conflict``: the supervisor lands the drone where it is. Times are
seconds on the caller's clock (``t_s``).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

MAX_OUT_OF_ORDER = 2      # out-of-order frames tolerated within the window (a restart is one)
WINDOW_S = 2.0


@dataclass
class MocapConsistency:
    """Feeds on every frame's number (:meth:`frame`) and on the estimator's re-anchoring
    (:meth:`reanchored`); each returns the conflict found (a sentence) or None."""

    max_out_of_order: int = MAX_OUT_OF_ORDER
    window_s: float = WINDOW_S
    last_frame: int | None = None
    out_of_order: int = 0          # in all, for the summary
    _recent: collections.deque[float] = field(default_factory=collections.deque)

    def frame(self, t_s: float, frame_number: int) -> str | None:
        """A frame numbered ``frame_number`` arrived at ``t_s``."""
        last, self.last_frame = self.last_frame, frame_number
        if last is None or frame_number > last:
            return None
        self.out_of_order += 1
        recent = self._recent
        recent.append(t_s)
        while recent and recent[0] < t_s - self.window_s:
            recent.popleft()
        if len(recent) > self.max_out_of_order:
            return (f"mocap conflict: {len(recent)} frames out of order in "
                    f"{self.window_s:g} s (frame {frame_number} after {last}): two streams "
                    f"interleave, one of them forged")
        return None

    @staticmethod
    def reanchored(refused: int, in_air: bool = True) -> str:
        """The estimator started over at a pose ``refused`` poses in a row disagreed with:
        in the air a conflict, on the ground a warning."""
        if not in_air:
            return (f"mocap: the drone's pose jumped and stayed there for {refused} frames "
                    f"on the ground: the filter re-anchored to it")
        return (f"mocap conflict: the drone's pose jumped and stayed there for {refused} "
                f"frames (a teleport): the filter re-anchored, the stream is not trusted")
