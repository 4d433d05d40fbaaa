"""HighD-format files: the format (official column names, driving directions), the plausible
ranges of every value, and validated reading.

A HighD recording ``XX`` is three CSV files in one directory (``XX`` = two-digit id)::

    XX_recordingMeta.csv   one row: frame rate, speed limit, lane markings, ...
    XX_tracksMeta.csv      one row per vehicle: size, class, driving direction, frames, ...
    XX_tracks.csv          one row per (vehicle, frame): bounding box, velocities, neighbours, ...

:func:`read_raw` checks all three files completely (files present, every official column present,
numbers where numbers belong, ids and frames consistent, every value inside its documented
plausible range -- the constants below, docs/highd.md "Plausibility") and raises
:class:`HighDFormatError` naming the file, the column and line and the rule before anything is
built; nothing is allocated from a number that has not been checked. The conversion of a
validated recording to the road frame is :mod:`hpamoec.data.highd`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

# --------------------------------------------------------------------------------------------
# The format: official column names (highD-dataset tools, Python/src/data_management/read_csv.py)
# --------------------------------------------------------------------------------------------

TRACKS_COLUMNS: tuple[str, ...] = (
    "frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
    "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
    "precedingXVelocity", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
    "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
)
TRACKS_META_COLUMNS: tuple[str, ...] = (
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class",
    "drivingDirection", "traveledDistance", "minXVelocity", "maxXVelocity", "meanXVelocity",
    "minDHW", "minTHW", "minTTC", "numLaneChanges",
)
RECORDING_META_COLUMNS: tuple[str, ...] = (
    "id", "frameRate", "locationId", "speedLimit", "month", "weekDay", "startTime", "duration",
    "totalDrivenDistance", "totalDrivenTime", "numVehicles", "numCars", "numTrucks",
    "upperLaneMarkings", "lowerLaneMarkings",
)
NEIGHBOUR_COLUMNS: tuple[str, ...] = (
    "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
    "rightPrecedingId", "rightAlongsideId", "rightFollowingId",
)

# Column kinds: integer-valued, free text; every other column must be a number.
_INT_COLUMNS = {
    "tracks": {"frame", "id", "laneId", *NEIGHBOUR_COLUMNS},
    "tracksMeta": {"id", "initialFrame", "finalFrame", "numFrames", "drivingDirection", "numLaneChanges"},
    "recordingMeta": {"id", "locationId", "numVehicles", "numCars", "numTrucks"},
}
_TEXT_COLUMNS = {
    "tracks": set(),
    "tracksMeta": {"class"},
    "recordingMeta": {"month", "weekDay", "startTime", "upperLaneMarkings", "lowerLaneMarkings"},
}
_COLUMNS = {"tracks": TRACKS_COLUMNS, "tracksMeta": TRACKS_META_COLUMNS, "recordingMeta": RECORDING_META_COLUMNS}

DIRECTION_UPPER = 1  # upper lanes of the image, moving toward -x
DIRECTION_LOWER = 2  # lower lanes of the image, moving toward +x
DIRECTIONS = (DIRECTION_UPPER, DIRECTION_LOWER)

# --------------------------------------------------------------------------------------------
# Plausibility: documented physical ranges (docs/highd.md, "Plausibility" -- quantity, range, why).
# A value outside its range is refused with HighDFormatError naming file, column, line and rule.
# --------------------------------------------------------------------------------------------

FRAME_RATE_RANGE = (5.0, 120.0)  # [Hz] HighD: 25; video frame rates of drone cameras
SPEED_LIMIT_RANGE = (5.0, 50.0)  # [m/s] or exactly -1 (none); German motorway signs 60..130 km/h
DURATION_MAX = 3600.0  # [s] HighD recordings ~17 min (one drone battery); 1 h bounds every allocation
DURATION_SLACK = 1.0  # [s] frames may end this much after recordingMeta duration (its 2-decimal rounding)
SECTION_LENGTH_MAX = 1000.0  # [m] largest image x (x + width); HighD sections ~420 m
X_MIN = -SECTION_LENGTH_MAX  # [m] smallest box x; HighD's boxes lie in the image (x >= 0), written files may not
LENGTH_RANGE = (1.0, 30.0)  # [m] vehicle length (tracks/tracksMeta 'width'); EU long trucks 25.25 m
WIDTH_RANGE = (0.5, 5.0)  # [m] vehicle width ('height'); EU limit 2.55 m, wide loads ~4 m
SPEED_MAX = 100.0  # [m/s] hypot(xVelocity, yVelocity); 360 km/h, above any car seen on a motorway
LATERAL_SPEED_MAX = 20.0  # [m/s] |yVelocity|; lane changes ~1-3 m/s, synthetic steering spikes ~8 m/s
REVERSE_SPEED_MAX = 1.0  # [m/s] largest xVelocity against the driving direction (standstill noise)
ACCELERATION_MAX = 500.0  # [m/s^2] |x/yAcceleration|: a sanity bound (synthetic finite-difference spikes reach ~210)
LANE_WIDTH_RANGE = (2.0, 6.0)  # [m] spacing of adjacent lane markings; German lanes 2.5 (works) .. 3.75
LANES_MAX = 8  # lanes per direction (markings - 1); German motorways have at most 4-5 + shoulder
MOTION_MISMATCH_MAX = 1.0  # [m] per frame: |dx - mean xVelocity / frameRate| (and y) of consecutive frames
TRACK_DRIFT_SLACK = 2.0  # [m] over a whole track: |x_last - x_first - integral of xVelocity| <= this + ...
TRACK_DRIFT_MAX = 0.1  # [-] ... this share of the distance the velocities integrate to (and y)
OFF_CARRIAGEWAY_MAX = 5.0  # [m] how far a centre may lie beyond its direction's outer markings (shoulder)
ID_MAX = 2**31 - 1  # vehicle / location ids and counts: 32-bit signed integers
INT_MAX = 2**53  # |value| of any integer column: exactly representable as float64 and int64
VEHICLE_CLASSES = ("Car", "Truck")  # tracksMeta 'class' (HighD has exactly these two)
# [m] (length, width) ranges of each class: cars 3-5.5 m x 1.5-2.1 m (vans, a box margin, a short
# trailer: up to 12 m x 3 m), trucks and buses 6-25.25 m x 2.3-2.6 m (small trucks from 4 m, wide loads 5 m)
CLASS_SIZE_RANGES = {"Car": ((2.0, 12.0), (1.2, 3.0)), "Truck": ((4.0, 30.0), (1.8, 5.0))}
SIZE_MISMATCH_MAX = 0.05  # [m] a vehicle's box in tracks.csv vs tracksMeta.csv (the files' 2-decimal rounding)
ACCELERATION_MISMATCH_MAX = 50.0  # [m/s^2] |x/yAcceleration - the velocity's change per second| (5 g)


class HighDFormatError(ValueError):
    """A HighD-format file is missing, malformed or implausible; the message (one line) names the
    file and the column / line and the rule."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))  # one line, whatever a cell or parser said


