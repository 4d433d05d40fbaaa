"""Scalarisation of the vector reward: ``R_base = omega . [R_safe, R_gen]`` (single and vector)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorWrapper


def _weights(env, weights) -> np.ndarray:
    w = np.asarray(weights if weights is not None else env.unwrapped.config["reward"]["weights"], dtype=np.float64)
    dim = getattr(env.unwrapped, "reward_dim", None)
    if dim is not None and w.shape != (dim,):
        raise ValueError(f"weights {w.tolist()} must have one entry per objective ({dim})")
    return w


class ScalarizeReward(gym.Wrapper):
    """Single env: float reward ``w . r`` (``w`` defaults to the config's omega = (0.4, 0.6))."""

    def __init__(self, env: gym.Env, weights=None):
        super().__init__(env)
        self.weights = _weights(env, weights)
        self.reward_dim = 1  # declared contract: the reward is now a scalar

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["vector_reward"] = reward
        return obs, float(np.dot(self.weights, reward)), terminated, truncated, info


class ScalarizeVectorReward(VectorWrapper):
    """Vector env: rewards [B] = ``r [B, N] @ w``."""

    def __init__(self, env, weights=None):
        super().__init__(env)
        self.weights = _weights(env, weights)
        self.reward_dim = 1  # declared contract: the rewards are now scalars

    def step(self, actions):
        obs, reward, terminated, truncated, infos = self.env.step(actions)
        infos["vector_reward"] = reward
        return obs, (np.asarray(reward, dtype=np.float64) @ self.weights).astype(np.float32), terminated, truncated, infos


def make_scalar_env(config=None, render_mode=None, weights=None) -> gym.Env:
    """Entry point of ``hpamoec/HighwayScalar-v0``."""
    from .highway import HighwayEnv

    return ScalarizeReward(HighwayEnv(config=config, render_mode=render_mode), weights)
