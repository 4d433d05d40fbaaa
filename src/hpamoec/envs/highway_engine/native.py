"""highway-env-native classes: the paper's action, state and rewards inside highway-env's own env.

- :class:`HybridParameterizedAction` (type name ``"HybridParameterizedAction"``): an ``ActionType``
  for the hybrid parameterized action (b, l, acc). Its ``act`` plans the quintic guiding path once
  per decision; its vehicle class :class:`GuidedVehicle` recomputes the Stanley steering in its own
  ``act()`` at **every simulation tick** (``Road.act`` calls it each frame of ``_simulate``), as
  highway-env's ``ControlledVehicle`` does for meta actions. Both reuse our action modes
  (:mod:`hpamoec.envs.actions`, :mod:`hpamoec.control`) on a one-vehicle view, so the semantics
  are exactly those of our MDP. ``mode=`` selects any of our five modes (default ``"hybrid"``).
- :class:`PaperStateObservation` (type name ``"PaperState"``): the 42-number state, computed by
  :func:`hpamoec.envs.observation.observe` on arrays built from the road.
- :class:`PaperHighwayEnv`: a ``highway_env.envs.HighwayEnv`` whose ``default_config`` selects
  both, with the paper's scenario (:mod:`.scene`: our spawning and density upkeep on highway-env's
  road), termination on collision or road departure, the paper's reward terms
  (:mod:`hpamoec.envs.rewards`: ``info["rewards"]``; reward R_base, or ``[R_safe, R_gen]`` with
  ``config["reward"]["mode"] = "vector"``) and the episode metrics in ``info["metrics"]``. Its
  decision step is HighwayMDP's: the same ticks per decision, per-tick sums and reward inputs
  (:class:`~hpamoec.envs.core.DecisionTicks`, :func:`~hpamoec.envs.core.step_reward_terms`,
  :func:`~hpamoec.envs.core.step_rewards`), read from arrays built from the road (:func:`road_arrays`).

highway-env's ``action_factory`` / ``observation_factory`` only know their own type names.
``PaperHighwayEnv.define_spaces`` knows ours; for any other highway-env env call
:func:`use_hpamoec_types` once (an explicit, reversible patch of the two factories).
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
from gymnasium import spaces
from highway_env.envs.common import abstract as _abstract
from highway_env.envs.common.action import ActionType, action_factory
from highway_env.envs.common.observation import ObservationType, observation_factory
from highway_env.envs.highway_env import HighwayEnv
from highway_env.vehicle.kinematics import Vehicle

from hpamoec.envs.actions import make_action_mode
from hpamoec.envs.config import default_config as hpamoec_default_config
from hpamoec.envs.config import resolve_config, ticks_per_decision
from hpamoec.envs.core import DecisionTicks, step_reward_terms, step_rewards
from hpamoec.envs.metrics import EpisodeMetrics, settled_lane
from hpamoec.envs.observation import observe
from hpamoec.envs.rewards import r_base_range
from hpamoec.envs.spaces import observation_space, reward_space_for

from . import engine_config_from
from .scene import RoadScene, neighbour_slots

ACTION_TYPE_NAME = "HybridParameterizedAction"
OBSERVATION_TYPE_NAME = "PaperState"
REWARD_MODES = ("scalar", "vector")
_SCENARIO_KEYS = ("lanes_count", "lane_width", "vc_ratio", "lane_capacity", "speed_limit", "road_length",
                  "simulation_frequency", "policy_frequency", "duration", "sim")


class _OpenRoad:
    road_length = math.inf


class _Arrays:
    """A one-road, TrafficSim-like snapshot ([1, n] arrays) for our observation, action and reward code."""

    config = _OpenRoad()
    num_roads = 1
    length = None  # every vehicle is VEHICLE_LENGTH (highway-env's Vehicle.LENGTH) long


def road_arrays(ego: Vehicle, road) -> _Arrays:
    """The road's vehicles as [1, n] arrays, ``ego`` first (slot 0): ``vehicles`` (the list),
    ``x, y, heading, speed, acceleration, lane, vehicle_crashed``."""
    vehicles = [ego] + [v for v in road.vehicles if v is not ego]
    a = _Arrays()
    a.vehicles = vehicles
    a.x = np.array([[v.position[0] for v in vehicles]])
    a.y = np.array([[v.position[1] for v in vehicles]])
    a.heading = np.array([[float(v.heading) for v in vehicles]])
    a.speed = np.array([[float(v.speed) for v in vehicles]])
    a.lane = np.array([[v.lane_index[2] for v in vehicles]], dtype=np.int64)
    a.acceleration = np.array([[float(v.action["acceleration"]) for v in vehicles]])
    a.vehicle_crashed = np.array([[bool(v.crashed) for v in vehicles]])
    return a


class _EgoView:
    """The ego vehicle as a one-road, one-vehicle 'sim' (x, y, heading, speed, lane: [1, 1])."""

    config = _OpenRoad()
    num_roads = 1

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle

    @property
    def x(self):
        return np.array([[self.vehicle.position[0]]])

    @property
    def y(self):
        return np.array([[self.vehicle.position[1]]])

    @property
    def heading(self):
        return np.array([[float(self.vehicle.heading)]])

    @property
    def speed(self):
        return np.array([[float(self.vehicle.speed)]])

    @property
    def lane(self):
        return np.array([[self.vehicle.lane_index[2]]], dtype=np.int64)


def _mdp_config(env_config: dict, **action: Any) -> dict:
    """Our resolved MDP config from a highway-env env config (its scenario keys, our action and
    observation keys) and action-type kwargs."""
    ours = hpamoec_default_config()
    cfg = {k: copy.deepcopy(env_config[k]) for k in _SCENARIO_KEYS if k in env_config and k in ours}
    if "lane_width" not in env_config:
        cfg["lane_width"] = 4.0  # highway-env's StraightLane.DEFAULT_WIDTH
    if "duration" in cfg:
        cfg["duration"] = float(cfg["duration"])
    obs = env_config.get("observation", {}) if isinstance(env_config.get("observation"), dict) else {}
    cfg["observation"] = {k: obs[k] for k in ours["observation"] if k in obs}
    cfg["reward"] = {k: v for k, v in dict(env_config.get("reward", {}) or {}).items() if k in ours["reward"]}
    mode = action.pop("mode", "hybrid")
    cfg["action"] = {"type": mode, **{k: v for k, v in action.items() if k in ours["action"] and k != "type"}}
    unknown = sorted(k for k in action if k not in ours["action"] and k != "type")
    if unknown:
        raise ValueError(f"{ACTION_TYPE_NAME}: unknown action option(s) {unknown}; allowed: 'mode' and "
                         f"{sorted(k for k in ours['action'] if k != 'type')}")
    return resolve_config(cfg)


# ------------------------------------------------------------------------------------------------
class GuidedVehicle(Vehicle):
    """A highway-env ``Vehicle`` whose ``act()`` asks an hpamoec action mode for its command at every
    simulation tick (Stanley on the guiding path for the hybrid mode); an explicit ``act(dict)``
    still sets the command directly, as for a plain ``Vehicle``."""

    def __init__(self, road, position, heading: float = 0, speed: float = 0):
        super().__init__(road, position, heading, speed)
        self.mode = None
        self.view = _EgoView(self)

    def bind(self, mode) -> None:
        """Drive with ``mode`` (an :class:`hpamoec.envs.actions.ActionMode` of one road) from now on."""
        self.mode = mode
        mode.reset(np.array([0]), self.view)

    def act(self, action: dict | str | None = None) -> None:
        if action:
            super().act(action)
            return
        if self.mode is not None:
            steer, acc = self.mode.command(self.view)
            super().act({"steering": float(np.asarray(steer).reshape(-1)[0]),
                         "acceleration": float(np.asarray(acc).reshape(-1)[0])})


class HybridParameterizedAction(ActionType):
    """The paper's hybrid parameterized action as a highway-env ``ActionType``.

    Space ``Tuple(Discrete(3), Tuple(Box(-1, 1, (2,)) x 3))`` (option 0 LLC, 1 LK, 2 RLC; params
    (l, acc)). ``mode`` picks another of our action modes ("discrete-acc", "meta", "continuous",
    "box-hybrid"); the other kwargs are our ``action`` config keys (acc_max, stanley_gain, ...).
    """

    def __init__(self, env, mode: str = "hybrid", **kwargs) -> None:
        super().__init__(env)
        kwargs.pop("type", None)
        self.config = _mdp_config(env.config, mode=mode, **kwargs)
        self.mode = make_action_mode(self.config, 1)
        self.last_action = None

    def space(self) -> spaces.Space:
        return self.mode.space

    @property
    def vehicle_class(self):
        return GuidedVehicle

    def act(self, action) -> None:
        vehicle = self.controlled_vehicle
        if not isinstance(vehicle, GuidedVehicle):
            raise TypeError(f"{ACTION_TYPE_NAME} drives a GuidedVehicle (its vehicle_class); the controlled vehicle "
                            f"is a {type(vehicle).__name__}")
        if vehicle.mode is not self.mode:
            vehicle.bind(self.mode)
        self.mode.decide(self.mode.parse(action, batched=False), vehicle.view)
        self.last_action = action

    def get_available_actions(self):
        raise NotImplementedError(f"{ACTION_TYPE_NAME} is a parameterized action space")


class PaperStateObservation(ObservationType):
    """The paper's 42-number state (docs/mdp.md) of the observer vehicle, as a highway-env ``ObservationType``.

    ``neighbours``: how the six SV slots are found ("highway-env": ``Road.neighbour_vehicles``;
    "closest-lane": our simulator's rule). The progress feature x uses the distance the observer
    travelled along x since it was first observed (a new vehicle object = a new episode).
    """

    def __init__(self, env, front_range: float = 160.0, rear_range: float = 80.0, neighbours: str = "highway-env",
                 **kwargs) -> None:
        super().__init__(env)
        if not (front_range > 0 and rear_range > 0):
            raise ValueError(f"{OBSERVATION_TYPE_NAME}: front_range and rear_range must be > 0 m, got {front_range}, {rear_range}")
        if neighbours not in ("highway-env", "closest-lane"):
            raise ValueError(f"{OBSERVATION_TYPE_NAME}: neighbours must be 'highway-env' or 'closest-lane', got {neighbours!r}")
        self.front_range, self.rear_range, self.neighbours = float(front_range), float(rear_range), neighbours
        self._origin: tuple[int, float] | None = None
        self.slots: list[int] = [-1] * 6  # road.vehicles indices of the last observation's SV slots

    def space(self) -> spaces.Space:
        return observation_space()

    def snapshot(self) -> _Arrays:
        """[1, n] arrays of the road's vehicles, the observer first (slot 0)."""
        ego, road = self.observer_vehicle, self.env.road
        a = road_arrays(ego, road)
        if self._origin is None or self._origin[0] != id(ego):
            self._origin = (id(ego), float(ego.position[0]))
        a.ego_distance = np.array([ego.position[0] - self._origin[1]])
        lanes = len(road.network.graph[ego.lane_index[0]][ego.lane_index[1]])
        a.neighbours = np.array([neighbour_slots(road, ego, a.vehicles, lanes, self.front_range, self.rear_range,
                                                 self.neighbours)], dtype=np.int64)
        return a

    def observe(self) -> np.ndarray:
        a = self.snapshot()
        self.slots = a.neighbours[0].tolist()
        ego, net, c = self.observer_vehicle, self.env.road.network, self.env.config
        lanes = len(net.graph[ego.lane_index[0]][ego.lane_index[1]])
        return observe(a, a.neighbours, lanes=lanes, lane_width=float(net.get_lane(ego.lane_index).width),
                       v_ref=float(c.get("speed_limit", 18.0)), duration=float(c.get("duration", 200.0)),
                       front_range=self.front_range, rear_range=self.rear_range)[0]


def _make_action(env, config: dict) -> ActionType:
    if config.get("type") == ACTION_TYPE_NAME:
        return HybridParameterizedAction(env, **{k: v for k, v in config.items() if k != "type"})
    return action_factory(env, config)


def _make_observation(env, config: dict) -> ObservationType:
    if config.get("type") == OBSERVATION_TYPE_NAME:
        return PaperStateObservation(env, **{k: v for k, v in config.items() if k != "type"})
    return observation_factory(env, config)


_ORIGINAL = {"action_factory": action_factory, "observation_factory": observation_factory}


def use_hpamoec_types(enable: bool = True) -> None:
    """Let every highway-env env (``AbstractEnv.define_spaces``) build our types from their names
    ``"HybridParameterizedAction"`` and ``"PaperState"``, e.g. ``gym.make("highway-v0", config=
    {"action": {"type": "HybridParameterizedAction"}, "observation": {"type": "PaperState"}})``.
    Patches the two factory names in ``highway_env.envs.common.abstract`` (unknown names still go to
    highway-env's factories); ``enable=False`` restores them. Never done at import time."""
    _abstract.action_factory = _make_action if enable else _ORIGINAL["action_factory"]
    _abstract.observation_factory = _make_observation if enable else _ORIGINAL["observation_factory"]


# ------------------------------------------------------------------------------------------------
class PaperHighwayEnv(HighwayEnv):
    """highway-env's ``HighwayEnv`` with the paper's scenario, hybrid action, 42-number state and rewards."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        ours = hpamoec_default_config()
        config.update({
            "observation": {"type": OBSERVATION_TYPE_NAME, **ours["observation"], "neighbours": "highway-env"},
            "action": {"type": ACTION_TYPE_NAME, "mode": "hybrid",
                       **{k: v for k, v in ours["action"].items() if k != "type"}},
            **{k: ours[k] for k in _SCENARIO_KEYS},
            "reward": {**ours["reward"], "mode": "scalar"},  # scalar: R_base; vector: [R_safe, R_gen]
            "engine": {},  # HighwayEngineConfig overrides (ego_target_speed, neighbours)
            "offroad_terminal": True,  # f_unsafe: a collision or leaving the road ends the episode
        })
        return config

    # --- spaces ---------------------------------------------------------------------------------
    def define_spaces(self) -> None:
        self.observation_type = _make_observation(self, self.config["observation"])
        self.action_type = _make_action(self, self.config["action"])
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()
        mode = dict(self.config.get("reward", {})).get("mode", "scalar")
        if mode not in REWARD_MODES:
            raise ValueError(f"config['reward']['mode'] = {mode!r}: expected one of {REWARD_MODES}")
        if mode == "vector":
            self.reward_space = reward_space_for(self._mdp())
            self.reward_dim = 2

    def _mdp(self) -> dict:
        act = {k: v for k, v in self.config["action"].items() if k != "type"}
        if self.config["action"].get("type") != ACTION_TYPE_NAME:
            act = {}
        return _mdp_config(self.config, **act)

    # --- scene ----------------------------------------------------------------------------------
    def _reset(self) -> None:
        self.mdp_config = cfg = self._mdp()
        engine = engine_config_from(cfg, self.config.get("engine") or {})
        self.scene = RoadScene(engine, self.np_random, ego_factory=self.action_type.vehicle_class)
        self.scene.spawn()
        self.road = self.scene.road
        self.road.record_history = self.config["show_trajectories"]
        self.controlled_vehicles = [self.scene.ego]
        self.weights = np.asarray(cfg["reward"]["weights"], dtype=np.float64)
        self.metrics = EpisodeMetrics(1, r_base_range(tuple(self.weights), float(cfg["action"]["acc_max"]),
                                                      cfg["reward"]["normalize"]))
        self._lane = self.scene.ego.lane_index[2]
        self._comfort = (np.zeros(1), np.zeros(1))
        self._offroad_step = False
        self._step_rewards = None

    def _simulate(self, action=None) -> None:
        """``AbstractEnv._simulate`` with our ticks per decision (:func:`~hpamoec.envs.config.ticks_per_decision`)
        plus, after each frame, the density upkeep and the step's sums (:class:`~hpamoec.envs.core.DecisionTicks`,
        as HighwayMDP)."""
        frames = ticks_per_decision(self.mdp_config)
        dt = 1 / self.config["simulation_frequency"]
        ego = self.vehicle
        ticks = DecisionTicks(np.array([ego.crashed]), np.array([not ego.on_road]))
        for frame in range(frames):
            if action is not None and not self.config["manual_control"] and self.steps % frames == 0:
                self.action_type.act(action)
            self.road.act()
            steer, acc = float(ego.action["steering"]), float(ego.action["acceleration"])  # the command
            self.road.step(dt)
            self.steps += 1
            self.scene.maintain()
            lane = ego.lane_index[2]
            ticks.add(self.metrics, np.array([steer]), np.array([acc]), np.array([ego.speed]),
                      np.array([float(lane != self._lane)]), np.array([ego.crashed]), np.array([not ego.on_road]))
            self._lane = lane
            if frame < frames - 1:
                self._automatic_rendering()
        self.enable_auto_render = False
        if action is not None:  # lane-change events and the settled lane: once a decision step (envs/core.py)
            self.action_type.mode.track(ego.view)
        self.metrics.add_settled(ticks.alive, settled_lane(np.array([self._lane]), np.array([ego.position[1]]),
                                                           self.mdp_config["lane_width"]))
        self._comfort = ticks.means()
        self._offroad_step = bool(ticks.offroad[0])
        self._step_rewards = None

    # --- rewards --------------------------------------------------------------------------------
    def _rewards_now(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
        """``(terms, reward, reward64, r_base)`` of one road ([1], [1, 2], [1, 2], [1]) at the current
        state, as HighwayMDP computes them (:func:`~hpamoec.envs.core.step_reward_terms`,
        :func:`~hpamoec.envs.core.step_rewards`)."""
        if self._step_rewards is None:
            cfg, ego = self.mdp_config, self.vehicle
            obs_t = self.observation_type
            if isinstance(obs_t, PaperStateObservation):
                front, rear, mode = obs_t.front_range, obs_t.rear_range, obs_t.neighbours
            else:
                front, rear, mode = cfg["observation"]["front_range"], cfg["observation"]["rear_range"], "highway-env"
            state = road_arrays(ego, self.road)
            slots = np.array([neighbour_slots(self.road, ego, state.vehicles, cfg["lanes_count"], front, rear, mode)],
                             dtype=np.int64)
            offroad = np.array([self._unsafe_offroad()])
            terms = step_reward_terms(state, slots, np.array([ego.crashed]) | offroad, *self._comfort, cfg)
            self._step_rewards = (terms, *step_rewards(terms, cfg, offroad))
        return self._step_rewards

    def _rewards(self, action) -> dict[str, float]:
        """The paper's named reward terms (hpamoec.envs.rewards) at the current state."""
        return {k: float(v[0]) for k, v in self._rewards_now()[0].items()}

    def _vector(self) -> np.ndarray:
        """[R_safe, R_gen] as HighwayMDP returns them (normalised by default, docs/mdp.md)."""
        return self._rewards_now()[1][0].copy()

    def _reward(self, action):
        if self.config["reward"].get("mode", "scalar") == "vector":
            return self._vector()
        return float(self._rewards_now()[3][0])

    def _unsafe_offroad(self) -> bool:
        """The ego left the road on some tick of the last step (or is off it now)."""
        return bool(getattr(self, "_offroad_step", False) or not self.vehicle.on_road)

    def _is_terminated(self) -> bool:
        return bool(self.vehicle.crashed or (self.config["offroad_terminal"] and self._unsafe_offroad()))

    def _is_truncated(self) -> bool:
        """The simulated time (ticks / simulation_frequency, not highway-env's clock of 1 / policy_frequency
        a step, which a decision every tick would outrun) has reached ``duration``, as HighwayMDP."""
        return bool(self.steps / self.config["simulation_frequency"] >= self.mdp_config["duration"] - 1e-9)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        _, vec, r64, r_base = self._rewards_now()
        ego = self.vehicle
        self.metrics.add_step(r64, r_base, np.array([ego.crashed]), np.array([self._unsafe_offroad()]))
        info["vector_reward"] = vec[0].copy()
        info["offroad"] = self._unsafe_offroad()
        if terminated or truncated:
            info["metrics"] = {k: float(v[0]) for k, v in self.metrics.finish(np.array([0]), 1 / self.config["simulation_frequency"]).items()}
        return obs, reward, terminated, truncated, info
