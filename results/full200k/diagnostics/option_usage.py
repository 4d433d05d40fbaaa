"""Post-hoc diagnostic of docs/results.md ("What we observed"): which option and parameters each
HPA-family run chooses on the first 16 test episodes (60 decisions each), at its step checkpoints
of 20k, 50k, 100k and 150k transitions and its final one.

Needs the run folders with their checkpoints (runs/full200k, not exported):
    python results/full200k/diagnostics/option_usage.py runs/full200k results/full200k/diagnostics/option_usage.csv
A third argument, the runs' final step count (default 200000), serves shorter sweeps (the step
checkpoints below it, then latest.pt). :func:`checkpoint_table` is shared with critic_saturation.py.
"""
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from hpamoec.agents.registry import load_agent
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED, make_eval_env

METHODS = ("hpa-moec", "hpa-mo", "hpa", "da-mo", "hpa-moec-no-eu")
ROADS, DECISIONS = 16, 60


STEPS = (20_000, 50_000, 100_000, 150_000)  # step checkpoints read below the final one


def usage(run: Path, method: str, checkpoint: str) -> dict:
    env_config = json.loads((run / "eval" / "sim.json").read_text())["env_config"]
    agent = load_agent(run / "checkpoints" / checkpoint, run_dir=run)
    env = make_eval_env(method, env_config, ROADS)
    obs, _ = env.reset(seed=[DEFAULT_EVAL_SEED + k for k in range(ROADS)])
    options, params = [], []
    for _ in range(DECISIONS):  # roads whose episode ended restart unseeded: a sample of states, not a test
        (o, boxes), _ = agent.predict(obs, deterministic=True)
        o = np.asarray(o)
        chosen = np.stack([np.asarray(boxes[k]) for k in range(len(boxes))], axis=1)[np.arange(ROADS), o]
        options.append(o)
        params.append(chosen)
        obs, *_ = env.step((o, boxes))
    o, p = np.concatenate(options), np.concatenate(params)
    share = np.bincount(o, minlength=3) / len(o)
    row = {"share_LLC": share[0], "share_LK": share[1], "share_RLC": share[2], "top_option_share": share.max()}
    names = ("a_l", "a_acc") if p.shape[1] == 2 else ("a_acc",)
    for j, name in enumerate(names):
        row[f"{name}_mean"], row[f"{name}_std"] = float(p[:, j].mean()), float(p[:, j].std())
    return row


def checkpoint_table(runs_dir: str, out: str, measure, final: str = "200000") -> None:
    """``measure(run, method, checkpoint) -> dict`` for seeds 0-2 of every method in ``runs_dir``
    at each checkpoint, one row each, written to ``out`` (CSV) and printed."""
    checkpoints = {**{s: f"step_{s:08d}.pt" for s in STEPS if s < int(final)}, int(final): "latest.pt"}
    rows = []
    for method in METHODS:
        for run in sorted(Path(runs_dir, method).glob("seed[0-2]")):  # the seeds of docs/results.md
            for step, checkpoint in checkpoints.items():
                rows.append({"method": method, "seed": int(run.name[4:]), "step": step,
                             **measure(run, method, checkpoint)})
    pd.DataFrame(rows).to_csv(out, index=False, float_format="%.4g")
    print(pd.DataFrame(rows).round(3).to_string(index=False))


if __name__ == "__main__":
    checkpoint_table(*sys.argv[1:3], usage, *sys.argv[3:4])
