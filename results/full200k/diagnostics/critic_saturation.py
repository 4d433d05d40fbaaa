"""Post-hoc diagnostic of docs/results.md ("What we observed"): how saturated the HPA family's
critics are along training. For each run's checkpoints at 20k, 50k, 100k, 150k and 200k, on the
states of its first 16 test episodes (30 greedy decisions each):
  - w0_abs_mean: mean |weight| of the critics' first layer (at initialisation about 0.07);
  - saturated: share of first-layer tanh pre-activations with |z| > 3 (tanh' < 0.01);
  - constant_units: share of first-layer units saturated on the same side for every input;
  - q_state_std: std over states of Q_all(s, o, mu(s)_o), averaged over the options.
Needs the run folders with their checkpoints (runs/full200k, not exported):
    python results/full200k/diagnostics/critic_saturation.py runs/full200k results/full200k/diagnostics/critic_saturation.csv
A third argument, the runs' final step count (default 200000), serves shorter sweeps (the step
checkpoints below it, then latest.pt); only the methods present in the folder are read.
"""
import json
import sys
from pathlib import Path

import numpy as np
import torch

from hpamoec.agents import core
from hpamoec.agents.registry import load_agent
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED, make_eval_env

from option_usage import checkpoint_table  # the same loop over methods, seeds 0-2 and checkpoints

ROADS, DECISIONS, SATURATED = 16, 30, 3.0


def saturation(run: Path, method: str, checkpoint: str) -> dict:
    env_config = json.loads((run / "eval" / "sim.json").read_text())["env_config"]
    agent = load_agent(run / "checkpoints" / checkpoint, run_dir=run)
    env = make_eval_env(method, env_config, ROADS)
    obs, _ = env.reset(seed=[DEFAULT_EVAL_SEED + k for k in range(ROADS)])
    states = []
    for _ in range(DECISIONS):
        states.append(obs.copy())
        action, _ = agent.predict(obs, deterministic=True)
        obs, *_ = env.step(action)
    s = torch.as_tensor(np.concatenate(states), dtype=torch.float32)
    critic = agent.critic
    with torch.no_grad():
        mu = agent.actor(s)
        K, B = critic.num_options, len(s)
        x = torch.cat([s.unsqueeze(0).expand(K, B, -1), mu.unsqueeze(0) * critic.mask.unsqueeze(1)], dim=-1)
        w0, b0 = critic.net.layer_params(True)[0]
        z = torch.matmul(x.reshape(K * B, -1), w0) + b0  # [E, K*B, H]: every critic's first layer
        q = core.q_all(critic.q_all_options(s, mu), agent.omega).numpy()  # [B, K]
    constant = ((z > SATURATED).all(dim=1) | (z < -SATURATED).all(dim=1)).float().mean()
    return {"w0_abs_mean": float(w0.abs().mean()), "saturated": float((z.abs() > SATURATED).float().mean()),
            "constant_units": float(constant), "q_state_std": float(q.std(axis=0).mean()), "q_mean": float(q.mean())}


if __name__ == "__main__":
    checkpoint_table(*sys.argv[1:3], saturation, *sys.argv[3:4])
