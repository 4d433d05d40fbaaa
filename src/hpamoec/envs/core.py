"""The MDP for B roads at once: one :class:`~hpamoec.sim.TrafficSim`, one action mode, the
observation, the named reward terms and the episode metrics. The single env and the vector env
are thin Gymnasium faces over this class.

One decision step is declared here once, for every engine: :class:`DecisionTicks` (what the step
gathers tick by tick), :func:`step_reward_terms` (the reward inputs read from the traffic state)
and :func:`step_rewards` (the vector reward and R_base). :class:`HighwayMDP` steps any traffic
source through them; the highway-env-native ``PaperHighwayEnv``
(:mod:`hpamoec.envs.highway_engine.native`) steps highway-env's own env through them.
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
        self.metrics = EpisodeMetrics(self.B, r_base_range(tuple(np.asarray(rew["weights"], dtype=np.float64)),
                                                           self.action_mode.acc_max, bool(rew["normalize"])))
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
        ticks = DecisionTicks(sim.crashed, sim.offroad)
        for _ in range(self.ticks):
            steer, acc = self.action_mode.command(sim)
            steer = np.asarray(steer, dtype=np.float64)
            acc = np.asarray(acc, dtype=np.float64)
            sim.step(steer, acc, ego_target_lane=self.action_mode.target_lane())
            lane = sim.lane[:, 0]
            ticks.add(self.metrics, steer, acc, sim.speed[:, 0], (lane != self._prev_lane).astype(np.float64),
                      sim.crashed, sim.offroad)
            self._prev_lane = lane.copy()
            self.last_steering, self.last_acc = steer, acc
        offroad = self.offroad_step = ticks.offroad
        self.action_mode.track(sim)  # lane-change events and the settled lane: once a decision step
        self.metrics.add_settled(ticks.alive, settled_lane(sim.lane[:, 0], sim.y[:, 0], self.cfg["lane_width"]))
        obs = self.observe()
        steer_mean, acc_mean = ticks.means()
        terms = step_reward_terms(sim, self._neighbours, sim.crashed | offroad, steer_mean, acc_mean, self.cfg)
        reward, r64, r_base = step_rewards(terms, self.cfg, offroad)
        self.metrics.add_step(r64, r_base, sim.crashed, offroad)
        self.steps += 1
        terminated = sim.crashed | offroad
        data_end = sim.truncated  # None, or [B]: the source's data ran out (HighD replay)
        truncated = (~terminated) & ((sim.time >= self.cfg["duration"] - 1e-9) | (False if data_end is None else data_end))
        return obs, reward, terminated, truncated, terms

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


# ------------------------------------------------------------------------------------------------
# One decision step's sums and rewards: HighwayMDP.step and the highway-env-native PaperHighwayEnv
# (hpamoec.envs.highway_engine.native) both step through these, so the two engines define the step
# and the reward inputs once.
# ------------------------------------------------------------------------------------------------
class DecisionTicks:
    """What one decision step gathers over its ticks (docs/mdp.md), B roads: the per-tick episode
    metrics and the mean |steering| and |acceleration| of the ticks a road began alive (not yet
    crashed nor off the road), and whether its ego left the road on ANY tick -- the simulators'
    off-road flag describes the current tick only, so a trip off the road and back within one
    decision step would otherwise go unpenalised."""

    def __init__(self, crashed: np.ndarray, offroad: np.ndarray):
        """``crashed``, ``offroad``: bool [B], the state the decision step starts from."""
        self.alive = ~(crashed | offroad)
        self.offroad = np.array(offroad, dtype=bool)
        self.steer_abs = np.zeros(len(self.alive))
        self.acc_abs = np.zeros(len(self.alive))
        self.n = np.zeros(len(self.alive))

    def add(self, metrics: EpisodeMetrics, steer: np.ndarray, acc: np.ndarray, speed: np.ndarray,
            lane_changed: np.ndarray, crashed: np.ndarray, offroad: np.ndarray) -> None:
        """One tick: the ego's command (steering [rad], acceleration [m/s^2]) and, after the tick, its
        speed, whether its lane changed (1.0 / 0.0) and the crashed and off-road flags, all [B]."""
        metrics.add_tick(self.alive, speed, steer, acc, lane_changed)
        m = self.alive.astype(np.float64)
        self.steer_abs += m * np.abs(steer)
        self.acc_abs += m * np.abs(acc)
        self.n += m
        self.offroad |= offroad
        self.alive = self.alive & ~(crashed | offroad)

    def means(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean |steering| and |acceleration| over the ticks each road began alive (0 with none)."""
        n = np.maximum(self.n, 1.0)
        return self.steer_abs / n, self.acc_abs / n