def recording_paths(root: str | Path, recording_id: int | str) -> dict[str, Path]:
    """The three files of recording ``recording_id`` under ``root`` (``XX_<kind>.csv``)."""
    rid = _normalise_id(recording_id)
    root = Path(root)
    return {kind: root / f"{rid:02d}_{kind}.csv" for kind in ("recordingMeta", "tracksMeta", "tracks")}


def list_recordings(root: str | Path) -> list[int]:
    """Ids of the recordings in ``root``, ascending. A recording whose files are not all there (a
    partly copied folder), or a file named with a one-digit id (``3_tracks.csv``: HighD writes
    ``03_tracks.csv``), is refused rather than skipped: the folder would be tested on fewer
    recordings without a word. A folder with only some files of one recording lists none."""
    root = Path(root)
    if not root.is_dir():
        raise HighDFormatError(f"{root}: not a directory (expected a folder of XX_tracks.csv files)")
    kinds: dict[int, set[str]] = {}
    for p in root.glob("*.csv"):
        m = re.fullmatch(r"(\d+)_(recordingMeta|tracksMeta|tracks)\.csv", p.name)
        if m is None:
            continue
        if len(m.group(1)) < 2:
            raise HighDFormatError(f"{p}: a HighD file name has a two-digit recording id "
                                   f"({int(m.group(1)):02d}_{m.group(2)}.csv); rename it")
        kinds.setdefault(int(m.group(1)), set()).add(m.group(2))
    complete = sorted(rid for rid, got in kinds.items() if len(got) == 3)
    for rid, got in sorted(kinds.items()):
        if len(got) < 3 and complete:
            missing = [path.name for kind, path in recording_paths(root, rid).items() if kind not in got]
            raise HighDFormatError(f"{root}: recording {rid:02d} lacks {', '.join(missing)} (recordings "
                                   f"{', '.join(f'{i:02d}' for i in complete)} are complete); copy it whole or remove it")
    return complete


def _show(value: object) -> str:
    """A cell value for an error message (plain Python repr, not numpy's)."""
    return repr(value.item() if hasattr(value, "item") else value)


def _normalise_id(recording_id: int | str) -> int:
    try:
        rid = int(recording_id)
    except (TypeError, ValueError):
        raise HighDFormatError(f"recording id {recording_id!r} is not an integer (expected e.g. 1 or '01')") from None
    if rid < 0:
        raise HighDFormatError(f"recording id {recording_id!r} is negative")
    return rid


# --------------------------------------------------------------------------------------------
# Raw, validated tables
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RawRecording:
    """The three tables of one recording, validated (numeric columns are numeric dtypes).

    ``tracks`` is sorted by (id, frame). ``upper_markings`` / ``lower_markings`` are the lane
    marking y values (image coordinates, metres, ascending).
    """

    recording_id: int
    paths: Mapping[str, Path]
    recording_meta: pd.DataFrame
    tracks_meta: pd.DataFrame
    tracks: pd.DataFrame
    upper_markings: np.ndarray
    lower_markings: np.ndarray


