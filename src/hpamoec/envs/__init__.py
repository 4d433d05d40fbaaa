"""The paper's MDP as Gymnasium environments: observation, action modes, rewards, metrics.

Importing ``hpamoec`` registers ``hpamoec/Highway-v0`` (vector reward ``[R_safe, R_gen]``) and
``hpamoec/HighwayScalar-v0`` (``R_base``). Names below are imported lazily so that the light
modules (rewards, metrics, config) load without the simulator.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "ACTION_TYPES": "config", "default_config": "config", "resolve_config": "config",
    "HighwayMDP": "core", "mdp_core": "core", "HighwayEnv": "highway", "HighwayVectorEnv": "vector",
    "ScalarizeReward": "wrappers", "ScalarizeVectorReward": "wrappers", "SB3VecEnv": "sb3",
}
__all__ = sorted(_LAZY) + ["ENGINES", "make_vector_env"]

# The traffic engines the same MDP runs on (docs/engines.md): "ours" is hpamoec.sim.TrafficSim, the
# batched Numba simulator (the value every saved run's config.json holds as train.engine);
# "highway-env" is the third-party highway_env package, driven through hpamoec.envs.highway_engine.
ENGINES = ("ours", "highway-env")


def make_vector_env(num_envs: int, config: dict | None = None, seed: int | None = None, scalar: bool = False,
                    engine: str = "ours"):
    """B roads of the MDP on ``engine`` (our batched simulator, or highway-env's own road);
    ``scalar=True`` wraps the rewards into R_base."""
    from .wrappers import ScalarizeVectorReward

    if engine == "ours":
        from .vector import HighwayVectorEnv

        env = HighwayVectorEnv(num_envs, config=config, seed=seed)
    elif engine == "highway-env":
        from .highway_engine import make_vector_env as make_highway_env

        env = make_highway_env(num_envs, config=config, seed=seed)
    else:
        raise ValueError(f"unknown engine {engine!r}; expected one of {ENGINES}")
    return ScalarizeVectorReward(env) if scalar else env


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
