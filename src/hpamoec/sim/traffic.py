"""``TrafficSim``: B periodic highway roads in lockstep (state in NumPy, ticks in Numba).

Randomness lives only here, in NumPy, at (re)spawn time: each road owns a
``np.random.Generator``; the Numba tick is deterministic. See docs/simulator.md.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from . import kernels as K
from .config import SimConfig
from .models import DELTA, LANE_CHANGE_DELAY
from .source import (
    ViewState, ego_commands, ego_target_lanes, road_count, road_generators, road_indices, road_seeds,
)

_EGO = 0


def draw_lane_change(rng: np.random.Generator, share: float) -> bool:
    """Whether a new SV may change lanes: True with probability ``share``. Shares of 0 and 1 draw
    nothing, so ``share = 1`` leaves the random stream (and the traffic) of the all-MOBIL roads."""
    if share >= 1.0:
        return True
    if share <= 0.0:
        return False
    return bool(rng.random() < share)


class TrafficSim(ViewState):
    """B independent periodic roads; vehicle 0 of each road is the ego (see docs/architecture.md).

    ``reset(seed=None, roads=None)`` respawns roads; ``step(steering, acceleration)`` advances every
    road by one tick of ``1 / simulation_frequency`` s. The state attributes are read-only NumPy
    views of shape [B, N] (vehicles) or [B] (roads).
    """

    def __init__(self, config: SimConfig | None = None, num_roads: int = 1, seed: int | None = None):
        if config is None:
            config = SimConfig()
        if not isinstance(config, SimConfig):
            raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
        self.config = config
        self.num_roads = B = road_count(num_roads)
        self.max_vehicles = N = config.max_vehicles
        L = config.lanes_count
        self._F = np.zeros((B, K.NF, N))
        self._I = np.zeros((B, K.NI, N), dtype=np.int64)
        self._I[:, K.I_ORDER] = np.arange(N)
        self._V = np.zeros((B, K.NV, N), dtype=np.bool_)
        self._R = np.zeros((B, K.NR))
        self._RB = np.zeros((B, K.NRB), dtype=np.bool_)
        self._members = np.zeros((B, L, N), dtype=np.int64)
        self._members_x = np.zeros((B, L, N))
        self._counts = np.zeros((B, L), dtype=np.int64)
        self._no_target = np.full(B, -1, dtype=np.int64)
        self._nb = np.zeros((B, 6), dtype=np.int64)
        self._collide_mode = K.COLLIDE_RESPAWN if config.sv_collision == "respawn" else K.COLLIDE_CRASH
        self.parallel = config.parallel and B >= config.parallel_min_roads
        self._rebuild()
        self.sv_collisions = np.zeros(B, dtype=np.int64)  # SV-SV collisions since each road's reset
        self.rngs: list[np.random.Generator] = road_generators(seed, B)
        self._bind_views()
        self.reset(seed=None, roads=None)

    _derived = ("_tick", "_nb_state")
    truncated = None  # the contract's optional parts (hpamoec.sim.source.TrafficSource): a periodic
    length = None  # road never runs out of data, and every vehicle is VEHICLE_LENGTH long

    def _rebuild(self) -> None:
        self._tick = K.tick_parallel if self.parallel else K.tick_serial
        self._nb_state = (self._F[:, K.F_X], self._I[:, K.I_LANE], self._V[:, K.V_ACTIVE])  # ego_neighbours' input

    def _views(self) -> dict[str, np.ndarray]:
        """The contract's read-only state attributes (hpamoec.sim.source.ViewState)."""
        F, I, V = self._F, self._I, self._V
        return {
            "x": F[:, K.F_X], "y": F[:, K.F_Y], "heading": F[:, K.F_HEADING], "speed": F[:, K.F_SPEED],
            "target_speed": F[:, K.F_TARGET_SPEED], "delta": F[:, K.F_DELTA], "timer": F[:, K.F_TIMER],
            "acceleration": F[:, K.F_ACC], "steering": F[:, K.F_STEER],
            "lane": I[:, K.I_LANE], "target_lane": I[:, K.I_TARGET_LANE],
            "active": V[:, K.V_ACTIVE], "vehicle_crashed": V[:, K.V_CRASHED],
            "lane_change": V[:, K.V_LANE_CHANGE],  # [B, N] this SV may change lanes
            "crashed": self._RB[:, K.RB_CRASHED], "offroad": self._RB[:, K.RB_OFFROAD],
            "time": self._R[:, K.R_TIME], "ego_distance": self._R[:, K.R_DISTANCE],
        }

    # ------------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return self.config.dt

    def _road_indices(self, roads: Any) -> np.ndarray:
        return road_indices(roads, self.num_roads)

    def reset(self, seed: int | Sequence[int] | None = None, roads: Any = None) -> None:
        """Respawn ``roads`` (None: all; int indices; bool mask [B]); others are untouched.

        ``seed``: None keeps each road's generator running; an int s re-seeds road b with child b
        of ``SeedSequence(s)`` (so road b gets the same traffic whichever roads are reset with it);
        a sequence gives the k-th reset road ``np.random.default_rng(seed[k])``.
        """
        idx = self._road_indices(roads)
        for b, rng in road_seeds(seed, idx, self.num_roads):
            self.rngs[b] = rng
        for b in idx:
            self._spawn_road(int(b))
        if idx.size:
            K.sort_roads(self._F, self._I, self._V, idx)

    # ------------------------------------------------------------------------------------------
    def _clear_road(self, b: int) -> None:
        self._F[b] = 0.0
        self._I[b, K.I_LANE] = 0
        self._I[b, K.I_TARGET_LANE] = 0
        self._I[b, K.I_ORDER] = np.arange(self.max_vehicles)
        self._V[b] = False
        self._R[b] = 0.0
        self._RB[b] = False
        self.sv_collisions[b] = 0

    def _set_sv(self, b: int, i: int, x: float, lane: int, target_speed: float, speed: float, delta: float,
                lane_change: bool = True) -> None:
        cfg = self.config
        F = self._F[b]
        y = lane * cfg.lane_width
        F[K.F_X, i] = x
        F[K.F_Y, i] = y
        F[K.F_HEADING, i] = 0.0
        F[K.F_SPEED, i] = speed
        F[K.F_TARGET_SPEED, i] = target_speed
        F[K.F_DELTA, i] = delta
        # IDMVehicle.__init__: timer = (sum(position) * pi) % LANE_CHANGE_DELAY
        F[K.F_TIMER, i] = ((x + y) * np.pi) % LANE_CHANGE_DELAY
        F[K.F_ACC, i] = 0.0
        F[K.F_STEER, i] = 0.0
        self._I[b, K.I_LANE, i] = lane
        self._I[b, K.I_TARGET_LANE, i] = lane
        self._V[b, K.V_ACTIVE, i] = True
        self._V[b, K.V_CRASHED, i] = False
        self._V[b, K.V_RESPAWN, i] = False
        self._V[b, K.V_LANE_CHANGE, i] = lane_change

    def _draw_sv(self, rng: np.random.Generator) -> tuple[float, float, float, bool]:
        """Desired speed, initial speed, IDM exponent and the may-change-lanes flag of a new SV."""
        cfg = self.config
        ts = cfg.speed_limit * rng.uniform(*cfg.sv_target_speed_range)
        v = ts * rng.uniform(*cfg.sv_initial_speed_range)
        delta = rng.uniform(*cfg.delta_range)
        return ts, v, delta, draw_lane_change(rng, cfg.lane_change_share)

    def _spawn_road(self, b: int) -> None:
        """Random lanes and positions at the configured density, no overlaps, ego with free space.

        Positions in a lane: n points with spacing >= min_spacing drawn uniformly among all such
        configurations (sorted uniforms plus i x min_spacing); in the ego's lane they fill the
        stretch outside [x_ego - clearance_rear, x_ego + clearance_front].
        """
        cfg = self.config
        rng = self.rngs[b]
        self._clear_road(b)
        L = cfg.road_length
        n = cfg.vehicles_per_lane
        s = cfg.min_spacing
        ego_lane = int(rng.integers(cfg.lanes_count))
        ego_x = float(rng.uniform(0.0, L))
        ego_v = float(rng.uniform(*cfg.ego_initial_speed_range))
        F = self._F[b]
        F[K.F_X, _EGO] = ego_x
        F[K.F_Y, _EGO] = ego_lane * cfg.lane_width
        F[K.F_SPEED, _EGO] = ego_v
        F[K.F_TARGET_SPEED, _EGO] = cfg.speed_limit  # the ego's IDM target (seen by SVs' MOBIL)
        F[K.F_DELTA, _EGO] = DELTA
        self._I[b, K.I_LANE, _EGO] = ego_lane
        self._I[b, K.I_TARGET_LANE, _EGO] = ego_lane
        self._V[b, K.V_ACTIVE, _EGO] = True
        slot = 1
        steps = np.arange(n) * s
        for lane in range(cfg.lanes_count):
            if n == 0:
                break
            if lane == ego_lane:
                start = ego_x + cfg.ego_clearance_front
                room = L - cfg.ego_clearance_front - cfg.ego_clearance_rear - (n - 1) * s
            else:
                start = rng.uniform(0.0, L)
                room = L - n * s
            xs = (start + np.sort(rng.uniform(0.0, room, size=n)) + steps) % L
            for x in xs:
                ts, v, delta, lc = self._draw_sv(rng)
                self._set_sv(b, slot, float(x), lane, ts, v, delta, lc)
                slot += 1

    def _respawn(self) -> None:
        """Re-enter the SVs flagged by an SV-SV collision, in free gaps outside the ego's view."""
        cfg = self.config
        L = cfg.road_length
        s = cfg.min_spacing
        for b, i in zip(*np.nonzero(self._V[:, K.V_RESPAWN])):
            b = int(b)
            i = int(i)
            rng = self.rngs[b]
            self._V[b, K.V_ACTIVE, i] = False  # out of the way while the gaps are measured
            x_ego = self._F[b, K.F_X, _EGO]
            # allowed stretch, as offsets ahead of the ego: (view_front + s, L - view_rear - s)
            lo_ok = cfg.view_front + s
            hi_ok = L - cfg.view_rear - s
            best = None  # fallback: the widest gap anywhere
            choices = []  # (lane, lo, hi) intervals of admissible offsets
            for lane in range(cfg.lanes_count):
                on = self._V[b, K.V_ACTIVE] & (self._I[b, K.I_LANE] == lane)
                offs = np.sort((self._F[b, K.F_X][on] - x_ego) % L)
                if offs.size == 0:
                    choices.append((lane, lo_ok, hi_ok))
                    continue
                nxt = np.append(offs[1:], offs[0] + L)
                for a, c in zip(offs, nxt):
                    if best is None or c - a > best[2] - best[1]:
                        best = (lane, a, c)
                    lo, hi = max(a + s, lo_ok), min(c - s, hi_ok)
                    if hi > lo:
                        choices.append((lane, lo, hi))
                    lo, hi = max(a + s, lo_ok + L), min(c - s, hi_ok + L)  # the wrapped copy
                    if hi > lo:
                        choices.append((lane, lo, hi))
            if choices:
                w = np.array([hi - lo for _, lo, hi in choices])
                lane, lo, hi = choices[int(rng.choice(len(choices), p=w / w.sum()))]
                off = rng.uniform(lo, hi)
            else:  # Interpretation: no admissible gap (very dense road): the middle of the widest one
                lane, a, c = best
                off = 0.5 * (a + c)
            ts, v, delta, lc = self._draw_sv(rng)
            self._set_sv(b, i, float((x_ego + off) % L), int(lane), ts, v, delta, lc)
            self.sv_collisions[b] += 1
        K.sort_roads(self._F, self._I, self._V, np.arange(self.num_roads))

    # ------------------------------------------------------------------------------------------
    def step(self, ego_steering: Any, ego_acceleration: Any, ego_target_lane: Any = None) -> None:
        """One tick: every road's SVs act (IDM/MOBIL), the egos take the commands, all move.

        ``ego_steering`` [rad], ``ego_acceleration`` [m/s^2]: arrays of shape [B], finite.
        ``ego_target_lane`` (optional, int [B], -1 = none): the lane the ego's controller heads
        for; SVs read it in MOBIL's abort test as highway-env reads a ControlledVehicle's target.
        """
        B = self.num_roads
        steer, acc = ego_commands(ego_steering, ego_acceleration, B)
        tl = ego_target_lanes(ego_target_lane, B, self.config.lanes_count)
        if tl is None:
            tl = self._no_target
        cfg = self.config
        respawns = self._tick(
            self._F, self._I, self._V, self._R, self._RB, steer, acc, tl,
            self._members, self._members_x, self._counts,
            cfg.lanes_count, cfg.lane_width, cfg.road_length, cfg.dt, cfg.lane_speed_limit,
            cfg.enable_lane_change, self._collide_mode,
        )
        if respawns:
            self._respawn()

    def neighbours(self, front: float = 160.0, rear: float = 80.0) -> np.ndarray:
        """int [B, 6] SV slots (-1 = none): [ahead same lane, behind same lane, ahead left lane,
        behind left lane, ahead right lane, behind right lane] ("left" = lane index - 1), the
        nearest with wrapped gap in [0, front] (ahead) or [-rear, 0) (behind), by closest lane."""
        front = float(front)
        rear = float(rear)
        if not (front >= 0 and rear >= 0) or max(front, rear) >= self.config.road_length / 2:
            raise ValueError(f"neighbours: front and rear must lie in [0, road_length/2), got {front}, {rear}")
        out = np.empty((self.num_roads, 6), dtype=np.int64)
        K.ego_neighbours(*self._nb_state, front, rear, self.config.road_length, out)
        return out

    # ------------------------------------------------------------------------------------------
    def set_road(
        self, road: int, x: Sequence[float], y: Sequence[float], speed: Sequence[float],
        heading: Sequence[float] | None = None, target_speed: Sequence[float] | None = None,
        target_lane: Sequence[int] | None = None, delta: Sequence[float] | None = None,
        timer: Sequence[float] | None = None, lane_change: Sequence[bool] | None = None,
    ) -> None:
        """Place a scripted scene on one road (tests, replays): entry 0 is the ego, entries
        1..n-1 are SVs; the remaining slots become inactive. Defaults follow highway-env's
        constructors: heading 0, target speed = speed, target lane = closest lane, DELTA 4, timer
        (x + y) pi mod 1, every SV may change lanes (``lane_change``; still off everywhere with
        ``enable_lane_change=False``). Time, distance and crash flags are cleared."""
        cfg = self.config
        b = int(road)
        if not 0 <= b < self.num_roads:
            raise ValueError(f"set_road: road must lie in [0, {self.num_roads}), got {road}")
        x = np.asarray(x, dtype=np.float64)
        n = x.size
        if n < 1 or n > self.max_vehicles:
            raise ValueError(f"set_road: need 1..{self.max_vehicles} vehicles, got {n}")

        def arr(v, default, dtype=np.float64):
            a = np.asarray(default if v is None else v, dtype=dtype)
            a = np.broadcast_to(a, (n,)).copy()
            return a

        y = arr(y, None)
        speed = arr(speed, None)
        heading = arr(heading, 0.0)
        target_speed = arr(target_speed, speed)
        lane = np.array([K.closest_lane(float(v), cfg.lanes_count, cfg.lane_width) for v in y], dtype=np.int64)
        target_lane = arr(target_lane, lane, np.int64)
        delta = arr(delta, DELTA)
        timer = arr(timer, ((x + y) * np.pi) % LANE_CHANGE_DELAY)
        for name, a in (("x", x), ("y", y), ("speed", speed), ("heading", heading), ("target_speed", target_speed),
                        ("delta", delta), ("timer", timer)):
            if not np.isfinite(a).all():
                raise ValueError(f"set_road: {name} must be finite")
        if target_lane.min() < 0 or target_lane.max() >= cfg.lanes_count:
            raise ValueError(f"set_road: target_lane must lie in [0, {cfg.lanes_count})")
        self._clear_road(b)
        F = self._F[b]
        F[K.F_X, :n] = x % cfg.road_length
        F[K.F_Y, :n] = y
        F[K.F_HEADING, :n] = heading
        F[K.F_SPEED, :n] = speed
        F[K.F_TARGET_SPEED, :n] = target_speed
        F[K.F_DELTA, :n] = delta
        F[K.F_TIMER, :n] = timer
        self._I[b, K.I_LANE, :n] = lane
        self._I[b, K.I_TARGET_LANE, :n] = target_lane
        self._V[b, K.V_ACTIVE, :n] = True
        self._V[b, K.V_LANE_CHANGE, :n] = arr(lane_change, True, np.bool_)
        K.sort_roads(self._F, self._I, self._V, np.array([b], dtype=np.int64))
