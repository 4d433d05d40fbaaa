"""Synthetic HighD-format recordings from the project's traffic simulator (NOT HighD data).

Each recording is two periodic simulator roads (``hpamoec.sim.TrafficSim``), one per driving
direction, observed through a fixed window ``[0, section_length]`` of the road, as a drone
observes a ~420 m stretch in HighD. A vehicle gets a new HighD id each time it enters the window
(also after an SV-SV collision respawn, which teleports it) and is recorded while its whole
length is inside the window. The simulator ticks at the recording's frame rate (25 Hz, one tick
per frame). Vehicle 0 of each road (the simulator's ego) is driven like the others: IDM toward
its target speed behind the vehicle ahead, highway-env's lane-keeping steering.

``hpamoec.sim`` is imported inside :func:`synthesise` so this module (and the reader) work
without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hpamoec.data.highd_read import (
    DIRECTION_LOWER,
    DIRECTION_UPPER,
    DURATION_MAX,
    FRAME_RATE_RANGE,
    SECTION_LENGTH_MAX,
)
from hpamoec.data.writer import RoadLayout, RoadTracks, WrittenRecording, write_recording
from hpamoec.utils.config import doc, replace_checked


@dataclass(frozen=True)
class SynthConfig:
    """What ``hpamoec highd synth`` generates."""

    seconds: float = doc("Recorded duration of each recording [s] (HighD recordings: ~17 min).", 60.0)
    recordings: int = doc("Number of recordings (ids first_id, first_id + 1, ...).", 1)
    seed: int = doc("Seed of the simulator's traffic (recording r uses roads 2r, 2r+1 of one TrafficSim).", 0)
    first_id: int = doc("Recording id of the first recording (two digits, 0..99).", 1)
    frame_rate: float = doc("Frames per second written [Hz] (HighD: 25); the simulator ticks at this rate.", 25.0)
    warmup: float = doc("Simulated time before recording starts, so the spawned traffic settles [s].", 20.0)
    section_length: float = doc("Length of the observed window [m] (HighD: about 420 m).", 420.0)
    median: float = doc("Gap between the two carriageways in the image [m].", 3.0)
    top: float = doc("Image y of the topmost lane marking [m].", 8.0)
    sim: Mapping[str, Any] | None = doc(
        "Overrides of hpamoec.sim.SimConfig (e.g. {'vc_ratio': 0.8}); simulation_frequency is set to frame_rate.",
        None,
    )

    def __post_init__(self) -> None:
        # the reader's plausible ranges (docs/highd.md, "Plausibility"): never write what it refuses
        if not 0 < self.seconds <= DURATION_MAX:
            raise ValueError(f"SynthConfig.seconds must lie in (0, {DURATION_MAX:g}] s, got {self.seconds!r}")
        if not (isinstance(self.recordings, int) and self.recordings >= 1):
            raise ValueError(f"SynthConfig.recordings must be an int >= 1, got {self.recordings!r}")
        if not (isinstance(self.first_id, int) and 0 <= self.first_id and self.first_id + self.recordings - 1 <= 99):
            raise ValueError(f"SynthConfig: recording ids {self.first_id}..{self.first_id + self.recordings - 1} "
                             "must lie in 0..99 (two digits)")
        if not FRAME_RATE_RANGE[0] <= self.frame_rate <= FRAME_RATE_RANGE[1]:
            raise ValueError(f"SynthConfig.frame_rate must lie in [{FRAME_RATE_RANGE[0]:g}, {FRAME_RATE_RANGE[1]:g}] Hz, "
                             f"got {self.frame_rate!r}")
        if not self.warmup >= 0:
            raise ValueError(f"SynthConfig.warmup must be >= 0 s, got {self.warmup!r}")
        if not 0 < self.section_length <= SECTION_LENGTH_MAX:
            raise ValueError(f"SynthConfig.section_length must lie in (0, {SECTION_LENGTH_MAX:g}] m, "
                             f"got {self.section_length!r}")


def synthesise(out_dir: str | Path, config: SynthConfig | None = None, overwrite: bool = False,
               **overrides) -> list[WrittenRecording]:
    """Simulate and write ``config.recordings`` HighD-format recordings to ``out_dir``. A recording
    id whose files already exist there (real HighD data, say) is refused before anything is
    simulated, unless ``overwrite``."""
    from hpamoec.data.highd_read import recording_paths

    cfg = replace_checked(config or SynthConfig(), overrides)
    if not overwrite:
        taken = [p for r in range(cfg.recordings) for p in recording_paths(out_dir, cfg.first_id + r).values()
                 if p.exists()]
        if taken:
            raise ValueError(f"{taken[0]} exists; synth would overwrite {len(taken)} recording file(s) in {out_dir} "
                             f"(give another folder or --first-id, or --overwrite)")
    sim = simulate(cfg)
    return [
        write_recording(out_dir, cfg.first_id + r, tracks, sim.layout, frame_rate=cfg.frame_rate,
                        speed_limit=sim.speed_limit, location_id=0)
        for r, tracks in enumerate(sim.tracks)
    ]


@dataclass(frozen=True, eq=False)
class SimulatedTraffic:
    """Road-frame tracks of each recording (writer input) and the road they were simulated on."""

    tracks: list[RoadTracks]
    layout: RoadLayout
    speed_limit: float  # [m/s]


def simulate(config: SynthConfig | None = None, **overrides) -> SimulatedTraffic:
    """Run the simulator and cut the window's tracks (what :func:`synthesise` writes)."""
    from hpamoec.sim import SimConfig, TrafficSim, idm_acceleration, steering_control, wrap_gap  # lazy: optional part

    cfg = replace_checked(config or SynthConfig(), overrides)
    if "simulation_frequency" in dict(cfg.sim or {}):  # it would be replaced by frame_rate without a word
        raise ValueError(f"sim simulation_frequency={dict(cfg.sim)['simulation_frequency']}: the recordings' "
                         f"simulator steps at their frame rate ({cfg.frame_rate:g} Hz); set it with --frame-rate "
                         f"(SynthConfig.frame_rate) instead")
    sim_cfg = SimConfig.from_dict({**dict(cfg.sim or {}), "simulation_frequency": float(cfg.frame_rate)})
    if cfg.section_length > sim_cfg.road_length:
        raise ValueError(f"section_length {cfg.section_length} m exceeds the simulator's periodic road "
                         f"({sim_cfg.road_length} m); raise sim road_length or shorten the section")
    from hpamoec.sim import VEHICLE_LENGTH, VEHICLE_WIDTH

    B = 2 * cfg.recordings
    sim = TrafficSim(sim_cfg, num_roads=B, seed=cfg.seed)
    dt = sim_cfg.dt
    w = sim_cfg.lane_width
    roads = np.arange(B)

    def ego_commands() -> tuple[np.ndarray, np.ndarray]:
        nb = sim.neighbours(front=min(sim_cfg.road_length / 2 - 1e-6, 200.0), rear=0.0)
        ahead = nb[:, 0]
        v = sim.speed[:, 0]
        has = ahead >= 0
        a = np.maximum(ahead, 0)
        gap = np.where(has, wrap_gap(sim.x[roads, a] - sim.x[:, 0], sim_cfg.road_length), np.inf)
        dv = np.where(has, v - sim.speed[roads, a], 0.0)
        acc = idm_acceleration(v, sim.target_speed[:, 0], gap, dv, 4.0, sim_cfg.lane_speed_limit)
        steer = steering_control(sim.y[:, 0], sim.heading[:, 0], v, sim.lane[:, 0] * w)
        return np.asarray(steer, dtype=np.float64), np.asarray(acc, dtype=np.float64)

    for _ in range(int(round(cfg.warmup * cfg.frame_rate))):
        sim.step(*ego_commands())
    T = int(round(cfg.seconds * cfg.frame_rate))
    N = sim.max_vehicles
    rec = {k: np.empty((T, B, N)) for k in ("x", "y", "speed", "heading", "steering")}
    active = np.empty((T, B, N), dtype=bool)
    for t in range(T):
        rec["x"][t], rec["y"][t] = sim.x, sim.y
        rec["speed"][t], rec["heading"][t], rec["steering"][t] = sim.speed, sim.heading, sim.steering
        active[t] = sim.active
        sim.step(*ego_commands())
    # velocity direction of the kinematic bicycle: heading + slip angle beta
    beta = np.arctan(0.5 * np.tan(rec["steering"]))
    vx = rec["speed"] * np.cos(rec["heading"] + beta)
    vy = rec["speed"] * np.sin(rec["heading"] + beta)
    half = 0.5 * VEHICLE_LENGTH
    inside = active & (rec["x"] - half >= 0.0) & (rec["x"] + half <= cfg.section_length)
    # a respawn (teleport) between frames starts a new track
    step_dx = wrap_gap(np.diff(rec["x"], axis=0), sim_cfg.road_length)
    expected = 0.5 * (vx[1:] + vx[:-1]) * dt
    jump = np.zeros_like(inside)
    jump[1:] = (np.abs(step_dx - expected) > 1.0) | (np.abs(np.diff(rec["y"], axis=0)) > 1.0)
    layout = RoadLayout(lane_widths_upper=(w,) * sim_cfg.lanes_count, lane_widths_lower=(w,) * sim_cfg.lanes_count,
                        top=cfg.top, median=cfg.median)
    tracks = [_tracks(r, inside, jump, rec["x"], rec["y"], vx, vy, dt, VEHICLE_LENGTH, VEHICLE_WIDTH)
              for r in range(cfg.recordings)]
    return SimulatedTraffic(tracks=tracks, layout=layout, speed_limit=float(sim_cfg.speed_limit))


