"""The shortest collision-free length of a mission's path, for path efficiency.

Obstacles are boxes of unbounded height, so the free space is a horizontal plan extruded
upward: the shortest 3-D path between two points at heights z0 and z1 is the shortest path in
the plan of length L, climbed evenly, of length sqrt(L^2 + (z1 - z0)^2). L is found on a
visibility graph (Lozano-Perez and Wesley, 1979) whose nodes are the two ends and the corners
of every static box footprint inflated by the hull radius. The inflated footprint (a rounded
rectangle) is approximated by the polygon circumscribing it, ``ARC_POINTS`` points per corner,
so L is at most a few millimetres long, never short: a path along it clears the hull.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

ARC_POINTS = 4
EPS_M = 1e-9


def footprint(c_w_m: tuple[float, float], size_m: tuple[float, float], yaw_w_rad: float,
              inflate_m: float) -> np.ndarray:
    """Counter-clockwise (n, 2) vertices of the box footprint grown by ``inflate_m`` (metres):
    each corner's quarter circle replaced by the polygon around it."""
    hx, hy = size_m[0] / 2.0, size_m[1] / 2.0
    if inflate_m <= 0.0:
        local = [(hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy)]
    else:
        # the tangents to each corner's arc at ARC_POINTS + 1 evenly spaced angles (the first
        # and last lie along the box's sides) meet at the mid angles, r / cos(step / 2) out
        step = (math.pi / 2.0) / ARC_POINTS
        r = inflate_m / math.cos(step / 2.0)
        local = []
        for k, (cx, cy) in enumerate([(hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy)]):
            a0 = -math.pi / 2.0 + k * math.pi / 2.0
            for j in range(ARC_POINTS):
                a = a0 + (j + 0.5) * step
                local.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    c, s = math.cos(yaw_w_rad), math.sin(yaw_w_rad)
    pts = np.array([(c_w_m[0] + c * x - s * y, c_w_m[1] + s * x + c * y) for x, y in local])
    return pts


def _halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals n (m, 2) and offsets d (m,): the interior is n . p < d for all edges."""
    edges = np.roll(poly, -1, axis=0) - poly
    n = np.stack([edges[:, 1], -edges[:, 0]], axis=1)      # outward for counter-clockwise
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.einsum("ij,ij->i", n, poly)


def inside(p: np.ndarray, planes: tuple[np.ndarray, np.ndarray]) -> bool:
    n, d = planes
    return bool(np.all(n @ p < d - EPS_M))


def blocked(p: np.ndarray, q: np.ndarray, planes: tuple[np.ndarray, np.ndarray]) -> bool:
    """Does the segment p-q pass through the polygon's interior (touching is free)? The
    Cyrus-Beck clip of the segment against the half-planes, with a strict interior."""
    n, d = planes
    a = n @ p - d              # < 0 inside each half-plane at t = 0
    b = n @ (q - p)            # change along the segment
    t0, t1 = 0.0, 1.0
    for ai, bi in zip(a, b):
        if abs(bi) < 1e-15:
            if ai >= -EPS_M:
                return False
            continue
        t = -ai / bi
        if bi < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t1 - t0 <= 1e-9:
            return False
    return t1 - t0 > 1e-9


def shortest_xy_m(a: Sequence[float], b: Sequence[float], polygons: list[np.ndarray]) -> float:
    """Shortest plan length from ``a`` to ``b`` around ``polygons``. A polygon containing
    either end is ignored (the drone starts or stops inside that margin anyway); inf when the
    obstacles close every way."""
    pa, pb = np.asarray(a[:2], float), np.asarray(b[:2], float)
    planes = [_halfplanes(p) for p in polygons]
    keep = [i for i, pl in enumerate(planes) if not inside(pa, pl) and not inside(pb, pl)]
    polys = [polygons[i] for i in keep]
    planes = [planes[i] for i in keep]
    if not any(blocked(pa, pb, pl) for pl in planes):
        return float(np.linalg.norm(pb - pa))
    nodes = [pa, pb] + [v for p in polys for v in p
                        if not any(inside(v, pl) for pl in planes)]
    dist = [math.inf] * len(nodes)
    dist[0] = 0.0
    todo = [(0.0, 0)]
    done = [False] * len(nodes)
    while todo:
        du, u = heapq.heappop(todo)
        if done[u]:
            continue
        if u == 1:
            return du
        done[u] = True
        for v in range(len(nodes)):
            if done[v] or v == u:
                continue
            w = float(np.linalg.norm(nodes[v] - nodes[u]))
            if du + w >= dist[v]:
                continue
            if any(blocked(nodes[u], nodes[v], pl) for pl in planes):
                continue
            dist[v] = du + w
            heapq.heappush(todo, (dist[v], v))
    return math.inf


def shortest_path_m(points: Sequence[Sequence[float]], polygons: list[np.ndarray]) -> float:
    """Length of the shortest collision-free path visiting ``points`` (x, y, z) in order."""
    total = 0.0
    for p, q in zip(points, points[1:]):
        L = shortest_xy_m(p, q, polygons)
        total += math.hypot(L, q[2] - p[2])
    return total
