"""The geofence's per-step questions made cheaper without changing an answer: ``breached``
and ``limit``'s "in no wall's band" against their 4e3ff28 forms (``outside_m(p) >
breach_m``, ``any(in_band(p))``) on seeded points inside, in the bands, past the walls, on
them, and NaN."""

from __future__ import annotations

import math

import numpy as np

from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.types import VelocityCommand


def test_breached_and_the_band_test_answer_as_before() -> None:
    rng = np.random.default_rng(1224)
    fences = [Geofence(GeofenceParams()), Geofence(GeofenceParams(margin_m=0.0, breach_m=0.0)),
              Geofence(GeofenceParams(x_min_m=-1.0, x_max_m=2.0, margin_m=0.5))]
    cmd = VelocityCommand((0.4, -0.2, 0.1), 0.3)
    seen = {"breached": 0, "banded": 0, "free": 0}
    for i in range(20000):
        f = fences[i % len(fences)]
        p = [float(x) for x in rng.uniform(-3.6, 3.6, 2)] + [float(rng.uniform(-0.5, 3.0))]
        if rng.uniform() < 0.05:
            p[int(rng.integers(3))] = math.nan
        if rng.uniform() < 0.05:
            p[0] = f.p.x_max_m + (0.0 if rng.uniform() < 0.5 else f.p.breach_m)   # on an edge
        old_breach = f.p.enabled and f.outside_m(p) > f.p.breach_m
        assert f.breached(p) is old_breach
        banded = any(f.in_band(p))
        got = f.limit(p, 0.7, cmd)
        assert (got is cmd) is (not banded)
        seen["breached" if old_breach else "banded" if banded else "free"] += 1
    assert min(seen.values()) > 100, seen
