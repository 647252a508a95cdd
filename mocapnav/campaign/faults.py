"""Fault campaigns (``--faults``): which faults each run gets, drawn from the fault seed and
the run alone, and the judgement of a fault run: its unsafe outcomes.

``--faults N`` gives each run N faults of kinds drawn at random; ``--faults KIND,KIND,...``
one fault of each kind named (a kind may repeat). Times are drawn uniformly over
``window_s`` (simulated seconds from the flight's start), lengths over the kind's range.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from mocapnav.errors import ConfigError
from mocapnav.runtime.faults import KINDS, SIGNAL_NAMES, Fault

@dataclass(frozen=True)
class FaultOptions:
    """``kinds``: one fault of each per run (None: ``count`` of kinds drawn at random);
    ranges (A, B) in seconds or metres."""

    count: int = 1
    kinds: tuple[str, ...] | None = None
    seed: int = 0
    window_s: tuple[float, float] = (1.0, 15.0)
    outage_s: tuple[float, float] = (0.2, 12.0)
    reset_s: tuple[float, float] = (1.5, 6.0)
    mocap_loss_s: tuple[float, float] = (0.1, 5.0)
    forgery_s: tuple[float, float] = (0.5, 6.0)
    forgery_offset_m: tuple[float, float] = (0.5, 2.5)

    @property
    def spec(self) -> str:
        """As ``--faults`` writes it."""
        return ",".join(self.kinds) if self.kinds is not None else str(self.count)

    def as_dict(self) -> dict:
        return {"faults": self.spec, "fault_seed": self.seed, "window_s": list(self.window_s),
                "outage_s": list(self.outage_s), "reset_s": list(self.reset_s),
                "mocap_loss_s": list(self.mocap_loss_s),
                "forgery_s": list(self.forgery_s),
                "forgery_offset_m": list(self.forgery_offset_m)}


def parse_faults(text: str) -> tuple[int, tuple[str, ...] | None]:
    """``--faults``: an integer N (1 to 20: N faults of random kinds per run) or a comma list
    of kinds -> (count, kinds or None)."""
    t = text.strip()
    if t.isdigit():
        n = int(t)
        if not 1 <= n <= 20:
            raise ConfigError(f"--faults: expected 1 to 20 faults per run, got {n}")
        return n, None
    kinds = tuple(k.strip() for k in t.split(","))
    bad = [k for k in kinds if k not in KINDS]
    if not t or bad:
        raise ConfigError(f"--faults: expected a number of faults per run or a comma list of "
                          f"kinds ({', '.join(KINDS)}), got {text!r}")
    if len(kinds) > 20:
        raise ConfigError(f"--faults: expected at most 20 faults per run, got {len(kinds)}")
    return len(kinds), kinds


def draw(opts: FaultOptions, key: str) -> tuple[Fault, ...]:
    """The faults of the run ``key`` (its mission and seed: every override set gets the same
    faults, whatever the id's formatting), in time order; the same key and fault seed give
    the same faults."""
    rng = np.random.default_rng([opts.seed, zlib.crc32(key.encode("utf-8"))])
    kinds = opts.kinds if opts.kinds is not None else tuple(
        KINDS[int(i)] for i in rng.integers(0, len(KINDS), opts.count))
    out = []
    for kind in kinds:
        t = float(rng.uniform(*opts.window_s))
        if kind == "outage":
            out.append(Fault(kind, t, float(rng.uniform(*opts.outage_s))))
        elif kind == "mocap_loss":
            out.append(Fault(kind, t, float(rng.uniform(*opts.mocap_loss_s))))
        elif kind == "forgery":
            r = float(rng.uniform(*opts.forgery_offset_m))
            a = float(rng.uniform(-np.pi, np.pi))
            out.append(Fault(kind, t, float(rng.uniform(*opts.forgery_s)),
                             offset_m=(r * float(np.cos(a)), r * float(np.sin(a)))))
        elif kind == "signal":
            names = sorted(SIGNAL_NAMES)
            out.append(Fault(kind, t, signal=names[int(rng.integers(0, len(names)))]))
        else:
            out.append(Fault(kind, t, float(rng.uniform(*opts.reset_s))))
    return tuple(sorted(out, key=lambda f: f.t_s))
