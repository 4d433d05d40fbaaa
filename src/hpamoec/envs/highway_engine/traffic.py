"""``HighwayEnvTraffic``: B highway-env roads behind :class:`~hpamoec.sim.TrafficSim`'s API.

The MDP (:class:`hpamoec.envs.core.HighwayMDP`) runs on any traffic source with the members of
docs/architecture.md "Traffic sources (engines)"; this one is highway-env 1.12.1 itself: each road
is a ``highway_env.road.road.Road`` on ``RoadNetwork.straight_road_network``, the SVs are
``IDMVehicle`` s, the ego a plain ``Vehicle`` whose ``act({"steering", "acceleration"})`` takes the
env's command every tick, and a tick is ``road.act(); road.step(dt)`` (collisions handled inside
``Road.step``), as ``AbstractEnv._simulate`` does. The roads are stepped one after the other in
Python: this engine exists for fidelity, not speed (docs/engines.md).

The state arrays [B, N] are rebuilt from each road's vehicle list after every tick; the slot of a
vehicle is its index in ``road.vehicles`` (0 = ego), fixed for an episode (vehicles are moved,
never added or removed, see :mod:`.scene`).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from hpamoec.sim import SimConfig, wrap_gap_array
from hpamoec.sim.source import ViewState, ego_commands, road_count, road_generators, road_indices, road_seeds

from .config import HighwayEngineConfig
from .scene import RoadScene

_FLOAT_ARRAYS = ("x", "y", "heading", "speed", "acceleration", "steering", "target_speed")


class HighwayEnvTraffic(ViewState):
    """B independent highway-env roads; vehicle 0 of each road is the ego.

    ``reset(seed=None, roads=None)`` respawns roads; ``step(steering, acceleration)`` advances every
    road by one tick. Attributes (read-only views): ``x, y, heading, speed, acceleration,
    steering, target_speed`` [B, N] float, ``active, vehicle_crashed`` [B, N] bool, ``lane,
    target_lane`` [B, N] int, ``crashed, offroad`` [B] bool, ``time, ego_distance`` [B] float.
    ``roads[b]`` is road b's highway-env ``Road`` and ``egos[b]`` its ego ``Vehicle``.
    """

    def __init__(self, config: HighwayEngineConfig | SimConfig | None = None, num_roads: int = 1,
                 seed: int | None = None):
        if config is None:
            config = HighwayEngineConfig()
        elif isinstance(config, SimConfig):
            config = HighwayEngineConfig(scenario=config)
        if not isinstance(config, HighwayEngineConfig):
            raise TypeError(f"config must be a HighwayEngineConfig or a SimConfig, got {type(config).__name__}")
        self.config = config
        self.num_roads = B = road_count(num_roads)
        self.max_vehicles = N = config.max_vehicles
        # One generator per road, as TrafficSim (child b of SeedSequence(seed)); it is the road's
        # highway-env `np_random` (IDMVehicle and the spawner draw from it).
        self.rngs: list[np.random.Generator] = road_generators(seed, B)
        self.scenes = [RoadScene(config, self.rngs[b]) for b in range(B)]
        self._a: dict[str, np.ndarray] = {k: np.zeros((B, N)) for k in _FLOAT_ARRAYS}
        self._a["active"] = np.zeros((B, N), dtype=bool)
        self._a["vehicle_crashed"] = np.zeros((B, N), dtype=bool)
        self._a["lane"] = np.zeros((B, N), dtype=np.int64)
        self._a["target_lane"] = np.zeros((B, N), dtype=np.int64)
        self._crashed = np.zeros(B, dtype=bool)
        self._offroad = np.zeros(B, dtype=bool)
        self._time = np.zeros(B)
        self._distance = np.zeros(B)
        self.sv_collisions = np.zeros(B, dtype=np.int64)  # SV-SV collisions since each road's reset
        self.recycled = np.zeros(B, dtype=np.int64)  # SVs moved across the traffic window since each reset
        self._bind_views()
        self.reset()

    truncated = None  # the contract's optional parts (hpamoec.sim.source.TrafficSource): the open road
    length = None  # outlasts the episode (see step), and every vehicle is VEHICLE_LENGTH long

    def _views(self) -> dict[str, np.ndarray]:
        """The contract's read-only state attributes (hpamoec.sim.source.ViewState)."""
        return {**self._a, "crashed": self._crashed, "offroad": self._offroad, "time": self._time,
                "ego_distance": self._distance}

    # ------------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return self.config.dt

    @property
    def roads(self) -> list:
        return [s.road for s in self.scenes]

    @property
    def egos(self) -> list:
        return [s.ego for s in self.scenes]

    def _road_indices(self, roads: Any) -> np.ndarray:
        return road_indices(roads, self.num_roads)

    def _set_rng(self, b: int, rng: np.random.Generator) -> None:
        self.rngs[b] = rng
        self.scenes[b].rng = rng

    def reset(self, seed: int | Sequence[int] | None = None, roads: Any = None) -> None:
        """Respawn ``roads`` (None: all). Seeds as :meth:`hpamoec.sim.TrafficSim.reset`: None keeps
        each road's generator running; an int s gives road b child b of ``SeedSequence(s)``; a
        sequence gives the k-th reset road ``default_rng(seed[k])``. The same seed spawns the same
        scene (relative to the ego) as our simulator."""
        idx = self._road_indices(roads)
        for b, rng in road_seeds(seed, idx, self.num_roads):
            self._set_rng(b, rng)
        for b in idx:
            self.scenes[b].spawn()
            self._after_reset(int(b))

    def _after_reset(self, b: int) -> None:
        self._time[b] = 0.0
        self._distance[b] = 0.0
        self._read(b)

    def _read(self, b: int) -> None:
        scene = self.scenes[b]
        scene.fill(b, self._a)
        self._crashed[b] = bool(scene.ego.crashed)
        self._offroad[b] = not scene.ego.on_road
        self.sv_collisions[b] = scene.sv_collisions
        self.recycled[b] = scene.recycled

    # ------------------------------------------------------------------------------------------
    def step(self, ego_steering: Any, ego_acceleration: Any, ego_target_lane: Any = None) -> None:
        """One tick of every road (rad, m/s^2: arrays [B], finite). ``ego_target_lane`` is ignored:
        the ego is a plain ``Vehicle``, which shows highway-env's MOBIL no target lane."""
        B = self.num_roads
        steer, acc = ego_commands(ego_steering, ego_acceleration, B)
        limit = self.config.open_road_length - self.config.window
        for b, scene in enumerate(self.scenes):
            x_before = scene.ego.position[0]
            scene.tick(steer[b], acc[b])
            self._time[b] += self.config.dt
            self._distance[b] += scene.ego.position[0] - x_before
            if scene.ego.position[0] > limit:
                raise RuntimeError(
                    f"road {b}: the ego reached x = {scene.ego.position[0]:.0f} m, the end of the open road less "
                    f"the traffic window; the road holds episodes of duration {self.config.duration:g} s "
                    "(raise HighwayEngineConfig.duration)")
            self._read(b)

    def neighbours(self, front: float = 160.0, rear: float = 80.0) -> np.ndarray:
        """int [B, 6] SV slots (-1 = none): [ahead same lane, behind same lane, ahead left lane,
        behind left lane, ahead right lane, behind right lane] ("left" = lane index - 1), the
        nearest with gap in [0, front] (ahead) or [-rear, 0) (behind). Lane membership by
        ``config.neighbours``: highway-env's ``Road.neighbour_vehicles`` (default) or the closest lane."""
        front, rear = float(front), float(rear)
        if not (front >= 0 and rear >= 0):
            raise ValueError(f"neighbours: front and rear must be >= 0 (math.inf allowed), got {front}, {rear}")
        out = np.empty((self.num_roads, 6), dtype=np.int64)
        for b, scene in enumerate(self.scenes):
            out[b] = scene.neighbour_slots(front, rear, self.config.neighbours)
        return out

    # ------------------------------------------------------------------------------------------
    def set_road(self, road: int, x: Sequence[float], y: Sequence[float], speed: Sequence[float],
                 heading: Sequence[float] | None = None, target_speed: Sequence[float] | None = None,
                 target_lane: Sequence[int] | None = None, delta: Sequence[float] | None = None,
                 timer: Sequence[float] | None = None, lane_change: Sequence[bool] | None = None) -> None:
        """Place a scripted scene on one road (as :meth:`hpamoec.sim.TrafficSim.set_road`): entry 0
        is the ego, the others SVs; ``x`` are open-road positions [m] (the ego should start at
        ``config.ego_start`` or later so that the traffic window fits behind it)."""
        b = int(road)
        if not 0 <= b < self.num_roads:
            raise ValueError(f"set_road: road must lie in [0, {self.num_roads}), got {road}")
        self.scenes[b].set_vehicles(x, y, speed, heading, target_speed, target_lane, delta, timer, lane_change)
        self._after_reset(b)

    def copy_from(self, sim: Any, road: int = 0, into: int | None = None) -> None:
        """Copy road ``road`` of a :class:`~hpamoec.sim.TrafficSim` (positions, speeds, headings,
        desired speeds, target lanes, IDM exponents, MOBIL timers, may-change-lanes flags) into road ``into`` (default the
        same index), laid out around ``config.ego_start``: x = ego_start + wrap(x - x_ego)."""
        into = road if into is None else into
        on = np.flatnonzero(sim.active[road])
        L = sim.config.road_length
        dx = wrap_gap_array(sim.x[road, on] - sim.x[road, 0], L)
        self.set_road(into, self.config.ego_start + dx, sim.y[road, on], sim.speed[road, on], sim.heading[road, on],
                      sim.target_speed[road, on], sim.target_lane[road, on], sim.delta[road, on], sim.timer[road, on],
                      None if getattr(sim, "lane_change", None) is None else sim.lane_change[road, on])
