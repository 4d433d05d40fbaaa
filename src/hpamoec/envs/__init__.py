"""The paper's MDP as Gymnasium environments: observation, action modes, rewards, metrics.

Importing ``hpamoec`` registers ``hpamoec/Highway-v0`` (vector reward ``[R_safe, R_gen]``) and
``hpamoec/HighwayScalar-v0`` (``R_base``). Names below are imported lazily so that the light
modules (rewards, metrics, config) load without the simulator.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "ACTION_TYPES": "config", "default_config": "config", "resolve_config": "config",
    "HighwayMDP": "core", "HighwayEnv": "highway", "HighwayVectorEnv": "vector",
    "ScalarizeReward": "wrappers", "ScalarizeVectorReward": "wrappers", "SB3VecEnv": "sb3",
}
__all__ = sorted(_LAZY) + ["make_vector_env"]


def make_vector_env(num_envs: int, config: dict | None = None, seed: int | None = None, scalar: bool = False):
    """B roads in one process; ``scalar=True`` wraps the rewards into R_base."""
    from .vector import HighwayVectorEnv
    from .wrappers import ScalarizeVectorReward

    env = HighwayVectorEnv(num_envs, config=config, seed=seed)
    return ScalarizeVectorReward(env) if scalar else env


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
