"""NatNet FRAMEOFDATA decode rate of ``mocapnav.codecs.natnet``, and the PyPI ``natnet`` beside it.

Two frames are decoded:

* **real 3.0**: ``tests/fixtures/natnet-motive-2.1/mocapframe_packet_v3.bin``, a frame Motive 2.1
  sent (NatNet 3.0, 336 bytes: 1 rigid body, 5 unlabeled and 6 labeled markers);
* **built 4.1**: 10 rigid bodies with tick and precision timestamps, NatNet 4.1, written by our
  own ``encode`` (506 bytes, no markers: the encoder writes none).

The reference is the PyPI distribution ``natnet`` 0.3.0: TimSchneider42/python-natnet-client
(PyPI's ``natnet`` releases, 0.2.0 and 0.3.0, are that project, not mje-nz's python_natnet,
whose captures our fixture comes from). It is timed the way its ``NatNetClient`` handles a
datagram: ``PacketBuffer(data)``, the two uint16 of the header, then
``DataFrame.read_from_buffer(buffer, version)``. It builds an object for every marker, which
ours only counts: both are timed doing what each offers a client for one datagram. If the
package is missing, its rows are left out and the script says so.

Before anything is timed, both decoders must agree on the frame number, every rigid body's
id, position, quaternion, mean error and tracking-valid flag, and (3.0) on the frame suffix;
what does not agree is printed, and a frame whose poses disagree is not compared.

Method: ``time.perf_counter_ns`` around a loop of ``n`` decodes of the same bytes, divided by
``n``; ``n`` is chosen per decoder so one loop lasts about ``--loop-ms`` (as ``timeit``'s
autorange does); the garbage collector is off while timing (``--gc`` leaves it on); each
repeat runs every row once, interleaved; the first ``--warmup`` repeats are discarded; the
median and the minimum over the repeats are reported. The numbers include the loop (about
0.03 us a decode).

The targets of the issue are printed as met / not met, never asserted.

Run from the repository root::

    python bench/natnet_decode.py [--repeat R] [--warmup W] [--loop-ms MS] [--json PATH]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mocapnav.codecs import natnet as N

REPO = Path(__file__).resolve().parent.parent
REAL_FRAME = REPO / "tests" / "fixtures" / "natnet-motive-2.1" / "mocapframe_packet_v3.bin"
N_BODIES_41 = 10

# Targets from the issue (printed, not asserted).
TARGET_RATIO = 10.0            # ours at least this many times faster than the reference
TARGET_REAL_FPS = 200_000.0    # frames per second on the real frame

Decoder = Callable[[bytes], object]


# -- the frames -----------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class BenchFrame:
    key: str
    label: str
    data: bytes
    version: tuple[int, int]


def built_frame_41() -> bytes:
    """10 tracked bodies spread over a room, tick stamps 1 us apart as the simulator's, and
    the 4.1 precision timestamp; values are float32-exact so nothing depends on rounding."""
    bodies = []
    for i in range(N_BODIES_41):
        a = 0.25 * math.pi * i
        half = 0.5 * (a - math.pi)
        s, c = math.sin(half), math.cos(half)
        bodies.append(N.RigidBody(
            id=i + 1,
            p_mc_m=(0.5 * math.cos(a), 1.0 + 0.125 * i, -0.5 * math.sin(a)),
            q_mc_xyzw=(0.0, s, 0.0, c),     # a yaw about Motive's Y (up) axis
            mean_error_m=0.0005,
            params=0x01,
        ))
    frame = N.Frame(
        frame_number=162734,
        rigid_bodies=tuple(bodies),
        timestamp_s=1356.1166666666666,
        mid_exposure_ticks=1_356_116_667,
        data_received_ticks=1_356_119_667,
        transmit_ticks=1_356_121_667,
        precision_timestamp=(1765700000, 0x40000000),
        params=0,
    )
    return N.encode(frame, (4, 1))


def bench_frames() -> list[BenchFrame]:
    return [
        BenchFrame("real_30", "real 3.0 (Motive 2.1)", REAL_FRAME.read_bytes(), (3, 0)),
        BenchFrame("built_41", f"built 4.1, {N_BODIES_41} bodies", built_frame_41(), (4, 1)),
    ]


# -- the decoders ---------------------------------------------------------------------------

def ours(version: tuple[int, int]) -> Decoder:
    decode = N.decode

    def run(data: bytes) -> object:
        return decode(data, version)
    return run


def reference_module():  # -> the natnet package, or None
    try:
        import natnet
        from natnet import DataFrame, Version  # noqa: F401
        from natnet.packet_buffer import PacketBuffer  # noqa: F401
    except ImportError:
        return None
    return natnet


def reference(version: tuple[int, int]) -> Decoder:
    """What ``natnet.NatNetClient`` does with a FRAMEOFDATA datagram."""
    from natnet import DataFrame, Version
    from natnet.packet_buffer import PacketBuffer

    v = Version(version[0], version[1], 0, 0)
    read = DataFrame.read_from_buffer

    def run(data: bytes) -> object:
        buf = PacketBuffer(data)
        buf.read_uint16()   # message id
        buf.read_uint16()   # payload bytes
        return read(buf, v)
    return run


def reference_version() -> str:
    try:
        from importlib.metadata import version
        return version("natnet")
    except Exception:  # noqa: BLE001 - any failure just means "unknown"
        return "unknown"


# -- agreement ------------------------------------------------------------------------------

def _same(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return len(a) == len(b) and all(x == y for x, y in zip(a, b))


def compare(tf: BenchFrame) -> tuple[bool, list[str]]:
    """(poses agree, every difference found) between ours and the reference on ``tf``."""
    mine = ours(tf.version)(tf.data)
    theirs = reference(tf.version)(tf.data)
    assert isinstance(mine, N.Frame)
    diffs: list[str] = []
    poses_ok = True
    if mine.frame_number != theirs.prefix.frame_number:
        diffs.append(f"frame number {mine.frame_number} vs {theirs.prefix.frame_number}")
        poses_ok = False
    if len(mine.rigid_bodies) != len(theirs.rigid_bodies):
        diffs.append(f"{len(mine.rigid_bodies)} vs {len(theirs.rigid_bodies)} rigid bodies")
        return False, diffs
    for a, b in zip(mine.rigid_bodies, theirs.rigid_bodies):
        same = (a.id == b.id_num and _same(a.p_mc_m, b.pos) and _same(a.q_mc_xyzw, b.rot)
                and a.mean_error_m == b.marker_error and a.tracking_valid == b.tracking_valid)
        if not same:
            diffs.append(f"rigid body {a.id}: {a} vs {b}")
            poses_ok = False
    s = theirs.suffix
    suffix = [("timestamp", mine.timestamp_s, s.timestamp),
              ("mid-exposure ticks", mine.mid_exposure_ticks, s.stamp_camera_mid_exposure),
              ("data-received ticks", mine.data_received_ticks, s.stamp_data_received),
              ("transmit ticks", mine.transmit_ticks, s.stamp_transmit),
              ("frame params", mine.params, s.param)]
    for name, x, y in suffix:
        if x != y:
            diffs.append(f"{name}: ours {x!r}, natnet {y!r}")
    n_lab = 0 if theirs.labeled_markers is None else len(theirs.labeled_markers)
    if mine.n_labeled_markers != n_lab:
        diffs.append(f"labeled markers: ours {mine.n_labeled_markers}, natnet {n_lab}")
    if mine.precision_timestamp is not None:
        diffs.append("precision timestamp: natnet does not read it (its suffix then reads "
                     "the frame params from the precision seconds)")
    return poses_ok, diffs


# -- measuring ------------------------------------------------------------------------------

@dataclass
class Row:
    frame: BenchFrame
    decoder: str
    run: Decoder
    n: int = 0
    samples_us: list[float] | None = None

    @property
    def median_us(self) -> float:
        return statistics.median(self.samples_us or [math.nan])

    @property
    def min_us(self) -> float:
        return min(self.samples_us or [math.nan])

    @property
    def fps(self) -> float:
        return 1e6 / self.median_us


def timed_loop(run: Decoder, data: bytes, n: int) -> int:
    t0 = time.perf_counter_ns()
    for _ in range(n):
        run(data)
    return time.perf_counter_ns() - t0


def calibrate(run: Decoder, data: bytes, loop_ms: float) -> int:
    """Decodes per timed loop so that one loop lasts about ``loop_ms``."""
    n = 1
    while True:
        ns = timed_loop(run, data, n)
        if ns >= 0.2e6 * loop_ms or n >= 1 << 24:
            return max(1, round(n * loop_ms * 1e6 / max(ns, 1)))
        n *= 2


def measure(rows: list[Row], repeat: int, warmup: int, keep_gc: bool, loop_ms: float) -> None:
    for row in rows:
        row.n = calibrate(row.run, row.frame.data, loop_ms)
        row.samples_us = []
    for r in range(warmup + repeat):
        for row in rows:
            gc.collect()
            if not keep_gc:
                gc.disable()
            try:
                ns = timed_loop(row.run, row.frame.data, row.n)
            finally:
                gc.enable()
            if r >= warmup:
                row.samples_us.append(ns / row.n / 1000.0)


def loop_overhead_us(n: int = 200_000) -> float:
    def nothing(data: bytes) -> None:
        return None
    return min(timed_loop(nothing, b"", n) for _ in range(3)) / n / 1000.0


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info(ref_present: bool) -> dict:
    return {
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "machine": platform.machine(),
        "cpu": cpu_model(),
        "cpus": os.cpu_count(),
        "natnet": reference_version() if ref_present else None,
        "loadavg_1m_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


# -- reporting ------------------------------------------------------------------------------

def ratio_of(rows: list[Row], frame_key: str, of_min: bool = False) -> float | None:
    """natnet / ours on one frame, of the medians (or of the minima)."""
    by = {(r.frame.key, r.decoder): r for r in rows}
    mine, ref = by.get((frame_key, "mocapnav")), by.get((frame_key, "natnet"))
    if mine is None or ref is None:
        return None
    if of_min:
        return ref.min_us / mine.min_us
    return ref.median_us / mine.median_us


def print_report(rows: list[Row], frames: list[BenchFrame], notes: dict[str, list[str]],
                 targets: list[tuple[str, bool | None, str]], info: dict, overhead_us: float,
                 args) -> None:
    ref = f"natnet {info['natnet']}" if info["natnet"] else "natnet MISSING"
    print(f"NatNet FRAMEOFDATA decode  (python {info['python']}, {info['machine']}, "
          f"{info['cpu']}, {info['cpus']} cpus, load {info['loadavg_1m_start']:.2f}; "
          f"reference: {ref})")
    print(f"{args.repeat} repeats after {args.warmup} warm-up, ~{args.loop_ms:g} ms per timed "
          f"loop, gc {'on' if args.gc else 'off'}; empty loop {overhead_us:.3f} us/decode")
    for tf in frames:
        print(f"frame {tf.label}: {len(tf.data)} bytes, NatNet {tf.version[0]}.{tf.version[1]}")
        for line in notes.get(tf.key, []):
            print(f"  {line}")
    print()
    head = (f"{'frame':<24} {'decoder':<9} {'median us':>10} {'min us':>8} {'frames/s':>10} "
            f"{'natnet/ours':>12} {'of minima':>10}")
    print(head)
    print("-" * len(head))
    for r in rows:
        ratio = ratio_min = ""
        if r.decoder == "natnet":
            q, qm = ratio_of(rows, r.frame.key), ratio_of(rows, r.frame.key, of_min=True)
            ratio = "" if q is None else f"{q:.1f}x"
            ratio_min = "" if qm is None else f"{qm:.1f}x"
        print(f"{r.frame.label:<24} {r.decoder:<9} {r.median_us:>10.2f} {r.min_us:>8.2f} "
              f"{r.fps:>10,.0f} {ratio:>12} {ratio_min:>10}")
    print()
    for name, ok, detail in targets:
        verdict = "cannot judge" if ok is None else ("met" if ok else "NOT met")
        print(f"target {name}: {verdict} ({detail})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=15, help="timed repeats (15)")
    ap.add_argument("--warmup", type=int, default=2, help="discarded repeats first (2)")
    ap.add_argument("--loop-ms", type=float, default=50.0,
                    help="length of one timed loop in ms (50)")
    ap.add_argument("--gc", action="store_true", help="leave the garbage collector on")
    ap.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.warmup < 0 or args.loop_ms <= 0:
        ap.error("need --repeat >= 1, --warmup >= 0, --loop-ms > 0")

    ref_present = reference_module() is not None
    info = machine_info(ref_present)
    frames = bench_frames()
    notes: dict[str, list[str]] = {}
    comparable: dict[str, bool] = {}
    for tf in frames:
        ev = N.decode(tf.data, tf.version)
        assert isinstance(ev, N.Frame) and ev.rigid_bodies, tf.key
        if not ref_present:
            notes[tf.key] = ["natnet reference: package not installed (pip install natnet)"]
            comparable[tf.key] = False
            continue
        try:
            ok, diffs = compare(tf)
        except Exception as exc:  # noqa: BLE001 - a reference that chokes is a finding
            ok, diffs = False, [f"natnet cannot decode it: {type(exc).__name__}: {exc}"]
        comparable[tf.key] = ok
        verdict = ("poses agree with natnet" if ok else
                   "natnet does NOT give the same poses: natnet not timed on this frame")
        notes[tf.key] = [verdict] + [f"differs: {d}" for d in diffs]

    rows: list[Row] = []
    for tf in frames:
        rows.append(Row(tf, "mocapnav", ours(tf.version)))
        if comparable[tf.key]:
            rows.append(Row(tf, "natnet", reference(tf.version)))
    overhead = loop_overhead_us()
    measure(rows, args.repeat, args.warmup, args.gc, args.loop_ms)

    real = next(r for r in rows if r.frame.key == "real_30" and r.decoder == "mocapnav")
    targets: list[tuple[str, bool | None, str]] = []
    for tf in frames:
        q = ratio_of(rows, tf.key)
        targets.append((f">= {TARGET_RATIO:g}x the natnet reference, {tf.label}",
                        None if q is None else q >= TARGET_RATIO,
                        "natnet missing or not comparable" if q is None else
                        f"{q:.1f}x of the medians, {ratio_of(rows, tf.key, True):.1f}x of the "
                        "minima"))
    targets.append((f">= {TARGET_REAL_FPS:,.0f} frames/s on the real frame",
                    real.fps >= TARGET_REAL_FPS,
                    (f"{real.fps:,.0f} frames/s of the median ({real.median_us:.2f} us), "
                     f"{1e6 / real.min_us:,.0f} of the minimum ({real.min_us:.2f} us)")))
    info["loadavg_1m_end"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print_report(rows, frames, notes, targets, info, overhead, args)

    if args.json:
        doc = {
            "date": time.strftime("%Y-%m-%d"),
            "machine": info,
            "settings": {"repeat": args.repeat, "warmup": args.warmup, "loop_ms": args.loop_ms,
                         "gc": args.gc},
            "loop_overhead_us": overhead,
            "frames": [{"key": tf.key, "label": tf.label, "bytes": len(tf.data),
                        "version": list(tf.version), "notes": notes.get(tf.key, [])}
                       for tf in frames],
            "rows": [{"frame": r.frame.key, "decoder": r.decoder, "decodes_per_loop": r.n,
                      "median_us": r.median_us, "min_us": r.min_us, "frames_per_s": r.fps,
                      "samples_us": r.samples_us,
                      "ratio_natnet_over_ours": (ratio_of(rows, r.frame.key)
                                                 if r.decoder == "natnet" else None),
                      "ratio_of_minima": (ratio_of(rows, r.frame.key, of_min=True)
                                          if r.decoder == "natnet" else None)}
                     for r in rows],
            "targets": [{"target": n, "met": ok, "detail": d} for n, ok, d in targets],
        }
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
