"""The 1-road vector face of a single env (:class:`OneEnvVector`): ``HPAMoEC`` trains on vector
envs and wraps a ``gym.Env`` it is given in one (agents/hpamoec.py)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array, iterate


class OneEnvVector(gym.vector.VectorEnv):
    """A single ``gym.Env`` as a 1-road vector env with same-step autoreset (our vector env's info
    convention: ``final_obs``/``_final_obs``, ``metrics``/``_metrics``); rewards [1] or [1, N]."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, env: gym.Env, reward_dim: int):
        self.env, self.num_envs, self.reward_dim = env, 1, int(reward_dim)
        self.single_observation_space, self.single_action_space = env.observation_space, env.action_space
        self.observation_space = batch_space(env.observation_space, 1)
        self.action_space = batch_space(env.action_space, 1)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        seed = seed[0] if isinstance(seed, (list, tuple)) else seed
        obs, _ = self.env.reset(seed=seed, options=options)
        return concatenate(self.single_observation_space, [obs], create_empty_array(self.single_observation_space, 1)), {}

    def step(self, actions):
        action = next(iterate(self.action_space, actions))
        obs, reward, terminated, truncated, info = self.env.step(action)
        infos: dict[str, Any] = {}
        if terminated or truncated:
            infos["final_obs"], infos["_final_obs"] = np.array([obs]), np.ones(1, bool)
            if isinstance(info.get("metrics"), dict):
                infos["metrics"] = {k: np.array([v]) for k, v in info["metrics"].items()}
                infos["_metrics"] = np.ones(1, bool)
            obs, _ = self.env.reset()
        empty = create_empty_array(self.single_observation_space, 1)
        reward = np.asarray(reward, dtype=np.float64).reshape(1, -1) if self.reward_dim > 1 else np.array([float(reward)])
        return (concatenate(self.single_observation_space, [obs], empty), reward, np.array([bool(terminated)]),
                np.array([bool(truncated)]), infos)
