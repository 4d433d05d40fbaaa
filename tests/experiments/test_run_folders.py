"""Issue 13 items 2, 3 and 6 through the CLI: owned run folders, evaluation that never falls back
to the default env, and one-line errors (naming the file or key) for bad input.

Tiny settings (hpa-moec, 16-48 transitions on 2 roads, 5 s episodes): the tests check the
plumbing, not learning. Every error case asserts the exit code 2, one stderr line, the file or
key named, and no traceback.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from _cli import one_line_error
from hpamoec.cli import main

TINY_SET = ["--set", "hidden_sizes=8", "--set", "batch_size=8", "--set", "buffer_size=64", "--set",
            "learning_starts=8", "--set", "num_critics=2", "--set", "num_candidates=2", "--set", "log_interval=8"]
TRAIN = ["train", "--algo", "hpa-moec", "--preset", "cpu", "--num-envs", "2", "--env-set", "duration=5",
         "--device", "cpu", "--no-progress", *TINY_SET]
SRC = str(Path(__file__).resolve().parents[2] / "src")


def _env():
    return {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished 32-transition run on lane_width 3.5 with a checkpoint at 16."""
    run = tmp_path_factory.mktemp("runs") / "r"
    assert main([*TRAIN, "--steps", "32", "--checkpoint-every", "16", "--env-set", "lane_width=3.5",
                 "--out", str(run)]) == 0
    return run


def copy_run(trained: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(trained, dst, ignore=shutil.ignore_patterns(".hpamoec.lock"))
    return dst


# ---------------------------------------------------------------------------------------------
# item 2: run folders are owned
# ---------------------------------------------------------------------------------------------
def test_a_second_writer_is_refused_while_the_first_holds_the_folder(tmp_path, capsys):
    """Two `train --out X` at once: the second fails at once and writes nothing."""
    run = tmp_path / "r"
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from hpamoec.utils.runlog import claim_run_dir
            with claim_run_dir({str(run)!r}, fresh=True):
                print("held", flush=True)
                time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True, env=_env())
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main([*TRAIN, "--steps", "16", "--out", str(run)]) == 2
        one_line_error(capsys, str(run), "in use by another hpamoec process")
        assert sorted(p.name for p in run.iterdir()) == [".hpamoec-run", ".hpamoec.lock"]  # nothing written
    finally:
        holder.kill()
        holder.wait()
    assert main([*TRAIN, "--steps", "16", "--out", str(run)]) == 0  # the lock died with its holder


def test_stale_logs_without_a_checkpoint_are_refused_then_overwritten(tmp_path, capsys):
    """A run killed before its first checkpoint leaves rows; a restart refuses them, --overwrite
    clears them and the new logs hold each step once."""
    from hpamoec.experiments.train import train

    run = tmp_path / "r"

    class Killed(Exception):
        pass

    def die(agent):
        if agent.num_timesteps >= 24:
            raise Killed

    over = {"hidden_sizes": "8", "batch_size": "8", "buffer_size": "64", "learning_starts": "8", "num_critics": "2",
            "num_candidates": "2", "log_interval": "8"}
    with pytest.raises(Killed):
        train("hpa-moec", preset="cpu", steps=48, num_envs=2, out=run, overrides=over, env_overrides={"duration": 5},
              checkpoint_every=0, device="cpu", callback=die)
    assert not (run / "checkpoints" / "latest.pt").exists()
    assert list(pd.read_csv(run / "progress.csv")["step"]) == [8, 16, 24]
    assert main([*TRAIN, "--steps", "32", "--out", str(run)]) == 2
    one_line_error(capsys, str(run), "stopped before its first checkpoint", "progress.csv", "--overwrite")
    assert list(pd.read_csv(run / "progress.csv")["step"]) == [8, 16, 24]  # untouched by the refusal
    assert main([*TRAIN, "--steps", "32", "--out", str(run), "--overwrite"]) == 0
    assert list(pd.read_csv(run / "progress.csv")["step"]) == [8, 16, 24, 32]  # no duplicated steps
    capsys.readouterr()  # the finished run's own notes (its short end-of-run validation)
    # a folder holding a run: refused, --resume or --overwrite named
    assert main([*TRAIN, "--steps", "32", "--out", str(run)]) == 2
    one_line_error(capsys, "already holds a run", "--resume", "--overwrite")


