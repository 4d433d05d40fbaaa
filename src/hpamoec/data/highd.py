"""HighD-format recordings in the road frame: :func:`load_recording` reads a recording
(:func:`hpamoec.data.highd_read.read_raw`: the files validated completely, or a one-line
:class:`~hpamoec.data.highd_read.HighDFormatError`) and turns it into one :class:`Scene` per
driving direction, in the project's road frame (see docs/architecture.md and docs/highd.md):

- x along the direction of travel (direction 1 is rotated by 180 degrees so that it also moves
  toward +x), y grows to the right of the direction of travel, lane 0 = the leftmost lane of that
  direction (the one next to the median) with its centre at y = 0;
- positions are the vehicle's centre (HighD gives the box's upper-left corner);
- every vehicle is resampled from the recording's frame rate (25 Hz) to the simulation frequency
  on one time grid ``t_k = k / frequency`` (t = 0 at frame 1), by linear interpolation between
  its own frames.

Storage (chosen for replay): per-vehicle arrays packed one after another (``offset``,
``first_step``, ``num_samples`` index them), not dense [T, V] arrays -- a 17-minute recording
has ~1000 vehicles per direction but only ~30 at any instant, so dense arrays would be ~97% NaN
(about 1 GB per recording at 15 Hz). :meth:`Scene.at` gives the vehicles present at one step and
:meth:`Scene.window` gives dense [T, V] arrays (NaN / mask for absent) for a replay episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from hpamoec.data.highd_read import DIRECTION_LOWER, DIRECTION_UPPER, RawRecording, read_raw
from hpamoec.utils.config import doc, replace_checked

# --------------------------------------------------------------------------------------------
# Road-frame scenes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HighDConfig:
    """How a HighD-format recording is converted to the road frame."""

    frequency: float = doc("Simulation frequency the tracks are resampled to [Hz] (docs/simulator.md: 15).", 15.0)
    heading_min_speed: float = doc(
        "Below this speed [m/s] the heading atan2(vy, vx) is unreliable: the vehicle's last reliable heading is held.",
        0.5,
    )
    x_extent: float | None = doc(
        "Length of the recorded section [m] about which direction 1 is mirrored (x -> x_extent - x); "
        "None = the largest x + width over all rows of tracks.csv (the image's right edge, as seen by the data).",
        None,
    )

    def __post_init__(self) -> None:
        if not (self.frequency > 0 and math.isfinite(self.frequency)):
            raise ValueError(f"HighDConfig.frequency must be a positive number of Hz, got {self.frequency!r}")
        if not self.heading_min_speed >= 0:
            raise ValueError(f"HighDConfig.heading_min_speed must be >= 0 m/s, got {self.heading_min_speed!r}")
        if self.x_extent is not None and not (self.x_extent > 0 and math.isfinite(self.x_extent)):
            raise ValueError(f"HighDConfig.x_extent must be None or a positive length in m, got {self.x_extent!r}")


@dataclass(frozen=True, eq=False)
class SceneWindow:
    """Dense arrays for the vehicles of a scene over steps ``steps`` (absent: NaN / -1 / False).

    Shapes: ``steps`` [T]; ``index``, ``ids``, ``length``, ``width`` [V]; the rest [T, V].
    """

    steps: np.ndarray
    t: np.ndarray
    index: np.ndarray
    ids: np.ndarray
    length: np.ndarray
    width: np.ndarray
    present: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    heading: np.ndarray
    lane: np.ndarray


@dataclass(frozen=True, eq=False)
class Scene:
    """One driving direction of a recording, in the road frame, resampled to ``frequency``.

    Vehicle ``v`` (0..V-1, ids ascending) is present at the grid steps
    ``first_step[v] .. first_step[v] + num_samples[v] - 1``; its sample at step ``k`` is
    ``offset[v] + k - first_step[v]`` in the packed arrays ``x, y, vx, vy, ax, ay, heading, lane``.
    Time of step ``k``: ``k / frequency`` seconds after frame 1.
    """

    recording_id: int
    direction: int  # HighD drivingDirection (1 = upper lanes, 2 = lower lanes)
    frequency: float  # [Hz] time grid
    num_steps: int  # steps 0..num_steps-1 cover the whole recording
    speed_limit: float | None  # [m/s], None = no limit
    x_extent: float  # [m] the section spans x in [0, x_extent]
    lane_boundaries: np.ndarray  # [n_lanes+1] road-frame y of the lane markings, ascending
    lane_centres: np.ndarray  # [n_lanes] real centres (lane 0 at 0)
    lane_widths: np.ndarray  # [n_lanes] real widths (marking spacing)
    highd_lane_ids: np.ndarray  # [n_lanes] HighD laneId of our lane i
    # per vehicle [V]
    ids: np.ndarray
    length: np.ndarray  # [m] along x
    width: np.ndarray  # [m] along y
    vehicle_class: np.ndarray  # str ("Car", "Truck")
    num_lane_changes: np.ndarray  # tracksMeta numLaneChanges
    initial_frame: np.ndarray  # HighD frames of the track (25 Hz)
    final_frame: np.ndarray
    first_step: np.ndarray
    num_samples: np.ndarray
    offset: np.ndarray
    # packed samples [S]
    x: np.ndarray  # [m] centre
    y: np.ndarray  # [m] centre, relative to lane 0's centre, growing to the right
    vx: np.ndarray  # [m/s]
    vy: np.ndarray  # [m/s]
    ax: np.ndarray  # [m/s^2]
    ay: np.ndarray  # [m/s^2]
    heading: np.ndarray  # [rad] atan2(vy, vx) (held below heading_min_speed)
    lane: np.ndarray  # int, lane containing the centre (clipped to 0..n_lanes-1)

    @property
    def lanes_count(self) -> int:
        return int(len(self.lane_centres))

    @property
    def lane_width(self) -> float:
        """Mean lane width [m] (the equal width an env with ``y = i * lane_width`` lanes should use)."""
        return float(np.mean(self.lane_widths))

    @property
    def num_vehicles(self) -> int:
        return int(len(self.ids))

    @property
    def duration(self) -> float:
        """Seconds covered by the time grid."""
        return (self.num_steps - 1) / self.frequency

    def index_of(self, vehicle_id: int) -> int:
        """Vehicle index of a HighD id (KeyError if not in this direction)."""
        i = int(np.searchsorted(self.ids, vehicle_id))
        if i >= len(self.ids) or self.ids[i] != vehicle_id:
            raise KeyError(f"vehicle id {vehicle_id} is not in direction {self.direction} of recording {self.recording_id:02d}")
        return i

    def track(self, v: int) -> dict[str, np.ndarray]:
        """Vehicle ``v``'s samples: ``step``, ``t`` and the packed arrays, each [num_samples[v]]."""
        s = slice(int(self.offset[v]), int(self.offset[v] + self.num_samples[v]))
        steps = np.arange(self.first_step[v], self.first_step[v] + self.num_samples[v])
        out = {"step": steps, "t": steps / self.frequency}
        for name in ("x", "y", "vx", "vy", "ax", "ay", "heading", "lane"):
            out[name] = getattr(self, name)[s]
        return out

    def present_at(self, step: int) -> np.ndarray:
        """Indices of the vehicles present at ``step`` (ascending)."""
        return np.flatnonzero((self.first_step <= step) & (step < self.first_step + self.num_samples))

    def at(self, step: int) -> dict[str, np.ndarray]:
        """The vehicles present at ``step``: ``index`` [n] and their ``x, y, vx, ..., lane`` [n]."""
        idx = self.present_at(step)
        j = self.offset[idx] + step - self.first_step[idx]
        out = {"index": idx, "ids": self.ids[idx], "length": self.length[idx], "width": self.width[idx]}
        for name in ("x", "y", "vx", "vy", "ax", "ay", "heading", "lane"):
            out[name] = getattr(self, name)[j]
        return out

    def window(self, start: int, stop: int, vehicles: Sequence[int] | np.ndarray | None = None) -> SceneWindow:
        """Dense [T, V] arrays over steps ``start..stop-1`` for ``vehicles`` (default: all present then)."""
        start, stop = max(int(start), 0), min(int(stop), self.num_steps)
        if stop <= start:
            raise ValueError(f"empty step window [{start}, {stop}) (scene has {self.num_steps} steps)")
        end = self.first_step + self.num_samples
        if vehicles is None:
            idx = np.flatnonzero((self.first_step < stop) & (end > start))
        else:
            idx = np.asarray(vehicles, dtype=np.int64)
        T, V = stop - start, len(idx)
        lo = np.maximum(self.first_step[idx], start)
        hi = np.minimum(end[idx], stop)
        cnt = np.maximum(hi - lo, 0)
        col = np.repeat(np.arange(V), cnt)
        within = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        step = np.repeat(lo, cnt) + within
        sample = np.repeat(self.offset[idx] - self.first_step[idx], cnt) + step
        row = step - start
        present = np.zeros((T, V), dtype=bool)
        present[row, col] = True
        arrays = {}
        for name in ("x", "y", "vx", "vy", "ax", "ay", "heading"):
            a = np.full((T, V), np.nan)
            a[row, col] = getattr(self, name)[sample]
            arrays[name] = a
        lane = np.full((T, V), -1, dtype=np.int64)
        lane[row, col] = self.lane[sample]
        steps = np.arange(start, stop)
        return SceneWindow(steps=steps, t=steps / self.frequency, index=idx, ids=self.ids[idx],
                           length=self.length[idx], width=self.width[idx], present=present, lane=lane, **arrays)


