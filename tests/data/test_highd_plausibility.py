"""Plausibility: well-formed but physically impossible values are refused, naming file, column, line and rule.

One test per kind of impossible value first, then one per documented range (docs/highd.md,
"Plausibility"), and a check that the documented table and the constants agree.
"""

from __future__ import annotations

import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from _highd_fuzz import MUTATIONS, copy_tables, outcome, read_tables, write_base, write_tables
from _highd_hand import RECORDING_META, TRACKS_META, hand_tracks, write_hand_recording

from hpamoec.data import highd_read as H
from hpamoec.data.highd import load_recording
from hpamoec.data.highd_read import HighDFormatError, read_raw

DOCS = Path(__file__).resolve().parents[2] / "docs" / "highd.md"


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return read_tables(write_base(tmp_path_factory.mktemp("plaus_base")))


def _col(tables, kind: str, name: str) -> int:
    return tables[kind][0].index(name)


def _with_cell(text: str, line: int, column: str, value: str) -> str:
    """``text`` (a CSV file, line 1 = header) with the cell of ``column`` on ``line`` set to ``value``."""
    lines = text.splitlines(keepends=True)
    cells = lines[line - 1].rstrip("\n").split(",")
    cells[lines[0].strip().split(",").index(column)] = value
    lines[line - 1] = ",".join(cells) + "\n"
    return "".join(lines)


def _refused(tmp_path, tables) -> str:
    write_tables(tmp_path, tables)
    with pytest.raises(HighDFormatError) as info:
        load_recording(tmp_path, 1)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


# --- one per kind of impossible value -------------------------------------------------------


def test_every_driving_direction_swapped_is_refused(base, tmp_path):
    t = copy_tables(base)
    MUTATIONS["swap_directions"](t, None)
    msg = _refused(tmp_path, t)
    assert re.search(r"01_tracks\.csv: column 'xVelocity', line \d+ \(id 1, frame 1\): 30\.0 disagrees with "
                     r"drivingDirection 1 in 01_tracksMeta\.csv \(toward -x: xVelocity must be <= 1 m/s\)", msg), msg


def test_a_standing_vehicle_with_swapped_direction_is_refused_by_its_lane(tmp_path):
    """xVelocity 0 agrees with both directions; the centre on the other carriageway does not."""
    text = hand_tracks()
    lines = text.splitlines(keepends=True)
    for i in range(9, 12):  # id 3 (direction 1): stands still
        lines[i] = lines[i].replace(",-30.00,", ",0.00,", 1)
    meta = TRACKS_META.replace("3,5.00,2.00,1,3,3,Car,1,", "3,5.00,2.00,1,3,3,Car,2,")
    root = write_hand_recording(tmp_path, tracks="".join(lines), tracks_meta=meta)
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: column 'y', line 10 \(id 3, frame 1\): 16\.125 puts "
                                               r"the centre .* off the carriageway of drivingDirection 2: it must lie "
                                               r"in \[20, 33\.5\] m"):
        read_raw(root, 1)


def test_one_row_with_a_huge_width_is_refused(base, tmp_path):
    t = copy_tables(base)
    t["tracks"][1][7][_col(t, "tracks", "width")] = "1e9"
    msg = _refused(tmp_path, t)
    assert re.search(r"01_tracks\.csv: column 'width', line 9 \(id 1, frame 8\): 1000000000\.0 must lie in "
                     r"\[1, 30\] m \(the vehicle's length\)", msg), msg


@pytest.mark.parametrize("shift", [10**9, 10**12])
def test_shifted_frames_are_refused_without_allocating(base, tmp_path, shift):
    t = copy_tables(base)
    MUTATIONS["shift_frames"](t, 0, shift)
    write_tables(tmp_path, t)
    tracemalloc.start()
    try:
        with pytest.raises(HighDFormatError) as info:
            load_recording(tmp_path, 1)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert re.search(rf"01_tracksMeta\.csv: column 'finalFrame', line 2 \(id 1\): {shift + 30} lies after the "
                     r"recording's end: frames must be <= 59 \(\(duration \+ 1 s\) x frameRate in "
                     r"01_recordingMeta\.csv\)", str(info.value)), str(info.value)
    # 59 = (duration 1.36 s (last frame 34 / 25 Hz) + 1 s) x 25 Hz
    assert peak < 20e6  # bytes: the files' size, nothing sized by the frame numbers


