"""Bad input: every case raises HighDFormatError naming the file and the column / line."""

import pytest
from _highd_hand import RECORDING_META, TRACKS_META, hand_tracks, write_hand_recording

from hpamoec.data import highd
from hpamoec.data.highd import load_recording
from hpamoec.data.highd_read import HighDFormatError, read_raw


def _replace_line(text: str, line_no: int, old: str, new: str) -> str:
    lines = text.splitlines(keepends=True)
    assert old in lines[line_no - 1]
    lines[line_no - 1] = lines[line_no - 1].replace(old, new, 1)
    return "".join(lines)


def test_error_is_a_value_error():
    assert issubclass(HighDFormatError, ValueError)


@pytest.mark.parametrize("kind", ["tracks", "tracksMeta", "recordingMeta"])
def test_missing_file(hand_dir, kind):
    (hand_dir / f"01_{kind}.csv").unlink()
    with pytest.raises(HighDFormatError, match=rf"missing file.*01_{kind}\.csv"):
        load_recording(hand_dir, 1)


def test_recording_that_does_not_exist(hand_dir):
    with pytest.raises(HighDFormatError, match=r"recording 07 does not exist.*recordings there: 01"):
        load_recording(hand_dir, 7)
    with pytest.raises(HighDFormatError, match="not an integer"):
        load_recording(hand_dir, "abc")


def test_directory_that_does_not_exist(tmp_path):
    with pytest.raises(HighDFormatError, match="does not exist"):
        load_recording(tmp_path / "nowhere", 1)


@pytest.mark.parametrize("column", ["xVelocity", "laneId", "frame"])
def test_missing_tracks_column(tmp_path, column):
    header, *rest = hand_tracks().splitlines(keepends=True)
    cols = header.strip().split(",")
    k = cols.index(column)
    drop = lambda line: ",".join(v for i, v in enumerate(line.strip().split(",")) if i != k) + "\n"  # noqa: E731
    root = write_hand_recording(tmp_path, tracks="".join(drop(line) for line in [header, *rest]))
    with pytest.raises(HighDFormatError, match=rf"01_tracks\.csv: missing column\(s\) \['{column}'\]"):
        read_raw(root, 1)


def test_misnamed_column_is_pointed_out(tmp_path):
    text = hand_tracks().replace("xVelocity", "xvelocity", 1)
    root = write_hand_recording(tmp_path, tracks=text)
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: missing column.*'xVelocity'.*misnamed\? 'xVelocity' \(found 'xvelocity'\)"):
        read_raw(root, 1)


def test_misnamed_meta_column(tmp_path):
    root = write_hand_recording(tmp_path, tracks_meta=TRACKS_META.replace("drivingDirection", "direction"))
    with pytest.raises(HighDFormatError, match=r"01_tracksMeta\.csv: missing column.*'drivingDirection'.*unexpected column.*'direction'"):
        read_raw(root, 1)


def test_non_numeric_track_value_names_column_and_line(tmp_path):
    text = _replace_line(hand_tracks(), 4, "12.000", "12.0x")  # line 4 = id 1, frame 3
    root = write_hand_recording(tmp_path, tracks=text)
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: column 'x', line 4: '12\.0x' is not a finite number"):
        read_raw(root, 1)


def test_empty_and_infinite_values(tmp_path):
    text = _replace_line(hand_tracks(), 3, ",25.00,", ",,")  # xVelocity missing
    with pytest.raises(HighDFormatError, match=r"column 'xVelocity', line 3: empty value"):
        read_raw(write_hand_recording(tmp_path / "a", tracks=text), 1)
    text = _replace_line(hand_tracks(), 6, "300.000", "inf")
    with pytest.raises(HighDFormatError, match=r"column 'x', line 6: inf is not a finite number"):
        read_raw(write_hand_recording(tmp_path / "b", tracks=text), 1)


