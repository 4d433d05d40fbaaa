"""``hpamoec bench predict``: the batch-invariant prediction of evaluation, road by road.

Evaluation predicts every road alone (experiments/evaluate.py, ``predict_rows``) so that an
episode's numbers do not depend on how many roads run beside it. Reference, in the same run: the
agent's ``predict`` called on one row at a time (for the SB3 baselines SB3's ``model.predict``,
which sets up eval mode, checks the input and, for SAC, builds a distribution object on every
call). Ours: the agent's ``predict_rows`` (agents/baselines.py does that set-up once per batch).
Both run on the same observations (the method's env after a few random steps) and must give the
same bits; the table says whether they did. SAC-C decides every simulation tick (3,000
decisions per 200 s test episode), so its evaluation time is mostly this prediction.
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

import numpy as np

from hpamoec.bench import add_torch_threads, time_loop

METHODS = ("sac-c", "sac-h", "dqn", "ppo-h", "hpa-moec")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS,
                        help="methods to time (default: the four SB3 baselines and HPA-MoEC)")
    parser.add_argument("--preset", default="cpu", choices=["cpu", "paper"], help="agent preset (default cpu)")
    parser.add_argument("--rows", type=int, default=256, help="observations per timed batch (default 256)")
    parser.add_argument("--seconds", type=float, default=2.0, help="wall time per measurement [s] (default 2)")
    add_torch_threads(parser)


def observations(env: Any, rows: int, seed: int = 0) -> np.ndarray:
    """``rows`` observations of ``env`` (a vector env): its roads stepped at random, every step's kept."""
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    while sum(len(o) for o in out) < rows:
        obs, *_ = env.step(env.action_space.sample())
        out.append(obs)
    return np.concatenate(out)[:rows].astype(np.float32)


def _rate(fn: Any, seconds: float) -> float:
    """Calls of ``fn`` per second over at least ``seconds`` (one untimed call first)."""
    fn()
    calls, dt = time_loop(fn, seconds, min_calls=1)
    return calls / dt


def time_method(method: str, preset: str, rows: int, seconds: float) -> dict[str, Any]:
    from hpamoec.agents.methods import env_config_for
    from hpamoec.agents.registry import make_agent
    from hpamoec.agents.runloop import predict_each_row
    from hpamoec.envs import HighwayVectorEnv

    env = HighwayVectorEnv(16, config=env_config_for(method), seed=0)
    obs = observations(env, rows)
    agent = make_agent(method, env, preset=preset, config_overrides={"device": "cpu"})
    ref = predict_each_row(agent.predict, obs)
    ours = agent.predict_rows(obs)
    same = all(np.array_equal(a, b) for a, b in zip(_leaves(ref), _leaves(ours)))
    ref_rate = _rate(lambda: predict_each_row(agent.predict, obs), seconds)
    our_rate = _rate(lambda: agent.predict_rows(obs), seconds)
    return {"method": method, "preset": preset, "rows": rows, "identical": bool(same),
            "reference_us_per_row": 1e6 / (ref_rate * rows), "ours_us_per_row": 1e6 / (our_rate * rows),
            "ratio": our_rate / ref_rate}


def _leaves(action: Any) -> list[np.ndarray]:
    return [np.asarray(a) for a in action] if isinstance(action, tuple) else [np.asarray(action)]


def run(args: argparse.Namespace) -> int:
    import torch

    from hpamoec.bench.train import machine

    if args.rows < 1 or args.seconds <= 0:
        raise ValueError("--rows takes an integer >= 1 and --seconds a positive time")
    torch.set_num_threads(args.torch_threads)
    facts = machine("cpu")
    rows = [time_method(m, args.preset, args.rows, args.seconds) for m in args.methods]
    facts["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps({"rows": rows, **facts}))
        return 0 if all(r["identical"] for r in rows) else 1
    print(f"batch-invariant prediction, {args.rows} observations, preset {args.preset}, "
          f"{facts['torch_threads']} torch thread(s), {facts['cpus']} CPUs, load {facts['load_average']} -> "
          f"{facts['load_average_end']}")
    print("| method | predict row by row [us/row] | predict_rows [us/row] | ratio | same actions |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['method']} | {r['reference_us_per_row']:,.0f} | {r['ours_us_per_row']:,.0f} | "
              f"{r['ratio']:.2f}x | {'yes' if r['identical'] else 'NO'} |")
    return 0 if all(r["identical"] for r in rows) else 1