def test_frames_after_the_end_in_tracks_alone_are_refused(tmp_path):
    text = hand_tracks()
    lines = text.splitlines(keepends=True)
    lines[1] = "1000000" + lines[1][1:]  # id 1's first row, frame 1 -> 1000000
    root = write_hand_recording(tmp_path, tracks="".join(lines))
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: column 'frame', line 2 \(id 1, frame 1000000\): "
                                               r"1000000 lies after the recording's end: frames must be <= 30"):
        read_raw(root, 1)


@pytest.mark.parametrize("kind,column,line", [("tracks", "id", 2), ("tracksMeta", "id", 2),
                                              ("tracks", "precedingId", 5)])
def test_an_id_of_1e19_is_refused(base, tmp_path, kind, column, line):
    t = copy_tables(base)
    t[kind][1][line - 2][_col(t, kind, column)] = "10000000000000000000"  # 1e19 > int64 max: used to wrap
    msg = _refused(tmp_path, t)
    assert re.search(rf"01_{kind}\.csv: column '{column}', line {line}: 10000000000000000000 is not an integer of "
                     r"at most 9007199254740992 in magnitude", msg), msg


def test_an_id_beyond_32_bits_is_refused(base, tmp_path):
    t = copy_tables(base)
    t["tracks"][1][0][_col(t, "tracks", "precedingId")] = str(2**40)
    msg = _refused(tmp_path, t)
    assert re.search(r"01_tracks\.csv: column 'precedingId', line 2 \(id 1, frame 1\): 1099511627776 is not a "
                     r"vehicle id or 0 \(none\): must lie in \[0, 2147483647\]", msg), msg


@pytest.mark.parametrize("kind,column", [("tracks", "laneId"), ("tracks", "frame"), ("tracksMeta", "numFrames"),
                                         ("recordingMeta", "numVehicles")])
@pytest.mark.parametrize("value", ["inf", "-inf"])
def test_inf_in_an_integer_column_names_file_and_column(base, tmp_path, kind, column, value):
    t = copy_tables(base)
    t[kind][1][0][_col(t, kind, column)] = value
    msg = _refused(tmp_path, t)
    assert re.search(rf"01_{kind}\.csv: column '{column}', line 2: {value} is not an integer", msg), msg


@pytest.mark.parametrize("value,shown", [("1e9", "1000000000.0"), ("0.5", "0.5"), ("1000", "1000.0")])
def test_implausible_frame_rate_is_refused(tmp_path, value, shown):
    rec = RECORDING_META.replace("\n1,25,", f"\n1,{value},", 1)
    root = write_hand_recording(tmp_path, recording_meta=rec)
    with pytest.raises(HighDFormatError, match=rf"01_recordingMeta\.csv: column 'frameRate', line 2: {re.escape(shown)} "
                                               r"must lie in \[5, 120\] Hz \(HighD: 25\)"):
        read_raw(root, 1)


# --- the other documented ranges ---------------------------------------------------------------


@pytest.mark.parametrize("value", ["0", "-5", "1e9", "130", "1", "4.9"])
def test_implausible_speed_limit_is_refused(tmp_path, value):
    rec = RECORDING_META.replace(",33.33,", f",{value},", 1)
    with pytest.raises(HighDFormatError, match=r"column 'speedLimit', line 2: .* must be -1 \(no limit\) or must lie in "
                                               r"\[5, 50\] m/s"):
        read_raw(write_hand_recording(tmp_path, recording_meta=rec), 1)


def test_no_speed_limit_is_accepted(tmp_path):
    rec = RECORDING_META.replace(",33.33,", ",-1,", 1)
    assert load_recording(write_hand_recording(tmp_path, recording_meta=rec), 1).speed_limit is None


@pytest.mark.parametrize("value", ["0", "-1", "7200", "1e9"])
def test_implausible_duration_is_refused(tmp_path, value):
    rec = RECORDING_META.replace(",0.20,", f",{value},", 1)
    with pytest.raises(HighDFormatError, match=r"column 'duration', line 2: .* must lie in \(0, 3600\] s"):
        read_raw(write_hand_recording(tmp_path, recording_meta=rec), 1)


