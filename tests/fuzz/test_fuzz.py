"""The CI slice of the fuzz suite: every decoder and reader, fed seeded mutations of real
captures and valid encodings, raises only its own error, within 10 ms an input, and what it
accepts is well-formed (see targets.py). ``bench/fuzz.py`` runs the same streams longer.

The slice is :data:`mutate.CI_CASES` inputs over all targets (``MOCAPNAV_FUZZ_CASES=100000``
for a longer local run). A failure names the target, the case, the seed and the mutators;
``python bench/fuzz.py --only TARGET --inputs N`` (N past the case) reproduces it and writes
the input to a file.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import mutate as M
import pytest
import targets as T

CASES = M.ci_cases(len(T.TARGETS))


def _shown(data: bytes, limit: int = 160) -> str:
    return repr(data[:limit]) + (f" ... ({len(data)} bytes)" if len(data) > limit else "")


@pytest.fixture
def scratch() -> Iterator[Path]:
    with T.scratch() as d:
        yield Path(d)


@pytest.mark.parametrize("target", T.TARGETS, ids=[t.name for t in T.TARGETS])
def test_fuzz(target: T.Target, scratch: Path) -> None:
    report = T.fuzz(target, CASES, scratch)
    lines = [f"{f}\n    input: {_shown(f.data)}" for f in report.failures[:5]]
    assert report.n_failures == 0, (
        f"{report.n_failures} of {report.cases} inputs failed "
        f"(python bench/fuzz.py --only {target.name} --inputs {report.cases}):\n"
        + "\n".join(lines))
    # the mutations reach past the first check and still get refused: both outcomes occur
    assert report.accepted >= CASES // 50, report
    if not target.name.startswith("mavlink"):  # MAVLink drops junk, it never raises on bytes
        assert report.rejected >= CASES // 50, report


@pytest.mark.parametrize("k", [pytest.param(k, marks=pytest.mark.xfail(
    strict=True, reason=f"{k.owner}: {k.summary}")) for k in T.KNOWN],
    ids=[f"{k.target}-{k.problem}-{i}" for i, k in enumerate(T.KNOWN)])
def test_known_defect_of_another_file(k: T.Known) -> None:
    """A defect the fuzzing found in a file this suite does not own, with its input. When
    the owner fixes it this passes, and strict xfail fails: delete the KNOWN entry."""
    outcome = T.replay_input(T.BY_NAME[k.target], k.reproducer)
    assert not outcome.problem, f"{outcome.problem}: {outcome.detail}"


@pytest.mark.parametrize("k", T.REGRESSIONS,
                         ids=[f"{k.target}-{k.problem}-{i}" for i, k in enumerate(T.REGRESSIONS)])
def test_fixed_defects_stay_fixed(k: T.Known) -> None:
    """Inputs the fuzzing once broke a loader with: refused cleanly, in time, now."""
    outcome = T.replay_input(T.BY_NAME[k.target], k.reproducer)
    assert not outcome.problem, f"{outcome.problem}: {outcome.detail}"
