"""Parameterized action spaces: ``Tuple(Discrete(K), Tuple(Box_1, ..., Box_K))`` <-> flat tensors.

Inside the agent every option's parameters live in normalised units, one flat vector of
D = sum_k dim_k entries in [-1, 1]; ``ParamSpace.to_env`` maps them affinely onto each Box.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import gymnasium as gym
from gymnasium import spaces

EXPECTED = "Tuple(Discrete(K), Tuple(Box_1, ..., Box_K)) with one finite 1-D Box per option"


@dataclass(frozen=True)
class ParamSpace:
    num_options: int
    dims: tuple[int, ...]
    low: np.ndarray  # [D] lower bounds of the flattened Boxes
    high: np.ndarray  # [D]
    dtypes: tuple[np.dtype, ...]

    @property
    def param_dim(self) -> int:
        return int(sum(self.dims))

    @property
    def slices(self) -> list[slice]:
        ends = np.cumsum((0, *self.dims))
        return [slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:])]

    def to_env(self, params: np.ndarray) -> tuple[np.ndarray, ...]:
        """Normalised ``[B, D]`` in [-1, 1] -> one ``[B, dim_k]`` array per Box."""
        x = self.low + (np.clip(params, -1.0, 1.0) + 1.0) * 0.5 * (self.high - self.low)
        return tuple(x[:, sl].astype(dt) for sl, dt in zip(self.slices, self.dtypes))

    def to_dict(self) -> dict:
        return {"num_options": self.num_options, "dims": list(self.dims), "low": self.low.tolist(),
                "high": self.high.tolist(), "dtypes": [np.dtype(d).str for d in self.dtypes]}

    @classmethod
    def from_dict(cls, d: dict) -> "ParamSpace":
        return cls(d["num_options"], tuple(d["dims"]), np.asarray(d["low"]), np.asarray(d["high"]),
                   tuple(np.dtype(x) for x in d["dtypes"]))


def parse_action_space(space: spaces.Space) -> ParamSpace:
    """Check the layout and return its ``ParamSpace``; ``TypeError`` naming the expected layout."""
    def fail(why: str) -> None:
        raise TypeError(f"HPA-MoEC needs an action space {EXPECTED}; got {space} ({why})")

    if not isinstance(space, spaces.Tuple) or len(space.spaces) != 2:
        fail("not a 2-element Tuple")
    disc, params = space.spaces
    if not isinstance(disc, spaces.Discrete) or int(disc.start) != 0:
        fail("first element is not Discrete(K) starting at 0")
    K = int(disc.n)
    if not isinstance(params, spaces.Tuple) or len(params.spaces) != K:
        fail(f"second element is not a Tuple of {K} Boxes")
    dims, lows, highs, dtypes = [], [], [], []
    for k, box in enumerate(params.spaces):
        if not isinstance(box, spaces.Box) or len(box.shape) != 1 or box.shape[0] < 1:
            fail(f"parameter space {k} is not a 1-D Box")
        if not (np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high))):
            fail(f"parameter Box {k} has infinite bounds")
        dims.append(int(box.shape[0]))
        lows.append(box.low.astype(np.float64))
        highs.append(box.high.astype(np.float64))
        dtypes.append(box.dtype)
    return ParamSpace(K, tuple(dims), np.concatenate(lows), np.concatenate(highs), tuple(dtypes))


def declared_reward_dim(env: Any) -> int:
    """The reward length an env declares (``reward_dim``, MO-Gymnasium's attribute; found through
    wrappers with ``get_wrapper_attr``); 1 = a scalar reward."""
    try:
        dim = env.get_wrapper_attr("reward_dim") if isinstance(env, gym.Env) else getattr(env, "reward_dim", 1)
    except AttributeError:
        return 1
    return int(dim)


def declared_reward_weights(env: Any) -> tuple[float, ...] | None:
    """The omega of R_base an env declares (``reward_weights``, hpamoec's envs; found through
    wrappers with ``get_wrapper_attr``, as :func:`declared_reward_dim`); None: it declares none."""
    try:
        w = env.get_wrapper_attr("reward_weights") if isinstance(env, gym.Env) else getattr(env, "reward_weights", None)
    except AttributeError:
        return None
    return None if w is None else tuple(float(x) for x in w)


def check_one_omega(omega: Any, env_weights: Any, given: str | None = None) -> None:
    """The agent's omega and the env's ``reward.weights`` (its R_base) are one setting: ValueError
    when they differ (by more than 1e-9 an entry, or in length). ``given``: how the user set both
    (the message quotes it), else the two values."""
    a, b = [float(x) for x in omega], [float(x) for x in env_weights]
    if len(a) == len(b) and all(abs(x - y) <= 1e-9 for x, y in zip(a, b)):
        return
    said = given or f"agent omega {tuple(a)} differs from the env's reward.weights {tuple(b)}"
    raise ValueError(f"{said}; they are one setting (set one, e.g. --set omega=... or --env-set reward.weights=...)")