@pytest.mark.parametrize("markings,rule", [
    ("8.00;8.50;15.25;19.00", r"the lane between markings 8 and 8\.5 is 0\.5 m wide; lane widths must lie in \[2, 6\] m"),
    ("8.00;11.50;15.25;29.00", r"is 13\.75 m wide"),
    ("-5000;-4996;-4992", r"must lie within \+-1000 m"),
    (";".join(str(8 + 3.5 * k) for k in range(11)), r"11 markings = 10 lanes; at most 8 lanes"),
])
def test_implausible_lane_markings_are_refused(tmp_path, markings, rule):
    rec = RECORDING_META.replace("8.00;11.50;15.25;19.00", markings, 1)
    with pytest.raises(HighDFormatError, match=r"01_recordingMeta\.csv: column 'upperLaneMarkings', line 2: .*" + rule):
        read_raw(write_hand_recording(tmp_path, recording_meta=rec), 1)


@pytest.mark.parametrize("kind,column,value,rule", [
    # tracks.csv line 3 = id 1 (direction 2, x 11 m, 25 m/s) at frame 2
    ("tracks", "x", "1e9", r"\+ width must be <= 1000 m"),
    ("tracks", "x", "-1e9", r"must be >= -1000 m"),
    ("tracks", "xVelocity", "150.0", r"gives a speed above 100 m/s"),
    ("tracks", "yVelocity", "-25.0", r"must lie in \+-20 m/s"),
    ("tracks", "xAcceleration", "1e9", r"must lie in \+-500 m/s\^2"),
    ("tracks", "yAcceleration", "-600", r"must lie in \+-500 m/s\^2"),
    ("tracks", "height", "0.1", r"must lie in \[0\.5, 5\] m \(the vehicle's width\)"),
    ("tracks", "laneId", "12", r"must lie in \[1, 8\]"),
    ("tracks", "followingId", "-3", r"is not a vehicle id or 0"),
    ("tracks", "y", "1e6", r"off the carriageway of drivingDirection 2"),
    # tracksMeta.csv line 2 = id 1
    ("tracksMeta", "width", "1e9", r"must lie in \[1, 30\] m \(the vehicle's length\)"),
    ("tracksMeta", "height", "0", r"must lie in \[0\.5, 5\] m"),
    ("tracksMeta", "class", "Bus", r"must be one of \['Car', 'Truck'\]"),
    ("tracksMeta", "numLaneChanges", "-1", r"must lie in \[0, numFrames\]"),
    ("tracksMeta", "id", "0", r"is not a vehicle id"),
    # the statistics columns: unused by the replay, still within physical ranges
    ("tracksMeta", "meanXVelocity", "-9.2e18", r"must lie in \[-100, 100\] m/s \(SPEED_MAX\)"),
    ("tracksMeta", "meanXVelocity", "30", r"must lie between minXVelocity and maxXVelocity"),
    ("tracksMeta", "minTHW", "-5", r"must be finite and >= 0 or -1 \(none\)"),
    ("tracksMeta", "traveledDistance", "1e9", r"must lie in \[0, 1000\] m"),
    ("tracks", "dhw", "-3", r"must lie in \[0, 1000\] m \(finite\)"),
    ("tracks", "precedingXVelocity", "1e9", r"must lie in \[-100, 100\] m/s \(finite\)"),
])
def test_implausible_values_are_refused(tmp_path, kind, column, value, rule):
    if kind == "tracks":
        files, where = {"tracks": _with_cell(hand_tracks(), 3, column, value)}, r"line 3 \(id 1, frame 2\)"
    else:
        files, where = {"tracks_meta": _with_cell(TRACKS_META, 2, column, value)}, r"line 2 \(id \d+\)"
    with pytest.raises(HighDFormatError, match=rf"01_{kind}\.csv: column '{column}', {where}: .*{rule}"):
        read_raw(write_hand_recording(tmp_path, **files), 1)


@pytest.mark.parametrize("kind, column", [("tracks", "ttc"), ("tracks", "frontSightDistance"), ("tracks", "thw"),
                                          ("tracksMeta", "minDHW"), ("tracksMeta", "minTTC"),
                                          ("recordingMeta", "totalDrivenTime")])
