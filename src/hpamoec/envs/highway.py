"""``hpamoec/Highway-v0``: the paper's three-lane highway as a single Gymnasium environment.

The reward is the vector ``[R_safe, R_gen]`` (MO-Gymnasium convention: ``reward_space``,
``reward_dim``); wrap it in :class:`hpamoec.envs.wrappers.ScalarizeReward` (or use
``hpamoec/HighwayScalar-v0``) for ``R_base``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .config import default_config
from .core import HighwayMDP
from .rewards import r_base_range
from .spaces import OBJECTIVE_NAMES, observation_space, reward_space_for


def _scalar_infos(terms: dict[str, np.ndarray], i: int) -> dict[str, float]:
    return {k: float(v[i]) for k, v in terms.items()}


class HighwayEnv(gym.Env):
    """One road of :class:`~hpamoec.envs.core.HighwayMDP`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, config: dict | None = None, render_mode: str | None = None, traffic=None):
        """``traffic``: optional one-road :class:`~hpamoec.sim.source.TrafficSource` (default: ours)."""
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.core = HighwayMDP(1, config, traffic=traffic)
        self.config = self.core.cfg
        self.render_mode = render_mode
        self.observation_space = observation_space()
        self.action_space = self.core.action_mode.space
        self.reward_space = reward_space_for(self.config)
        self.reward_dim = 2  # declared contract (docs/architecture.md): length of the vector reward
        self.reward_weights = tuple(self.config["reward"]["weights"])  # omega of R_base (metrics, SB3)
        self.action_type = self.config["action"]["type"]  # the action mode (layout of the action space)
        self.objective_names = OBJECTIVE_NAMES
        self._frames: list[np.ndarray] = []

    @staticmethod
    def default_config() -> dict[str, Any]:
        return default_config()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self.core.reset(seed=None if seed is None else [int(seed)])
        return obs[0], self._info(None, 0)

    def step(self, action):
        obs, reward, terminated, truncated, terms = self.core.step(action, batched=False)
        info = self._info(terms, 0)
        if terminated[0] or truncated[0]:
            info["metrics"] = {k: float(v[0]) for k, v in self.core.finish(np.array([0])).items()}
        return obs[0], reward[0], bool(terminated[0]), bool(truncated[0]), info

    def _info(self, terms, i: int) -> dict[str, Any]:
        sim = self.core.sim
        info = {
            "speed": float(sim.speed[i, 0]),
            "lane": int(sim.lane[i, 0]),
            "crashed": bool(sim.crashed[i]),
            "offroad": bool(self.core.offroad_step[i]),  # on any tick of the last step
            "time": float(sim.time[i]),
            "option": int(self.core.action_mode.option[i]),
            "steering": float(self.core.last_steering[i]),
            "acceleration": float(self.core.last_acc[i]),
        }
        if terms is not None:
            info["rewards"] = _scalar_infos(terms, i)
        return info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.core.render_road(0)

    def r_base_range(self) -> tuple[float, float]:
        return r_base_range(self.config["reward"]["weights"], self.config["action"]["acc_max"],
                            self.config["reward"]["normalize"])
