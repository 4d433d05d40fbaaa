"""The run folder is one truth: config.json, checkpoints/latest.pt and the logs must
agree, or the command that reads them refuses in one line naming the files and the rule; stale
temp files go; a run folder inside another is refused; the small CLI messages are right.

Tiny settings (hpa-moec, 32 transitions on 2 roads, 5 s episodes): plumbing, not learning.
"""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import pytest

from _cli import one_line_error
from hpamoec.cli import main

TINY_SET = ["--set", "hidden_sizes=8", "--set", "batch_size=8", "--set", "buffer_size=64", "--set",
            "learning_starts=8", "--set", "num_critics=2", "--set", "num_candidates=2", "--set", "log_interval=8"]
TRAIN = ["train", "--algo", "hpa-moec", "--preset", "cpu", "--num-envs", "2", "--env-set", "duration=5",
         "--device", "cpu", "--no-progress", *TINY_SET]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished 32-transition run with checkpoints at 16 and 32."""
    run = tmp_path_factory.mktemp("runs") / "r"
    assert main([*TRAIN, "--steps", "32", "--checkpoint-every", "16", "--out", str(run)]) == 0
    return run


def copy_run(trained: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(trained, dst, ignore=shutil.ignore_patterns(".hpamoec.lock"))
    return dst


def edit_env(run: Path, **changes) -> None:
    path = run / "config.json"
    cfg = json.loads(path.read_text())
    cfg["env_config"].update(changes)
    path.write_text(json.dumps(cfg))


def test_edited_config_json_is_refused_by_resume_and_evaluate(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    edit_env(run, vc_ratio=0.9)
    assert main(["train", "--resume", "--out", str(run), "--steps", "48", "--no-progress"]) == 2
    one_line_error(capsys, str(run / "config.json"), "latest.pt", "disagree on the env config",
                   "vc_ratio: 0.9 in config.json vs 0.5 in the checkpoint")
    assert main(["evaluate", str(run), "--episodes", "1", "--num-envs", "1", "--device", "cpu"]) == 2
    one_line_error(capsys, "config.json", "disagree on the env config", "vc_ratio", "restore it")
    assert not (run / "eval").exists()


def test_a_step_checkpoint_over_latest_is_refused(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    shutil.copy(run / "checkpoints" / "step_00000016.pt", run / "checkpoints" / "latest.pt")
    assert main(["train", "--resume", "--out", str(run), "--steps", "48", "--no-progress"]) == 2
    one_line_error(capsys, "latest.pt is a step checkpoint (step 16", "no replay buffer")


def test_a_checkpoint_older_than_the_logs_is_refused(tmp_path):
    """A latest.pt without a kind (written before headers had one), older than the logs."""
    from hpamoec.utils.runlog import check_resumable

    run = tmp_path / "r"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "latest.pt").write_text(json.dumps({"format": "x", "counters": {"num_timesteps": 16}}))
    (run / "progress.csv").write_text("step,a\n8,1\n16,1\n24,1\n32,1\n40,1\n48,1\n")
    cfg = {"train": {"checkpoint_every": 16, "num_envs": 2}}
    with pytest.raises(ValueError, match=r"latest.pt is at step 16 but .* run to step 48, past the next checkpoint"):
        check_resumable(run, cfg)
    (run / "progress.csv").write_text("step,a\n8,1\n16,1\n24,1\n32,1\n")  # a kill before the step-32 checkpoint
    check_resumable(run, cfg)


def test_stale_temp_files_are_removed_on_claim(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    stale = [run / "checkpoints" / ".latest.pt.abc123.tmp", run / ".config.json.xyz.tmp"]
    for p in stale:
        p.write_bytes(b"")
    assert main(["train", "--resume", "--out", str(run), "--steps", "48", "--no-progress"]) == 0
    assert not any(p.exists() for p in stale)


def test_resuming_a_finished_run_says_so(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    capsys.readouterr()
    assert main(["train", "--resume", "--out", str(run), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert f"run folder {run} was already finished at 32 transitions; nothing to train" in out
    assert "trained 32 transitions" not in out


def test_a_run_folder_inside_a_run_folder_is_refused(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    inner = run / "eval" / "nested"
    assert main([*TRAIN, "--steps", "16", "--out", str(inner)]) == 2
    one_line_error(capsys, f"--out {inner} is inside the run folder {run}", "choose an --out outside it")
    assert not inner.exists()


def test_ctrl_c_before_the_first_checkpoint_hint_works_as_given(tmp_path, capsys):
    """The hint is a whole command: run as printed, it starts the same run over (recipe and
    validation included) and finishes."""
    from hpamoec.experiments.train import TrainingInterrupted, train

    run = tmp_path / "r"

    def ctrl_c(agent):
        raise KeyboardInterrupt

    with pytest.raises(TrainingInterrupted) as exc:
        train("hpa-moec", preset="cpu", steps=16, num_envs=2, out=run, device="cpu", callback=ctrl_c,
              overrides=dict(a.split("=", 1) for a in TINY_SET[1::2]), env_overrides={"duration": 5},
              recipe="authors", eval_every=8, val_episodes=1)
    msg = str(exc.value)
    assert "start again with hpamoec train --algo hpa-moec" in msg and "(no checkpoint was written yet)" in msg
    command = msg.split("start again with ", 1)[1].rsplit(" (no checkpoint", 1)[0]
    argv = shlex.split(command)
    assert argv[:2] == ["hpamoec", "train"] and argv[-3:] == ["--overwrite", "--out", str(run)]
    assert main([*argv[1:], "--no-progress"]) == 0
    assert "trained 16 transitions" in capsys.readouterr().out
    t = json.loads((run / "config.json").read_text())["train"]
    assert (t["recipe"], t["eval_every"], t["val_episodes"]) == ("authors", 8, 1)


def test_extending_an_sb3_run_says_its_schedules_follow_the_new_budget(tmp_path, capsys):
    """SB3 measures its schedules against the new budget on a longer resume (the HPA family keeps
    its first budget's): a note says so, and a resume to the run's own budget gives none."""
    pytest.importorskip("stable_baselines3")
    run = tmp_path / "dqn"
    base = ["--num-envs", "2", "--env-set", "duration=5", "--device", "cpu", "--no-progress", "--set",
            "learning_starts=8", "--set", "batch_size=8", "--set", "buffer_size=64", "--set", "hidden_sizes=8"]
    assert main(["train", "--algo", "dqn", "--preset", "cpu", "--steps", "16", *base, "--out", str(run)]) == 0
    capsys.readouterr()
    assert main(["train", "--resume", "--out", str(run), "--steps", "32", "--no-progress"]) == 0
    assert ("note: dqn continues to 32 transitions; SB3 measures its schedules (the step size under --recipe "
            "authors, DQN's epsilon) against this new budget, not the run's 16") in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(run), "--steps", "32", "--no-progress"]) == 0
    assert "SB3 measures" not in capsys.readouterr().err


def test_a_set_key_the_method_never_reads_is_said(tmp_path, capsys):
    """--set num_candidates for HPA-Mo (random exploration) changes nothing: train says so; HPA-MoEC,
    which reads it, gets no note."""
    from hpamoec.agents.config import HPAMoECConfig

    assert HPAMoECConfig(exploration="random").unread_fields()["num_candidates"] == "exploration='uncertainty'"
    assert "num_candidates" not in HPAMoECConfig().unread_fields()
    assert HPAMoECConfig(init="uniform", lr_schedule="linear").unread_fields().keys() == {
        "epsilon_start", "epsilon_end", "noise_std_start", "noise_std_end", "gate_threshold", "test_threshold"}
    assert TRAIN[:3] == ["train", "--algo", "hpa-moec"]
    assert main(["train", "--algo", "hpa-mo", *TRAIN[3:], "--steps", "16", "--set", "init_scale=0.2",
                 "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert ("note: hpa-mo never reads num_candidates (read only with exploration='uncertainty'), init_scale "
            "(read only with init='uniform') under this config; config.json still records the value") in err
    assert ("num_critics=2 changes what defines hpa-mo (num_critics=1, agents/config.py VARIANTS): the run is not "
            "the paper's hpa-mo") in err  # TINY_SET's num_critics=2
    assert main([*TRAIN, "--steps", "16", "--out", str(tmp_path / "b")]) == 0
    assert "never reads" not in capsys.readouterr().err
