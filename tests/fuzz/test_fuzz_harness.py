"""The fuzz harness itself: reproducible streams, walkers that find real fields, mutators
that change what they claim to, and a loop that tells errors, slowness and malformed results
apart (a fuzz suite that cannot fail proves nothing)."""

from __future__ import annotations

import math
import struct
import time
from dataclasses import replace
from pathlib import Path

import formats as F
import mutate as M
import numpy as np
import pytest
import targets as T

STRUCT_TARGETS = ("natnet", "vrpn-stream", "vrpn-datagram", "navdata", "mavlink-stream")


def test_streams_are_reproducible_and_independent() -> None:
    target = T.BY_NAME["natnet"]
    corpus, mutators = target.corpus(), target.mutators()

    def stream(name: str, seed: int) -> list[bytes]:
        rng = M.target_rng(name, seed)
        return [M.mutate(rng, corpus, mutators, {}, target.first())[0] for _ in range(50)]

    assert stream("natnet", 1) == stream("natnet", 1)
    assert stream("natnet", 1) != stream("natnet", 2)
    assert stream("natnet", 1) != stream("vrpn-stream", 1)


def test_the_ci_slice_splits_the_total_between_the_targets(monkeypatch) -> None:
    assert M.ci_cases(10) == M.CI_CASES // 10
    monkeypatch.setenv(M.CI_CASES_ENV, "500")
    assert M.ci_cases(10) == 50


@pytest.mark.parametrize("name", STRUCT_TARGETS)
def test_walkers_find_real_length_and_float_fields(name: str) -> None:
    """In a valid seed a length or count is small and a float a plausible value; a walker
    off by a byte would read garbage (huge counts, denormals, NaN)."""
    n_floats = 0
    for seed in T.BY_NAME[name].corpus():
        for f in seed.lengths:
            if f.fmt in (M.TEXT_INT, M.TEXT_FLOAT):   # the VRPN connect request is text
                continue
            assert f.offset + f.size <= len(seed.data), (seed.name, f)
            (v,) = struct.unpack_from(f.fmt, seed.data, f.offset)
            assert 0 <= v <= len(seed.data) + 64, (seed.name, f, v)
        for f in seed.floats:
            (v,) = struct.unpack_from(f.fmt, seed.data, f.offset)
            if math.isnan(v) and name.startswith("mavlink"):
                continue   # MAVLink's "not set" (the covariance our encoder leaves unknown)
            assert math.isfinite(v) and (v == 0.0 or 1e-9 < abs(v) < 1e7), (seed.name, f, v)
            n_floats += 1
    assert n_floats > 0


@pytest.mark.parametrize("name", ["at", "motive-csv", "mission", "config"])
def test_text_fields_are_numbers(name: str) -> None:
    for seed in T.BY_NAME[name].corpus():
        assert seed.lengths or seed.floats, seed.name
        for f in (*seed.lengths, *seed.floats):
            float(seed.data[f.offset:f.offset + f.size])


def test_the_natnet_walker_finds_the_rigid_body_floats() -> None:
    """NaN written to each float field of the real frame shows up in the decoded rigid body
    exactly when the field is one of the body's (markers are only counted)."""
    from mocapnav.codecs import natnet as N

    seed = next(s for s in F.natnet_seeds() if s.name == "mocapframe_packet_v3.bin")
    hits = 0
    for f in seed.floats:
        data = seed.data[:f.offset] + struct.pack(f.fmt, math.nan) + seed.data[f.offset + 4:]
        frame = N.decode(data, (3, 0))
        values = [v for b in frame.rigid_bodies for v in (*b.p_mc_m, *b.q_mc_xyzw,
                                                           b.mean_error_m)]
        hits += sum(math.isnan(v) for v in values) + math.isnan(frame.timestamp_s)
    assert hits == 8 + 1   # one body: position, quaternion, mean error; and the timestamp


def test_mutators_change_their_input() -> None:
    rng = np.random.default_rng(0)
    seed = T.BY_NAME["navdata"].corpus()[0]
    corpus = [seed]
    for name, mutator in M.byte_mutators((b"x",)).items():
        changed = sum(mutator(rng, seed.data, seed, corpus) != seed.data for _ in range(50))
        assert changed > 0 if name == "splice" else changed >= 40, name


