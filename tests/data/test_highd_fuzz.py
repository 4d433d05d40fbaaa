"""Property-based fuzzing of the HighD reader (hypothesis): corrupt a small recording, read it back.

Every outcome must be either a recording that passes the plausibility invariants
(_highd_fuzz.implausible: the documented ranges of docs/highd.md, checked on the converted
recording) or a HighDFormatError whose message is one line naming one of the files; no other
exception, and each example within the hypothesis deadline.
"""

from __future__ import annotations

import pytest
from _highd_fuzz import KINDS, MUTATIONS, NASTY, SHIFTS, copy_tables, outcome, read_tables, write_base

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

FUZZ = settings(max_examples=100, deadline=3000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

cell_values = st.one_of(
    st.sampled_from(NASTY),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-2**70, 2**70).map(str),
    st.text(max_size=6),
)
index = st.integers(0, 10**6)
kinds = st.sampled_from(KINDS)
mutation = st.one_of(
    st.tuples(st.just("set_cell"), st.tuples(kinds, index, index, cell_values)),
    st.tuples(st.just("set_column"), st.tuples(kinds, index, cell_values)),
    st.tuples(st.just("scale_column"), st.tuples(kinds, index, st.sampled_from((-1.0, 0.0, 1e-9, 3.6, 1e3, 1e9)))),
    st.tuples(st.just("drop_rows"), st.tuples(kinds, index, st.sampled_from((1, 2, 10, 10**6)))),
    st.tuples(st.just("duplicate_row"), st.tuples(kinds, index)),
    st.tuples(st.just("drop_column"), st.tuples(kinds, index)),
    st.tuples(st.just("swap_directions"), st.tuples(st.one_of(st.none(), index))),
    st.tuples(st.just("shift_frames"), st.tuples(index, st.one_of(st.sampled_from(SHIFTS), st.integers(-10**13, 10**13)))),
)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return read_tables(write_base(tmp_path_factory.mktemp("fuzz_base")))


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz_case")


def test_base_recording_is_accepted_and_plausible(base, work):
    assert outcome(work, copy_tables(base)) == ("accepted", "")


@FUZZ
@given(muts=st.lists(mutation, min_size=1, max_size=3))
def test_any_corruption_is_refused_cleanly_or_plausible(base, work, muts):
    t = copy_tables(base)
    done = [MUTATIONS[name](t, *args) for name, args in muts]
    kind, detail = outcome(work, t)
    assert kind in ("clean", "accepted"), f"{'; '.join(done)} -> {kind}: {detail}"


@FUZZ
@given(vehicles=st.sets(st.integers(0, 5), min_size=1))
def test_swapped_directions_are_always_refused(base, work, vehicles):
    t = copy_tables(base)
    for v in vehicles:
        MUTATIONS["swap_directions"](t, v)
    kind, detail = outcome(work, t)
    assert kind == "clean" and "drivingDirection" in detail, detail


@FUZZ
@given(vehicle=st.integers(0, 5), by=st.integers(-10**13, 10**13))
def test_shifted_frames_are_refused_or_stay_inside_the_recording(base, work, vehicle, by):
    t = copy_tables(base)
    MUTATIONS["shift_frames"](t, vehicle, by)
    kind, detail = outcome(work, t)
    assert kind in ("clean", "accepted"), detail
    if abs(by) > 10**6:  # far outside a recording of duration + 1 s at 25 Hz
        assert kind == "clean" and ("Frame" in detail or "frame" in detail), detail


@FUZZ
@given(kind=kinds, row=index, col=index, value=st.floats(allow_nan=True, allow_infinity=True))
def test_any_single_number_is_refused_cleanly_or_plausible(base, work, kind, row, col, value):
    t = copy_tables(base)
    MUTATIONS["set_cell"](t, kind, row, col, repr(value))
    got, detail = outcome(work, t)
    assert got in ("clean", "accepted"), detail