@pytest.mark.parametrize("value, shown", [("inf", "inf"), ("-inf", "-inf"), ("1e400", "inf")])
def test_a_non_finite_number_is_refused_in_any_column(base, tmp_path, kind, column, value, shown):
    """inf, or 1e400 (read as inf), in a column the replay does not read (ttc, sight distances,
    the statistics) was accepted: every number of every file must be finite."""
    t = copy_tables(base)
    t[kind][1][0][_col(t, kind, column)] = value
    msg = _refused(tmp_path, t)
    assert re.search(rf"01_{kind}\.csv: column '{column}', line 2: {re.escape(shown)} is not a finite number", msg), msg


def _tracks_with(tables, column: str, line: int, value: str):
    t = copy_tables(tables)
    t["tracks"][1][line - 2][_col(t, "tracks", column)] = value
    return t


def test_an_acceleration_the_velocities_do_not_show_is_refused(base, tmp_path):
    """One row of xAcceleration = -500 m/s^2 (under the old sanity bound of 500) in a track whose
    xVelocity is constant: refused by ACCELERATION_MISMATCH_MAX; 40 m/s^2 off is within it."""
    msg = _refused(tmp_path, _tracks_with(base, "xAcceleration", 5, "-500"))
    assert re.search(r"01_tracks\.csv: column 'xAcceleration', line 5 \(id 1, frame 4\): -500\.0 is more than 50 "
                     r"m/s\^2 from the change of xVelocity over its frames", msg), msg
    msg = _refused(tmp_path, _tracks_with(base, "yAcceleration", 7, "80"))
    assert "column 'yAcceleration', line 7" in msg and "change of yVelocity" in msg
    write_tables(tmp_path, _tracks_with(base, "xAcceleration", 5, "40"))
    load_recording(tmp_path, 1)


@pytest.mark.parametrize("cls, column, value, rule", [
    ("Car", "height", "1.00", r"must lie in \[1\.2, 3\] m for a Car \(its width"),
    ("Car", "width", "25.00", r"must lie in \[2, 12\] m for a Car \(its length"),
    ("Truck", "width", "3.00", r"must lie in \[4, 30\] m for a Truck \(its length"),
    ("Truck", "height", "1.50", r"must lie in \[1\.8, 5\] m for a Truck \(its width"),
])
def test_a_size_implausible_for_the_class_is_refused(base, tmp_path, cls, column, value, rule):
    t = copy_tables(base)
    row = next(r for r in t["tracksMeta"][1] if r[_col(t, "tracksMeta", "class")] == cls)
    row[_col(t, "tracksMeta", column)] = value
    msg = _refused(tmp_path, t)
    assert re.search(rf"01_tracksMeta\.csv: column '{column}', line \d+ \(id \d+\): {re.escape(str(float(value)))} {rule}",
                     msg), msg


def test_tracks_meta_headers_swapped_are_refused(base, tmp_path):
    """tracksMeta's 'width' and 'minXVelocity' headers swapped, the data not moved: a car 'length'
    of its speed, refused for its class; every vehicle's height set to 1 m: refused as well; and a
    box in tracks.csv other than tracksMeta's: refused naming both files."""
    synth = read_tables(write_base(tmp_path / "synth", synth_seconds=10.0))  # speeds ~18 m/s: within [1, 30] m
    header = synth["tracksMeta"][0]
    i, j = header.index("width"), header.index("minXVelocity")
    header[i], header[j] = header[j], header[i]
    msg = _refused(tmp_path, synth)
    assert re.search(r"01_tracksMeta\.csv: column 'width', line \d+ \(id \d+\): [\d.]+ must lie in \[2, 12\] m for a "
                     r"Car \(its length", msg), msg
    t = copy_tables(base)
    for row in t["tracksMeta"][1]:
        row[_col(t, "tracksMeta", "height")] = "1.00"
    assert "column 'height'" in _refused(tmp_path, t)
    msg = _refused(tmp_path, _tracks_with(base, "width", 4, "4.80"))
    assert re.search(r"01_tracks\.csv: column 'width', line 4 \(id 1, frame 3\): 4\.8 differs from the vehicle's "
                     r"'width' in 01_tracksMeta\.csv by more than 0\.05 m", msg), msg