def read_raw(root: str | Path, recording_id: int | str) -> RawRecording:
    """Read and validate the three files of a recording; nothing is returned half-checked."""
    rid = _normalise_id(recording_id)
    paths = recording_paths(root, rid)
    missing = [p for p in paths.values() if not p.is_file()]
    if missing:
        root = Path(root)
        if not root.is_dir():
            raise HighDFormatError(f"{root}: HighD directory does not exist")
        if len(missing) == 3:
            avail = list_recordings(root)
            raise HighDFormatError(
                f"recording {rid:02d} does not exist in {root} (no {paths['tracks'].name}, "
                f"{paths['tracksMeta'].name}, {paths['recordingMeta'].name}); "
                f"recordings there: {', '.join(f'{i:02d}' for i in avail) or 'none'}"
            )
        raise HighDFormatError(
            f"recording {rid:02d}: missing file(s) {', '.join(str(p) for p in missing)}"
        )
    tables = {kind: _read_table(path, kind) for kind, path in paths.items()}
    rec, meta, tracks = tables["recordingMeta"], tables["tracksMeta"], tables["tracks"]
    bounds = _validate_recording_meta(rec, paths["recordingMeta"], rid)
    _validate_tracks_meta(meta, paths["tracksMeta"], bounds, paths["recordingMeta"])
    tracks = _validate_tracks(tracks, paths["tracks"], meta, paths["tracksMeta"], bounds, paths["recordingMeta"])
    _validate_totals(meta, paths["tracksMeta"], bounds, paths["recordingMeta"])
    return RawRecording(rid, paths, rec, meta, tracks, bounds.upper, bounds.lower)


def _read_table(path: Path, kind: str) -> pd.DataFrame:
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise HighDFormatError(f"{path}: file is empty (expected a header with columns {list(_COLUMNS[kind])})") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise HighDFormatError(f"{path}: not a readable CSV file: {exc}") from None
    df.columns = [str(c).strip() for c in df.columns]
    expected = _COLUMNS[kind]
    missing = [c for c in expected if c not in df.columns]
    if missing:
        lower = {c.lower(): c for c in df.columns}
        hints = [f"{c!r} (found {lower[c.lower()]!r})" for c in missing if c.lower() in lower]
        extra = [c for c in df.columns if c not in expected]
        raise HighDFormatError(
            f"{path}: missing column(s) {missing}"
            + (f"; misnamed? {', '.join(hints)}" if hints else "")
            + (f"; unexpected column(s) {extra}" if extra else "")
            + f"; expected the HighD columns {list(expected)}"
        )
    if df.empty:
        raise HighDFormatError(f"{path}: no data rows")
    for col in expected:
        if col in _TEXT_COLUMNS[kind]:
            bad = df[col].isna()
            if bad.any():
                i = int(np.flatnonzero(bad.to_numpy())[0])
                raise HighDFormatError(f"{path}: column {col!r}, line {i + 2}: empty value")
            df[col] = df[col].astype(str).str.strip()
            continue
        values = df[col]
        if not pd.api.types.is_numeric_dtype(values) or pd.api.types.is_bool_dtype(values):
            values = pd.to_numeric(values.astype(str).str.strip(), errors="coerce")
        # every number must be finite, the columns the replay reads or not: inf, nan or 1e400 (which
        # parses as inf) is a damaged cell wherever it stands (HighD writes -1 for "none")
        bad = values.isna().to_numpy().copy()
        if col not in _INT_COLUMNS[kind]:  # an integer column's inf is refused below, as not an integer
            bad |= ~np.isfinite(values.to_numpy(dtype=float, na_value=np.nan))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            cell = df[col].iloc[i]
            what = "empty value" if pd.isna(cell) else f"{_show(cell)} is not a finite number"
            raise HighDFormatError(
                f"{path}: column {col!r}, line {i + 2}: {what} ({int(bad.sum())} bad value(s) in this column)"
            )
        if col in _INT_COLUMNS[kind]:
            arr = values.to_numpy(dtype=float)  # also uint64 / huge ints: checked before any int cast
            huge = ~(np.abs(arr) <= INT_MAX)  # inf, nan and beyond 2**53 (would wrap or lose digits)
            if huge.any():
                i = int(np.flatnonzero(huge)[0])
                raise HighDFormatError(f"{path}: column {col!r}, line {i + 2}: {_show(df[col].iloc[i])} is not an "
                                       f"integer of at most {INT_MAX} in magnitude (integer column)")
            frac = arr != np.round(arr)
            if frac.any():
                i = int(np.flatnonzero(frac)[0])
                raise HighDFormatError(f"{path}: column {col!r}, line {i + 2}: {_show(df[col].iloc[i])} is not an integer")
            values = pd.Series(arr.astype(np.int64), index=values.index)
        else:
            values = values.astype(np.float64)
        df[col] = values
    return df