@dataclass(frozen=True, eq=False)
class Recording:
    """A HighD-format recording converted to the road frame: one :class:`Scene` per direction."""

    recording_id: int
    frame_rate: float  # [Hz] of the files (HighD: 25)
    frequency: float  # [Hz] of the scenes' time grid
    location_id: int
    speed_limit: float | None  # [m/s], None when the file says -1
    x_extent: float  # [m] mirror line of direction 1
    upper_markings: np.ndarray  # image y of the upper lane markings
    lower_markings: np.ndarray  # image y of the lower lane markings
    scenes: Mapping[int, Scene]  # by driving direction (1, 2); a direction without lanes is absent
    meta: Mapping[str, object]  # recordingMeta row as read


def highd_lane_id(direction: int, lane: int | np.ndarray, n_upper_markings: int, n_lower_markings: int):
    """HighD ``laneId`` of our lane index ``lane`` (0 = leftmost of that direction).

    HighD numbers lane areas from the top of the image: the area above the first upper marking is
    1, the lane between upper markings k and k+1 (0-based) is k+2, the median k = n_upper+1, the
    lane between lower markings k and k+1 is n_upper+2+k. Direction 1's leftmost lane is the
    upper lane next to the median (the last one); direction 2's is the first lower lane.
    """
    lane = np.asarray(lane)
    n = (n_upper_markings if direction == DIRECTION_UPPER else n_lower_markings) - 1
    if np.any((lane < 0) | (lane >= n)):
        raise ValueError(f"lane index {lane} outside 0..{n - 1} for direction {direction}")
    if direction == DIRECTION_UPPER:
        out = n + 1 - lane  # k = n-1-lane, id = k+2
    else:
        out = n_upper_markings + 2 + lane
    return out if out.ndim else int(out)


