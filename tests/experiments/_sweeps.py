"""Hand-made sweep folders for the report's statistics (test_report_stats.py, test_compare.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd


def write_eval_csv(path: Path, method: str, episodes: int, ar: np.ndarray, cr: np.ndarray) -> None:
    """An evaluation CSV and its JSON as the evaluator writes them: AR and the collisions given,
    AS = 10 AR, the other metrics constant."""
    path.parent.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame({"method": method, "seed": 1_000_000 + np.arange(episodes), "episode": np.arange(episodes),
                       "collision": cr, "offroad": 0.0, "steps": 200.0, "AR": ar, "AS": 10.0 * ar, "NL": 2.0,
                       "VS": 0.001, "VA": 1.0, "CR_episode": 100.0 * cr})
    df.to_csv(path, index=False)
    path.with_suffix(".json").write_text(json.dumps({"episodes": episodes}))


def make_stats_sweep(out: Path) -> Path:
    """hpa-moec and sac-h x seeds 0-2 (200 final episodes, milestones 20 and 50 of 100 episodes)
    and the rule driver, in ``out``. HPA-MoEC's AR is 0.1 above SAC-H's on every seed; it crashes
    more (20 % against 10 % of episodes). Every run is finished (done.json at the budget, every
    test written), as `hpamoec status` sees it."""
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"methods": ["hpa-moec", "sac-h", "rule"], "seeds": [0, 1, 2],
                                                "steps": 100, "episodes": 200, "eval_at": [20, 50],
                                                "eval_at_episodes": 100, "scenarios": ["sim"],
                                                "eval_seed": 1_000_000}))
    rng = np.random.default_rng(0)
    for method, base in (("hpa-moec", 0.9), ("sac-h", 0.8)):
        for seed in range(3):
            run = out / method / f"seed{seed}"
            ar = base + 0.01 * seed + 0.001 * rng.standard_normal(200)
            cr = (rng.random(200) < (0.2 if method == "hpa-moec" else 0.1)).astype(float)
            write_eval_csv(run / "eval" / "sim.csv", method, 200, ar, cr)
            (run / "done.json").write_text(json.dumps({"num_timesteps": 100}))
            for m, shift in ((20, -0.2), (50, -0.1)):
                write_eval_csv(run / "eval" / "steps" / f"sim_{m:08d}.csv", method, 100, ar[:100] + shift, cr[:100])
            pd.DataFrame({"step": [10, 20, 30], "return_base": [1.0 + seed, 2.0, 3.0 + (method == "hpa-moec")],
                          "collision": 0.0, "offroad": 0.0}).to_csv(run / "episodes.csv", index=False)
    write_eval_csv(out / "rule" / "seed0" / "eval" / "sim.csv", "rule", 200, np.full(200, 0.95), np.zeros(200))
    return out