def _parse_markings(text: str, path: Path, col: str) -> np.ndarray:
    parts = [p.strip() for p in str(text).split(";") if p.strip()]
    try:
        vals = np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise HighDFormatError(f"{path}: column {col!r}, line 2: {text!r} is not ';'-separated numbers") from None
    if not np.all(np.isfinite(vals)) or np.any(np.diff(vals) <= 0):
        raise HighDFormatError(f"{path}: column {col!r}, line 2: markings {text!r} must be finite and strictly increasing")
    if len(vals) > LANES_MAX + 1:
        raise HighDFormatError(f"{path}: column {col!r}, line 2: {len(vals)} markings = {len(vals) - 1} lanes; "
                               f"at most {LANES_MAX} lanes per direction are plausible")
    if np.any(np.abs(vals) > SECTION_LENGTH_MAX):
        raise HighDFormatError(f"{path}: column {col!r}, line 2: markings {text!r} must lie within "
                               f"+-{SECTION_LENGTH_MAX:g} m (image y)")
    widths = np.diff(vals)
    bad = np.flatnonzero((widths < LANE_WIDTH_RANGE[0]) | (widths > LANE_WIDTH_RANGE[1]))
    if bad.size:
        k = int(bad[0])
        raise HighDFormatError(
            f"{path}: column {col!r}, line 2: the lane between markings {vals[k]:g} and {vals[k + 1]:g} is "
            f"{widths[k]:g} m wide; lane widths must lie in [{LANE_WIDTH_RANGE[0]:g}, {LANE_WIDTH_RANGE[1]:g}] m")
    return vals


@dataclass(frozen=True)
class _Bounds:
    """What recordingMeta allows the other two files: the last frame and the lane markings."""

    frame_max: int  # last plausible frame: duration x frameRate (+ DURATION_SLACK)
    frame_rate: float  # [Hz]
    upper: np.ndarray
    lower: np.ndarray
    duration: float = 0.0  # [s]
    num_vehicles: int = 0  # numVehicles and numTrucks: the counts tracksMeta must hold
    num_trucks: int = 0


def _num(v: float) -> str:
    """A threshold for a message: integers in full (2147483647, not 2.14748e+09), others as %g."""
    return str(int(v)) if float(v).is_integer() else f"{v:g}"


def _range_rule(lo: float | None, hi: float | None, unit: str) -> str:
    if lo is None:
        return f"must be <= {_num(hi)}{unit}"
    if hi is None:
        return f"must be >= {_num(lo)}{unit}"
    return f"must lie in [{_num(lo)}, {_num(hi)}]{unit}"


def _outside(a: np.ndarray, lo: float | None, hi: float | None) -> np.ndarray:
    """Mask of values outside [lo, hi] (NaN counts as outside)."""
    ok = np.ones(a.shape, dtype=bool)
    if lo is not None:
        ok &= a >= lo
    if hi is not None:
        ok &= a <= hi
    return ~ok


def _validate_recording_meta(rec: pd.DataFrame, path: Path, rid: int) -> _Bounds:
    if len(rec) != 1:
        raise HighDFormatError(f"{path}: expected exactly one data row, found {len(rec)}")

    def fail(col: str, what: str) -> None:
        raise HighDFormatError(f"{path}: column {col!r}, line 2: {_show(rec[col].iloc[0])} {what}")

    if int(rec["id"].iloc[0]) != rid:
        fail("id", f"does not match the file's recording id {rid}")
    fr = float(rec["frameRate"].iloc[0])
    if _outside(np.array(fr), *FRAME_RATE_RANGE):
        fail("frameRate", _range_rule(*FRAME_RATE_RANGE, " Hz") + " (HighD: 25)")
    sl = float(rec["speedLimit"].iloc[0])
    if sl != -1.0 and _outside(np.array(sl), *SPEED_LIMIT_RANGE):
        fail("speedLimit", "must be -1 (no limit) or " + _range_rule(*SPEED_LIMIT_RANGE, " m/s"))
    duration = float(rec["duration"].iloc[0])
    if not 0.0 < duration <= DURATION_MAX:  # also NaN
        fail("duration", f"must lie in (0, {DURATION_MAX:g}] s (HighD recordings last about 17 minutes)")
    for col in ("locationId", "numVehicles", "numCars", "numTrucks"):
        if _outside(np.array(rec[col].iloc[0]), 0, ID_MAX):
            fail(col, _range_rule(0, ID_MAX, ""))
    if int(rec["numCars"].iloc[0]) + int(rec["numTrucks"].iloc[0]) != int(rec["numVehicles"].iloc[0]):
        fail("numVehicles", f"must equal numCars + numTrucks ({int(rec['numCars'].iloc[0])} + "
                            f"{int(rec['numTrucks'].iloc[0])})")
    for col in ("totalDrivenDistance", "totalDrivenTime"):
        if not (math.isfinite(float(rec[col].iloc[0])) and float(rec[col].iloc[0]) >= 0):
            fail(col, "must be a finite number >= 0")
    upper = _parse_markings(rec["upperLaneMarkings"].iloc[0], path, "upperLaneMarkings")
    lower = _parse_markings(rec["lowerLaneMarkings"].iloc[0], path, "lowerLaneMarkings")
    if len(upper) >= 2 and len(lower) >= 2 and upper[-1] > lower[0]:
        raise HighDFormatError(f"{path}: upperLaneMarkings must lie above (smaller y than) lowerLaneMarkings")
    return _Bounds(frame_max=int(math.floor((duration + DURATION_SLACK) * fr + 1e-6)), frame_rate=fr,
                   upper=upper, lower=lower, duration=duration, num_vehicles=int(rec["numVehicles"].iloc[0]),
                   num_trucks=int(rec["numTrucks"].iloc[0]))