def lane_geometry(direction: int, markings: np.ndarray) -> tuple[np.ndarray, float]:
    """Road-frame lane boundaries [n+1] (ascending, lane 0 centred at 0) and the image y of lane 0's centre.

    Direction 2 (toward +x, image y down = right of travel): road y = image y - c0.
    Direction 1 (toward -x, image y down = LEFT of travel): road y = c0 - image y.
    """
    m = np.asarray(markings, dtype=np.float64)
    if direction == DIRECTION_LOWER:
        c0 = 0.5 * (m[0] + m[1])
        return m - c0, c0
    c0 = 0.5 * (m[-1] + m[-2])
    return c0 - m[::-1], c0


def load_recording(
    root: str | Path,
    recording_id: int | str,
    config: HighDConfig | None = None,
    **overrides,
) -> Recording:
    """Read, validate and convert a recording (``overrides`` go to :class:`HighDConfig`)."""
    cfg = replace_checked(config or HighDConfig(), overrides)
    return convert(read_raw(root, recording_id), cfg)


def convert(raw: RawRecording, config: HighDConfig | None = None) -> Recording:
    """Road-frame scenes of a validated recording."""
    cfg = config or HighDConfig()
    rec = raw.recording_meta.iloc[0]
    fr = float(rec["frameRate"])
    speed_limit = None if float(rec["speedLimit"]) < 0 else float(rec["speedLimit"])
    tr = raw.tracks
    x_extent = cfg.x_extent if cfg.x_extent is not None else float((tr["x"] + tr["width"]).max())
    last_frame = int(tr["frame"].max())
    num_steps = int(math.floor((last_frame - 1) / fr * cfg.frequency + 1e-9)) + 1
    meta = raw.tracks_meta.sort_values("id").reset_index(drop=True)
    # rows of each vehicle in the (id, frame)-sorted tracks table
    ids_rows = tr["id"].to_numpy()
    uniq, row_start, row_count = np.unique(ids_rows, return_index=True, return_counts=True)
    scenes = {}
    for direction, marks in ((DIRECTION_UPPER, raw.upper_markings), (DIRECTION_LOWER, raw.lower_markings)):
        if len(marks) < 2:
            continue
        sel = meta["drivingDirection"].to_numpy() == direction
        m = meta[sel]
        pos = np.searchsorted(uniq, m["id"].to_numpy())
        scenes[direction] = _scene(
            raw, cfg, direction, marks, m, row_start[pos], row_count[pos], fr, num_steps, speed_limit, x_extent
        )
    return Recording(
        recording_id=raw.recording_id, frame_rate=fr, frequency=cfg.frequency,
        location_id=int(rec["locationId"]), speed_limit=speed_limit, x_extent=x_extent,
        upper_markings=raw.upper_markings, lower_markings=raw.lower_markings, scenes=scenes,
        meta={k: (v.item() if hasattr(v, "item") else v) for k, v in rec.items()},
    )


