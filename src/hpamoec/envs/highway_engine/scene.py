"""One highway-env road carrying the scenario's traffic: spawning, density upkeep, state arrays.

Shared by :class:`~hpamoec.envs.highway_engine.traffic.HighwayEnvTraffic` (B roads behind
the traffic-source contract, :class:`hpamoec.sim.source.TrafficSource`) and :class:`~hpamoec.envs.highway_engine.native.PaperHighwayEnv` (a
highway-env ``HighwayEnv`` subclass). Everything that moves is highway-env's own code: the road is
``highway_env.road.road.Road`` on a straight network, the SVs are ``IDMVehicle`` and a tick is
``road.act(); road.step(dt)``. This module only places vehicles:

- **spawn** (:meth:`RoadScene.spawn`): our simulator's spawning rules (docs/simulator.md §3) drawn
  from the road's ``np_random``: the same V/C density, SV desired/initial speed and IDM-exponent
  distributions, spacing and ego clearance. The draw is made on a one-road ``TrafficSim`` whose
  generator *is* the road's ``np_random`` (so one seed gives the same scene in both engines),
  then laid out around the ego: ``x = ego_start + wrap(x_sim - x_ego_sim)``.
- **density upkeep** (:meth:`RoadScene.maintain`, after every tick): the traffic lives in the
  window ``[x_ego - D, x_ego + D)``, D = half the scenario's road length. An SV that leaves it
  behind is moved to its periodic image ``x + 2D`` ahead (one that leaves it ahead, to ``x - 2D``
  behind), keeping lane, speed, desired speed, IDM exponent and timer -- what the periodic road
  does, seen from the ego. If the image lands within ``min_spacing`` of a vehicle on its lane, the
  SV goes instead to a random free gap of the same far half-band (outside the ego's view plus
  ``min_spacing``), weighted by gap length; failing that, the middle of the widest gap.
- **SV-SV collisions** (``scenario.sv_collision``): ``"respawn"`` re-enters both SVs (fresh draws,
  crash flags cleared) in free gaps outside the ego's view, as our simulator does; ``"crash"``
  leaves highway-env's behaviour (crashed, braking to a stop).
"""

from __future__ import annotations

import functools
import math
from typing import Callable, Sequence

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from hpamoec.sim import SimConfig, TrafficSim, wrap_gap_array
from hpamoec.sim.traffic import draw_lane_change

from .config import HighwayEngineConfig

NODES = ("0", "1")  # straight_road_network's node names


def make_network(config: HighwayEngineConfig) -> RoadNetwork:
    """``RoadNetwork.straight_road_network`` with the scenario's lanes, length and lane speed limit
    (lanes of another width than highway-env's 4 m are built the same way, with that width)."""
    length = config.open_road_length
    if config.lane_width == StraightLane.DEFAULT_WIDTH:
        return RoadNetwork.straight_road_network(config.lanes_count, length=length,
                                                 speed_limit=config.lane_speed_limit, nodes_str=NODES)
    net = RoadNetwork()
    lanes, w = config.lanes_count, config.lane_width
    for lane in range(lanes):
        line_types = [LineType.CONTINUOUS_LINE if lane == 0 else LineType.STRIPED,
                      LineType.CONTINUOUS_LINE if lane == lanes - 1 else LineType.NONE]
        net.add_lane(*NODES, StraightLane([0.0, lane * w], [length, lane * w], width=w, line_types=line_types,
                                          speed_limit=config.lane_speed_limit))
    return net


@functools.lru_cache(maxsize=8)
def _spawner(scenario: SimConfig) -> TrafficSim:
    return TrafficSim(scenario, num_roads=1, seed=0)


