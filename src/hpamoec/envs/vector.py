"""B roads in one process as a ``gymnasium.vector.VectorEnv`` with same-step autoreset.

When a road's episode ends, the observation returned for it is already the first observation of
its next episode; the last one is in ``infos["final_obs"]`` (mask ``infos["_final_obs"]``) and
the episode metrics in ``infos["metrics"]`` (mask ``infos["_metrics"]``), following Gymnasium's
vector-info convention (a key holds an array over roads, ``_key`` says which entries are set).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .config import default_config
from .core import HighwayMDP
from .metrics import METRIC_KEYS
from .rewards import r_base_range
from .spaces import OBJECTIVE_NAMES, observation_space, reward_space_for


class HighwayVectorEnv(VectorEnv):
    """``num_envs`` roads stepped in lockstep by one batched simulator."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, num_envs: int, config: dict | None = None, seed: int | None = None,
                 render_mode: str | None = None, traffic=None):
        """``traffic``: optional :class:`~hpamoec.sim.source.TrafficSource` of ``num_envs`` roads (default: ours)."""
        self.core = HighwayMDP(num_envs, config, seed=seed, traffic=traffic)
        self.config = self.core.cfg
        self.num_envs = self.core.B
        self.single_observation_space = observation_space()
        self.single_action_space = self.core.action_mode.space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.reward_space = reward_space_for(self.config)
        self.reward_dim = 2  # declared contract (docs/architecture.md): length of the vector reward
        self.reward_weights = tuple(self.config["reward"]["weights"])  # omega of R_base (metrics, SB3)
        self.action_type = self.config["action"]["type"]  # the action mode (layout of the action space)
        self.objective_names = OBJECTIVE_NAMES
        self.render_mode = render_mode
        self._seeded = seed is not None

    @staticmethod
    def default_config() -> dict[str, Any]:
        return default_config()

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is not None:
            seeds = [int(seed) + i for i in range(self.num_envs)] if np.isscalar(seed) else [int(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset(seed=...) needs one seed per road ({self.num_envs}), got {len(seeds)}")
        else:
            seeds = None
        obs = self.core.reset(seed=seeds)
        return obs, {}

    def step(self, actions):
        obs, reward, terminated, truncated, terms = self.core.step(actions, batched=True)
        done = terminated | truncated
        infos: dict[str, Any] = {"rewards": terms, "speed": self.core.sim.speed[:, 0].copy(),
                                 "option": self.core.action_mode.option.copy()}
        if done.any():
            idx = np.flatnonzero(done)
            finished = self.core.finish(idx)
            metrics = {k: np.zeros(self.num_envs) for k in METRIC_KEYS}
            for k, v in finished.items():
                metrics[k][idx] = v
            infos["metrics"], infos["_metrics"] = metrics, done.copy()
            final_obs = np.zeros_like(obs)
            final_obs[idx] = obs[idx]
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            obs = self.core.reset(roads=idx)
        return obs, reward, terminated, truncated, infos

    def render(self):
        return self.core.render_road(0)

    def r_base_range(self) -> tuple[float, float]:
        return r_base_range(self.config["reward"]["weights"], self.config["action"]["acc_max"],
                            self.config["reward"]["normalize"])
