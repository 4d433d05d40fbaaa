"""Stable-Baselines3 ``VecEnv`` over :class:`HighwayVectorEnv`: B roads, one process, no copies.

SB3 works with Box and Discrete spaces, so this adapter serves the ``meta``, ``continuous`` and
``box-hybrid`` action modes. Rewards are scalarised to ``R_base = omega . [R_safe, R_gen]``.
Episode ends follow SB3's conventions: ``infos[i]["terminal_observation"]``,
``infos[i]["TimeLimit.truncated"]``, and ``infos[i]["episode"] = {"r", "l", "t"}`` (what SB3's
Monitor would write), plus our ``infos[i]["metrics"]``.
"""

from __future__ import annotations

import time
import warnings
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector import HighwayVectorEnv


class SB3VecEnv(VecEnv):
    def __init__(self, env: HighwayVectorEnv, weights: Sequence[float] | None = None):
        if not isinstance(env.single_action_space, (spaces.Box, spaces.Discrete)):
            raise TypeError(
                f"SB3VecEnv needs a Box or Discrete action space (modes meta, continuous, box-hybrid); "
                f"action.type={env.config['action']['type']!r} has {env.single_action_space}"
            )
        self.render_mode = None  # SB3's VecEnv reads it in __init__ (rendering goes through the vector env)
        with warnings.catch_warnings():
            # SB3's VecEnv.__init__ asks get_attr("render_mode") of the roads, finds none on the vector
            # env and warns that it sets None: that is the right value here (hpamoec render draws the
            # vector env), so the warning on every SB3 train says nothing. Only this message is silenced.
            warnings.filterwarnings("ignore", message="The `render_mode` attribute is not defined",
                                    category=UserWarning)
            super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self.env = env
        self.core = env.core  # declared contract (envs/core.py mdp_core): the batched MDP it steps
        self.action_type = env.action_type  # declared contract: the action mode; the reward is scalar
        self.reward_dim = 1
        self.weights = np.asarray(weights if weights is not None else env.config["reward"]["weights"], dtype=np.float64)
        self._actions = None
        self._seeds: list[int] | None = None
        self._ep_return = np.zeros(self.num_envs)
        self._ep_len = np.zeros(self.num_envs, dtype=np.int64)
        self._t0 = time.time()

    # --- VecEnv API ---------------------------------------------------------------------
    def reset(self):
        seed = self._seeds
        self._seeds = None
        obs, _ = self.env.reset(seed=seed)
        self._ep_return[:] = 0.0
        self._ep_len[:] = 0
        return obs

    def seed(self, seed: int | None = None):
        self._seeds = None if seed is None else [int(seed) + i for i in range(self.num_envs)]
        return self._seeds or [None] * self.num_envs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward_vec, terminated, truncated, infos = self.env.step(self._actions)
        rewards = (np.asarray(reward_vec, dtype=np.float64) @ self.weights).astype(np.float32)
        dones = terminated | truncated
        self._ep_return += rewards
        self._ep_len += 1
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            info = out[i]
            info["terminal_observation"] = infos["final_obs"][i]
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            info["episode"] = {"r": float(self._ep_return[i]), "l": int(self._ep_len[i]), "t": round(time.time() - self._t0, 6)}
            info["metrics"] = {k: float(v[i]) for k, v in infos["metrics"].items()}
            self._ep_return[i] = 0.0
            self._ep_len[i] = 0
        return obs, rewards, dones, out

    def close(self) -> None:
        pass

    # The B roads are one batched env, not B env objects: an attribute or a method belongs to all of
    # them at once. So a call over every road reads or runs it once (SB3's list, one entry per road,
    # repeats the answer), and a call that names some roads only is refused in one line: it cannot
    # be honoured, and setting or running it on every road instead would be a silent wrong.
    def get_attr(self, attr_name: str, indices=None):
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._all_roads(indices, f"set_attr({attr_name!r})")
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        n = self._all_roads(indices, f"env_method({method_name!r})")
        return [getattr(self.env, method_name)(*method_args, **method_kwargs)] * n

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)

    def _all_roads(self, indices, what: str) -> int:
        """The number of roads, after checking that ``indices`` names all of them."""
        chosen = sorted(set(int(i) % self.num_envs for i in self._indices(indices)))
        if chosen != list(range(self.num_envs)):
            raise ValueError(f"SB3VecEnv.{what}: indices {list(self._indices(indices))} name some of the "
                             f"{self.num_envs} roads, but they are one batched env; call it for all roads (indices=None)")
        return self.num_envs
