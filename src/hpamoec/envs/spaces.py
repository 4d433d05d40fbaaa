"""The spaces the single env and the vector env share: the 42-number observation, the reward
space of ``[R_safe, R_gen]`` and the objectives' names (the action space is the action mode's)."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

from .observation import OBS_DIM
from .rewards import reward_ranges

OBJECTIVE_NAMES = ("safe", "gen")


def reward_space_for(cfg: Mapping[str, Any]) -> spaces.Box:
    """The attainable bounds of [R_safe, R_gen]: [0, 1] each by default (normalised), else raw."""
    rng = reward_ranges(cfg["action"]["acc_max"], cfg["reward"]["normalize"])
    return spaces.Box(rng[:, 0].astype(np.float32), rng[:, 1].astype(np.float32), dtype=np.float32)


def observation_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (OBS_DIM,), dtype=np.float32)