def _validate_tracks_meta(meta: pd.DataFrame, path: Path, bounds: _Bounds, rec_path: Path) -> None:
    def fail(mask: np.ndarray, col: str, what: str) -> None:
        i = int(np.flatnonzero(mask)[0])
        raise HighDFormatError(f"{path}: column {col!r}, line {i + 2} (id {meta['id'].iloc[i]}): {_show(meta[col].iloc[i])} {what}")

    bad = _outside(meta["id"].to_numpy(), 1, ID_MAX)
    if bad.any():
        fail(bad, "id", "is not a vehicle id: " + _range_rule(1, ID_MAX, "") + " (0 means 'no vehicle')")
    dup = meta["id"].duplicated().to_numpy()
    if dup.any():
        fail(dup, "id", "is a duplicate id")
    d = meta["drivingDirection"].to_numpy()
    bad = ~np.isin(d, DIRECTIONS)
    if bad.any():
        fail(bad, "drivingDirection", "must be 1 (upper lanes, toward -x) or 2 (lower lanes, toward +x)")
    bad = ~meta["class"].isin(VEHICLE_CLASSES).to_numpy()
    if bad.any():
        fail(bad, "class", f"must be one of {list(VEHICLE_CLASSES)} (HighD's classes)")
    for col, rng in (("width", LENGTH_RANGE), ("height", WIDTH_RANGE)):
        bad = _outside(meta[col].to_numpy(), *rng)
        if bad.any():
            fail(bad, col, _range_rule(*rng, " m") + f" (the vehicle's {'length' if col == 'width' else 'width'})")
    for cls, sizes in CLASS_SIZE_RANGES.items():  # a size for its class (all widths 1 m, a swapped header)
        for col, rng in zip(("width", "height"), sizes):
            bad = (meta["class"] == cls).to_numpy() & _outside(meta[col].to_numpy(), *rng)
            if bad.any():
                fail(bad, col, _range_rule(*rng, " m") + f" for a {cls} (its {'length' if col == 'width' else 'width'}, "
                               f"CLASS_SIZE_RANGES)")
    f0, f1, n = (meta[c].to_numpy() for c in ("initialFrame", "finalFrame", "numFrames"))
    bad = f0 < 1
    if bad.any():
        fail(bad, "initialFrame", "must be >= 1 (HighD frames start at 1)")
    bad = f1 > bounds.frame_max
    if bad.any():
        fail(bad, "finalFrame", f"lies after the recording's end: frames must be <= {bounds.frame_max} "
                                f"((duration + {DURATION_SLACK:g} s) x frameRate in {rec_path.name})")
    bad = f1 - f0 + 1 != n
    if bad.any():
        fail(bad, "numFrames", "must equal finalFrame - initialFrame + 1")
    bad = _outside(meta["numLaneChanges"].to_numpy(), 0, None) | (meta["numLaneChanges"].to_numpy() > n)
    if bad.any():
        fail(bad, "numLaneChanges", "must lie in [0, numFrames]")
    for direction, marks, col in ((1, bounds.upper, "upperLaneMarkings"), (2, bounds.lower, "lowerLaneMarkings")):
        if np.any(d == direction) and len(marks) < 2:
            fail(d == direction, "drivingDirection", f"has vehicles but recordingMeta {col} has fewer than 2 markings")
    _validate_statistics(meta, path)