def test_synthetic_recordings_pass_every_plausibility_check(tmp_path):
    """What `hpamoec highd synth` writes (simulated traffic, accelerations up to ~100 m/s^2 from
    the simulator's one-frame steering changes) is read whole."""
    from hpamoec.data.synth import synthesise

    synthesise(tmp_path, seconds=20.0, warmup=5.0, seed=3, recordings=2)
    for rid in (1, 2):
        raw = read_raw(tmp_path, rid)
        assert len(raw.tracks) > 1000 and set(raw.tracks_meta["class"]) <= set(H.VEHICLE_CLASSES)


@pytest.mark.parametrize("mutation", [("scale_column", -1.0), ("set_column", "195.75")])
def test_positions_that_disagree_with_the_velocities_are_refused(base, tmp_path, mutation):
    """Negated or frozen x (accepted before): id 1 moves 30 m/s, i.e. 1.2 m per frame; now -1.2 or 0."""
    t = copy_tables(base)
    name, arg = mutation
    MUTATIONS[name](t, "tracks", _col(t, "tracks", "x"), arg)
    msg = _refused(tmp_path, t)
    miss = "2.4" if name == "scale_column" else "1.2"
    assert re.search(rf"01_tracks\.csv: column 'x', line 3 \(id 1, frame 2\): .* is {miss} m away from where the "
                     r"previous frame and xVelocity put it \(at most 1 m per frame\)", msg), msg


def test_a_section_of_no_length_is_refused(base, tmp_path):
    """Every box left of the image origin (x + width <= 0) would give x_extent <= 0."""
    t = copy_tables(base)
    c = _col(t, "tracks", "x")
    for row in t["tracks"][1]:
        row[c] = "-100"
    msg = _refused(tmp_path, t)
    assert re.search(r"01_tracks\.csv: column 'x', line \d+ \(id \d+, frame \d+\): -100\.0 \+ width 15\.0 is the "
                     r"largest x \+ width: the recorded section \[0, max\(x \+ width\)\] must have a positive length",
                     msg), msg


def test_a_standstill_jitter_against_the_direction_is_accepted(tmp_path):
    """xVelocity up to REVERSE_SPEED_MAX against the direction (standstill noise) is not refused."""
    text = hand_tracks()
    for line in range(2, 6):  # id 1, direction 2: standing at x = 10 m, velocity noise -0.9 m/s
        text = _with_cell(_with_cell(text, line, "x", "10.000"), line, "xVelocity", "-0.90")
    rec = load_recording(write_hand_recording(tmp_path, tracks=text), 1)
    assert rec.scenes[2].vx.min() == pytest.approx(-0.9)
    assert outcome(tmp_path / "again", read_tables(tmp_path)) == ("accepted", "")


# --- the documented table and the constants agree -----------------------------------------------


def _doc_table() -> dict[str, str]:
    text = DOCS.read_text()
    part = text[text.index("### Plausibility"):]
    rows = re.findall(r"^\| `([A-Z_]+)` \| ([^|]+) \|", part, flags=re.M)
    return {name: rng.strip() for name, rng in rows}


def test_every_threshold_is_documented_with_its_value():
    table = _doc_table()
    consts = [n for n in dir(H) if n.isupper() and n.endswith(("_RANGE", "_MAX", "_MIN", "_SLACK", "_CLASSES"))]
    assert set(consts) <= set(table), f"undocumented: {sorted(set(consts) - set(table))}"
    for name in consts:
        value = getattr(H, name)
        numbers = [float(v) for v in np.atleast_1d(value)] if not name.endswith("_CLASSES") else None
        doc = table[name].replace(",", "")
        if numbers is None:
            assert all(c in doc for c in value), (name, doc)
        else:
            found = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e\d+)?", doc)]
            assert all(any(abs(n - f) <= 1e-9 * max(1.0, abs(n)) for f in found) for n in numbers), (name, doc)


# --- plausibility across columns -------------------------------------------------------------


