"""hpamoec: hybrid-action, multi-objective ensemble-critic RL for highway driving.

Reference implementation of "Hybrid Action Based Reinforcement Learning for Multi-Objective
Compatible Autonomous Driving" (IEEE TNNLS 2026, method HPA-MoEC).

Layout: ``sim`` (batched traffic engine), ``control`` (guiding path and controllers), ``envs``
(the MDP), ``agents`` (HPA-MoEC and baselines), ``data`` (HighD), ``experiments`` (train,
evaluate, sweep, report), ``bench`` (benchmarks), ``cli``.
"""

__version__ = "0.1.0"


def register_envs() -> None:
    """Register ``hpamoec/Highway-v0`` (vector reward), ``hpamoec/HighwayScalar-v0`` (R_base), and the
    highway-env-engine ids ``hpamoec/HighwayEnvEngine-v0`` and ``hpamoec/PaperHighwayEnv-v0``.

    Lazy string entry points: registering imports nothing heavy.
    """
    import gymnasium as gym

    if "hpamoec/Highway-v0" not in gym.registry:
        # The vector reward would trip Gymnasium's passive checker (it expects a scalar);
        # MO-Gymnasium's mo.make disables it the same way.
        gym.register(id="hpamoec/Highway-v0", entry_point="hpamoec.envs.highway:HighwayEnv", disable_env_checker=True)
        gym.register(id="hpamoec/HighwayScalar-v0", entry_point="hpamoec.envs.wrappers:make_scalar_env")
        # The same MDP on highway-env's own road and vehicles (optional extra "highway").
        gym.register(id="hpamoec/HighwayEnvEngine-v0", entry_point="hpamoec.envs.highway_engine:make_env",
                     disable_env_checker=True)
        gym.register(id="hpamoec/PaperHighwayEnv-v0", entry_point="hpamoec.envs.highway_engine.native:PaperHighwayEnv")


register_envs()