def _scene(raw, cfg, direction, marks, m, row_start, row_count, fr, num_steps, speed_limit, x_extent) -> Scene:
    tr = raw.tracks
    boundaries, c0 = lane_geometry(direction, marks)
    # image -> road frame, per 25 Hz row (all rows; only this direction's are used)
    xc = tr["x"].to_numpy() + 0.5 * tr["width"].to_numpy()
    yc = tr["y"].to_numpy() + 0.5 * tr["height"].to_numpy()
    sign = 1.0 if direction == DIRECTION_LOWER else -1.0
    cols = {
        # direction 1 is rotated by 180 degrees (x and y both flip): still right-handed, now moving +x
        "x": xc if direction == DIRECTION_LOWER else x_extent - xc,
        "y": sign * (yc - c0),
        "vx": sign * tr["xVelocity"].to_numpy(),
        "vy": sign * tr["yVelocity"].to_numpy(),
        "ax": sign * tr["xAcceleration"].to_numpy(),
        "ay": sign * tr["yAcceleration"].to_numpy(),
    }
    f0 = m["initialFrame"].to_numpy().astype(np.int64)
    n_rows = row_count.astype(np.int64)
    f = cfg.frequency
    # grid steps inside [t_first, t_last] with t = (frame - 1) / fr
    eps = 1e-9
    k_first = np.ceil((f0 - 1) / fr * f - eps).astype(np.int64)
    k_last = np.floor((f0 - 1 + n_rows - 1) / fr * f + eps).astype(np.int64)
    num_samples = np.maximum(k_last - k_first + 1, 0)
    offset = (np.cumsum(num_samples) - num_samples).astype(np.int64)
    S = int(num_samples.sum())
    veh = np.repeat(np.arange(len(m)), num_samples)
    k = np.repeat(k_first, num_samples) + (np.arange(S) - np.repeat(offset, num_samples))
    u = k * (fr / f) - (f0[veh] - 1)  # fractional row index within the vehicle's track
    u = np.clip(u, 0.0, (n_rows[veh] - 1).astype(np.float64))
    j = np.minimum(np.floor(u + eps).astype(np.int64), np.maximum(n_rows[veh] - 2, 0))
    w = np.clip(u - j, 0.0, 1.0)
    r0 = row_start[veh] + j
    r1 = np.minimum(r0 + 1, row_start[veh] + n_rows[veh] - 1)
    out = {name: a[r0] * (1.0 - w) + a[r1] * w for name, a in cols.items()}
    heading = _heading(out["vx"], out["vy"], offset, num_samples, cfg.heading_min_speed)
    inner = boundaries[1:-1]
    lane = np.clip(np.searchsorted(inner, out["y"], side="right"), 0, len(boundaries) - 2).astype(np.int64)
    n_lanes = len(boundaries) - 1
    return Scene(
        recording_id=raw.recording_id, direction=direction, frequency=f, num_steps=num_steps,
        speed_limit=speed_limit, x_extent=x_extent, lane_boundaries=boundaries,
        lane_centres=0.5 * (boundaries[:-1] + boundaries[1:]), lane_widths=np.diff(boundaries),
        highd_lane_ids=np.asarray(highd_lane_id(direction, np.arange(n_lanes), len(raw.upper_markings),
                                                len(raw.lower_markings))).reshape(n_lanes),
        ids=m["id"].to_numpy().astype(np.int64), length=m["width"].to_numpy().astype(np.float64),
        width=m["height"].to_numpy().astype(np.float64), vehicle_class=m["class"].to_numpy().astype(str),
        num_lane_changes=m["numLaneChanges"].to_numpy().astype(np.int64), initial_frame=f0,
        final_frame=m["finalFrame"].to_numpy().astype(np.int64), first_step=k_first, num_samples=num_samples,
        offset=offset, heading=heading, lane=lane, **out,
    )


def _heading(vx: np.ndarray, vy: np.ndarray, offset: np.ndarray, count: np.ndarray, min_speed: float) -> np.ndarray:
    """atan2(vy, vx); where the speed is below ``min_speed`` hold the vehicle's nearest earlier
    reliable heading (or its first reliable one; 0 if it never moves fast enough)."""
    heading = np.arctan2(vy, vx)
    slow = np.hypot(vx, vy) < min_speed
    if not slow.any():
        return heading
    veh = np.repeat(np.arange(len(count)), count)
    for v in np.unique(veh[slow]):  # only vehicles that ever crawl (rare on a highway)
        s = slice(int(offset[v]), int(offset[v] + count[v]))
        h, bad = heading[s], slow[s]
        good = np.flatnonzero(~bad)
        if good.size == 0:
            heading[s] = 0.0
            continue
        last = np.maximum.accumulate(np.where(bad, -1, np.arange(len(h))))
        last[last < 0] = good[0]
        heading[s] = h[last]
    return heading


__all__ = ["HighDConfig", "Recording", "Scene", "SceneWindow", "convert", "highd_lane_id", "lane_geometry",
           "load_recording"]
