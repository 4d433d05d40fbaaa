"""Write HighD-format recordings from road-frame trajectories (the inverse of :mod:`.highd`).

The input (:class:`RoadTracks`) is generic: one row per (vehicle, frame) in the road frame of
the vehicle's driving direction (x along travel, y to the right of travel, lane 0 = leftmost lane
with its centre at y = 0), for vehicles of both driving directions. :func:`write_recording`
writes ``XX_recordingMeta.csv``, ``XX_tracksMeta.csv`` and ``XX_tracks.csv`` with HighD's
columns, units and conventions: image coordinates (y down), bounding-box upper-left corner,
direction 1 in the upper half of the image moving toward -x, direction 2 in the lower half
moving toward +x, ';'-separated lane markings, HighD laneId numbering, neighbour ids (0 = none).

What is real and what is derived (see docs/highd.md): x, y, width, height, velocities,
accelerations, laneId and the neighbour ids come from the input; frontSightDistance,
backSightDistance, dhw, thw, ttc, precedingXVelocity and the tracksMeta / recordingMeta
statistics are computed here with the simple definitions in :func:`_kinematics`.
Files written here are synthetic -- they are NOT HighD data.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd
from numba import njit

from hpamoec.data.highd import highd_lane_id, lane_geometry
from hpamoec.data.highd_read import (
    DIRECTION_LOWER,
    DIRECTION_UPPER,
    DIRECTIONS,
    RECORDING_META_COLUMNS,
    TRACKS_COLUMNS,
    TRACKS_META_COLUMNS,
    recording_paths,
)
from hpamoec.utils.config import doc
from hpamoec.utils.io import atomic_write_text


@dataclass(frozen=True)
class RoadLayout:
    """Lateral layout of a written recording (image y, metres, growing downward)."""

    lane_widths_upper: tuple[float, ...] = doc(
        "Lane widths of direction 1 (upper lanes) [m], our lane 0 (leftmost = next to the median) first.",
        (3.75, 3.75, 3.75),
    )
    lane_widths_lower: tuple[float, ...] = doc(
        "Lane widths of direction 2 (lower lanes) [m], our lane 0 (leftmost = next to the median) first.",
        (3.75, 3.75, 3.75),
    )
    top: float = doc("Image y of the first (topmost) upper lane marking [m].", 8.0)
    median: float = doc("Gap between the two carriageways' inner markings [m].", 3.0)

    def __post_init__(self) -> None:
        for name in ("lane_widths_upper", "lane_widths_lower"):
            w = getattr(self, name)
            if len(w) < 1 or not all(float(v) > 0 for v in w):
                raise ValueError(f"RoadLayout.{name} must be one or more positive widths in m, got {w!r}")
        if not self.median >= 0 or not math.isfinite(self.top):
            raise ValueError(f"RoadLayout: median must be >= 0 and top finite, got {self.median!r}, {self.top!r}")

    def markings(self) -> tuple[np.ndarray, np.ndarray]:
        """(upperLaneMarkings, lowerLaneMarkings) image y values, ascending."""
        # upper lanes from the top: our lane n-1 (rightmost of direction 1) is at the top
        up = self.top + np.concatenate([[0.0], np.cumsum(np.asarray(self.lane_widths_upper, float)[::-1])])
        low = up[-1] + self.median + np.concatenate([[0.0], np.cumsum(np.asarray(self.lane_widths_lower, float))])
        return up, low

    def lane_widths(self, direction: int) -> tuple[float, ...]:
        return self.lane_widths_upper if direction == DIRECTION_UPPER else self.lane_widths_lower


_ROW_FIELDS = ("frame", "id", "direction", "x", "y", "vx", "vy", "ax", "ay", "length", "width")


@dataclass(frozen=True, eq=False)
class RoadTracks:
    """Writer input: one row per (vehicle, frame), road frame of the vehicle's direction. All [M].

    ``frame`` is the HighD frame number (1-based, at the written frame rate); a vehicle's frames
    must be consecutive. ``id`` >= 1, unique across both directions. ``lane`` is our lane index
    (0 = leftmost of that direction) or None to derive it from y. ``vehicle_class`` maps id ->
    "Car" / "Truck" (default "Car").
    """

    frame: np.ndarray
    id: np.ndarray
    direction: np.ndarray
    x: np.ndarray  # [m] centre
    y: np.ndarray  # [m] centre, relative to lane 0's centre, growing to the right of travel
    vx: np.ndarray  # [m/s]
    vy: np.ndarray
    ax: np.ndarray  # [m/s^2]
    ay: np.ndarray
    length: np.ndarray  # [m]
    width: np.ndarray  # [m]
    lane: np.ndarray | None = None
    vehicle_class: Mapping[int, str] | None = None

    def __post_init__(self) -> None:
        m = None
        for name in _ROW_FIELDS + (("lane",) if self.lane is not None else ()):
            a = np.asarray(getattr(self, name))
            if a.ndim != 1:
                raise ValueError(f"RoadTracks.{name} must be a 1-D array, got shape {a.shape}")
            if m is None:
                m = len(a)
            elif len(a) != m:
                raise ValueError(f"RoadTracks.{name} has {len(a)} rows, expected {m} (same as 'frame')")
            if not np.all(np.isfinite(a.astype(float))):
                raise ValueError(f"RoadTracks.{name} has non-finite values")
            object.__setattr__(self, name, a)
        if m == 0:
            raise ValueError("RoadTracks is empty")
        for name in ("frame", "id", "direction") + (("lane",) if self.lane is not None else ()):
            a = getattr(self, name)
            if np.any(a != np.round(a)):
                raise ValueError(f"RoadTracks.{name} must be integers")
            object.__setattr__(self, name, a.astype(np.int64))
        for name in ("x", "y", "vx", "vy", "ax", "ay", "length", "width"):
            object.__setattr__(self, name, getattr(self, name).astype(np.float64))
        if np.any(self.frame < 1):
            raise ValueError("RoadTracks.frame must be >= 1 (HighD frames start at 1)")
        if np.any(self.id < 1):
            raise ValueError("RoadTracks.id must be >= 1 (0 means 'no vehicle' in HighD neighbour columns)")
        if not np.all(np.isin(self.direction, DIRECTIONS)):
            raise ValueError("RoadTracks.direction must be 1 (upper lanes) or 2 (lower lanes)")
        if np.any(self.length <= 0) or np.any(self.width <= 0):
            raise ValueError("RoadTracks.length and .width must be > 0 m")


@dataclass(frozen=True)
class WrittenRecording:
    """Where a recording went and the direction-1 mirror line used (``HighDConfig.x_extent``)."""

    paths: Mapping[str, Path]
    x_extent: float


def write_recording(
    out_dir: str | Path,
    recording_id: int,
    tracks: RoadTracks,
    layout: RoadLayout | None = None,
    *,
    frame_rate: float = 25.0,
    speed_limit: float | None = None,
    location_id: int = 0,
    x_extent: float | None = None,
    decimals: int = 2,
) -> WrittenRecording:
    """Write one HighD-format recording (three CSV files) to ``out_dir``.

    ``x_extent``: image x about which direction 1 is mirrored; None picks the value the reader
    will infer (the largest front-bumper x of direction 2), so reading back returns the input x
    exactly when every direction-1 vehicle has x >= length/2. ``decimals``: HighD writes 2.
    """
    layout = layout or RoadLayout()
    if not frame_rate > 0:
        raise ValueError(f"frame_rate must be > 0 Hz, got {frame_rate!r}")
    rid = int(recording_id)
    if not 0 <= rid <= 99:
        raise ValueError(f"recording_id must be 0..99 (two digits), got {recording_id!r}")
    t = tracks
    order = np.lexsort((t.frame, t.id))
    g = {name: getattr(t, name)[order] for name in _ROW_FIELDS}
    g["lane"] = t.lane[order] if t.lane is not None else None
    ids = g["id"]
    uniq, start, count = np.unique(ids, return_index=True, return_counts=True)
    # per-vehicle constants and consecutive frames
    for name in ("direction", "length", "width"):
        a = g[name]
        first = np.repeat(a[start], count)
        bad = np.flatnonzero(a != first)
        if bad.size:
            raise ValueError(f"RoadTracks.{name} changes within vehicle id {ids[bad[0]]}; it must be constant per id")
    same = ids[1:] == ids[:-1]
    gap = np.flatnonzero(same & (np.diff(g["frame"]) != 1))
    if gap.size:
        raise ValueError(f"vehicle id {ids[gap[0]]}: frames must be consecutive and unique (frame {g['frame'][gap[0]]} "
                         f"is followed by {g['frame'][gap[0] + 1]})")
    q = 10.0 ** decimals
    length = np.round(g["length"] * q) / q  # the sizes the file will hold
    width = np.round(g["width"] * q) / q
    d = g["direction"]
    up = d == DIRECTION_UPPER
    upper, lower = layout.markings()
    # lanes: ours -> HighD laneId
    lane = np.empty(len(ids), dtype=np.int64)
    for direction in DIRECTIONS:
        sel = d == direction
        if not sel.any():
            continue
        marks = upper if direction == DIRECTION_UPPER else lower
        bounds, _ = lane_geometry(direction, marks)
        n = len(bounds) - 1
        if g["lane"] is None:
            lane[sel] = np.clip(np.searchsorted(bounds[1:-1], g["y"][sel], side="right"), 0, n - 1)
        else:
            bad = np.flatnonzero(sel & ((g["lane"] < 0) | (g["lane"] >= n)))
            if bad.size:
                raise ValueError(f"vehicle id {ids[bad[0]]}: lane {g['lane'][bad[0]]} outside 0..{n - 1} "
                                 f"of direction {direction}")
            lane[sel] = g["lane"][sel]
    lane_id = np.empty_like(lane)
    for direction in DIRECTIONS:
        sel = d == direction
        if sel.any():
            lane_id[sel] = highd_lane_id(direction, lane[sel], len(upper), len(lower))
    # mirror line of direction 1
    lower_rows = ~up
    if x_extent is None:
        front = g["x"] + 0.5 * length
        x_extent = float(np.max(front[lower_rows])) if lower_rows.any() else float(np.max(front))
    X = round(float(x_extent), decimals)
    # road -> image
    s = np.where(up, -1.0, 1.0)
    _, c_up = lane_geometry(DIRECTION_UPPER, upper)
    _, c_low = lane_geometry(DIRECTION_LOWER, lower)
    xc = np.where(up, X - g["x"], g["x"])
    yc = np.where(up, c_up - g["y"], g["y"] + c_low)
    x_img = xc - 0.5 * length
    y_img = yc - 0.5 * width
    inferred = float(np.max(np.round(x_img * q) / q + length))
    if up.any() and abs(inferred - X) > 1.5 / q:
        warnings.warn(
            f"recording {rid:02d}: the reader will mirror direction 1 about x = {inferred:.{decimals}f} "
            f"(largest x + width in the file), not {X:.{decimals}f}; read it with HighDConfig(x_extent={X}) "
            "to get the input x back exactly",
            stacklevel=2,
        )
    vx_img, vy_img, ax_img, ay_img = s * g["vx"], s * g["vy"], s * g["ax"], s * g["ay"]
    # neighbours and headway measures, frame by frame
    frame = g["frame"]
    by_frame = np.lexsort((g["x"], d, frame))
    kin = _kinematics(frame[by_frame], d[by_frame], g["x"][by_frame], lane[by_frame], length[by_frame],
                      g["vx"][by_frame], x_img[by_frame], X)
    inv = np.empty_like(by_frame)
    inv[by_frame] = np.arange(len(by_frame))
    nb_sorted, front_sight, back_sight, dhw, thw, ttc = (a[inv] for a in kin)
    nb_rows = np.where(nb_sorted >= 0, by_frame[np.maximum(nb_sorted, 0)], -1)  # back to row numbers
    nb_ids = np.where(nb_rows >= 0, ids[np.maximum(nb_rows, 0)], 0)
    pre = nb_rows[:, 0]
    pre_vx = np.where(pre >= 0, vx_img[np.maximum(pre, 0)], 0.0)
    cols = {
        "frame": frame, "id": ids, "x": x_img, "y": y_img, "width": length, "height": width,
        "xVelocity": vx_img, "yVelocity": vy_img, "xAcceleration": ax_img, "yAcceleration": ay_img,
        "frontSightDistance": front_sight, "backSightDistance": back_sight, "dhw": dhw, "thw": thw, "ttc": ttc,
        "precedingXVelocity": pre_vx,
    }
    # HighD neighbour order: preceding, following, left{Preceding,Alongside,Following}, right{...}
    for k, name in enumerate(("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
                              "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId")):
        cols[name] = nb_ids[:, k]
    cols["laneId"] = lane_id
    tracks_df = pd.DataFrame({c: cols[c] for c in TRACKS_COLUMNS})
    # tracksMeta
    last = start + count - 1
    classes = t.vehicle_class or {}
    vx_road = np.abs(g["vx"])
    seg = np.repeat(np.arange(len(uniq)), count)

    def seg_min_positive(a: np.ndarray) -> np.ndarray:
        vals = np.where(a > 0, a, np.inf)
        m = np.minimum.reduceat(vals, start)
        return np.where(np.isfinite(m), m, -1.0)

    lane_change = np.zeros(len(ids), dtype=np.int64)
    lane_change[1:] = (lane_id[1:] != lane_id[:-1]) & same
    meta_df = pd.DataFrame({
        "id": uniq,
        "width": length[start],
        "height": width[start],
        "initialFrame": frame[start],
        "finalFrame": frame[last],
        "numFrames": count,
        "class": [str(classes.get(int(i), "Car")) for i in uniq],
        "drivingDirection": d[start],
        "traveledDistance": np.abs(g["x"][last] - g["x"][start]),
        "minXVelocity": np.minimum.reduceat(vx_road, start),
        "maxXVelocity": np.maximum.reduceat(vx_road, start),
        "meanXVelocity": np.add.reduceat(vx_road, start) / count,
        "minDHW": seg_min_positive(dhw),
        "minTHW": seg_min_positive(thw),
        "minTTC": seg_min_positive(ttc),
        "numLaneChanges": np.bincount(seg, weights=lane_change, minlength=len(uniq)).astype(np.int64),
    })[list(TRACKS_META_COLUMNS)]
    n_trucks = int(np.sum(meta_df["class"].str.lower() == "truck"))
    fmt = lambda v: f"{v:.{decimals}f}"  # noqa: E731
    rec_df = pd.DataFrame([{
        "id": rid,
        "frameRate": frame_rate,
        "locationId": int(location_id),
        "speedLimit": -1.0 if speed_limit is None else float(speed_limit),
        "month": "synthetic",
        "weekDay": "synthetic",
        "startTime": "synthetic",
        "duration": int(frame.max()) / frame_rate,
        "totalDrivenDistance": float(meta_df["traveledDistance"].sum()),
        "totalDrivenTime": float(count.sum()) / frame_rate,
        "numVehicles": len(uniq),
        "numCars": len(uniq) - n_trucks,
        "numTrucks": n_trucks,
        "upperLaneMarkings": ";".join(fmt(v) for v in upper),
        "lowerLaneMarkings": ";".join(fmt(v) for v in lower),
    }])[list(RECORDING_META_COLUMNS)]
    if rec_df["frameRate"].iloc[0] == int(frame_rate):
        rec_df["frameRate"] = int(frame_rate)
    paths = recording_paths(out_dir, rid)
    float_format = f"%.{decimals}f"
    for kind, df in (("tracks", tracks_df), ("tracksMeta", meta_df), ("recordingMeta", rec_df)):
        atomic_write_text(paths[kind], df.to_csv(index=False, float_format=float_format))
    return WrittenRecording(paths=paths, x_extent=X)


def _kinematics(frame, direction, x, lane, length, v, x_img, x_extent):
    """Neighbour rows and headway measures for rows sorted by (frame, direction, x).

    Definitions (simple, documented in docs/highd.md): same lane: preceding = nearest centre ahead,
    following = nearest behind; adjacent lane (left = our lane - 1): alongside = boxes overlap
    along x (nearest centre if several), preceding / following = nearest ahead / behind without
    overlap. dhw = |x_img(preceding) - x_img| (HighD box reference points), thw = dhw / |v|,
    ttc = bumper gap / closing speed when closing, else 0; dhw, thw are 0 without a preceding
    vehicle. Sight distances: from the front / rear bumper to the section's ends [0, x_extent].
    """
    key = frame * 4 + direction
    brk = np.flatnonzero(np.diff(key)) + 1
    starts = np.concatenate([[0], brk]).astype(np.int64)
    ends = np.concatenate([brk, [len(key)]]).astype(np.int64)
    nb = _neighbour_rows(starts, ends, x.astype(np.float64), lane.astype(np.int64), length.astype(np.float64))
    pre = nb[:, 0]
    has = pre >= 0
    p = np.maximum(pre, 0)
    dhw = np.where(has, np.abs(x_img[p] - x_img), 0.0)
    speed = np.abs(v)
    thw = np.where(has & (speed > 0), dhw / np.where(speed > 0, speed, 1.0), 0.0)
    gap = x[p] - x - 0.5 * (length + length[p])
    closing = v - v[p]
    ok = has & (closing > 0) & (gap > 0)
    ttc = np.where(ok, gap / np.where(ok, closing, 1.0), 0.0)
    front_sight = x_extent - (x + 0.5 * length)
    back_sight = x - 0.5 * length
    return nb, front_sight, back_sight, dhw, thw, ttc


@njit(cache=True)
def _neighbour_rows(starts, ends, x, lane, length):  # pragma: no cover - compiled
    m = len(x)
    out = np.full((m, 8), -1, dtype=np.int64)
    for g in range(len(starts)):
        a, b = starts[g], ends[g]
        for i in range(a, b):
            best = np.full(8, np.inf)
            for j in range(a, b):
                if j == i:
                    continue
                dl = lane[j] - lane[i]
                dx = x[j] - x[i]
                if dl == 0:
                    if dx > 0 and dx < best[0]:
                        best[0] = dx
                        out[i, 0] = j
                    elif dx < 0 and -dx < best[1]:
                        best[1] = -dx
                        out[i, 1] = j
                elif dl == -1 or dl == 1:
                    base = 2 if dl == -1 else 5
                    half = 0.5 * (length[i] + length[j])
                    if abs(dx) < half:
                        k = base + 1
                    elif dx > 0:
                        k = base
                    else:
                        k = base + 2
                    if abs(dx) < best[k]:
                        best[k] = abs(dx)
                        out[i, k] = j
    return out


__all__ = ["RoadLayout", "RoadTracks", "WrittenRecording", "write_recording"]