def test_non_integer_id(tmp_path):
    text = _replace_line(hand_tracks(), 2, "1,1,", "1,1.5,")
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: column 'id', line 2: .*not an integer"):
        read_raw(write_hand_recording(tmp_path, tracks=text), 1)


def test_non_numeric_meta_values(tmp_path):
    meta = _replace_line(TRACKS_META, 3, "16.00", "long")
    with pytest.raises(HighDFormatError, match=r"01_tracksMeta\.csv: column 'width', line 3: 'long'"):
        read_raw(write_hand_recording(tmp_path / "a", tracks_meta=meta), 1)
    rec = RECORDING_META.replace("8.00;11.50", "8.00;eleven")
    with pytest.raises(HighDFormatError, match=r"01_recordingMeta\.csv: column 'upperLaneMarkings'"):
        read_raw(write_hand_recording(tmp_path / "b", recording_meta=rec), 1)
    rec = RECORDING_META.replace(",25,2,", ",fast,2,")
    with pytest.raises(HighDFormatError, match=r"01_recordingMeta\.csv: column 'frameRate', line 2: 'fast'"):
        read_raw(write_hand_recording(tmp_path / "c", recording_meta=rec), 1)


def test_inconsistent_tables(tmp_path):
    # tracksMeta says id 2 ends at frame 6, tracks stop at 5
    meta = _replace_line(TRACKS_META, 3, "2,5,4", "2,6,5")
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: column 'frame', id 2: rows cover frames 2\.\.5"):
        read_raw(write_hand_recording(tmp_path / "a", tracks_meta=meta), 1)
    # a track row of an id that tracksMeta does not know
    text = hand_tracks() + hand_tracks().splitlines(keepends=True)[1].replace("1,1,", "1,9,", 1)
    with pytest.raises(HighDFormatError, match=r"column 'id', line 13 .*id 9 is not in 01_tracksMeta\.csv"):
        read_raw(write_hand_recording(tmp_path / "b", tracks=text), 1)
    # a vehicle without rows
    meta = TRACKS_META + "4,4.00,2.00,1,2,2,Car,2,1.0,20,20,20,-1,-1,-1,0\n"
    with pytest.raises(HighDFormatError, match=r"01_tracksMeta\.csv: column 'id', line 5: id 4 has no rows"):
        read_raw(write_hand_recording(tmp_path / "c", tracks_meta=meta), 1)
    # a driving direction that does not exist
    meta = _replace_line(TRACKS_META, 2, ",Car,2,", ",Car,3,")
    with pytest.raises(HighDFormatError, match=r"column 'drivingDirection', line 2 \(id 1\): 3 must be 1"):
        read_raw(write_hand_recording(tmp_path / "d", tracks_meta=meta), 1)
    # the recording's own id disagrees with its file name
    rec = RECORDING_META.replace("\n1,25", "\n4,25", 1)
    with pytest.raises(HighDFormatError, match=r"column 'id', line 2: 4 does not match"):
        read_raw(write_hand_recording(tmp_path / "e", recording_meta=rec), 1)
    # a duplicated (id, frame) row
    text = hand_tracks() + hand_tracks().splitlines(keepends=True)[1]
    with pytest.raises(HighDFormatError, match=r"duplicate \(id, frame\) row"):
        read_raw(write_hand_recording(tmp_path / "f", tracks=text), 1)


def test_empty_file(tmp_path):
    root = write_hand_recording(tmp_path, tracks="")
    with pytest.raises(HighDFormatError, match=r"01_tracks\.csv: file is empty"):
        read_raw(root, 1)


def test_nothing_half_loaded(tmp_path, monkeypatch):
    """A bad tracks file is caught before any conversion (no Scene is ever built)."""
    built = []
    monkeypatch.setattr(highd, "_scene", lambda *a, **k: built.append(1))
    text = _replace_line(hand_tracks(), 12, "97.600", "oops")  # the very last row
    with pytest.raises(HighDFormatError, match=r"column 'x', line 12: 'oops'"):
        load_recording(write_hand_recording(tmp_path, tracks=text), 1)
    assert built == []
