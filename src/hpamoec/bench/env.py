"""``hpamoec bench env``: env steps per second of our env (each action mode) vs highway-env.

Reference, measured in the same run: highway-env's ``highway-v0`` with ContinuousAction, 3 lanes,
30 vehicles, 15 Hz simulation and 1 Hz policy (one env step = 15 simulation ticks, the same as
ours). Random actions, auto-reset on episode end for both. Our env is timed as the batched
vector env at each B (roads stepped in lockstep); steps/s counts road-steps (B per call).
"""

from __future__ import annotations

import argparse
import json
import platform

import numpy as np

from hpamoec.bench import time_loop
from hpamoec.envs.config import ACTION_TYPES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 256], help="numbers of roads B to time (default: 1 256)")
    parser.add_argument("--modes", nargs="+", default=list(ACTION_TYPES), choices=ACTION_TYPES, help="action modes to time")
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement [s] (default 3)")
    parser.add_argument("--reference-seconds", type=float, default=8.0, help="wall time for highway-env [s] (default 8)")
    parser.add_argument("--no-reference", action="store_true", help="skip highway-env (no ratios)")


def highway_env_steps_per_second(seconds: float, seed: int = 0) -> float:
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers highway-v0)

    env = gym.make(
        "highway-v0",
        config={
            "action": {"type": "ContinuousAction"},
            "lanes_count": 3,
            "vehicles_count": 30,
            "simulation_frequency": 15,
            "policy_frequency": 1,
            "duration": 200,
        },
    )
    env.reset(seed=seed)
    env.action_space.seed(seed)
    rng = np.random.default_rng(seed)

    def step():
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32))
        if term or trunc:
            env.reset()

    step()  # warm-up
    calls, dt = time_loop(step, seconds)
    env.close()
    return calls / dt


def ours_steps_per_second(mode: str, num_roads: int, seconds: float, seed: int = 0) -> float:
    from hpamoec.envs.vector import HighwayVectorEnv

    env = HighwayVectorEnv(num_roads, config={"action": {"type": mode}}, seed=seed)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    samples = [env.action_space.sample() for _ in range(16)]  # sampling is not part of the env
    k = [0]

    def step():
        env.step(samples[k[0] % len(samples)])
        k[0] += 1

    for _ in range(3):  # warm-up (numba kernels are compiled / loaded from cache)
        step()
    calls, dt = time_loop(step, seconds)
    return calls * num_roads / dt


def run(args: argparse.Namespace) -> int:
    for b in args.batch:
        if b < 1:
            raise ValueError(f"--batch values must be >= 1, got {b}")
    ref = None if args.no_reference else highway_env_steps_per_second(args.reference_seconds)
    rows = []
    for mode in args.modes:
        for b in args.batch:
            sps = ours_steps_per_second(mode, b, args.seconds)
            rows.append({"mode": mode, "B": b, "steps_per_s": sps, "ratio": None if ref is None else sps / ref})
    result = {
        "benchmark": "env",
        "machine": platform.processor() or platform.machine(),
        "highway_env_steps_per_s": ref,
        "ours": rows,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print("env steps/s (one step = 1 s of driving = 15 simulation ticks)")
    if ref is not None:
        print(f"highway-env highway-v0 (ContinuousAction, 3 lanes, 30 vehicles): {ref:,.1f} steps/s")
    print(f"{'mode':<14}{'B':>6}{'steps/s':>14}{'ratio':>10}")
    for r in rows:
        ratio = "" if r["ratio"] is None else f"{r['ratio']:,.0f}x"
        print(f"{r['mode']:<14}{r['B']:>6}{r['steps_per_s']:>14,.0f}{ratio:>10}")
    return 0