def _validate_totals(meta: pd.DataFrame, path: Path, bounds: _Bounds, rec_path: Path) -> None:
    """recordingMeta's counts and duration describe the vehicles and frames of the other files."""
    trucks = int((meta["class"] == "Truck").sum())
    for col, said, found in (("numVehicles", bounds.num_vehicles, len(meta)), ("numTrucks", bounds.num_trucks, trucks)):
        if said != found:
            raise HighDFormatError(f"{rec_path}: column {col!r}, line 2: {said} but {path.name} lists {found} "
                                   f"{'vehicles' if col == 'numVehicles' else 'trucks'} (the counts must agree)")
    last = int(meta["finalFrame"].max())
    if last < math.floor((bounds.duration - DURATION_SLACK) * bounds.frame_rate + 1e-6):
        raise HighDFormatError(f"{rec_path}: column 'duration', line 2: {bounds.duration:g} s but the last frame in "
                               f"{path.name} is {last} ({last / bounds.frame_rate:.2f} s): the frames must reach the "
                               f"recording's end within {DURATION_SLACK:g} s")


def _validate_statistics(meta: pd.DataFrame, path: Path) -> None:
    """tracksMeta's per-vehicle statistics within physical ranges (the replay does not use them, a
    reader of the file would): speeds within +-SPEED_MAX and min <= mean <= max, distances within
    the section, headways and TTC -1 (none) or finite and >= 0."""
    def fail(mask: np.ndarray, col: str, what: str) -> None:
        i = int(np.flatnonzero(mask)[0])
        raise HighDFormatError(f"{path}: column {col!r}, line {i + 2} (id {meta['id'].iloc[i]}): "
                               f"{_show(meta[col].iloc[i])} {what}")

    v = {c: meta[c].to_numpy(dtype=float) for c in ("minXVelocity", "meanXVelocity", "maxXVelocity")}
    for col, a in v.items():
        bad = _outside(a, -SPEED_MAX, SPEED_MAX)
        if bad.any():
            fail(bad, col, _range_rule(-SPEED_MAX, SPEED_MAX, " m/s") + " (SPEED_MAX)")
    slack = 0.01 + 1e-6 * np.abs(v["meanXVelocity"])  # the files' 2-decimal rounding
    bad = (v["minXVelocity"] > v["meanXVelocity"] + slack) | (v["meanXVelocity"] > v["maxXVelocity"] + slack)
    if bad.any():
        fail(bad, "meanXVelocity", "must lie between minXVelocity and maxXVelocity")
    for col, hi in (("traveledDistance", SECTION_LENGTH_MAX), ("minDHW", SECTION_LENGTH_MAX), ("minTHW", None),
                    ("minTTC", None)):
        a = meta[col].to_numpy(dtype=float)
        none = (a == -1.0) if col != "traveledDistance" else np.zeros(a.shape, dtype=bool)
        bad = ~none & (_outside(a, 0.0, hi) | ~np.isfinite(a))
        if bad.any():
            rule = "must be finite and >= 0" if hi is None else _range_rule(0.0, hi, " m")
            fail(bad, col, rule + (" or -1 (none)" if col != "traveledDistance" else ""))


