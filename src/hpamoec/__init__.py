"""hpamoec: hybrid-action, multi-objective ensemble-critic RL for highway driving.

Reference implementation of "Hybrid Action Based Reinforcement Learning for Multi-Objective
Compatible Autonomous Driving" (IEEE TNNLS 2026, method HPA-MoEC).

Layout: ``sim`` (batched traffic engine), ``control`` (guiding path and controllers), ``envs``
(the MDP), ``agents`` (HPA-MoEC and baselines), ``data`` (HighD), ``experiments`` (train,
evaluate, sweep, report), ``bench`` (benchmarks), ``cli``.
"""

__version__ = "0.1.0"