def test_field_mutators_write_extremes_into_the_field() -> None:
    rng = np.random.default_rng(1)
    seed = M.Seed("one int", b"\x00\x00" + struct.pack("<i", 7) + b"\x00\x00",
                  lengths=(M.Field.of(2, "<i"),), floats=(M.Field.of(2, "<f"),))
    ints = {struct.unpack_from("<i", M.length_field()(rng, seed.data, seed, [seed]), 2)[0]
            for _ in range(200)}
    assert {0, -1, -(2**31), 2**31 - 1} <= ints
    floats = [struct.unpack_from("<f", M.float_field(rng, seed.data, seed, [seed]), 2)[0]
              for _ in range(200)]
    assert any(math.isnan(x) for x in floats) and math.inf in floats and -math.inf in floats
    text = M.Seed("text", b"x: 1.5\n", floats=(M.Field(3, M.TEXT_FLOAT, 3),))
    assert {M.float_field(rng, text.data, text, [text]) for _ in range(100)} >= {b"x: nan\n",
                                                                               b"x: .inf\n"}


def test_data_cuts_reassemble_and_depend_only_on_the_data() -> None:
    for n in range(40):
        data = bytes(range(n))
        pieces = M.data_cuts(data)
        assert b"".join(pieces) == data and pieces == M.data_cuts(data)
        assert 1 <= len(pieces) <= 3


def test_the_mcap_json_mutator_keeps_the_log_well_framed() -> None:
    rng = np.random.default_rng(2)
    seed = F.flight_log_seeds()[1]
    for _ in range(30):
        data = F.mcap_json(rng, seed.data, seed, [seed])
        records = F.mcap_records(data)
        assert records and records[-1][0] + records[-1][2] == len(data) - 8  # footer magic


# -- the loop ---------------------------------------------------------------------------------

def _fake(run, check=lambda r: None, errors=(ValueError,)) -> T.Target:
    seeds = [M.Seed("a", b"abc"), M.Seed("b", b"xyz")]
    return T.Target("fake", errors, lambda: seeds, run, check)


def test_the_loop_reports_an_escaping_error(tmp_path: Path) -> None:
    def run(data: bytes) -> bytes:
        if data != b"abc" and data != b"xyz":
            raise KeyError("boom")
        return data
    report = T.fuzz(_fake(run), 50, tmp_path)
    assert report.n_failures > 0
    f = report.failures[0]
    assert f.problem == "error" and "KeyError: 'boom'" in f.detail and "in run" in f.where


def test_the_loop_allows_the_documented_error(tmp_path: Path) -> None:
    def run(data: bytes) -> bytes:
        if data not in (b"abc", b"xyz"):
            raise ValueError("refused")
        return data
    report = T.fuzz(_fake(run), 50, tmp_path)
    assert report.n_failures == 0 and report.rejected > 0 and report.accepted > 0


def test_the_loop_reports_a_malformed_result(tmp_path: Path) -> None:
    def check(result: bytes) -> None:
        assert result in (b"abc", b"xyz"), "not a seed"
    report = T.fuzz(_fake(lambda d: d, check), 50, tmp_path)
    assert report.failures and report.failures[0].problem == "malformed"


def test_the_loop_reports_an_input_over_the_budget_twice(tmp_path: Path) -> None:
    slow_calls: list[bytes] = []

    def run(data: bytes) -> bytes:
        if data not in (b"abc", b"xyz"):   # over the budget in this thread's CPU time, so
            slow_calls.append(data)         # even a loaded machine cannot excuse it
            end = time.thread_time() + 5 * M.BUDGET_S
            while time.thread_time() < end:
                pass
        return data
    report = T.fuzz(_fake(run), 10, tmp_path)
    # each slow input ran twice (once more at the end) and failed both times; an input equal
    # to a seed may be over the budget in wall time on a loaded machine, and is rerun, not failed
    assert slow_calls and report.n_failures == len(slow_calls) // 2
    assert report.reruns >= report.n_failures
    assert {f.problem for f in report.failures} == {"slow"}


def test_a_known_defect_is_counted_not_failed(tmp_path: Path, monkeypatch) -> None:
    k = T.Known("fake", "error", r"^KeyError", "elsewhere.py", b"", "a known KeyError")
    monkeypatch.setattr(T, "KNOWN", (k,))

    def run(data: bytes) -> bytes:
        if data not in (b"abc", b"xyz"):
            raise KeyError(data)
        return data
    report = T.fuzz(_fake(run), 30, tmp_path)
    assert report.n_failures == 0 and report.known["a known KeyError"] > 0
    assert T.known("fake", "slow", "KeyError") is None
    assert T.known("fake", "error", "KeyError: x") is k
    assert replace(k, pattern=None) != k
