"""HighD replay: recorded traffic as a traffic source of the driving MDP (docs/highd.md).

:class:`ReplayTraffic` is a :class:`hpamoec.sim.source.TrafficSource`, the contract that
:class:`hpamoec.envs.core.HighwayMDP` runs on (docs/architecture.md, "Traffic sources"): B roads,
each replaying one episode = one (recording, driving direction, ego vehicle) of a set of
HighD-format recordings:

- the **ego** (vehicle 0) starts from the chosen recorded vehicle's recorded state (x, y, heading,
  speed) at its first sample and then moves by highway-env's kinematic bicycle
  (:func:`hpamoec.sim.bicycle_step_scalar`) under the env's (steering, acceleration) commands;
- every **other vehicle** follows its recorded trajectory exactly (the scene is already resampled
  to the simulation frequency: one tick = one step of :class:`~hpamoec.data.highd.Scene`); the
  recorded ego vehicle itself is not among them. Recorded vehicles do not react to the ego.
- the episode **ends** on a collision (``crashed``: the ego's box overlaps an SV's box, oriented
  rectangles with the recorded sizes), a road departure (``offroad``: the ego's centre leaves the
  direction's carriageway) -- both terminate -- or the end of the recorded section
  (``truncated``: the ego's recorded track has no more data, or the ego's centre left the
  section ``[0, x_extent]``). :class:`~hpamoec.envs.core.HighwayMDP` ORs ``truncated`` into its
  own truncation (``duration``).

Egos are drawn reproducibly: each road owns a ``numpy.random.Generator`` (re-seeded by
``reset(seed=...)`` exactly as ``TrafficSim``) and draws uniformly from one pool shared by all
roads (candidates of :func:`hpamoec.data.egos.ego_candidates`, sorted by (recording, direction,
id)), so an episode depends on its seed only, not on the road it runs on.

:func:`make_vector_env` / :func:`make_env` build the Gymnasium envs over a folder of recordings.
See docs/highd.md, section "Replay".
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from numba import njit

from hpamoec.data.egos import EgoSelection, ego_candidates
from hpamoec.data.highd import Recording, Scene, load_recording
from hpamoec.data.highd_read import list_recordings
from hpamoec.sim.kernels import ego_neighbours
from hpamoec.sim.models import VEHICLE_LENGTH, VEHICLE_WIDTH, bicycle_step_scalar
from hpamoec.sim.models import boxes_overlap_scalar as boxes_overlap  # real vehicle sizes
from hpamoec.sim.source import (
    ViewState, ego_commands, road_count, road_generators, road_indices, road_seeds,
)
from hpamoec.utils.config import doc, replace_checked

EGO_SIZES = ("recorded", "simulator")

# packed per-vehicle float fields [NF, B, N]
F_X, F_Y, F_HEADING, F_SPEED, F_ACC, F_STEER, F_LENGTH, F_WIDTH, F_TARGET_SPEED = range(9)
NF = 9
# samples [5, S]
S_X, S_Y, S_HEADING, S_SPEED, S_AX = range(5)
# per-road ints [B, 4]
RI_K0, RI_TICK, RI_NTICKS, RI_CURSOR = range(4)
# per-road floats [B, 5]
RF_TIME, RF_DIST, RF_YLO, RF_YHI, RF_XEND = range(5)
# per-road bools [B, 3]
RB_CRASHED, RB_OFFROAD, RB_TRUNCATED = range(3)


@dataclass(frozen=True)
class ReplayConfig(EgoSelection):
    """Which recorded vehicles become egos (the fields of :class:`EgoSelection`; an episode lasts at
    most its ego's recorded track), and how the ego is modelled."""

    ego_size: str = doc(
        "Collision box of the ego: 'recorded' (the taken-over vehicle's recorded length x width) or "
        "'simulator' (highway-env's 5 x 2 m).",
        "recorded",
    )
    speed_scale: float = doc(
        "Slow-motion factor s in (0, 1] [-]: the recording plays back at s x real time, so every "
        "recorded speed is x s and acceleration x s^2 while positions, gaps and lanes stay real; the "
        "ego starts at s x its recorded speed (docs/highd.md; the paper's protocol, authors' code: 1/3). "
        "The recordings must then be resampled at simulation_frequency / s (make_env does it).",
        1.0,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.ego_size not in EGO_SIZES:
            raise ValueError(f"ReplayConfig.ego_size must be one of {EGO_SIZES}, got {self.ego_size!r}")
        s = self.speed_scale
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (0.0 < s <= 1.0):
            raise ValueError(f"ReplayConfig.speed_scale must be a number in (0, 1], got {s!r}")


@dataclass(frozen=True)
class ReplayRoadConfig:
    """The geometry part of ``TrafficSim.config`` that the MDP reads (one for all roads)."""

    lanes_count: int = doc("Lanes per direction (every used direction has this many).", 3)
    lane_width: float = doc("Mean lane width over the used directions [m] (the env's equal-width lanes).", 4.0)
    simulation_frequency: float = doc("Ticks per second [Hz] = the scenes' resampling frequency.", 15.0)
    road_length: float = doc("Open road: no longitudinal wrap [m].", math.inf)
    speed_limit: float = doc("The env's speed limit [m/s]: the ego's target_speed (read by rule-based drivers).", 18.0)
    lane_speed_limit: float = doc("IDM's lane speed clip [m/s] for drivers written for TrafficSim (its default).", 30.0)

    @property
    def dt(self) -> float:
        return 1.0 / self.simulation_frequency


class EgoRef(tuple):
    """(recording_id, direction, vehicle_id) of one episode's ego (a plain tuple subclass)."""

    __slots__ = ()

    def __new__(cls, recording_id: int, direction: int, vehicle_id: int):
        return super().__new__(cls, (int(recording_id), int(direction), int(vehicle_id)))

    recording_id = property(lambda self: self[0])
    direction = property(lambda self: self[1])
    vehicle_id = property(lambda self: self[2])


def max_concurrency(scene: Scene) -> int:
    """Largest number of vehicles present at one step of ``scene``."""
    if scene.num_vehicles == 0:
        return 0
    d = np.zeros(scene.num_steps + 1, dtype=np.int64)
    np.add.at(d, scene.first_step, 1)
    np.add.at(d, np.minimum(scene.first_step + scene.num_samples, scene.num_steps), -1)
    return int(np.cumsum(d).max())


def assign_slots(start: np.ndarray, end: np.ndarray, first_slot: int = 1) -> np.ndarray:
    """Slots for intervals ``[start, end)`` so that overlapping intervals never share one.

    Greedy by start time reusing the lowest freed slot: uses exactly as many slots as the
    largest number of intervals alive at once (interval-graph colouring).
    """
    order = np.lexsort((end, start))
    out = np.empty(len(start), dtype=np.int64)
    busy: list[tuple[int, int]] = []  # (end, slot)
    free: list[int] = []
    nxt = first_slot
    for i in order:
        s = int(start[i])
        while busy and busy[0][0] <= s:
            heapq.heappush(free, heapq.heappop(busy)[1])
        slot = heapq.heappop(free) if free else nxt
        if slot == nxt:
            nxt += 1
        out[i] = slot
        heapq.heappush(busy, (int(end[i]), slot))
    return out


# ------------------------------------------------------------------------------------------------
# Numba kernels
# ------------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _closest(y: float, centres: np.ndarray) -> int:
    """argmin |y - centre_i| (lowest index on a tie), as highway-env's closest lane."""
    best = 0
    best_d = abs(y - centres[0])
    for i in range(1, centres.shape[0]):
        d = abs(y - centres[i])
        if d < best_d:
            best = i
            best_d = d
    return best


@njit(cache=True, error_model="numpy")
def _place(b, k, F, LANE, VID, ACTIVE, OCC, RI, W, lo, hi, G_off, G_first, G_size, G_id, S, centres):
    """Road ``b``'s SVs at scene step ``k`` (steps visited one by one from the episode's first).

    ``W[:, lo:hi]`` = the road's window vehicles (global index, first step, end step, slot),
    sorted by first step; ``OCC[b, i]`` = the window entry (relative to ``lo``) in slot i, -1 if
    none; ``RI[b, RI_CURSOR]`` = the next entry to enter. Slots were coloured so that an entry
    only enters a slot whose previous occupant has left: O(N) per tick.
    """
    n = F.shape[2]
    k_last = RI[b, RI_K0] + RI[b, RI_NTICKS]
    for i in range(1, n):
        j = OCC[b, i]
        if j >= 0 and (W[2, lo + j] <= k or k > k_last):
            OCC[b, i] = -1
            ACTIVE[b, i] = False
    c = RI[b, RI_CURSOR]
    while lo + c < hi and W[1, lo + c] <= k and k <= k_last:
        OCC[b, W[3, lo + c]] = c
        c += 1
    RI[b, RI_CURSOR] = c
    for i in range(1, n):
        j = OCC[b, i]
        if j < 0:
            continue
        g = W[0, lo + j]
        r = G_off[g] + k - G_first[g]
        F[F_X, b, i] = S[S_X, r]
        F[F_Y, b, i] = S[S_Y, r]
        F[F_HEADING, b, i] = S[S_HEADING, r]
        F[F_SPEED, b, i] = S[S_SPEED, r]
        F[F_TARGET_SPEED, b, i] = S[S_SPEED, r]
        F[F_ACC, b, i] = S[S_AX, r]
        F[F_STEER, b, i] = 0.0
        F[F_LENGTH, b, i] = G_size[0, g]
        F[F_WIDTH, b, i] = G_size[1, g]
        LANE[b, i] = _closest(S[S_Y, r], centres[b])
        VID[b, i] = G_id[g]
        ACTIVE[b, i] = True


@njit(cache=True, error_model="numpy")
def _tick(F, LANE, VID, ACTIVE, OCC, RI, RF, RB, W, WLO, WHI, G_off, G_first, G_size, G_id, S, centres,
          steer, acc, dt):
    """One tick of every road: the ego's bicycle step, the SVs' recorded step k0 + tick, then the
    per-road flags (off-road, collision, end of the recorded section)."""
    B = F.shape[1]
    n = F.shape[2]
    for b in range(B):
        RI[b, RI_TICK] += 1
        k = RI[b, RI_K0] + RI[b, RI_TICK]
        x0 = F[F_X, b, 0]
        x, y, h, v, st, ac = bicycle_step_scalar(
            x0, F[F_Y, b, 0], F[F_HEADING, b, 0], F[F_SPEED, b, 0], steer[b], acc[b], dt, RB[b, RB_CRASHED])
        F[F_X, b, 0] = x
        F[F_Y, b, 0] = y
        F[F_HEADING, b, 0] = h
        F[F_SPEED, b, 0] = v
        F[F_STEER, b, 0] = st
        F[F_ACC, b, 0] = ac
        LANE[b, 0] = _closest(y, centres[b])
        RF[b, RF_DIST] += x - x0
        RF[b, RF_TIME] += dt
        _place(b, k, F, LANE, VID, ACTIVE, OCC, RI, W, WLO[b], WHI[b], G_off, G_first, G_size, G_id, S, centres)
        RB[b, RB_OFFROAD] = y < RF[b, RF_YLO] or y > RF[b, RF_YHI]
        la, wa = F[F_LENGTH, b, 0], F[F_WIDTH, b, 0]
        for i in range(1, n):
            if ACTIVE[b, i] and boxes_overlap(F[F_X, b, i] - x, F[F_Y, b, i] - y, h, la, wa,
                                              F[F_HEADING, b, i], F[F_LENGTH, b, i], F[F_WIDTH, b, i]):
                RB[b, RB_CRASHED] = True
        if RI[b, RI_TICK] >= RI[b, RI_NTICKS] or x > RF[b, RF_XEND] or x < 0.0:
            RB[b, RB_TRUNCATED] = True



# ------------------------------------------------------------------------------------------------
# The traffic source
# ------------------------------------------------------------------------------------------------
class ReplayTraffic(ViewState):
    """B roads replaying HighD-format recordings; vehicle 0 of each road is the ego.

    Args:
        recordings: loaded :class:`~hpamoec.data.highd.Recording` objects (all at the same
            ``frequency`` = the env's simulation frequency).
        num_roads: B.
        seed: seeds the roads' generators (road b: child b of ``SeedSequence(seed)``).
        config: :class:`ReplayConfig` (ego selection, ego box); ``overrides`` replace its fields.
        lanes_count: use only driving directions with this many lanes (None: all directions,
            which must then agree).
        duration: the env's episode length [s]; windows are not prepared beyond it (None: no cap).
        decision_ticks: ticks per decision step of the env; the replay window is a whole number
            of decision steps (the recorded data never run out inside a step).
        speed_limit: the env's speed limit [m/s] (the ego's ``target_speed``).
        egos: restrict the pool to these (recording_id, direction, vehicle_id) triples (they need
            not satisfy ``config``'s selection, only have one decision step of data).

    State attributes are read-only views, [B, N] per vehicle or [B] per road, as TrafficSim's.
    """

    vehicle_crashed = None  # the contract's optional part (hpamoec.sim.source.TrafficSource): recorded SVs never crash

    def __init__(self, recordings: Sequence[Recording] | Recording, num_roads: int = 1, seed: int | None = None,
                 config: ReplayConfig | None = None, *, lanes_count: int | None = None, duration: float | None = None,
                 decision_ticks: int = 1, speed_limit: float = 18.0,
                 egos: Iterable[tuple[int, int, int]] | None = None, **overrides):
        self.replay_config = cfg = replace_checked(config or ReplayConfig(), overrides)
        if isinstance(recordings, Recording):
            recordings = [recordings]
        recordings = list(recordings)
        if not recordings or not all(isinstance(r, Recording) for r in recordings):
            raise ValueError("ReplayTraffic needs one or more hpamoec.data.highd.Recording objects "
                             "(load_recording(root, id, frequency=...))")
        if isinstance(decision_ticks, bool) or not isinstance(decision_ticks, (int, np.integer)) or decision_ticks < 1:
            raise ValueError(f"decision_ticks must be an int >= 1, got {decision_ticks!r}")
        if duration is not None and not duration > 0:
            raise ValueError(f"duration must be None or > 0 s, got {duration!r}")
        freqs = {float(r.frequency) for r in recordings}
        if len(freqs) != 1:
            raise ValueError(f"recordings are resampled to different frequencies {sorted(freqs)} Hz; load them all "
                             "at the env's simulation_frequency")
        # one resampled step per tick: with speed_scale s the ticks run at s x the resampling rate
        freq = round(freqs.pop() * float(cfg.speed_scale), 9)
        # --- scenes used ---
        found = [(r.recording_id, d, r.scenes[d].lanes_count) for r in recordings for d in sorted(r.scenes)]
        scenes = [r.scenes[d] for r in recordings for d in sorted(r.scenes)
                  if lanes_count is None or r.scenes[d].lanes_count == lanes_count]
        #: (recording id, direction, its lanes) of the driving directions not replayed (another lanes_count)
        self.skipped: list[tuple[int, int, int]] = [f for f in found if lanes_count is not None and f[2] != lanes_count]
        if not scenes:
            raise ValueError(f"no driving direction with lanes_count={lanes_count}; the recordings have "
                             + ", ".join(f"{rid:02d}/dir {d}: {n} lanes" for rid, d, n in found)
                             + " (set the env config's lanes_count to one of these)")
        counts = sorted({s.lanes_count for s in scenes})
        if len(counts) != 1:
            raise ValueError(f"the recordings mix {counts} lanes per direction; pass lanes_count= to use one kind")
        L = counts[0]
        self.scenes: list[Scene] = scenes
        self.num_roads = B = road_count(num_roads)
        self.decision_ticks = int(decision_ticks)
        self.max_ticks = None if duration is None else int(math.ceil(duration * freq / decision_ticks - 1e-9)) * decision_ticks
        self.config = ReplayRoadConfig(
            lanes_count=L, lane_width=float(np.mean(np.concatenate([s.lane_widths for s in scenes]))),
            simulation_frequency=freq, speed_limit=float(speed_limit))
        # --- global vehicle / sample store (all scenes concatenated) ---
        nveh = np.array([s.num_vehicles for s in scenes])
        nsamp = np.array([len(s.x) for s in scenes])
        self._vbase = np.concatenate([[0], np.cumsum(nveh)[:-1]]).astype(np.int64)
        sbase = np.concatenate([[0], np.cumsum(nsamp)[:-1]]).astype(np.int64)
        self._G_off = np.concatenate([s.offset + sb for s, sb in zip(scenes, sbase)]).astype(np.int64)
        self._G_first = np.concatenate([s.first_step for s in scenes]).astype(np.int64)
        self._G_id = np.concatenate([s.ids for s in scenes]).astype(np.int64)
        self._G_size = np.stack([np.concatenate([s.length for s in scenes]),
                                 np.concatenate([s.width for s in scenes])]).astype(np.float64)
        self._S = np.stack([np.concatenate([s.x for s in scenes]), np.concatenate([s.y for s in scenes]),
                            np.concatenate([s.heading for s in scenes]),
                            np.concatenate([np.hypot(s.vx, s.vy) for s in scenes]),
                            np.concatenate([s.ax for s in scenes])]).astype(np.float64)
        self._S[S_SPEED] *= cfg.speed_scale  # slow motion: v x s, a x s^2 (ReplayConfig.speed_scale)
        self._S[S_AX] *= cfg.speed_scale ** 2
        # --- the ego pool ---
        self.pool: list[tuple[int, int]] = self._pool(cfg, egos)  # (scene index, vehicle index)
        self.max_vehicles = N = 1 + max(max_concurrency(s) for s in scenes)
        # --- state ---
        self._F = np.zeros((NF, B, N))
        self._LANE = np.zeros((B, N), dtype=np.int64)
        self._VID = np.zeros((B, N), dtype=np.int64)
        self._ACTIVE = np.zeros((B, N), dtype=np.bool_)
        self._RI = np.zeros((B, 4), dtype=np.int64)
        self._OCC = np.full((B, N), -1, dtype=np.int64)
        self._RF = np.zeros((B, 5))
        self._RB = np.zeros((B, 3), dtype=np.bool_)
        self._centres = np.zeros((B, L))
        self._road_scene = np.zeros(B, dtype=np.int64)
        self._road_ego = np.zeros(B, dtype=np.int64)  # vehicle index in its scene
        self._windows: list[np.ndarray] = [np.zeros((4, 0), dtype=np.int64)] * B
        self._W = np.zeros((4, 0), dtype=np.int64)
        self._WLO = np.zeros(B, dtype=np.int64)
        self._WHI = np.zeros(B, dtype=np.int64)
        self.rngs = road_generators(seed, B)
        self._bind_views()
        self.reset(seed=None, roads=None)

    def _views(self) -> dict[str, np.ndarray]:
        """The contract's read-only state attributes (hpamoec.sim.source.ViewState)."""
        f = self._F
        return {
            "x": f[F_X], "y": f[F_Y], "heading": f[F_HEADING], "speed": f[F_SPEED],
            "acceleration": f[F_ACC], "steering": f[F_STEER], "length": f[F_LENGTH], "width": f[F_WIDTH],
            "target_speed": f[F_TARGET_SPEED], "lane": self._LANE,
            "target_lane": self._LANE,  # recorded vehicles announce nothing: their target is their lane
            "vehicle_id": self._VID,  # HighD id of each slot (the ego's: the taken-over vehicle)
            "active": self._ACTIVE, "time": self._RF[:, RF_TIME], "ego_distance": self._RF[:, RF_DIST],
            "crashed": self._RB[:, RB_CRASHED], "offroad": self._RB[:, RB_OFFROAD],
            "truncated": self._RB[:, RB_TRUNCATED],
        }

    # --------------------------------------------------------------------------------------------
    @classmethod
    def from_dir(cls, highd_dir: str | Path, recordings: Sequence[int] | str | None = None, num_roads: int = 1,
                 seed: int | None = None, *, frequency: float = 15.0, **kwargs) -> "ReplayTraffic":
        """Load ``recordings`` (None: every recording in ``highd_dir``) at ``frequency`` and replay them."""
        return cls(load_recordings(highd_dir, recordings, frequency), num_roads, seed, **kwargs)

    @property
    def dt(self) -> float:
        return self.config.dt

    def _pool(self, cfg: ReplayConfig, egos) -> list[tuple[int, int]]:
        D = self.decision_ticks
        if egos is not None:
            index = {(s.recording_id, s.direction): i for i, s in enumerate(self.scenes)}
            pool = []
            for ref in egos:
                rid, d, vid = (int(v) for v in ref)
                if (rid, d) not in index:
                    raise ValueError(f"ego {ref}: recording {rid:02d} direction {d} is not among the replayed scenes "
                                     f"{sorted(index)}")
                s = index[(rid, d)]
                v = self.scenes[s].index_of(vid)
                if self.scenes[s].num_samples[v] - 1 < D:
                    raise ValueError(f"ego {ref}: its track has {self.scenes[s].num_samples[v]} samples, fewer than "
                                     f"one decision step ({D} ticks) + 1")
                pool.append((s, v))
            if not pool:
                raise ValueError("egos= is empty")
            return pool
        pool = [(s, int(v)) for s, sc in enumerate(self.scenes) for v in ego_candidates(sc, cfg)
                if sc.num_samples[v] - 1 >= D]
        if not pool:
            raise ValueError(
                f"no recorded vehicle qualifies as ego in recordings {sorted({s.recording_id for s in self.scenes})} "
                f"(min_duration {cfg.min_duration} s, lane_changes_only {cfg.lane_changes_only}, classes {cfg.classes}, "
                f"exclude_truncated {cfg.exclude_truncated})")
        return pool

    def _road_indices(self, roads: Any) -> np.ndarray:
        return road_indices(roads, self.num_roads)

    def reset(self, seed: int | Sequence[int] | None = None, roads: Any = None) -> None:
        """Start a new episode on ``roads`` (None: all; int indices; bool mask [B]).

        ``seed`` as ``TrafficSim.reset``: None continues each road's generator; an int s re-seeds
        road b with child b of ``SeedSequence(s)``; a sequence gives the k-th reset road
        ``numpy.random.default_rng(seed[k])`` (what ``HighwayEnv.reset(seed=s)`` and the vector
        env pass). The road's generator then draws the ego uniformly from :attr:`pool`.
        """
        idx = self._road_indices(roads)
        for b, rng in road_seeds(seed, idx, self.num_roads):
            self.rngs[b] = rng
        for b in idx:
            s, v = self.pool[int(self.rngs[b].integers(len(self.pool)))]
            self._start(int(b), s, v)
        if idx.size:
            self._pack_windows()
            for b in idx:
                b = int(b)
                _place(b, int(self._RI[b, RI_K0]), self._F, self._LANE, self._VID, self._ACTIVE, self._OCC, self._RI,
                       self._W, int(self._WLO[b]), int(self._WHI[b]), self._G_off, self._G_first, self._G_size,
                       self._G_id, self._S, self._centres)

    def _start(self, b: int, s: int, v: int) -> None:
        """Road ``b`` replays scene ``s`` with vehicle ``v`` as ego, from its first sample."""
        sc = self.scenes[s]
        D = self.decision_ticks
        k0 = int(sc.first_step[v])
        n_ticks = (int(sc.num_samples[v]) - 1) // D * D  # Decision: whole decision steps only
        if self.max_ticks is not None:
            n_ticks = min(n_ticks, self.max_ticks)
        k_last = k0 + n_ticks
        end = sc.first_step + sc.num_samples
        others = np.flatnonzero((sc.first_step <= k_last) & (end > k0))
        others = others[others != v]
        start = np.maximum(sc.first_step[others], k0)
        stop = np.minimum(end[others], k_last + 1)
        slots = assign_slots(start, stop)
        order = np.argsort(start, kind="stable")  # entries enter in order of their first step
        self._windows[b] = np.stack([self._vbase[s] + others, start, stop, slots])[:, order].astype(np.int64)
        self._OCC[b] = -1
        self._road_scene[b], self._road_ego[b] = s, v
        self._RI[b] = (k0, 0, n_ticks, 0)
        self._RF[b] = 0.0
        self._RF[b, RF_YLO], self._RF[b, RF_YHI] = sc.lane_boundaries[0], sc.lane_boundaries[-1]
        self._RF[b, RF_XEND] = sc.x_extent
        self._RB[b] = False
        self._centres[b] = sc.lane_centres
        r = int(sc.offset[v])
        F = self._F
        F[:, b, :] = 0.0
        self._ACTIVE[b] = False
        F[F_X, b, 0], F[F_Y, b, 0] = sc.x[r], sc.y[r]
        F[F_HEADING, b, 0] = sc.heading[r]
        F[F_SPEED, b, 0] = math.hypot(sc.vx[r], sc.vy[r]) * self.replay_config.speed_scale
        F[F_TARGET_SPEED, b, 0] = self.config.speed_limit
        if self.replay_config.ego_size == "recorded":
            F[F_LENGTH, b, 0], F[F_WIDTH, b, 0] = sc.length[v], sc.width[v]
        else:
            F[F_LENGTH, b, 0], F[F_WIDTH, b, 0] = VEHICLE_LENGTH, VEHICLE_WIDTH
        self._LANE[b, 0] = int(np.argmin(np.abs(sc.y[r] - sc.lane_centres)))
        self._VID[b, 0] = sc.ids[v]
        self._ACTIVE[b, 0] = True

    def _pack_windows(self) -> None:
        sizes = np.array([w.shape[1] for w in self._windows], dtype=np.int64)
        self._WHI = np.cumsum(sizes)
        self._WLO = self._WHI - sizes
        self._W = np.ascontiguousarray(np.concatenate(self._windows, axis=1))

    # --------------------------------------------------------------------------------------------
    def step(self, ego_steering: Any, ego_acceleration: Any, ego_target_lane: Any = None) -> None:
        """One tick of ``config.dt``: egos by the bicycle model, SVs one recorded step further.
        ``ego_target_lane`` is ignored: recorded vehicles do not react to the ego."""
        B = self.num_roads
        steer, acc = ego_commands(ego_steering, ego_acceleration, B)
        _tick(self._F, self._LANE, self._VID, self._ACTIVE, self._OCC, self._RI, self._RF, self._RB, self._W, self._WLO,
              self._WHI, self._G_off, self._G_first, self._G_size, self._G_id, self._S, self._centres,
              np.ascontiguousarray(steer), np.ascontiguousarray(acc), self.config.dt)

    def neighbours(self, front: float = 160.0, rear: float = 80.0) -> np.ndarray:
        """int [B, 6] SV slots (-1 = none) in TrafficSim's order: [ahead same lane, behind same
        lane, ahead left lane, behind left lane, ahead right lane, behind right lane] ("left" =
        lane index - 1), nearest with gap in [0, front] (ahead) or [-rear, 0) (behind)."""
        front, rear = float(front), float(rear)
        if not (front >= 0 and rear >= 0):
            raise ValueError(f"neighbours: front and rear must be >= 0 m, got {front}, {rear}")
        out = np.empty((self.num_roads, 6), dtype=np.int64)
        ego_neighbours(self._F[F_X], self._LANE, self._ACTIVE, front, rear, math.inf, out)  # open road: no wrap
        return out

    # --------------------------------------------------------------------------------------------
    def episode(self, road: int) -> dict[str, Any]:
        """What road ``road`` replays: recording, direction, ego id, first step, window ticks."""
        b = int(road)
        sc = self.scenes[int(self._road_scene[b])]
        return {"recording_id": sc.recording_id, "direction": sc.direction,
                "ego_id": int(sc.ids[self._road_ego[b]]), "ego_index": int(self._road_ego[b]),
                "first_step": int(self._RI[b, RI_K0]), "ticks": int(self._RI[b, RI_NTICKS]),
                "tick": int(self._RI[b, RI_TICK])}

    def pool_refs(self) -> list[EgoRef]:
        """The ego pool as (recording_id, direction, vehicle_id) triples."""
        return [EgoRef(self.scenes[s].recording_id, self.scenes[s].direction, self.scenes[s].ids[v])
                for s, v in self.pool]


# ------------------------------------------------------------------------------------------------
# Gymnasium envs over a folder of recordings
# ------------------------------------------------------------------------------------------------
def parse_recordings(recordings: Sequence[int] | str | int | None) -> list[int] | None:
    """``None`` | ``3`` | ``"1,2"`` | ``[1, 2]`` -> a list of ids (None = all)."""
    if recordings is None:
        return None
    if isinstance(recordings, str):
        parts = [p.strip() for p in recordings.split(",") if p.strip()]
    elif isinstance(recordings, (int, np.integer)):
        parts = [recordings]
    else:
        parts = list(recordings)
    try:
        ids = [int(p) for p in parts]
    except (TypeError, ValueError):
        raise ValueError(f"recordings must be ids like 1,2 or [1, 2], got {recordings!r}") from None
    if not ids:
        raise ValueError(f"recordings: no ids in {recordings!r}")
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:  # a recording loaded twice would double its scenes' weight in the test draw
        raise ValueError(f"recordings: {', '.join(map(str, twice))} given twice in {recordings!r}; give each id once")
    return ids


def load_recordings(highd_dir: str | Path | None, recordings=None, frequency: float = 15.0) -> list[Recording]:
    """Load and convert the recordings (None = all in ``highd_dir``) at ``frequency`` Hz."""
    if highd_dir is None:
        raise ValueError("the HighD replay needs highd_dir= (the folder holding XX_tracks.csv, XX_tracksMeta.csv, "
                         "XX_recordingMeta.csv; HighD's data/ folder)")
    ids = parse_recordings(recordings)
    if ids is None:
        ids = list_recordings(highd_dir)
        if not ids:
            raise ValueError(f"{highd_dir}: no HighD-format recordings (XX_tracks.csv + XX_tracksMeta.csv + "
                             "XX_recordingMeta.csv)")
    return [load_recording(highd_dir, rid, frequency=float(frequency)) for rid in ids]


def _replay_setup(num_roads: int, config: Mapping[str, Any] | None, highd_dir, recordings, seed,
                  lane_changes_only: bool | None, min_duration: float | None, replay: ReplayConfig | Mapping[str, Any] | None,
                  egos) -> tuple[dict[str, Any], ReplayTraffic]:
    from hpamoec.envs.config import resolve_config, ticks_per_decision

    base = dict(config or {})
    cfg = resolve_config(base)
    if isinstance(replay, ReplayConfig):
        rcfg = replay
    else:
        rcfg = replace_checked(ReplayConfig(), dict(replay or {}))
    if lane_changes_only is not None:
        rcfg = dataclasses.replace(rcfg, lane_changes_only=bool(lane_changes_only))
    if min_duration is not None:
        rcfg = dataclasses.replace(rcfg, min_duration=float(min_duration))
    recs = load_recordings(highd_dir, recordings, float(cfg["simulation_frequency"]) / rcfg.speed_scale)
    traffic = ReplayTraffic(recs, num_roads, seed, rcfg, lanes_count=cfg["lanes_count"], duration=cfg["duration"],
                            decision_ticks=ticks_per_decision(cfg), speed_limit=cfg["speed_limit"], egos=egos)
    unused = sorted({rid for rid, _, _ in traffic.skipped} - {s.recording_id for s in traffic.scenes})
    if unused and recordings is not None:  # named, yet not replayed: refused rather than dropped
        rid = unused[0]
        dirs = ", ".join(f"dir {d}: {n} lanes" for r, d, n in traffic.skipped if r == rid)
        raise ValueError(f"recording {rid:02d} is named in recordings but has no driving direction with "
                         f"lanes_count={cfg['lanes_count']} ({dirs}); leave it out or set the env's lanes_count")
    if traffic.skipped:  # documented (docs/highd.md), and said: a folder's mix of 2- and 3-lane locations
        import warnings

        warnings.warn(f"{highd_dir}: {len(traffic.skipped)} driving direction(s) without lanes_count="
                      f"{cfg['lanes_count']} are not replayed ("
                      + ", ".join(f"{r:02d}/dir {d}: {n} lanes" for r, d, n in traffic.skipped[:4])
                      + (", ..." if len(traffic.skipped) > 4 else "") + ")", stacklevel=2)
    # Decision: the env's equal-width lanes use the recordings' mean width (real centres stay real).
    base["lane_width"] = traffic.config.lane_width
    return base, traffic


def make_vector_env(num_envs: int, config: Mapping[str, Any] | None = None, *, highd_dir: str | Path | None = None,
                    recordings: Sequence[int] | str | None = None, seed: int | None = None,
                    lane_changes_only: bool | None = None, min_duration: float | None = None,
                    replay: ReplayConfig | Mapping[str, Any] | None = None, egos=None, render_mode: str | None = None):
    """``HighwayVectorEnv`` of ``num_envs`` roads replaying ``recordings`` of ``highd_dir``.

    ``config``: the env config (action mode, rewards, ...); its ``lanes_count`` (default 3)
    selects the driving directions used and ``lane_width`` is set to their mean lane width.
    ``recordings``: ids (``[1, 2]`` or ``"1,2"``), None = every recording in the folder.
    Reset roads with ``env.core.reset(roads=..., seed=[...])`` (one seed per road).
    """
    from hpamoec.envs.vector import HighwayVectorEnv

    cfg, traffic = _replay_setup(num_envs, config, highd_dir, recordings, seed, lane_changes_only, min_duration,
                                 replay, egos)
    return HighwayVectorEnv(num_envs, config=cfg, traffic=traffic, render_mode=render_mode)


def make_env(config: Mapping[str, Any] | None = None, *, highd_dir: str | Path | None = None,
             recordings: Sequence[int] | str | None = None, seed: int | None = None,
             lane_changes_only: bool | None = None, min_duration: float | None = None,
             replay: ReplayConfig | Mapping[str, Any] | None = None, egos=None, render_mode: str | None = None):
    """``HighwayEnv`` (one road) replaying ``recordings`` of ``highd_dir`` (see :func:`make_vector_env`)."""
    from hpamoec.envs.highway import HighwayEnv

    cfg, traffic = _replay_setup(1, config, highd_dir, recordings, seed, lane_changes_only, min_duration,
                                 replay, egos)
    return HighwayEnv(config=cfg, render_mode=render_mode, traffic=traffic)


__all__ = [
    "EGO_SIZES", "EgoRef", "ReplayConfig", "ReplayRoadConfig", "ReplayTraffic", "assign_slots", "boxes_overlap",
    "load_recordings", "make_env", "make_vector_env", "max_concurrency", "parse_recordings",
]
