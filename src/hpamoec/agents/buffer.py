"""Uniform replay buffer D (Algorithm 1) as preallocated NumPy ring arrays."""

from __future__ import annotations

import numpy as np


class ReplayBuffer:
    """Stores (s_t, o_t, a_t (normalised, all options), r_t [N], s_{t+1}, terminated)."""

    FIELDS = ("obs", "option", "params", "reward", "next_obs", "terminated")

    def __init__(self, capacity: int, obs_dim: int, param_dim: int, reward_dim: int):
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.option = np.zeros(capacity, np.int64)
        self.params = np.zeros((capacity, param_dim), np.float32)
        self.reward = np.zeros((capacity, reward_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add_batch(self, obs, option, params, reward, next_obs, terminated) -> None:
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx], self.option[idx], self.params[idx] = obs, option, params
        self.reward[idx], self.next_obs[idx], self.terminated[idx] = reward, next_obs, terminated
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        idx = rng.integers(0, self.size, size=batch_size)
        return {f: getattr(self, f)[idx] for f in self.FIELDS}

    def state_dict(self) -> dict:
        n = self.size
        d = {f: getattr(self, f)[:n].copy() if n < self.capacity else getattr(self, f).copy() for f in self.FIELDS}
        d.update(pos=self.pos, size=self.size, capacity=self.capacity)
        return d

    def load_state_dict(self, d: dict) -> None:
        if d["capacity"] != self.capacity:
            raise ValueError(f"replay buffer capacity {d['capacity']} in the checkpoint != {self.capacity}")
        n = d["size"]
        for f in self.FIELDS:
            getattr(self, f)[:n] = d[f][:n]
        self.pos, self.size = int(d["pos"]), int(n)
