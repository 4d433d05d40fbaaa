"""The paper's MDP on highway-env itself (docs/engines.md).

Two faces:

- **our MDP on highway-env's traffic**: :class:`HighwayEnvTraffic` is a traffic source with
  :class:`hpamoec.sim.TrafficSim`'s API whose roads are highway-env ``Road`` s; every action mode,
  reward and metric of :mod:`hpamoec.envs` runs on it unchanged::

      from hpamoec.envs.highway_engine import make_env, make_vector_env
      env = make_env({"action": {"type": "hybrid"}}, seed=0)        # a HighwayEnv (vector reward)
      venv = make_vector_env(4, {"action": {"type": "meta"}}, seed=0)   # a HighwayVectorEnv
      env = gym.make("hpamoec/HighwayEnvEngine-v0")                 # after register()

- **highway-env-native classes** (:mod:`.native`, imported on first use): the hybrid
  parameterized ``ActionType``, the 42-number ``ObservationType`` and ``PaperHighwayEnv`` (a
  ``highway_env.envs.HighwayEnv`` with the paper's scenario, action, observation and rewards).
"""

from __future__ import annotations

import importlib
from typing import Any, Mapping

from hpamoec.utils.config import replace_checked

from .config import HighwayEngineConfig
from .traffic import HighwayEnvTraffic

ENV_ID = "hpamoec/HighwayEnvEngine-v0"
NATIVE_ENV_ID = "hpamoec/PaperHighwayEnv-v0"

_NATIVE = ("GuidedVehicle", "HybridParameterizedAction", "PaperStateObservation", "PaperHighwayEnv",
           "use_hpamoec_types", "ACTION_TYPE_NAME", "OBSERVATION_TYPE_NAME")
__all__ = ["HighwayEngineConfig", "HighwayEnvTraffic", "engine_config_from", "make_env", "make_vector_env",
           "register", "ENV_ID", "NATIVE_ENV_ID", *_NATIVE]


def engine_config_from(cfg: Mapping[str, Any], engine: Mapping[str, Any] | None = None) -> HighwayEngineConfig:
    """The engine config for a resolved env config: its scenario (``sim_config_from``, the same
    SimConfig our simulator would get), its ``duration``, and ``engine`` overrides of
    :class:`HighwayEngineConfig`'s other fields."""
    from hpamoec.envs.core import sim_config_from

    over = dict(engine or {})
    if "scenario" in over:
        raise ValueError("engine: the scenario comes from the env config (lanes_count, vc_ratio, sim, ...), "
                         "not from engine={'scenario': ...}")
    over.setdefault("duration", float(cfg["duration"]))
    over["scenario"] = sim_config_from(cfg)
    return replace_checked(HighwayEngineConfig(), over)


def make_vector_env(num_envs: int, config: dict | None = None, seed: int | None = None,
                    engine: Mapping[str, Any] | None = None):
    """``HighwayVectorEnv(num_envs, config, seed)`` on highway-env roads (same signature, so the
    CLI's ``--engine highway-env`` is one line); ``engine``: :class:`HighwayEngineConfig` overrides."""
    from hpamoec.envs.config import resolve_config
    from hpamoec.envs.vector import HighwayVectorEnv

    cfg = resolve_config(config)
    traffic = HighwayEnvTraffic(engine_config_from(cfg, engine), num_roads=num_envs, seed=seed)
    return HighwayVectorEnv(num_envs, config=config, seed=seed, traffic=traffic)


def make_env(config: dict | None = None, seed: int | None = None, render_mode: str | None = None,
             engine: Mapping[str, Any] | None = None):
    """``hpamoec.envs.HighwayEnv`` (one road, vector reward) on a highway-env road; the entry
    point of ``hpamoec/HighwayEnvEngine-v0``."""
    from hpamoec.envs.config import resolve_config
    from hpamoec.envs.highway import HighwayEnv

    cfg = resolve_config(config)
    traffic = HighwayEnvTraffic(engine_config_from(cfg, engine), num_roads=1, seed=seed)
    return HighwayEnv(config=config, render_mode=render_mode, traffic=traffic)


def register() -> None:
    """Register ``hpamoec/HighwayEnvEngine-v0`` and ``hpamoec/PaperHighwayEnv-v0`` (``import hpamoec``
    already does: one registration table, :func:`hpamoec.register_envs`)."""
    from hpamoec import register_envs

    register_envs()


def __getattr__(name: str):
    if name in _NATIVE:
        return getattr(importlib.import_module(".native", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