def _slow_vehicle(sign: float = 1.0) -> tuple[str, str]:
    """Tracks and tracksMeta with id 1 (direction 2) at 6.8 m/s for 25 frames; x times ``sign``."""
    lines = hand_tracks().splitlines(keepends=True)
    others = [ln for ln in lines[1:] if ln.split(",")[1] != "1"]
    rows = [_with_cell(_with_cell(_with_cell(_with_cell(lines[0] + lines[1], 2, "frame", str(1 + k)), 2, "x",
                                             f"{sign * (10 + 6.8 / 25 * k):.3f}"), 2, "xVelocity", "6.80"),
                       2, "y", "22.375").splitlines(keepends=True)[1] for k in range(25)]
    meta = TRACKS_META.replace("1,4.00,2.00,1,4,4,Car,2,3.00,25.00,25.00,25.00", "1,4.00,2.00,1,25,25,Car,2,6.53,6.80,6.80,6.80")
    return lines[0] + "".join(rows + others), meta


def test_one_vehicle_with_x_negated_is_refused_over_its_track(tmp_path):
    """Backwards at -6.8 m/s while xVelocity says +6.8: 0.54 m per frame slips under the per-frame
    bound (1 m), the whole track does not."""
    tracks, meta = _slow_vehicle()
    read_raw(write_hand_recording(tmp_path / "ok", tracks=tracks, tracks_meta=meta), 1)  # as written: fine
    tracks, meta = _slow_vehicle(sign=-1.0)
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: column 'x', id 1, lines 2\.\.26: the track moves "
                                               r"-6\.53 m from frame 1 to 25 but xVelocity integrates to \+6\.53 m; "
                                               r"they may differ by at most 2 m \+ 0\.1 x the distance travelled"):
        read_raw(write_hand_recording(tmp_path / "neg", tracks=tracks, tracks_meta=meta), 1)


def test_a_truncated_recording_meta_that_loses_a_marking_is_refused(tmp_path):
    """id 1 drives in direction 2's second lane (laneId 7); the file cut inside lowerLaneMarkings
    keeps two markings, so laneId 7 becomes the area beyond the road."""
    text = hand_tracks()
    for line in range(2, 6):
        text = _with_cell(_with_cell(text, line, "y", f"{25.625 + 0.02 * (line - 2):.3f}"), line, "laneId", "7")
    read_raw(write_hand_recording(tmp_path / "ok", tracks=text), 1)
    cut = RECORDING_META.rstrip("\n")[: -len(";28.50")]
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: column 'laneId', line 2 \(id 1, frame 1\): 7 is not "
                                               r"a lane of drivingDirection 2: 01_recordingMeta\.csv's 2 "
                                               r"lowerLaneMarkings make its lanes laneId 6\.\.6 \(a lost marking\?\)"):
        read_raw(write_hand_recording(tmp_path / "cut", tracks=text, recording_meta=cut), 1)


@pytest.mark.parametrize("column, value, rule", [
    ("duration", "100.00", r"column 'duration', line 2: 100 s but the last frame in 01_tracksMeta\.csv is 5 "
                           r"\(0\.20 s\): the frames must reach the recording's end within 1 s"),
    ("numVehicles", "4", r"column 'numVehicles', line 2: 4 must equal numCars \+ numTrucks \(2 \+ 1\)"),
    ("numCars", "3", r"column 'numVehicles', line 2: 3 must equal numCars \+ numTrucks \(3 \+ 1\)"),
    ("totalDrivenTime", "-inf", r"column 'totalDrivenTime', line 2: -inf is not a finite number"),
])
def test_recording_meta_totals_must_describe_the_data(tmp_path, column, value, rule):
    meta = _with_cell(RECORDING_META, 2, column, value)
    with pytest.raises(HighDFormatError, match=rf"01_recordingMeta\.csv: {rule}"):
        read_raw(write_hand_recording(tmp_path, recording_meta=meta), 1)


def test_num_vehicles_must_count_the_tracks_meta_rows(tmp_path):
    meta = _with_cell(_with_cell(RECORDING_META, 2, "numVehicles", "4"), 2, "numCars", "3")
    with pytest.raises(HighDFormatError, match=r"01_recordingMeta\.csv: column 'numVehicles', line 2: 4 but "
                                               r"01_tracksMeta\.csv lists 3 vehicles \(the counts must agree\)"):
        read_raw(write_hand_recording(tmp_path, recording_meta=meta), 1)
