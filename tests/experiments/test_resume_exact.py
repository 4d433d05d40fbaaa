"""Exact resume through the CLI on the real driving env (docs/experiments.md, "Resumability").

A run is killed with SIGKILL right after its checkpoint at step C (the test hook
``HPAMOEC_TEST_KILL_AFTER_CHECKPOINT`` of hpamoec.utils.runlog: the process kills itself, so the
point is reproducible), then ``hpamoec train --resume`` continues it in a fresh process. Its
progress.csv, episodes.csv and final weights must equal an uninterrupted run's. Before the
traffic sources pickled their state explicitly (hpamoec.sim.source.ViewState) the resumed env's
observations froze: no episode was logged after the resume and the weights differed.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch

from hpamoec.utils.runlog import KILL_AFTER_CHECKPOINT

STEPS, EVERY = 480, 240
TINY = ["--preset", "cpu", "--steps", str(STEPS), "--num-envs", "4", "--seed", "3",
        "--checkpoint-every", str(EVERY), "--set", "log_interval=40", "--no-progress"]
OFF_POLICY = ["--set", "learning_starts=64", "--set", "batch_size=32"]  # updates well before the cut
SIZES = {"hpa-moec": OFF_POLICY, "sac-h": OFF_POLICY, "dqn": OFF_POLICY,
         "ppo-h": ["--set", "rollout_steps=30", "--set", "batch_size=40"]}  # 4 rollouts, one across the cut
WALL_CLOCK = {"train/steps_per_second"}  # the only column that measures time, not training


def _cli(args: list[str], kill_at: int | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop(KILL_AFTER_CHECKPOINT, None)
    if kill_at is not None:
        env[KILL_AFTER_CHECKPOINT] = str(kill_at)
    return subprocess.run([sys.executable, "-m", "hpamoec.cli", *args], env=env, capture_output=True, text=True,
                          timeout=600)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in WALL_CLOCK} for row in csv.DictReader(fh)]


def _weights(ckpt_path: Path) -> dict[str, torch.Tensor]:
    """Every network tensor of a run's checkpoint (HPA-MoEC's state dicts, or the SB3 zip's policy)."""
    ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
    if "model_zip" in ckpt:
        with zipfile.ZipFile(io.BytesIO(ckpt["model_zip"])) as z:
            policy = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=False)
        return {f"policy.{k}": v for k, v in policy.items()}
    return {f"{net}.{k}": v for net in ("actor", "critic", "actor_target", "critic_target")
            for k, v in ckpt[net].items()}


def _assert_same_run(a: Path, b: Path) -> None:
    for name in ("progress.csv", "episodes.csv"):
        ra, rb = _rows(a / name), _rows(b / name)
        assert len(ra) == len(rb) and len(ra) > 0, name
        assert ra == rb, name
    steps = [int(r["step"]) for r in _rows(a / "episodes.csv")]
    assert max(steps) > EVERY  # episodes were logged after the resume point
    wa, wb = _weights(a / "checkpoints" / "latest.pt"), _weights(b / "checkpoints" / "latest.pt")
    assert wa.keys() == wb.keys() and wa
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


@pytest.mark.slow
@pytest.mark.parametrize("method", sorted(SIZES))
def test_train_killed_after_a_checkpoint_resumes_exactly(tmp_path, method):
    """hpa-moec, sac-h: the env views (ViewState); dqn: the SB3 action space's generator, which
    SB3's load re-seeds (epsilon-greedy actions); ppo-h: SB3's train/ values pending at the cut."""
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    args = ["train", "--algo", method, *TINY, *SIZES[method]]
    done = _cli([*args, "--out", str(whole)])
    assert done.returncode == 0, done.stderr
    cut = _cli([*args, "--out", str(killed)], kill_at=EVERY)
    assert cut.returncode == -signal.SIGKILL, cut.stderr
    kept = [int(p.stem.split("_")[1]) for p in (killed / "checkpoints").glob("step_*.pt")]
    assert len(kept) == 1 and EVERY <= kept[0] < STEPS  # killed right after its first checkpoint
    resumed = _cli(["train", "--resume", "--out", str(killed), "--no-progress"])
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_run(whole, killed)


@pytest.mark.slow
def test_sweep_interrupted_mid_run_resumes_exactly(tmp_path):
    args = ["sweep", "--methods", "hpa-moec", "--seeds", "3", "--steps", str(STEPS), "--num-envs", "4",
            "--preset", "cpu", "--checkpoint-every", str(EVERY), "--set", "log_interval=40",
            "--set", "learning_starts=64", "--set", "batch_size=32", "--episodes", "2", "--eval-num-envs", "2",
            "--env-set", "duration=8", "--workers", "1"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    done = _cli([*args, "--out", str(whole)])
    assert done.returncode == 0, done.stdout + done.stderr
    first = _cli([*args, "--out", str(cut)], kill_at=EVERY)  # the run's worker dies after checkpoint EVERY
    assert first.returncode != 0 and "failed" in first.stderr
    run = cut / "hpa-moec" / "seed3"
    assert not (run / "eval").exists() and (run / "checkpoints" / "latest.pt").exists()
    again = _cli([*args, "--out", str(cut)])
    assert again.returncode == 0, again.stdout + again.stderr
    assert "resuming from checkpoints/latest.pt" in (run / "train.log").read_text()
    _assert_same_run(whole / "hpa-moec" / "seed3", run)
    assert (whole / "hpa-moec" / "seed3" / "eval" / "sim.csv").read_text() == (run / "eval" / "sim.csv").read_text()


@pytest.mark.slow
def test_validation_and_best_checkpoint_resume_exactly(tmp_path):
    """Validation on (every 160 transitions, 2 episodes): killed after the checkpoint at 240 (one
    validation before it, two after), the resumed run's logs, val/ rows and best.pt equal an
    uninterrupted run's: the best-so-far and the next validation step are in the checkpoint."""
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    args = ["train", "--algo", "hpa-moec", *TINY, *OFF_POLICY, "--eval-every", "160", "--val-episodes", "2",
            "--env-set", "duration=30"]
    done = _cli([*args, "--out", str(whole)])
    assert done.returncode == 0, done.stderr
    assert _cli([*args, "--out", str(killed)], kill_at=EVERY).returncode == -signal.SIGKILL
    resumed = _cli(["train", "--resume", "--out", str(killed), "--no-progress"])
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_run(whole, killed)
    val = [r for r in _rows(whole / "progress.csv") if r.get("val/return_base")]
    assert [int(r["step"]) for r in val] == [160, 320, 480]
    scores = [float(r["val/return_base"]) for r in val]
    best = max(range(3), key=lambda i: (scores[i], -i))  # the first of the highest
    assert float(val[-1]["val/best_step"]) == [160, 320, 480][best]
    assert float(val[-1]["val/best_return_base"]) == pytest.approx(scores[best])
    ba, bb = (torch.load(d / "checkpoints" / "best.pt", map_location="cpu", weights_only=False) for d in (whole, killed))
    assert ba["counters"]["num_timesteps"] == [160, 320, 480][best] == bb["counters"]["num_timesteps"]
    for net in ("actor", "critic"):
        assert all(torch.equal(ba[net][k], bb[net][k]) for k in ba[net])
