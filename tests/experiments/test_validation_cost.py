"""A run shorter than one validation interval validates once, at its end, on its share of the
validation episodes (docs/experiments.md, "Validation and the best checkpoint")."""

from __future__ import annotations

import csv

import pytest
import torch

from hpamoec.cli import main
from hpamoec.experiments.evaluate import VAL_SEED, make_eval_env, run_episodes, summarize, validation_episodes

torch.set_num_threads(1)


def test_validation_episodes_are_the_runs_share_below_one_interval():
    assert validation_episodes(20, 10_000, 64) == 1  # ceil(0.128): the 64-step run
    assert validation_episodes(20, 480, 48) == 2
    assert validation_episodes(20, 480, 300) == 13  # ceil(12.5)
    assert validation_episodes(20, 480, 479) == 20  # ceil(19.96)
    assert validation_episodes(20, 480, 480) == 20 == validation_episodes(20, 480, 10_000)  # one interval or more
    assert validation_episodes(3, 1000, 1) == 1


def test_a_short_run_validates_its_share_of_the_episodes_at_its_end(tmp_path, capsys):
    """48 transitions against --eval-every 480: one validation, at step 48, on 2 of the 20
    validation episodes (said on stderr), and its val/ row is exactly those 2 episodes of the
    final networks (seeds 2,000,000 and 2,000,001), which best.pt holds."""
    from hpamoec.agents.registry import load_agent

    run = tmp_path / "run"
    assert main(["train", "--algo", "hpa-moec", "--preset", "cpu", "--steps", "48", "--num-envs", "4",
                 "--eval-every", "480", "--val-episodes", "20", "--env-set", "duration=5",
                 "--set", "learning_starts=16", "--set", "batch_size=8", "--out", str(run), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "48 transitions are fewer than --eval-every 480: the one validation, at the end, runs 2 of the 20" in err
    with open(run / "progress.csv", newline="") as fh:
        val = [r for r in csv.DictReader(fh) if r.get("val/return_base")]
    assert [int(r["step"]) for r in val] == [48] and float(val[0]["val/episodes"]) == 2
    best = torch.load(run / "checkpoints" / "best.pt", map_location="cpu", weights_only=False)
    assert best["counters"]["num_timesteps"] == 48
    agent = load_agent(run / "checkpoints" / "latest.pt", device="cpu")
    env = make_eval_env("hpa-moec", best["env_config"], 2)
    again = summarize(run_episodes(agent, env, 2, seed=VAL_SEED, method="hpa-moec", batch_invariant=False))
    assert float(val[0]["val/return_base"]) == pytest.approx(again["return_base"], rel=1e-12)
    assert float(val[0]["val/AR"]) == pytest.approx(again["AR"], rel=1e-12)