def test_a_foreign_folder_is_never_written(tmp_path, capsys):
    """--out at the user's own folder: refused; their config.json and CSV are unchanged. --overwrite
    does not change that."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "config.json").write_text('{"my": "settings"}')
    (mine / "progress.csv").write_text("step,x\n1,2\n")
    for extra in ([], ["--overwrite"]):
        assert main([*TRAIN, "--steps", "16", "--out", str(mine), *extra]) == 2
        one_line_error(capsys, str(mine), "not an hpamoec run folder")
    assert (mine / "config.json").read_text() == '{"my": "settings"}'
    assert (mine / "progress.csv").read_text() == "step,x\n1,2\n"
    assert sorted(p.name for p in mine.iterdir()) == ["config.json", "progress.csv"]


def test_run_logger_claims_the_folder_for_every_writer(tmp_path):
    """The claim lives in RunLogger, so an agent trained from Python gets it too."""
    from hpamoec.utils.runlog import RunLogger, holds_run_dir

    log = RunLogger(tmp_path / "r", tensorboard=False)
    assert (tmp_path / "r" / ".hpamoec-run").is_file() and holds_run_dir(tmp_path / "r")
    log.log(8, {"train/a": 1.0})
    log.close()
    assert not holds_run_dir(tmp_path / "r")
    with pytest.raises(ValueError, match="stopped before its first checkpoint"):
        RunLogger(tmp_path / "r", tensorboard=False)
    RunLogger(tmp_path / "r", tensorboard=False, overwrite=True).close()
    assert not (tmp_path / "r" / "progress.csv").exists()


# ---------------------------------------------------------------------------------------------
# item 3: evaluation never falls back to defaults
# ---------------------------------------------------------------------------------------------
def test_evaluation_recovers_the_env_from_the_checkpoint(trained, tmp_path, capsys):
    """config.json missing or damaged: the env stored in the checkpoint is used with a note, and the
    per-episode results equal those with config.json present."""
    run = copy_run(trained, tmp_path)
    ev = ["evaluate", str(run), "--episodes", "2", "--num-envs", "2", "--no-progress"]
    assert main([*ev, "--out", str(tmp_path / "with.csv")]) == 0
    capsys.readouterr()
    for damage in ("missing", "truncated", "list"):
        if damage == "missing":
            (run / "config.json").unlink()
        else:
            (run / "config.json").write_text('{"method": "hpa' if damage == "truncated" else "[1, 2]")
        out = tmp_path / f"{damage}.csv"
        assert main([*ev, "--out", str(out)]) == 0
        err = capsys.readouterr().err
        assert "note:" in err and str(run / "config.json") in err and "stored in" in err
        info = json.loads(out.with_suffix(".json").read_text())
        assert info["env_config"]["lane_width"] == 3.5  # the trained env, not the default 4.0
        assert pd.read_csv(out).equals(pd.read_csv(tmp_path / "with.csv"))


def test_evaluation_without_any_env_config_is_an_error(trained, tmp_path, capsys):
    """An old checkpoint (no stored env config) without config.json: an error naming both files."""
    from hpamoec.utils.io import atomic_torch_save

    run = copy_run(trained, tmp_path)
    ckpt = run / "checkpoints" / "latest.pt"
    state = torch.load(ckpt, map_location="cpu", weights_only=False)
    assert state.pop("env_config")["lane_width"] == 3.5
    atomic_torch_save(state, ckpt)  # as written before checkpoints stored the env: no header either
    (run / "config.json").unlink()
    assert main(["evaluate", str(run), "--episodes", "2", "--no-progress"]) == 2
    one_line_error(capsys, str(run / "config.json"), str(ckpt), "never falls back to the defaults")
    assert main(["render", str(run), "--out", str(tmp_path / "x.gif"), "--seconds", "2"]) == 2
    one_line_error(capsys, "never falls back to the defaults")


# ---------------------------------------------------------------------------------------------
# item 6: one-line errors
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("damage", ["truncated", "empty", "random", "random-454"])
def test_a_corrupt_latest_checkpoint_is_one_line(trained, tmp_path, capsys, damage):
    # random-454: bytes whose unpickling runs out of memory and prints a SystemError on its way
    # (it once made the message two lines)
    run = copy_run(trained, tmp_path)
    ckpt = run / "checkpoints" / "latest.pt"
    data = ckpt.read_bytes()
    ckpt.write_bytes({"truncated": data[: len(data) // 2], "empty": b"", "random": os.urandom(4096),
                      "random-454": random.Random(454).randbytes(4096)}[damage])
    assert main(["evaluate", str(run), "--episodes", "2", "--no-progress"]) == 2
    one_line_error(capsys, str(ckpt))
    assert main(["train", "--resume", "--out", str(run), "--no-progress"]) == 2
    one_line_error(capsys, str(ckpt))
    assert main(["render", str(run), "--out", str(tmp_path / "x.gif")]) == 2
    one_line_error(capsys, str(ckpt))


@pytest.mark.parametrize("text, needle", [
    ("[1, 2]", "must hold a JSON object"),
    ('{"method": "hpa-moec", "train": {"st', "is not valid JSON"),
    ('{"method": "hpa-moec", "env_config": {}, "train": {"num_envs": 2, "seed": 0}}', "'train.steps'"),
])
def test_a_bad_config_json_is_one_line(trained, tmp_path, capsys, text, needle):
    run = copy_run(trained, tmp_path)
    (run / "config.json").write_text(text)
    assert main(["train", "--resume", "--out", str(run), "--no-progress"]) == 2
    one_line_error(capsys, str(run / "config.json"), needle)


@pytest.mark.parametrize("argv, needles", [
    (["--device", "nope"], ["--device 'nope'", "auto, cpu, cuda"]),
    (["--torch-threads", "-1"], ["--torch-threads -1", "an integer in [0, 256]"]),
    (["--seed", "-1"], ["--seed -1", ">= 0"]),
    (["--checkpoint-every", "-1"], ["--checkpoint-every -1", ">= 0"]),
    (["--env-set", "duration=abc"], ["'duration'", "'abc'", "finite number"]),
    (["--set", "buffer_size=10", "--set", "batch_size=64"], ["buffer_size", "batch_size (64)"]),
])
def test_bad_train_flags_are_one_line(tmp_path, capsys, argv, needles):
    # TRAIN's own --set / --env-set of a key that argv sets again are dropped: a key given twice is refused
    keys = {a.split("=", 1)[0] for a in argv if "=" in a}
    base = [a for i, a in enumerate(TRAIN) if not (a in ("--set", "--env-set") and TRAIN[i + 1].split("=", 1)[0] in keys)
            and not (i and TRAIN[i - 1] in ("--set", "--env-set") and a.split("=", 1)[0] in keys)]
    assert main([*base, "--steps", "16", "--out", str(tmp_path / "r"), *argv]) == 2
    one_line_error(capsys, *needles)
    assert not (tmp_path / "r" / "progress.csv").exists()


def test_buffer_smaller_than_a_batch_is_refused_for_sb3_too(tmp_path, capsys):
    assert main(["train", "--algo", "sac-h", "--preset", "cpu", "--steps", "16", "--set", "buffer_size=10",
                 "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    one_line_error(capsys, "buffer_size = 10", "batch_size")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_cuda_is_one_line(tmp_path, capsys):
    assert main([*TRAIN, "--steps", "16", "--out", str(tmp_path / "r"), "--device", "cuda"]) == 2
    one_line_error(capsys, "--device cuda", "CUDA is not available")
    assert main(["evaluate", "--algo", "rule", "--episodes", "1", "--device", "cuda", "--no-progress"]) == 2
    one_line_error(capsys, "CUDA is not available")


def test_out_that_is_a_file_or_an_evaluate_folder_is_one_line(trained, tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert main([*TRAIN, "--steps", "16", "--out", str(a_file)]) == 2
    one_line_error(capsys, str(a_file), "is a file")
    ev = ["evaluate", "--algo", "rule", "--episodes", "1", "--no-progress"]
    assert main([*ev, "--out", str(tmp_path)]) == 2
    one_line_error(capsys, str(tmp_path), "is a folder")
    assert main([*ev, "--out", str(a_file / "x.csv")]) == 2
    one_line_error(capsys, str(a_file), "is a file")
    assert main(["sweep", "--methods", "rule", "--steps", "1", "--out", str(a_file)]) == 2
    one_line_error(capsys, str(a_file), "is a file")
    assert main(["report", str(trained.parent), "--out", str(a_file)]) == 2
    one_line_error(capsys, str(a_file), "is a file")
    assert a_file.read_text() == "x"


def test_render_refuses_fps_0_and_mp4_without_imageio_ffmpeg(tmp_path, capsys, monkeypatch):
    base = ["render", "--algo", "rule", "--seconds", "2"]
    assert main([*base, "--fps", "0", "--out", str(tmp_path / "x.gif")]) == 2
    one_line_error(capsys, "--fps 0", "> 0")
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "imageio_ffmpeg" else real(name, *a))
    assert main([*base, "--out", str(tmp_path / "x.mp4")]) == 2
    one_line_error(capsys, str(tmp_path / "x.mp4"), "imageio-ffmpeg")
    assert not (tmp_path / "x.mp4").exists()


def test_ctrl_c_during_train_is_one_line_and_resumable(tmp_path):
    """SIGINT after the first checkpoint: exit 130, the resume command on one line, no traceback,
    latest.pt intact; the resume then finishes the run."""
    run = tmp_path / "r"
    cmd = [sys.executable, "-m", "hpamoec.cli", *TRAIN, "--steps", "100000", "--checkpoint-every", "16",
           "--set", "compile=off", "--out", str(run)]  # a run this long would compile its step (config.compile)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    latest = run / "checkpoints" / "latest.pt"
    deadline = time.monotonic() + 120
    while not latest.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert latest.exists(), proc.communicate()
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "interrupted at step " in err and f"resume with hpamoec train --resume --out {run}" in err
    ckpt = torch.load(latest, map_location="cpu", weights_only=False)
    step = ckpt["counters"]["num_timesteps"]
    assert step >= 16 and step % 16 == 0
    assert main(["train", "--resume", "--out", str(run), "--steps", str(step + 16), "--no-progress"]) == 0
    assert int(pd.read_csv(run / "progress.csv")["step"].max()) == step + 16


def test_evaluate_out_replaces_only_its_own_files_unless_told(tmp_path, capsys):
    """`evaluate --out some.txt` replaced any existing file: now a file that is not an evaluation CSV
    written by evaluate (judged by its header), or a JSON beside it that is not its summary, is
    refused in one line and kept; an earlier evaluation is replaced; --overwrite replaces any."""
    ev = ["evaluate", "--algo", "rule", "--episodes", "1", "--env-set", "duration=2", "--no-progress"]
    notes = tmp_path / "some.txt"
    notes.write_text("my notes\n")
    assert main([*ev, "--out", str(notes)]) == 2
    one_line_error(capsys, f"--out {notes}: {notes} exists and is not an evaluation written by hpamoec evaluate",
                   "--overwrite")
    assert notes.read_text() == "my notes\n" and not notes.with_suffix(".json").exists()
    out = tmp_path / "sim.csv"
    assert main([*ev, "--out", str(out)]) == 0
    assert main([*ev, "--out", str(out), "--seed", "5"]) == 0  # its own CSV and JSON: replaced
    assert pd.read_csv(out)["seed"].tolist() == [5]
    out.with_suffix(".json").write_text('{"mine": 1}')  # a JSON beside it that evaluate did not write
    assert main([*ev, "--out", str(out)]) == 2
    one_line_error(capsys, f"{out.with_suffix('.json')} exists and is not an evaluation")
    assert json.loads(out.with_suffix(".json").read_text()) == {"mine": 1}
    assert main([*ev, "--out", str(notes), "--overwrite"]) == 0
    assert pd.read_csv(notes)["episode"].tolist() == [0]
