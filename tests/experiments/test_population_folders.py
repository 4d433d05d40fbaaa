"""Population runs (experiments/train.py train_population / resume_population, sweep run_group)
get the run-folder ownership of single runs (utils/runlog.py, docs/experiments.md "Run folders
are owned"): every member's folder claimed for the whole population run, stale logs refused
unless overwritten, the env config stored in each member's checkpoints, Ctrl-C as one
TrainingInterrupted naming every member, and a sweep's population task restarting clean through
overwrite and re-running failed seeds with --retry-failed.

Tiny settings (hpa-moec, 16-48 transitions on 2 roads, 5 s episodes): plumbing, not learning.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import torch

from _cli import diverging, one_line_error
from hpamoec.cli import build_parser, main

OVER = {"hidden_sizes": "8", "batch_size": "8", "buffer_size": "64", "learning_starts": "8", "num_critics": "2",
        "num_candidates": "2", "log_interval": "8"}
TINY = ["--num-envs", "2", "--episodes", "2", "--env-set", "duration=5", "--eval-num-envs", "2",
        "--set", "hidden_sizes=8", "--set", "batch_size=8", "--set", "buffer_size=64", "--set", "learning_starts=8",
        "--set", "num_critics=2", "--set", "num_candidates=2", "--set", "log_interval=8", "--device", "cpu",
        "--workers", "1"]


def _train_pop(dirs, steps=32, **kw):
    from hpamoec.experiments.train import train_population

    return train_population("hpa-moec", list(range(len(dirs))), dirs, preset="cpu", steps=steps, num_envs=2,
                            overrides=OVER, env_overrides={"duration": 5, "lane_width": 3.5}, device="cpu", **kw)


class Killed(Exception):
    pass


def die_at(step):
    """A callback that kills the population (member 0 first) once a member reaches ``step``."""
    def die(member):
        if member.num_timesteps >= step:
            raise Killed
    return die


def test_population_claims_every_member_folder_and_stores_the_env(tmp_path):
    """While the population trains, this process holds every member's folder (marker written);
    after it, none; each member's checkpoint stores the env it trained on, which evaluation uses
    when config.json is gone."""
    from hpamoec.agents.registry import run_env_config
    from hpamoec.utils.runlog import RUN_MARKER, holds_run_dir

    dirs = [tmp_path / "seed0", tmp_path / "seed1"]
    seen = []

    def check(member):
        seen.append(all(holds_run_dir(d) for d in dirs))

    pop, out = _train_pop(dirs, steps=16, checkpoint_every=8, callback=check)
    assert out == dirs and pop.num_timesteps == 16
    assert seen and all(seen)  # every vector step of every member ran with both folders claimed
    assert not any(holds_run_dir(d) for d in dirs)
    for d in dirs:
        assert (d / RUN_MARKER).is_file()
        ckpt = torch.load(d / "checkpoints" / "latest.pt", map_location="cpu", weights_only=False)
        assert ckpt["env_config"]["lane_width"] == 3.5 and ckpt["env_config"]["duration"] == 5
        (d / "config.json").unlink()
        env, note = run_env_config(d / "checkpoints" / "latest.pt")
        assert env["lane_width"] == 3.5 and "config.json" in note


def test_population_refuses_stale_logs_then_overwrites(tmp_path):
    """A population killed before its first checkpoint leaves rows in both folders; a new
    population there is refused (naming the folder, nothing written into either), overwrite=True
    clears them and each step is logged once. One folder given for two members is refused."""
    dirs = [tmp_path / "seed0", tmp_path / "seed1"]

    with pytest.raises(Killed):
        _train_pop(dirs, steps=48, checkpoint_every=0, callback=die_at(24))
    # member 0's callback stopped the step at 24 before member 1 logged it
    for d, rows in zip(dirs, ([8, 16, 24], [8, 16])):
        assert not (d / "checkpoints" / "latest.pt").exists()
        assert list(pd.read_csv(d / "progress.csv")["step"]) == rows
    before = (dirs[0] / "config.json").read_text()
    with pytest.raises(ValueError, match="stopped before its first checkpoint") as exc:
        _train_pop(dirs)
    assert str(dirs[0]) in str(exc.value)
    assert (dirs[0] / "config.json").read_text() == before
    for d, rows in zip(dirs, ([8, 16, 24], [8, 16])):
        assert list(pd.read_csv(d / "progress.csv")["step"]) == rows  # untouched by the refusal
    _train_pop(dirs, overwrite=True)
    for d in dirs:
        assert list(pd.read_csv(d / "progress.csv")["step"]) == [8, 16, 24, 32]
    with pytest.raises(ValueError, match="given for two population members"):
        _train_pop([tmp_path / "x", tmp_path / "y" / ".." / "x"])
    assert not (tmp_path / "x").exists()


def test_ctrl_c_in_a_population_names_every_member(tmp_path):
    """KeyboardInterrupt mid-population: one TrainingInterrupted whose line names each member's
    folder with its own next step (resume from a checkpoint); the folders are released and a
    resume_population finishes both."""
    from hpamoec.experiments.train import TrainingInterrupted, resume_population
    from hpamoec.utils.runlog import holds_run_dir

    dirs = [tmp_path / "seed0", tmp_path / "seed1"]

    def ctrl_c(member):
        if member.num_timesteps >= 24:
            raise KeyboardInterrupt

    with pytest.raises(TrainingInterrupted) as exc:
        _train_pop(dirs, steps=48, checkpoint_every=16, callback=ctrl_c)
    e = exc.value
    assert e.step == 24 and e.run_dir == dirs[0] and e.checkpoint_step == 16
    assert e.members == [(dirs[0], 16), (dirs[1], 16)]
    msg = str(e)
    assert "\n" not in msg and msg.startswith("interrupted at step 24 (a population of 2 runs)")
    for d in dirs:
        assert f"resume with hpamoec train --resume --out {d} (the last checkpoint (step 16) is intact)" in msg
    assert not any(holds_run_dir(d) for d in dirs)
    pop, _ = resume_population(dirs, steps=48)
    assert pop.num_timesteps == 48
    for d in dirs:
        steps = pd.read_csv(d / "progress.csv")["step"]
        assert steps.is_unique and list(steps) == [8, 16, 24, 32, 40, 48]


def test_sweep_flags_reach_the_config_together():
    from hpamoec.experiments.sweep import SweepConfig

    args = build_parser().parse_args(["sweep", "--out", "x", "--steps", "8", "--retry-failed",
                                     "--one-process-per-run"])
    cfg = SweepConfig.from_args(args)
    assert cfg.retry_failed and cfg.one_process_per_run
    cfg = SweepConfig.from_args(build_parser().parse_args(["sweep", "--out", "x", "--steps", "8"]))
    assert not cfg.retry_failed and not cfg.one_process_per_run


def test_retry_failed_reruns_a_failed_population(tmp_path, capsys):
    """Two seeds fail as one population task (training diverges at its first update, which only
    the update sees: check_finite stops it; _cli.diverging), both listed; --retry-failed with the corrected
    --set re-runs them from scratch as one population; finished, a change is refused again."""
    out = tmp_path / "s"
    base = ["sweep", "--methods", "hpa-moec", "--seeds", "0-1", "--steps", "16", "--out", str(out), *diverging(TINY)]
    assert main([*base, "--set", "init_scale=10"]) == 1
    cap = capsys.readouterr()
    assert "2 runs on local in 1 processes" in cap.out and "2 of 2 runs failed" in cap.err
    for s in (0, 1):
        run = out / "hpa-moec" / f"seed{s}"
        assert "non-finite critic loss" in (run / "train.log").read_text() and not (run / "done.json").exists()
    assert main([*base, "--set", "init_scale=0.1"]) == 2
    one_line_error(capsys, "holds a sweep with other settings", "--retry-failed")
    assert main([*base, "--set", "init_scale=0.1", "--retry-failed"]) == 0
    cap = capsys.readouterr().out
    assert "hpa-moec/seed0 starts over" in cap and "2 runs on local in 1 processes" in cap
    for s in (0, 1):
        run = out / "hpa-moec" / f"seed{s}"
        assert json.loads((run / "done.json").read_text())["how"] == "trained"
        assert json.loads((run / "config.json").read_text())["agent"]["init_scale"] == 0.1
        assert "as one population of 2" in (run / "train.log").read_text()
        assert list(pd.read_csv(run / "progress.csv")["step"]) == [8, 16]
        assert len(pd.read_csv(run / "eval" / "sim.csv")) == 2
    assert main([*base, "--set", "init_scale=0.2", "--retry-failed"]) == 2
    one_line_error(capsys, "finished under its settings", "hpa-moec/seed0")


def test_sweep_population_restarts_folders_with_stale_logs_clean(tmp_path, capsys):
    """Seeds whose population died before its first checkpoint (stale rows, no checkpoint): the
    sweep's population task starts them over through overwrite (no duplicated steps)."""
    out = tmp_path / "s"
    base = ["sweep", "--methods", "hpa-moec", "--seeds", "0-1", "--steps", "32", "--out", str(out), *TINY,
            "--env-set", "lane_width=3.5"]
    assert main([*base, "--seeds", "9"]) == 0  # writes sweep.json (seed 9 only)
    capsys.readouterr()
    dirs = [out / "hpa-moec" / "seed0", out / "hpa-moec" / "seed1"]

    with pytest.raises(Killed):
        _train_pop(dirs, steps=32, checkpoint_every=0, callback=die_at(24))
    assert list(pd.read_csv(dirs[0] / "progress.csv")["step"]) == [8, 16, 24]
    assert main(base) == 0
    assert "2 runs on local in 1 processes" in capsys.readouterr().out
    for d in dirs:
        assert json.loads((d / "done.json").read_text())["how"] == "trained"
        assert list(pd.read_csv(d / "progress.csv")["step"]) == [8, 16, 24, 32]
        assert Path(d / "eval" / "sim.csv").exists()