def _validate_tracks(tracks: pd.DataFrame, path: Path, meta: pd.DataFrame, meta_path: Path, bounds: _Bounds,
                     rec_path: Path) -> pd.DataFrame:
    tracks = tracks.sort_values(["id", "frame"], kind="stable").reset_index()  # 'index' = original row
    ids = tracks["id"].to_numpy()
    frames = tracks["frame"].to_numpy()
    line = tracks["index"].to_numpy() + 2

    def fail_row(i: int, col: str, what: str) -> None:
        raise HighDFormatError(f"{path}: column {col!r}, line {line[i]} (id {ids[i]}, frame {frames[i]}): {what}")

    def check(col: str, values: np.ndarray, bad: np.ndarray, rule: str) -> None:
        k = np.flatnonzero(bad)
        if k.size:
            fail_row(int(k[0]), col, f"{_show(values[k[0]])} {rule} ({k.size} such row(s))")

    check("id", ids, _outside(ids, 1, ID_MAX), "is not a vehicle id: " + _range_rule(1, ID_MAX, ""))
    check("frame", frames, frames < 1, "< 1 (HighD frames start at 1)")
    check("frame", frames, frames > bounds.frame_max,
          f"lies after the recording's end: frames must be <= {bounds.frame_max} "
          f"((duration + {DURATION_SLACK:g} s) x frameRate in {rec_path.name})")
    for col, rng in (("width", LENGTH_RANGE), ("height", WIDTH_RANGE)):
        v = tracks[col].to_numpy()
        check(col, v, _outside(v, *rng), _range_rule(*rng, " m") + f" (the vehicle's {'length' if col == 'width' else 'width'})")
    same = ids[1:] == ids[:-1]
    dup = np.flatnonzero(same & (frames[1:] == frames[:-1]))
    if dup.size:
        fail_row(int(dup[0] + 1), "frame", "duplicate (id, frame) row")
    meta_ids = meta["id"].to_numpy()
    unknown = np.flatnonzero(~np.isin(ids, meta_ids))
    if unknown.size:
        fail_row(int(unknown[0]), "id", f"id {ids[unknown[0]]} is not in {meta_path.name}")
    uniq, start, count = np.unique(ids, return_index=True, return_counts=True)
    absent = np.flatnonzero(~np.isin(meta_ids, uniq))
    if absent.size:
        i = int(absent[0])
        raise HighDFormatError(f"{meta_path}: column 'id', line {i + 2}: id {meta_ids[i]} has no rows in {path.name}")
    m = meta.set_index("id").loc[uniq]
    first, last = frames[start], frames[start + count - 1]
    for k in np.flatnonzero((first != m["initialFrame"].to_numpy()) | (last != m["finalFrame"].to_numpy())
                            | (count != m["numFrames"].to_numpy()))[:1]:
        raise HighDFormatError(
            f"{path}: column 'frame', id {uniq[k]}: rows cover frames {first[k]}..{last[k]} ({count[k]} rows) but "
            f"{meta_path.name} says initialFrame {m['initialFrame'].iloc[k]}, finalFrame {m['finalFrame'].iloc[k]}, "
            f"numFrames {m['numFrames'].iloc[k]} (a vehicle's frames must be consecutive)"
        )
    # --- physical ranges (docs/highd.md, "Plausibility") ---
    x, y, w, h = (tracks[c].to_numpy() for c in ("x", "y", "width", "height"))
    check("x", x, x < X_MIN, f"must be >= {X_MIN:g} m (box upper-left corner, image x)")
    check("x", x, x + w > SECTION_LENGTH_MAX,
          f"+ width must be <= {SECTION_LENGTH_MAX:g} m (the recorded section; HighD: ~420 m)")
    front = x + w
    if not front.max() > 0:
        k = int(np.argmax(front))
        fail_row(k, "x", f"{_show(x[k])} + width {_show(w[k])} is the largest x + width: the recorded section "
                         "[0, max(x + width)] must have a positive length")
    vx, vy = tracks["xVelocity"].to_numpy(), tracks["yVelocity"].to_numpy()
    check("xVelocity", vx, ~(np.hypot(vx, vy) <= SPEED_MAX), f"gives a speed above {SPEED_MAX:g} m/s")
    check("yVelocity", vy, ~(np.abs(vy) <= LATERAL_SPEED_MAX), f"must lie in +-{LATERAL_SPEED_MAX:g} m/s")
    for col in ("xAcceleration", "yAcceleration"):
        a = tracks[col].to_numpy()
        check(col, a, ~(np.abs(a) <= ACCELERATION_MAX), f"must lie in +-{ACCELERATION_MAX:g} m/s^2")
    # an acceleration is the velocity's change: within 5 g of its central difference over the
    # neighbouring frames of the vehicle (one-sided at a track's ends), so one row of -500 m/s^2 in
    # a smooth track, or the acceleration columns swapped with others, is refused
    for col, v in (("xAcceleration", vx), ("yAcceleration", vy)):
        a = tracks[col].to_numpy()
        prev_ok = np.zeros(len(v), bool)
        prev_ok[1:] = same
        next_ok = np.zeros(len(v), bool)
        next_ok[:-1] = same
        span = (prev_ok.astype(float) + next_ok.astype(float)) / bounds.frame_rate
        dv = np.where(next_ok, np.roll(v, -1), v) - np.where(prev_ok, np.roll(v, 1), v)
        rate = np.where(span > 0, dv / np.where(span > 0, span, 1.0), a)
        miss = np.abs(a - rate)
        check(col, a, ~(miss <= ACCELERATION_MISMATCH_MAX),
              f"is more than {ACCELERATION_MISMATCH_MAX:g} m/s^2 from the change of "
              f"{'xVelocity' if col[0] == 'x' else 'yVelocity'} over its frames (ACCELERATION_MISMATCH_MAX)")
    for col in ("width", "height"):  # one box per vehicle: the size tracksMeta gives it
        v = tracks[col].to_numpy()
        check(col, v, ~(np.abs(v - np.repeat(m[col].to_numpy(), count)) <= SIZE_MISMATCH_MAX),
              f"differs from the vehicle's {col!r} in {meta_path.name} by more than {SIZE_MISMATCH_MAX:g} m "
              f"(one box per vehicle; columns swapped?)")
    d = np.repeat(m["drivingDirection"].to_numpy(), count)  # rows are sorted by id, as uniq
    check("xVelocity", vx, (d == DIRECTION_UPPER) & (vx > REVERSE_SPEED_MAX),
          f"disagrees with drivingDirection 1 in {meta_path.name} (toward -x: xVelocity must be "
          f"<= {REVERSE_SPEED_MAX:g} m/s)")
    check("xVelocity", vx, (d == DIRECTION_LOWER) & (vx < -REVERSE_SPEED_MAX),
          f"disagrees with drivingDirection 2 in {meta_path.name} (toward +x: xVelocity must be "
          f">= {-REVERSE_SPEED_MAX:g} m/s)")
    yc = y + 0.5 * h
    mid = 0.5 * (bounds.upper[-1] + bounds.lower[0]) if len(bounds.upper) and len(bounds.lower) else None
    for direction, marks in ((DIRECTION_UPPER, bounds.upper), (DIRECTION_LOWER, bounds.lower)):
        sel = d == direction
        if not sel.any():
            continue
        lo, hi = marks[0] - OFF_CARRIAGEWAY_MAX, marks[-1] + OFF_CARRIAGEWAY_MAX
        if mid is not None:
            lo, hi = (lo, min(hi, mid)) if direction == DIRECTION_UPPER else (max(lo, mid), hi)
        check("y", y, sel & _outside(yc, lo, hi),
              f"puts the centre (y + height/2) off the carriageway of drivingDirection {direction}: it must lie in "
              f"[{lo:g}, {hi:g}] m (its lane markings +-{OFF_CARRIAGEWAY_MAX:g} m, on its side of the median)")
    n_lanes_ids = len(bounds.upper) + len(bounds.lower) + 1
    lane = tracks["laneId"].to_numpy()
    check("laneId", lane, _outside(lane, 1, n_lanes_ids),
          f"must lie in [1, {n_lanes_ids}] (HighD numbers the lane areas of {rec_path.name}'s markings from 1)")
    for direction, first_id, marks, col in ((DIRECTION_UPPER, 2, bounds.upper, "upperLaneMarkings"),
                                            (DIRECTION_LOWER, len(bounds.upper) + 2, bounds.lower, "lowerLaneMarkings")):
        ids_of = (first_id, first_id + len(marks) - 2)  # the lanes between the markings, not the areas outside
        check("laneId", lane, (d == direction) & _outside(lane, *ids_of),
              f"is not a lane of drivingDirection {direction}: {rec_path.name}'s {len(marks)} {col} make its lanes "
              f"laneId {ids_of[0]}..{ids_of[1]} (a lost marking?)")
    for col in NEIGHBOUR_COLUMNS:
        v = tracks[col].to_numpy()
        check(col, v, _outside(v, 0, ID_MAX), "is not a vehicle id or 0 (none): " + _range_rule(0, ID_MAX, ""))
    for col, lo, hi, unit in (("dhw", 0.0, SECTION_LENGTH_MAX, " m"), ("thw", 0.0, None, " s"),
                              ("precedingXVelocity", -SPEED_MAX, SPEED_MAX, " m/s")):
        v = tracks[col].to_numpy(dtype=float)
        check(col, v, _outside(v, lo, hi) | ~np.isfinite(v), _range_rule(lo, hi, unit) + " (finite)")
    # positions move as the velocities say (frames of one vehicle are consecutive by now)
    for pos, col, v in (("x", "xVelocity", vx), ("y", "yVelocity", vy)):
        p = tracks[pos].to_numpy()
        miss = np.zeros(len(p))
        miss[1:] = np.where(same, np.abs(np.diff(p) - 0.5 * (v[1:] + v[:-1]) / bounds.frame_rate), 0.0)
        check(pos, p, ~(miss <= MOTION_MISMATCH_MAX),
              f"is {miss[int(np.argmax(~(miss <= MOTION_MISMATCH_MAX)))]:.3g} m away from where the previous frame "
              f"and {col} put it (at most {MOTION_MISMATCH_MAX:g} m per frame)")
        # ... and over the whole track, where a per-frame error under the bound may add up (one
        # vehicle's x negated moves backwards at 6.8 m/s, 0.54 m per frame from where xVelocity says)
        moved = np.zeros(len(p))
        moved[1:] = np.where(same, 0.5 * (v[1:] + v[:-1]) / bounds.frame_rate, 0.0)
        step = np.zeros(len(p))
        step[1:] = np.where(same, np.diff(p), 0.0)
        drift = np.add.reduceat(step - moved, start)
        path_len = np.add.reduceat(np.abs(moved), start)
        bad = np.flatnonzero(~(np.abs(drift) <= TRACK_DRIFT_SLACK + TRACK_DRIFT_MAX * path_len))
        if bad.size:
            k = int(bad[0])
            i0, i1 = int(start[k]), int(start[k] + count[k] - 1)
            raise HighDFormatError(
                f"{path}: column {pos!r}, id {uniq[k]}, lines {line[i0]}..{line[i1]}: the track moves "
                f"{p[i1] - p[i0]:+.3g} m from frame {frames[i0]} to {frames[i1]} but {col} integrates to "
                f"{np.sum(moved[i0 + 1:i1 + 1]):+.3g} m; they may differ by at most {TRACK_DRIFT_SLACK:g} m + "
                f"{TRACK_DRIFT_MAX:g} x the distance travelled")
    return tracks.drop(columns="index")


__all__ = [
    "DIRECTIONS", "DIRECTION_LOWER", "DIRECTION_UPPER", "HighDFormatError", "NEIGHBOUR_COLUMNS",
    "RECORDING_META_COLUMNS", "RawRecording", "TRACKS_COLUMNS", "TRACKS_META_COLUMNS", "list_recordings",
    "read_raw", "recording_paths",
]
