"""Post-hoc diagnostic of docs/results.md ("What we observed"): which option and parameters each
HPA-family run chooses on the first 16 test episodes (60 decisions each), at its step checkpoints
of 20k, 50k, 100k and 150k transitions and its final one.

Needs the run folders with their checkpoints (runs/full200k, not exported):
    python results/full200k/diagnostics/option_usage.py runs/full200k results/full200k/diagnostics/option_usage.csv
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


CHECKPOINTS = {20_000: "step_00020000.pt", 50_000: "step_00050000.pt", 100_000: "step_00100000.pt",
               150_000: "step_00150000.pt", 200_000: "latest.pt"}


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


def main(runs_dir: str, out: str) -> None:
    rows = []
    for method in METHODS:
        for run in sorted(Path(runs_dir, method).glob("seed[0-2]")):
            for step, checkpoint in CHECKPOINTS.items():
                rows.append({"method": method, "seed": int(run.name[4:]), "step": step,
                             **usage(run, method, checkpoint)})
    pd.DataFrame(rows).to_csv(out, index=False, float_format="%.4g")
    print(pd.DataFrame(rows).round(3).to_string(index=False))


if __name__ == "__main__":
    main(*sys.argv[1:3])