def _tracks(r, inside, jump, x, y, vx, vy, dt, length, width) -> RoadTracks:
    """Rows of recording ``r`` (roads 2r -> direction 2, 2r+1 -> direction 1), one id per window pass."""
    cols = {}
    parts = []
    for k, (b, direction) in enumerate(((2 * r, DIRECTION_LOWER), (2 * r + 1, DIRECTION_UPPER))):
        m = inside[:, b].T  # [N, T], flattened per vehicle slot then time
        start = m & ~np.concatenate([np.zeros((m.shape[0], 1), bool), m[:, :-1]], axis=1)
        start |= m & jump[:, b].T
        flat = m.ravel()
        seg = np.cumsum(start.ravel())[flat]  # segment label per recorded row
        t_idx = np.tile(np.arange(m.shape[1]), m.shape[0])[flat]
        parts.append(dict(
            seg=seg, frame=t_idx + 1, direction=np.full(seg.size, direction),
            x=x[:, b].T.ravel()[flat], y=y[:, b].T.ravel()[flat],
            vx=vx[:, b].T.ravel()[flat], vy=vy[:, b].T.ravel()[flat],
        ))
    # ids: direction 2's segments first, then direction 1's, numbered from 1
    base = 0
    for p in parts:
        labels, p["id"] = np.unique(p["seg"], return_inverse=True)
        p["id"] = p["id"] + 1 + base
        base += len(labels)
    for key in ("frame", "id", "direction", "x", "y", "vx", "vy"):
        cols[key] = np.concatenate([p[key] for p in parts])
    # drop one-frame passes (no velocity difference to take); rows are grouped by id, ordered by frame
    ids, counts = np.unique(cols["id"], return_counts=True)
    keep = np.isin(cols["id"], ids[counts >= 2])
    cols = {k: v[keep] for k, v in cols.items()}
    _, cols["id"] = np.unique(cols["id"], return_inverse=True)
    cols["id"] = cols["id"] + 1
    cols["ax"] = _segment_gradient(cols["vx"], cols["id"], dt)
    cols["ay"] = _segment_gradient(cols["vy"], cols["id"], dt)
    n = len(cols["id"])
    return RoadTracks(length=np.full(n, float(length)), width=np.full(n, float(width)), **cols)


def _segment_gradient(v: np.ndarray, seg: np.ndarray, dt: float) -> np.ndarray:
    """d v / d t within each run of equal ``seg`` (central inside, one-sided at the ends)."""
    g = np.empty_like(v)
    same_prev = np.zeros(len(v), bool)
    same_prev[1:] = seg[1:] == seg[:-1]
    same_next = np.zeros(len(v), bool)
    same_next[:-1] = same_prev[1:]
    prev = np.where(same_prev, np.roll(v, 1), v)
    nxt = np.where(same_next, np.roll(v, -1), v)
    span = (same_prev.astype(float) + same_next.astype(float)) * dt
    g[:] = np.where(span > 0, (nxt - prev) / np.where(span > 0, span, 1.0), 0.0)
    return g


__all__ = ["SimulatedTraffic", "SynthConfig", "simulate", "synthesise"]