def step_reward_terms(state: Any, neighbours: np.ndarray, unsafe: np.ndarray, steering: np.ndarray,
                      acceleration: np.ndarray, cfg: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Every named reward term [B] at the end of a decision step (:func:`~hpamoec.envs.rewards.reward_terms`).

    ``state``: the traffic state, arrays [B, N] with the ego in slot 0 (``x, heading, speed,
    acceleration``, ``length`` or None: all VEHICLE_LENGTH long, ``vehicle_crashed`` or None: no SV
    ever crashes, and ``config.road_length``, infinite for an open road); ``neighbours``: int
    [B, 6] SV slots (-1 = none), the nearest ahead in the ego's lane first; ``unsafe``: bool [B]
    (a crash, or off the road on some tick); ``steering``, ``acceleration``: the step's mean
    |command| (:meth:`DecisionTicks.means`); ``cfg``: the resolved env config.
    """
    nb = neighbours
    rows = np.arange(len(nb))
    front = nb[:, 0]
    has_front = front >= 0
    fi = np.where(has_front, front, 0)
    lengths = state.length  # None (every vehicle VEHICLE_LENGTH long), or the real lengths [B, N] (HighD)
    half = VEHICLE_LENGTH if lengths is None else 0.5 * (lengths[rows, fi] + lengths[:, 0])
    gap = wrap_gap_array(state.x[rows, fi] - state.x[:, 0], state.config.road_length) - half  # bumper to bumper
    gap = np.where(has_front, gap, np.inf)
    closing = state.speed[:, 0] * np.cos(state.heading[:, 0]) - state.speed[rows, fi] * np.cos(state.heading[rows, fi])
    ttc = time_to_collision(gap, np.where(has_front, closing, 0.0))
    present = nb >= 0
    slots = np.where(present, nb, 0)
    # A crashed SV brakes with a = -v (highway-env's clip_actions), which is no reaction to the
    # ego: it does not enter R_int; every other |acc_n| is capped at IDM's ACC_MAX so that
    # the term keeps its documented bound with recorded (HighD) accelerations too.
    crashed_sv = state.vehicle_crashed  # None (the source's SVs never crash: a replay), or [B, N]
    if crashed_sv is not None:
        present = present & ~crashed_sv[rows[:, None], slots]
    sv_acc = np.minimum(np.abs(state.acceleration[rows[:, None], slots]), SV_ACC_BOUND)
    sv_abs_acc_sum = (present * sv_acc).sum(axis=1)
    a, r = cfg["action"], cfg["reward"]
    return reward_terms(
        unsafe=unsafe, ttc=ttc, speed=state.speed[:, 0], steering=steering, acceleration=acceleration,
        sv_abs_acc_sum=sv_abs_acc_sum, target_speed=cfg["speed_limit"], low_speed=r["low_speed"],
        ttc_max=r["ttc_max"], steering_max=a["steering_max"], acc_max=a["acc_max"],
    )


def step_rewards(terms: Mapping[str, np.ndarray], cfg: Mapping[str, Any],
                 offroad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(reward, reward64, r_base)`` of a decision step: the rewards every method sees, float32
    [B, 2] ``[R_safe, R_gen]`` (normalised by default, with the authors' on-road factor when
    ``reward.on_road_factor``; docs/mdp.md), the same in float64, and R_base = omega . reward [B]
    from them (elementwise, so bit-identical for any B). ``offroad``: bool [B], off the road on
    some tick of the step."""
    rew = cfg["reward"]
    reward = vector_reward(terms, normalize=bool(rew["normalize"]), acc_max=float(cfg["action"]["acc_max"]),
                           on_road=~offroad if rew["on_road_factor"] else None)
    r64 = reward.astype(np.float64)
    w = np.asarray(rew["weights"], dtype=np.float64)
    return reward, r64, r64[:, 0] * w[0] + r64[:, 1] * w[1]


def mdp_core(env: Any, needed_by: str = "this") -> HighwayMDP:
    """The batched MDP (:class:`HighwayMDP`) an hpamoec env declares as ``core``: a
    HighwayVectorEnv or HighwayEnv on any engine, or a Gymnasium wrapper of one (through
    ``unwrapped``). TypeError naming ``needed_by`` and the env's type for any other env."""
    core = getattr(getattr(env, "unwrapped", env), "core", None)  # Gymnasium wrappers forward unwrapped
    if not isinstance(core, HighwayMDP):
        raise TypeError(f"{needed_by} needs an hpamoec env (HighwayVectorEnv, HighwayEnv or a wrapper of one) "
                        f"to read the simulator state from; got {type(env).__name__}")
    return core