def draw_scene(scenario: SimConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One scene by our simulator's spawning rules, drawn from ``rng``; ego first, SV x as offsets
    ``dx`` from the ego in ``[-L/2, L/2)``. Keys: dx, y, heading, speed, target_speed, delta, timer,
    lane_change (the SV may change lanes: ``scenario.lane_change_share``)."""
    sim = _spawner(scenario)
    sim.rngs[0] = rng
    sim.reset(roads=[0])
    on = np.flatnonzero(sim.active[0])
    dx = wrap_gap_array(sim.x[0, on] - sim.x[0, 0], scenario.road_length)
    return {"dx": dx, "y": sim.y[0, on].copy(), "heading": sim.heading[0, on].copy(),
            "speed": sim.speed[0, on].copy(), "target_speed": sim.target_speed[0, on].copy(),
            "delta": sim.delta[0, on].copy(), "timer": sim.timer[0, on].copy(),
            "lane_change": sim.lane_change[0, on].copy()}


def neighbour_slots(road: Road, ego: Vehicle, vehicles: Sequence[Vehicle], lanes: int, front: float, rear: float,
                    mode: str = "highway-env") -> list[int]:
    """Six indices into ``vehicles`` (-1 = none): the nearest vehicle ahead (gap in [0, front]) and
    behind (gap in [-rear, 0)) of ``ego`` in its lane, the lane to its left (index - 1) and to its
    right (+ 1). ``mode``: ``"highway-env"`` asks ``road.neighbour_vehicles(ego, lane)`` for each
    lane (a vehicle within w/2 + 1 m of a lane's centre is on it, so one between two lanes can fill
    a slot of each); ``"closest-lane"`` uses each vehicle's closest lane (our simulator's rule)."""
    x_e = ego.position[0]
    lane0 = ego.lane_index[2]
    out = [-1] * 6
    if mode == "highway-env":
        index = {id(v): i for i, v in enumerate(vehicles)}
        _from, _to = ego.lane_index[:2]
        for k, dl in enumerate((0, -1, 1)):
            lane = lane0 + dl
            if not 0 <= lane < lanes:
                continue
            f, r = road.neighbour_vehicles(ego, (_from, _to, lane))
            if f is not None and id(f) in index and 0.0 <= f.position[0] - x_e <= front:
                out[2 * k] = index[id(f)]
            if r is not None and id(r) in index and -rear <= r.position[0] - x_e < 0.0:
                out[2 * k + 1] = index[id(r)]
        return out
    best = [math.inf] * 6
    for i, v in enumerate(vehicles):
        if v is ego:
            continue
        dl = v.lane_index[2] - lane0
        if dl not in (0, -1, 1):
            continue
        k = (0, 2, 4)[(0, -1, 1).index(dl)]
        g = v.position[0] - x_e
        if 0.0 <= g <= front:
            if g < best[k]:
                best[k], out[k] = g, i
        elif -rear <= g < 0.0 and -g < best[k + 1]:
            best[k + 1], out[k + 1] = -g, i
    return out


class RoadScene:
    """A highway-env ``Road`` with an ego (``road.vehicles[0]``) and IDMVehicle SVs in a fixed order."""

    def __init__(self, config: HighwayEngineConfig, rng: np.random.Generator,
                 ego_factory: Callable[..., Vehicle] = Vehicle):
        self.config = config
        self.rng = rng
        self.ego_factory = ego_factory
        self.network = make_network(config)
        self.road: Road | None = None
        self.ego: Vehicle | None = None
        self.sv_collisions = 0  # SV-SV collisions since the last reset (respawn mode)
        self.recycled = 0  # SVs moved across the window since the last reset
        self.start_x = config.ego_start

    # ------------------------------------------------------------------ building scenes
    def spawn(self) -> None:
        """A fresh random scene (module doc), drawn from ``self.rng``."""
        s = draw_scene(self.config.scenario, self.rng)
        self.set_vehicles(self.config.ego_start + s["dx"], s["y"], s["speed"], s["heading"],
                          s["target_speed"], None, s["delta"], s["timer"], s["lane_change"])

    def set_vehicles(self, x: Sequence[float], y: Sequence[float], speed: Sequence[float],
                     heading: Sequence[float] | None = None, target_speed: Sequence[float] | None = None,
                     target_lane: Sequence[int] | None = None, delta: Sequence[float] | None = None,
                     timer: Sequence[float] | None = None, lane_change: Sequence[bool] | None = None) -> None:
        """Place a scene: entry 0 is the ego, the others IDMVehicle SVs (open-road x [m]).
        Defaults as highway-env's constructors: heading 0, target speed = speed, target lane = the
        closest lane, DELTA 4, timer = IDMVehicle's (x + y) pi mod 1, every SV may change lanes
        (``lane_change``, and'ed with ``scenario.enable_lane_change``)."""
        cfg = self.config
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        n = x.size
        if n < 1 or n > cfg.max_vehicles:
            raise ValueError(f"set_road: need 1..{cfg.max_vehicles} vehicles (max_vehicles), got {n}")

        def arr(v, default, dtype=np.float64, name=""):
            a = np.broadcast_to(np.asarray(default if v is None else v, dtype=dtype), (n,)).copy()
            if dtype is np.float64 and not np.isfinite(a).all():
                raise ValueError(f"set_road: {name} must be finite, got {a.tolist()}")
            return a

        y = arr(y, None, name="y")
        speed = arr(speed, None, name="speed")
        heading = arr(heading, 0.0, name="heading")
        target_speed = arr(target_speed, speed, name="target_speed")
        delta = arr(delta, IDMVehicle.DELTA, name="delta")
        x = arr(x, None, name="x")
        if x.min() < 0 or x.max() > cfg.open_road_length:
            raise ValueError(f"set_road: x must lie on the open road [0, {cfg.open_road_length:g}] m, "
                             f"got [{x.min():g}, {x.max():g}]")
        road = Road(network=self.network, np_random=self.rng)
        ego = self.ego_factory(road, [x[0], y[0]], heading[0], speed[0])
        if cfg.ego_target_speed:
            ego.target_speed = cfg.speed_limit  # read by SVs' MOBIL (docs/simulator.md deviation 5)
        road.vehicles.append(ego)
        for i in range(1, n):
            lane = road.network.get_closest_lane_index(np.array([x[i], y[i]]), heading[i])
            tl = lane if target_lane is None else (NODES[0], NODES[1], int(target_lane[i]))
            may_change = cfg.scenario.enable_lane_change and (lane_change is None or bool(lane_change[i]))
            v = IDMVehicle(road, [x[i], y[i]], heading=heading[i], speed=speed[i], target_lane_index=tl,
                           target_speed=target_speed[i], enable_lane_change=may_change,
                           timer=None if timer is None else float(timer[i]))
            if timer is not None:
                v.timer = float(timer[i])  # IDMVehicle's `timer or ...` would redraw a timer of exactly 0
            v.target_speed = float(target_speed[i])  # ControlledVehicle's `target_speed or speed` drops 0
            v.DELTA = float(delta[i])
            road.vehicles.append(v)
        self.road, self.ego = road, ego
        self.start_x = float(x[0])
        self.sv_collisions = 0
        self.recycled = 0

    # ------------------------------------------------------------------ one tick
    def tick(self, steering: float | None, acceleration: float | None) -> None:
        """highway-env's ``AbstractEnv._simulate`` frame: the ego takes the command (None: keep its
        own, e.g. a controlled vehicle class), every vehicle acts, every vehicle steps, collisions
        are handled (inside ``Road.step``); then the density upkeep."""
        if steering is not None:
            self.ego.act({"steering": float(steering), "acceleration": float(acceleration)})
        self.road.act()
        self.road.step(self.config.dt)
        self.maintain()

    # ------------------------------------------------------------------ density upkeep
    def maintain(self) -> None:
        """SV-SV collisions (respawn mode), then the recycling of SVs outside the window."""
        cfg, sc = self.config, self.config.scenario
        ego = self.ego
        if sc.sv_collision == "respawn":
            for v in self.road.vehicles[1:]:
                # (an SV with only a pending `impact` is crashed by highway-env next tick, then respawned)
                if not v.crashed:
                    continue
                # An SV touching the ego took part in the ego's collision: leave it (highway-env).
                if ego.crashed and np.linalg.norm(v.position - ego.position) <= 2.0 * ego.diagonal:
                    continue
                self._respawn(v)
                self.sv_collisions += 1
        D = cfg.window
        x_e = ego.position[0]
        for v in self.road.vehicles[1:]:
            dx = v.position[0] - x_e
            if -D <= dx < D:
                continue
            self.recycled += 1
            image = (dx + D) % (2 * D) - D  # the periodic road's wrap, seen from the ego
            lane = v.lane_index[2]
            if self._free(lane, image, exclude=v):
                self._move(v, x_e + image, None)
            else:
                side = "front" if image >= 0 else "rear"
                lane, off = self._free_gap(side, exclude=v)
                self._move(v, x_e + off, lane)

    def _lane_offsets(self, lane: int, exclude: Vehicle) -> np.ndarray:
        x_e = self.ego.position[0]
        return np.array([v.position[0] - x_e for v in self.road.vehicles if v is not exclude and v.lane_index[2] == lane])

    def _free(self, lane: int, off: float, exclude: Vehicle) -> bool:
        offs = self._lane_offsets(lane, exclude)
        return offs.size == 0 or bool(np.min(np.abs(offs - off)) >= self.config.scenario.min_spacing)

    def _free_gap(self, side: str, exclude: Vehicle) -> tuple[int, float]:
        """A random admissible (lane, offset) in the far band(s), weighted by free length."""
        sc, D = self.config.scenario, self.config.window
        s = sc.min_spacing
        bands = []
        if side in ("front", "any"):
            bands.append((sc.view_front + s, D - 1e-6))
        if side in ("rear", "any"):
            bands.append((-D, -(sc.view_rear + s)))
        choices, best = [], None
        for lane in range(sc.lanes_count):
            offs = np.sort(self._lane_offsets(lane, exclude))
            edges = np.concatenate(([-np.inf], offs, [np.inf]))
            for a, c in zip(edges[:-1], edges[1:]):
                lo_gap, hi_gap = max(a, -D), min(c, D)
                if hi_gap > lo_gap and (best is None or hi_gap - lo_gap > best[2] - best[1]):
                    best = (lane, lo_gap, hi_gap)
                for lo_b, hi_b in bands:
                    lo, hi = max(a + s, lo_b), min(c - s, hi_b)
                    if hi > lo:
                        choices.append((lane, lo, hi))
        if choices:
            w = np.array([hi - lo for _, lo, hi in choices])
            lane, lo, hi = choices[int(self.rng.choice(len(choices), p=w / w.sum()))]
            return lane, float(self.rng.uniform(lo, hi))
        lane, a, c = best  # Interpretation: no admissible gap (very dense road): the widest one's middle
        return lane, 0.5 * (a + c)

    def _move(self, v: IDMVehicle, x: float, lane: int | None) -> None:
        v.position = np.array([x, v.position[1] if lane is None else lane * self.config.lane_width], dtype=np.float64)
        if lane is not None:
            v.heading = 0.0
            v.target_lane_index = (NODES[0], NODES[1], int(lane))
        v.on_state_update()

    def _respawn(self, v: IDMVehicle) -> None:
        """Re-enter a crashed SV with fresh draws (our simulator's ``_draw_sv``) outside the view."""
        sc = self.config.scenario
        lane, off = self._free_gap("any", exclude=v)
        ts = sc.speed_limit * self.rng.uniform(*sc.sv_target_speed_range)
        speed = ts * self.rng.uniform(*sc.sv_initial_speed_range)
        v.DELTA = float(self.rng.uniform(*sc.delta_range))
        v.enable_lane_change = sc.enable_lane_change and draw_lane_change(self.rng, sc.lane_change_share)
        v.crashed = False
        v.impact = None
        v.speed = float(speed)
        v.target_speed = float(ts)
        v.action = {"steering": 0.0, "acceleration": 0.0}
        self._move(v, self.ego.position[0] + off, lane)
        v.timer = (np.sum(v.position) * np.pi) % v.LANE_CHANGE_DELAY

    # ------------------------------------------------------------------ reading the state
    def lane_index(self, lane: int) -> tuple[str, str, int]:
        return (NODES[0], NODES[1], int(lane))

    def neighbour_slots(self, front: float, rear: float, mode: str) -> list[int]:
        """Six indices into ``road.vehicles`` (-1 = none), see :func:`neighbour_slots`."""
        return neighbour_slots(self.road, self.ego, self.road.vehicles, self.config.lanes_count, front, rear, mode)

    def fill(self, b: int, arrays: dict[str, np.ndarray]) -> None:
        """Write this road's vehicles into row ``b`` of the [B, N] arrays (rebuilt every tick)."""
        vehicles = self.road.vehicles
        n = len(vehicles)
        for name in ("x", "y", "heading", "speed", "acceleration", "steering", "target_speed"):
            arrays[name][b, n:] = 0.0
        arrays["active"][b, :] = False
        arrays["active"][b, :n] = True
        arrays["lane"][b, n:] = 0
        arrays["target_lane"][b, n:] = 0
        arrays["vehicle_crashed"][b, :] = False
        for i, v in enumerate(vehicles):
            arrays["x"][b, i] = v.position[0]
            arrays["y"][b, i] = v.position[1]
            arrays["heading"][b, i] = v.heading
            arrays["speed"][b, i] = v.speed
            arrays["acceleration"][b, i] = v.action["acceleration"]
            arrays["steering"][b, i] = v.action["steering"]
            arrays["lane"][b, i] = v.lane_index[2]
            tl = getattr(v, "target_lane_index", None)
            arrays["target_lane"][b, i] = v.lane_index[2] if tl is None else tl[2]
            arrays["target_speed"][b, i] = getattr(v, "target_speed", 0.0)
            arrays["vehicle_crashed"][b, i] = v.crashed
