"""The MDP for B roads at once: one :class:`~hpamoec.sim.TrafficSim`, one action mode, the
observation, the named reward terms and the episode metrics. The single env and the vector env
are thin Gymnasium faces over this class.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from hpamoec.sim import VEHICLE_LENGTH, TrafficSim, wrap_gap_array
from hpamoec.sim.source import TrafficSource, missing_members, road_count

from .actions import make_action_mode
from .config import resolve_config, sim_config_from, ticks_per_decision  # noqa: F401 (sim_config_from: public here too)
from .metrics import EpisodeMetrics, settled_lane
from .observation import OBS_DIM, observe
from .rewards import SV_ACC_BOUND, r_base_range, reward_terms, time_to_collision, vector_reward


class HighwayMDP:
    """Batched MDP core. ``step`` returns arrays; the Gymnasium classes wrap them."""

    def __init__(self, num_roads: int, config: Mapping[str, Any] | None = None, seed: int | None = None,
                 traffic: TrafficSource | None = None):
        """``traffic``: optional prebuilt :class:`~hpamoec.sim.source.TrafficSource` (e.g. a HighD
        replay or highway-env); by default our simulator is built from ``config``.
        """
        self.B = road_count(num_roads)
        self.cfg = resolve_config(config)
        if traffic is None:
            traffic = TrafficSim(sim_config_from(self.cfg), num_roads=self.B, seed=seed)
        else:
            missing = missing_members(traffic)
            if missing:
                raise TypeError(f"traffic: a {type(traffic).__name__} is not a traffic source; it lacks {missing} "
                                "(hpamoec.sim.source.TrafficSource, docs/architecture.md)")
            if traffic.num_roads != self.B:
                raise ValueError(f"traffic has {traffic.num_roads} roads, expected num_roads={self.B}")
        self.sim: TrafficSource = traffic
        self.action_mode = make_action_mode(self.cfg, self.B)
        self.ticks = ticks_per_decision(self.cfg)
        self.dt = 1.0 / float(self.cfg["simulation_frequency"])
        rew = self.cfg["reward"]
        self.weights = np.asarray(rew["weights"], dtype=np.float64)
        self.normalize = bool(rew["normalize"])
        self.on_road_factor = bool(rew["on_road_factor"])
        self.metrics = EpisodeMetrics(self.B, r_base_range(tuple(self.weights), self.action_mode.acc_max, self.normalize))
        self.steps = np.zeros(self.B, dtype=np.int64)
        self.last_steering = np.zeros(self.B)
        self.last_acc = np.zeros(self.B)
        self._prev_lane = np.zeros(self.B, dtype=np.int64)
        self.offroad_step = np.zeros(self.B, dtype=bool)  # [B] the ego left the road on some tick of the last step

    # ------------------------------------------------------------------------------------
    @property
    def obs_dim(self) -> int:
        return OBS_DIM

    def reset(self, roads: np.ndarray | None = None, seed: Any = None) -> np.ndarray:
        """Reset ``roads`` (all when None); returns the observation of every road [B, 42]."""
        idx = np.arange(self.B) if roads is None else np.asarray(roads, dtype=np.int64).reshape(-1)
        if idx.size:
            self.sim.reset(seed=seed, roads=idx)
            self.action_mode.reset(idx, self.sim)
            self.metrics.reset(idx)
            self.steps[idx] = 0
            self.last_steering[idx] = 0.0
            self.last_acc[idx] = 0.0
            self._prev_lane[idx] = self.sim.lane[idx, 0]
            self.offroad_step[idx] = False
        return self.observe()

    def observe(self) -> np.ndarray:
        o = self.cfg["observation"]
        self._neighbours = self.sim.neighbours(front=o["front_range"], rear=o["rear_range"])
        return observe(
            self.sim, self._neighbours, lanes=self.cfg["lanes_count"], lane_width=self.cfg["lane_width"],
            v_ref=self.cfg["speed_limit"], duration=self.cfg["duration"],
            front_range=o["front_range"], rear_range=o["rear_range"],
        )

    def step(self, action: Any, batched: bool = True):
        """Advance every road one decision step.

        Returns ``(obs [B,42], reward [B,2] float32, terminated [B], truncated [B], terms)`` where
        ``terms`` maps every named reward term to an array [B]. Finished roads are NOT reset here.
        """
        parsed = self.action_mode.parse(action, batched)
        sim = self.sim
        self.action_mode.decide(parsed, sim)
        alive = ~(sim.crashed | sim.offroad)
        # Leaving the road on ANY tick of the step counts (docs/mdp.md): the simulators' off-road
        # flag describes the current tick only, so a trip off the road and back within one
        # decision step would otherwise go unpenalised.
        offroad = sim.offroad.copy()
        steer_abs = np.zeros(self.B)
        acc_abs = np.zeros(self.B)
        n = np.zeros(self.B)
        for _ in range(self.ticks):
            steer, acc = self.action_mode.command(sim)
            steer = np.asarray(steer, dtype=np.float64)
            acc = np.asarray(acc, dtype=np.float64)
            sim.step(steer, acc, ego_target_lane=self.action_mode.target_lane())
            lane = sim.lane[:, 0]
            m = alive.astype(np.float64)
            self.metrics.add_tick(alive, sim.speed[:, 0], steer, acc, (lane != self._prev_lane).astype(np.float64))
            self._prev_lane = lane.copy()
            steer_abs += m * np.abs(steer)
            acc_abs += m * np.abs(acc)
            n += m
            self.last_steering, self.last_acc = steer, acc
            offroad |= sim.offroad
            alive = alive & ~(sim.crashed | sim.offroad)
        self.offroad_step = offroad
        self.action_mode.track(sim)  # lane-change events and the settled lane: once a decision step
        self.metrics.add_settled(alive, settled_lane(sim.lane[:, 0], sim.y[:, 0], self.cfg["lane_width"]))
        n = np.maximum(n, 1.0)
        obs = self.observe()
        terms = self._reward_terms(steer_abs / n, acc_abs / n)
        # the rewards every method sees (normalised by default, docs/mdp.md); R_base and AR from the same
        reward = vector_reward(terms, normalize=self.normalize, acc_max=self.action_mode.acc_max,
                               on_road=~offroad if self.on_road_factor else None)
        r64 = reward.astype(np.float64)
        r_base = r64[:, 0] * self.weights[0] + r64[:, 1] * self.weights[1]  # elementwise: bit-identical for any B
        unsafe = sim.crashed | offroad
        self.metrics.add_step(r64, r_base, sim.crashed, offroad)
        self.steps += 1
        terminated = unsafe.copy()
        data_end = sim.truncated  # None, or [B]: the source's data ran out (HighD replay)
        truncated = (~terminated) & ((sim.time >= self.cfg["duration"] - 1e-9) | (False if data_end is None else data_end))
        return obs, reward, terminated, truncated, terms

    def _reward_terms(self, steer_abs: np.ndarray, acc_abs: np.ndarray) -> dict[str, np.ndarray]:
        sim, nb = self.sim, self._neighbours
        rows = np.arange(self.B)
        front = nb[:, 0]
        has_front = front >= 0
        fi = np.where(has_front, front, 0)
        lengths = sim.length  # None (every vehicle VEHICLE_LENGTH long), or the real lengths [B, N] (HighD)
        half = VEHICLE_LENGTH if lengths is None else 0.5 * (lengths[rows, fi] + lengths[:, 0])
        gap = wrap_gap_array(sim.x[rows, fi] - sim.x[:, 0], sim.config.road_length) - half  # bumper to bumper
        gap = np.where(has_front, gap, np.inf)
        closing = sim.speed[:, 0] * np.cos(sim.heading[:, 0]) - sim.speed[rows, fi] * np.cos(sim.heading[rows, fi])
        ttc = time_to_collision(gap, np.where(has_front, closing, 0.0))
        present = nb >= 0
        slots = np.where(present, nb, 0)
        # A crashed SV brakes with a = -v (highway-env's clip_actions), which is no reaction to the
        # ego: it does not enter R_int; every other |acc_n| is capped at IDM's ACC_MAX so that
        # the term keeps its documented bound with recorded (HighD) accelerations too.
        crashed_sv = sim.vehicle_crashed  # None (the source's SVs never crash: a replay), or [B, N]
        if crashed_sv is not None:
            present = present & ~crashed_sv[rows[:, None], slots]
        sv_acc = np.minimum(np.abs(sim.acceleration[rows[:, None], slots]), SV_ACC_BOUND)
        sv_abs_acc_sum = (present * sv_acc).sum(axis=1)
        a = self.cfg["action"]
        return reward_terms(
            unsafe=(sim.crashed | self.offroad_step),
            ttc=ttc,
            speed=sim.speed[:, 0],
            steering=steer_abs,
            acceleration=acc_abs,
            sv_abs_acc_sum=sv_abs_acc_sum,
            target_speed=self.cfg["speed_limit"],
            low_speed=self.cfg["reward"]["low_speed"],
            ttc_max=self.cfg["reward"]["ttc_max"],
            steering_max=a["steering_max"],
            acc_max=a["acc_max"],
        )

    def render_road(self, road: int = 0) -> np.ndarray:
        """Top-down RGB frame [H, W, 3] of one road: lanes, SVs, the ego, its guiding path, speed."""
        from .actions import periodic_length
        from .render import render_frame

        sim, r = self.sim, self.cfg["render"]
        return render_frame(
            sim.x[road], sim.y[road], sim.heading[road], sim.active[road], ego_index=0,
            lanes_count=self.cfg["lanes_count"], lane_width=self.cfg["lane_width"],
            road_length=periodic_length(sim), path_xy=self.action_mode.guiding_path(road, sim),
            speed=float(sim.speed[road, 0]), width=r["width"], height=r["height"],
            window=r["window"], lateral_exaggeration=r["lateral_exaggeration"],
            target_lane=int(self.action_mode.target_lane()[road]) if r["annotate"] else None,
            clock=float(sim.time[road]) if r["annotate"] else None,
            caption=r["caption"] or None, legend=r["annotate"],
        )

    def finish(self, roads: np.ndarray) -> dict[str, np.ndarray]:
        return self.metrics.finish(roads, self.dt)


def mdp_core(env: Any, needed_by: str = "this") -> HighwayMDP:
    """The batched MDP (:class:`HighwayMDP`) an hpamoec env declares as ``core``: a
    HighwayVectorEnv or HighwayEnv on any engine, or a Gymnasium wrapper of one (through
    ``unwrapped``). TypeError naming ``needed_by`` and the env's type for any other env."""
    core = getattr(getattr(env, "unwrapped", env), "core", None)  # Gymnasium wrappers forward unwrapped
    if not isinstance(core, HighwayMDP):
        raise TypeError(f"{needed_by} needs an hpamoec env (HighwayVectorEnv, HighwayEnv or a wrapper of one) "
                        f"to read the simulator state from; got {type(env).__name__}")
    return core
