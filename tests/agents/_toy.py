"""A small parameterized-action task for the agent tests (any K, any Box sizes).

Each step shows a context c (one-hot) and the time fraction. Option c is the right one
(r_task = 1, else 0); its parameters should hit a target t[c] (r_param = -mean |a_c - t[c]| in
normalised units, for the chosen option's own target). Choosing option (c + 1) % K ends the
episode (terminated); otherwise it is truncated after ``horizon`` steps.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ToyParamEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, dims=(1, 2, 1), horizon=8, vector_reward=True, bounds=None, terminate=True):
        self.K = len(dims)
        self.dims = tuple(dims)
        bounds = bounds or [(-1.0, 1.0)] * self.K
        self.boxes = [spaces.Box(lo, hi, (d,), np.float32) for d, (lo, hi) in zip(dims, bounds)]
        self.action_space = spaces.Tuple((spaces.Discrete(self.K), spaces.Tuple(self.boxes)))
        self.observation_space = spaces.Box(-1.0, 1.0, (self.K + 1,), np.float32)
        self.horizon, self.vector_reward, self.terminate = horizon, vector_reward, terminate
        if vector_reward:
            self.reward_space = spaces.Box(-2.0, 1.0, (2,), np.float32)
            self.reward_dim = 2
        # target of option o's parameters (normalised units), fixed
        self.targets = [0.6 * np.sin(1.0 + 2.0 * o + np.arange(d)) for o, d in enumerate(dims)]

    def _obs(self):
        x = np.zeros(self.K + 1, np.float32)
        x[self.c] = 1.0
        x[-1] = self.t / self.horizon
        return x

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.correct = 0, 0
        self.c = int(self.np_random.integers(self.K))
        return self._obs(), {}

    def step(self, action):
        o, params = action
        o = int(o)
        box = self.boxes[o]
        a = 2.0 * (np.asarray(params[o], np.float64) - box.low) / (box.high - box.low) - 1.0
        r_task = 1.0 if o == self.c else 0.0
        r_param = -float(np.mean(np.abs(a - self.targets[o])))
        self.correct += int(o == self.c)
        terminated = self.terminate and o == (self.c + 1) % self.K
        self.t += 1
        truncated = (not terminated) and self.t >= self.horizon
        self.c = int(self.np_random.integers(self.K))
        info = {"rewards": {"task": r_task, "param": r_param}}
        if terminated or truncated:
            info["metrics"] = {"correct_share": self.correct / self.t, "steps": float(self.t)}
        r = np.array([r_task, r_param], np.float32) if self.vector_reward else 0.5 * r_task + 0.5 * r_param
        return self._obs(), r, terminated, truncated, info


def evaluate(agent, env: ToyParamEnv, n: int = 60) -> tuple[float, float]:
    """(share of right options, mean |a_c - t[c]|) of the deterministic policy on n contexts."""
    rng = np.random.default_rng(123)
    right, err = 0, []
    for _ in range(n):
        c = int(rng.integers(env.K))
        obs = np.zeros(env.K + 1, np.float32)
        obs[c] = 1.0
        obs[-1] = float(rng.integers(env.horizon)) / env.horizon
        (o, params), _ = agent.predict(obs)
        right += int(o == c)
        box = env.boxes[c]
        a = 2.0 * (np.asarray(params[c], np.float64) - box.low) / (box.high - box.low) - 1.0
        err.append(np.mean(np.abs(a - env.targets[c])))
    return right / n, float(np.mean(err))


# the toy env is ours, not hpamoec's: declared safe to rebuild from a checkpoint's env snapshot
# (agents/runloop.py allow_env_classes; a snapshot of an undeclared class is refused)
from hpamoec.agents.runloop import allow_env_classes  # noqa: E402

allow_env_classes(ToyParamEnv)
