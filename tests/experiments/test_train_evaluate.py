"""`hpamoec train` / `hpamoec evaluate` end to end, the evaluator's reproducibility, resume."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from hpamoec.cli import build_parser, main
from hpamoec.envs.metrics import METRIC_KEYS
from hpamoec.experiments.evaluate import evaluate, run_episodes
from hpamoec.experiments.train import parse_env_overrides, resolved_env_config, resume, train

torch.set_num_threads(1)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """`hpamoec train --algo sac-h --steps 200 ...` once for the module."""
    out = tmp_path_factory.mktemp("runs") / "sac-h"
    rc = main(["train", "--algo", "sac-h", "--preset", "cpu", "--steps", "200", "--num-envs", "8",
               "--seed", "3", "--out", str(out), "--env-set", "duration=15", "--env-set", "action.acc_max=2.5",
               "--set", "log_interval=64", "--checkpoint-every", "100", "--no-progress"])
    assert rc == 0
    return out


@pytest.mark.slow
def test_cli_train_writes_the_run_folder(sac_run):
    names = sorted(p.name for p in sac_run.iterdir() if not p.name.startswith("."))
    assert names == ["checkpoints", "config.json", "episodes.csv", "progress.csv", "tb"]
    assert json.loads((sac_run / ".hpamoec-run").read_text())["hpamoec"] == "run folder"  # the ownership marker
    ckpts = sorted(p.name for p in (sac_run / "checkpoints").iterdir())
    # best.pt: the CLI validates by default (at the end of this 200-transition run)
    assert ckpts[:2] == ["best.pt", "latest.pt"] and "step_00000200.pt" in ckpts and len(ckpts) >= 4
    conf = json.loads((sac_run / "config.json").read_text())
    assert conf["method"] == "sac-h" and conf["label"] == "SAC-H" and conf["preset"] == "cpu"
    assert conf["agent"]["log_interval"] == 64 and conf["agent"]["seed"] == 3 and conf["agent"]["hidden_sizes"] == [64, 64]
    assert conf["env_config"]["duration"] == 15 and conf["env_config"]["action"]["acc_max"] == 2.5
    assert conf["env_config"]["action"]["type"] == "box-hybrid"
    assert conf["train"] == {"steps": 200, "num_envs": 8, "seed": 3, "device": "auto", "checkpoint_every": 100,
                             "engine": "ours", "recipe": "paper", "eval_every": 10_000, "val_episodes": 20}
    assert conf["env"]["num_envs"] == 8  # the agent's own view is kept
    prog = read_csv(sac_run / "progress.csv")
    assert [int(r["step"]) for r in prog][-1] == 200
    eps = read_csv(sac_run / "episodes.csv")
    assert eps and {"AR", "CR_episode", "return_total"} <= set(eps[0])


@pytest.mark.slow
def test_cli_evaluate_files_and_columns(sac_run, capsys):
    rc = main(["evaluate", str(sac_run), "--episodes", "6", "--num-envs", "4", "--seed", "10", "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    for label in ("AR", "AS [m/s]", "NL", "VS", "VA", "CR per step [%]", "CR per episode [%]"):
        assert label in printed
    path = sac_run / "eval" / "sim_seed10_n6.csv"
    rows = read_csv(path)
    assert list(rows[0]) == ["method", "seed", "episode", *METRIC_KEYS]
    assert [int(r["episode"]) for r in rows] == list(range(6))
    assert [int(r["seed"]) for r in rows] == list(range(10, 16))
    assert {r["method"] for r in rows} == {"sac-h"}
    assert all(float(r["duration"]) <= 15.0 + 1e-9 for r in rows)  # the run's env config (duration 15 s)
    summary = json.loads(path.with_suffix(".json").read_text())
    assert summary["method"] == "sac-h" and summary["episodes"] == 6 and summary["num_timesteps"] == 200
    mean_ar = np.mean([float(r["AR"]) for r in rows])
    assert summary["summary"]["AR"] == pytest.approx(mean_ar)
    unsafe = sum(max(float(r["collision"]), float(r["offroad"])) for r in rows)
    steps = sum(float(r["steps"]) for r in rows)
    assert summary["summary"]["CR_step"] == pytest.approx(100.0 * unsafe / steps)
    # the same checkpoint and seeds: the same file, whatever the number of roads
    rc = main(["evaluate", str(sac_run / "checkpoints" / "latest.pt"), "--episodes", "6", "--seed", "10",
               "--num-envs", "1", "--out", str(sac_run / "eval" / "b1.csv"), "--env-set", "duration=15",
               "--no-progress"])
    assert rc == 0
    again = read_csv(sac_run / "eval" / "b1.csv")
    for a, b in zip(rows, again):
        for k in METRIC_KEYS:
            assert float(a[k]) == pytest.approx(float(b[k]), rel=1e-12, abs=1e-12), k


def test_evaluate_gives_the_same_csv_at_one_and_two_threads(sac_run, tmp_path, monkeypatch):
    """--torch-threads changes the speed, not the results (docs/performance.md, "Threads")."""
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(key, "1")  # main sets them; restored after the test
    try:
        for n in (1, 2):
            assert main(["evaluate", str(sac_run), "--episodes", "4", "--num-envs", "2", "--torch-threads", str(n),
                         "--out", str(tmp_path / f"t{n}.csv"), "--no-progress"]) == 0
            assert torch.get_num_threads() == n
    finally:
        torch.set_num_threads(1)
    assert (tmp_path / "t1.csv").read_bytes() == (tmp_path / "t2.csv").read_bytes()


def test_evaluator_reproducible_across_runs_and_batch_sizes():
    from hpamoec.agents.rule_based import RuleBasedDriver

    cfg = {"duration": 25.0}
    ref = evaluate(RuleBasedDriver(), "rule", cfg, episodes=7, seed=42, num_envs=3)["rows"]
    assert ref == evaluate(RuleBasedDriver(), "rule", cfg, episodes=7, seed=42, num_envs=3)["rows"]
    for B in (1, 7, 16):
        rows = evaluate(RuleBasedDriver(), "rule", cfg, episodes=7, seed=42, num_envs=B)["rows"]
        assert [r["seed"] for r in rows] == list(range(42, 49))
        for a, b in zip(ref, rows):
            for k in METRIC_KEYS:  # return_base's dot product may differ in the last bit with B
                assert a[k] == pytest.approx(b[k], rel=1e-12, abs=1e-12)
    other = evaluate(RuleBasedDriver(), "rule", cfg, episodes=7, seed=43, num_envs=3)["rows"]
    assert other[0]["AS"] == pytest.approx(ref[1]["AS"], rel=1e-12)  # episode 0 of seed 43 = episode 1 of seed 42
    with pytest.raises(ValueError, match="episodes"):
        run_episodes(RuleBasedDriver(), None, 0)


def test_rule_train_and_evaluate_without_checkpoint(tmp_path, capsys):
    out = tmp_path / "rule.csv"
    assert main(["evaluate", "--algo", "rule", "--episodes", "4", "--num-envs", "2", "--out", str(out),
                 "--env-set", "duration=10", "--no-progress"]) == 0
    rows = read_csv(out)
    assert len(rows) == 4 and rows[0]["method"] == "rule"
    assert json.loads(out.with_suffix(".json").read_text())["checkpoint"] is None
    run = tmp_path / "rule-run"
    assert main(["train", "--algo", "rule", "--out", str(run), "--no-progress"]) == 0
    assert (run / "checkpoints" / "latest.pt").exists() and json.loads((run / "config.json").read_text())["method"] == "rule"
    assert main(["evaluate", str(run), "--episodes", "2", "--env-set", "duration=5", "--no-progress"]) == 0
    assert (run / "eval" / "sim_seed1000000_n2.csv").exists()


class Interrupt(Exception):
    pass


@pytest.mark.slow
@pytest.mark.parametrize("method", ["sac-h", "ppo-h", "hpa-moec"])
def test_resume_finishes_an_interrupted_run(tmp_path, method):
    out = tmp_path / method
    # small batches / rollouts so that checkpoints (PPO: at rollout starts) fall before the crash
    over = {"hpa-moec": {"learning_starts": 16, "batch_size": 16}, "ppo-h": {"rollout_steps": 32, "batch_size": 16},
            "sac-h": {}}[method]

    def crash(agent):
        if agent.num_timesteps >= 100:
            raise Interrupt

    with pytest.raises(Interrupt):
        train(method, preset="cpu", steps=160, num_envs=4, seed=1, out=out, overrides=over,
              env_overrides={"duration": 10}, checkpoint_every=48, callback=crash)
    ckpt = torch.load(out / "checkpoints" / "latest.pt", weights_only=False)
    saved = ckpt["counters"]["num_timesteps"]
    assert 0 < saved < 160
    assert main(["train", "--resume", "--out", str(out), "--no-progress"]) == 0
    ckpt = torch.load(out / "checkpoints" / "latest.pt", weights_only=False)
    assert ckpt["counters"]["num_timesteps"] >= 160
    conf = json.loads((out / "config.json").read_text())
    assert conf["method"] == method and conf["train"]["steps"] == 160 and conf["env_config"]["duration"] == 10
    rows = read_csv(out / "episodes.csv")
    steps = [int(r["step"]) for r in rows]
    assert steps and steps == sorted(steps)  # 10 s episodes: several ended in 160 transitions
    # resuming a finished run is a no-op; a larger --steps extends it
    before = (out / "episodes.csv").read_bytes()
    assert resume(out)[0].num_timesteps == ckpt["counters"]["num_timesteps"]
    assert (out / "episodes.csv").read_bytes() == before
    if method == "sac-h":
        agent, _ = resume(out, steps=192)
        assert agent.num_timesteps == 192


def test_a_resume_without_an_env_snapshot_says_it_is_not_bit_identical(tmp_path, monkeypatch, capsys):
    """An env that cannot be pickled: one note while training, the reason in the checkpoint, and a
    note naming it when the resume falls back to a fresh env (never a silent inexact resume)."""
    from hpamoec.agents import runloop

    monkeypatch.setattr(runloop, "snapshot_env", lambda env: (None, "the env cannot be pickled (test)"))
    out = tmp_path / "run"
    train("hpa-moec", preset="cpu", steps=64, num_envs=4, seed=1, out=out, env_overrides={"duration": 10},
          overrides={"learning_starts": 16, "batch_size": 16, "hidden_sizes": (8,)}, checkpoint_every=32)
    err = capsys.readouterr().err
    assert err.count("the env cannot be pickled (test)") == 1 and "not bit for bit" in err  # once, not per save
    latest = out / "checkpoints" / "latest.pt"
    ckpt = torch.load(latest, weights_only=False)
    assert ckpt["env_pickle"] is None and ckpt["env_snapshot_missing"] == "the env cannot be pickled (test)"
    monkeypatch.undo()
    agent, _ = resume(out, steps=96)
    err = capsys.readouterr().err
    assert f"{latest} holds no usable env snapshot (the env cannot be pickled (test))" in err
    assert "seeded with seed + 64, so it is not bit-identical" in err and agent.num_timesteps == 96
    assert "holds no usable env snapshot" not in err.split("seed + 64")[1]  # the resumed run pickles its env again
    assert torch.load(latest, weights_only=False)["env_pickle"] is not None


def test_a_resume_from_an_env_snapshot_that_cannot_be_unpickled_continues_on_a_fresh_env(tmp_path, capsys):
    """A snapshot written by another version of the package (here: bytes pickle cannot read) is the
    case of a checkpoint without one: a note naming why, then a fresh env, never a traceback."""
    from hpamoec.utils.runlog import atomic_torch_save, checkpoint_header

    out = tmp_path / "run"
    train("hpa-moec", preset="cpu", steps=64, num_envs=4, seed=1, out=out, env_overrides={"duration": 10},
          overrides={"learning_starts": 16, "batch_size": 16, "hidden_sizes": (8,)}, checkpoint_every=32)
    latest = out / "checkpoints" / "latest.pt"
    ckpt = torch.load(latest, weights_only=False)
    ckpt["env_pickle"] = b"\x80\x04not a pickle"
    atomic_torch_save(ckpt, latest, header={**checkpoint_header(ckpt), "kind": "latest"})
    capsys.readouterr()
    agent, _ = resume(out, steps=96)
    err = capsys.readouterr().err
    assert f"{latest} holds no usable env snapshot (its env snapshot cannot be unpickled (UnpicklingError" in err
    assert "seeded with seed + 64, so it is not bit-identical" in err and agent.num_timesteps == 96
    assert torch.load(latest, weights_only=False)["env_pickle"] is not None  # the resumed run's own snapshot


def test_resume_refuses_flags_that_would_not_apply_and_fewer_steps(tmp_path, capsys):
    """--seed, --num-envs and --preset other than the run's own were silently ignored, and a smaller
    --steps rewrote config.json's target; each is one line now, and config.json is untouched."""
    out = tmp_path / "run"
    train("hpa-moec", preset="cpu", steps=64, num_envs=4, seed=1, out=out, env_overrides={"duration": 10},
          overrides={"learning_starts": 16, "batch_size": 16, "hidden_sizes": (8,)})
    before = (out / "config.json").read_text()
    base = ["train", "--resume", "--out", str(out), "--no-progress"]
    for extra, needle in ((["--seed", "5"], "--seed 5 but"), (["--num-envs", "3"], "--num-envs 3 but"),
                          (["--preset", "paper"], "--preset paper but"), (["--steps", "32"], "--steps 32 is below the 64")):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err
    assert (out / "config.json").read_text() == before
    assert main([*base, "--seed", "1", "--num-envs", "4"]) == 0  # the run's own values are fine
    assert "already finished at 64 transitions" in capsys.readouterr().out


def test_evaluate_never_overwrites_an_evaluation_under_other_settings(tmp_path, monkeypatch, capsys):
    """The default file name says scenario, checkpoint, seed and episodes only: another --env-set
    (or engine, HighD data, batch invariance) is refused there instead of replacing the file."""
    monkeypatch.chdir(tmp_path)
    base = ["evaluate", "--pretrained", "hpa-moec", "--episodes", "1", "--num-envs", "1", "--no-progress"]
    assert main([*base, "--env-set", "duration=5"]) == 0
    csv = tmp_path / "eval" / "hpa-moec_sim_pretrained_seed1000000_n1.csv"
    first = csv.read_text()
    assert json.loads(csv.with_suffix(".json").read_text())["env_set"] == ["duration=5"]
    assert main([*base, "--env-set", "duration=6"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds an evaluation under other settings" in err
    assert "env_set: ['duration=5'] there vs ['duration=6'] now" in err and csv.read_text() == first
    assert main([*base, "--env-set", "duration=5"]) == 0  # the same settings: redone in place
    assert main([*base, "--env-set", "duration=6", "--out", str(tmp_path / "other.csv")]) == 0
    assert main([*base, "--scenario", "highd", "--highd-dir", str(tmp_path), "--engine", "highway-env"]) == 2
    assert "--engine highway-env applies to --scenario sim" in capsys.readouterr().err


def test_env_set_parsing_and_errors(tmp_path, capsys):
    over = parse_env_overrides(["action.acc_max=2", "duration=60", "sim.sv_target_speed_range=[0.9,1.1]",
                                "reward.normalize=true", "road_length=None"])
    assert over == {"action": {"acc_max": 2}, "duration": 60, "sim": {"sv_target_speed_range": [0.9, 1.1]},
                    "reward": {"normalize": True}, "road_length": None}
    cfg = resolved_env_config("dqn", over)
    assert cfg["action"]["type"] == "meta" and cfg["action"]["acc_max"] == 2 and cfg["reward"]["normalize"] is True
    with pytest.raises(ValueError, match="key=value"):
        parse_env_overrides(["duration"])
    with pytest.raises(ValueError, match="unknown config key 'action.acc_mx'"):
        resolved_env_config("dqn", parse_env_overrides(["action.acc_mx=2"]))
    with pytest.raises(ValueError, match="drives the 'meta' action mode"):
        resolved_env_config("dqn", {"action": {"type": "hybrid"}})
    # CLI errors: one line, exit code 2
    assert main(["train", "--algo", "sac-h", "--set", "lr=1", "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "unknown config key 'lr'" in capsys.readouterr().err
    assert main(["train", "--no-progress"]) == 2
    assert "--algo METHOD is required" in capsys.readouterr().err
    assert main(["train", "--resume", "--out", str(tmp_path / "none"), "--no-progress"]) == 2
    assert "not a resumable run folder" in capsys.readouterr().err
    assert main(["evaluate", "--algo", "dqn", "--no-progress"]) == 2
    assert "needs a checkpoint" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path / "missing"), "--no-progress"]) == 2
    assert "no checkpoint or run folder" in capsys.readouterr().err


def test_existing_run_is_not_overwritten(tmp_path, capsys):
    run = tmp_path / "r"
    assert main(["train", "--algo", "rule", "--out", str(run), "--no-progress"]) == 0
    assert main(["train", "--algo", "rule", "--out", str(run), "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", "--resume", "--algo", "dqn", "--out", str(run), "--no-progress"]) == 2
    assert "holds a 'rule' run" in capsys.readouterr().err


def test_highd_scenario(tmp_path, capsys):
    highd = tmp_path / "highd"
    assert main(["highd", "synth", str(highd), "--seconds", "20", "--warmup", "2", "--recordings", "1"]) == 0
    out = tmp_path / "rule_highd.csv"
    assert main(["evaluate", "--algo", "rule", "--scenario", "highd", "--highd-dir", str(highd), "--episodes", "3",
                 "--num-envs", "2", "--out", str(out), "--no-progress"]) == 0
    rows = read_csv(out)
    assert len(rows) == 3 and all(float(r["steps"]) >= 1 for r in rows)
    assert json.loads(out.with_suffix(".json").read_text())["scenario"] == "highd"
    capsys.readouterr()
    assert main(["evaluate", "--algo", "rule", "--scenario", "highd", "--no-progress"]) == 2
    assert "needs --highd-dir" in capsys.readouterr().err
    # the paper's slow-motion protocol: every recorded speed x 1/3, so the rule driver's episodes change
    slow = tmp_path / "rule_highd_slow.csv"
    assert main(["evaluate", "--algo", "rule", "--scenario", "highd", "--highd-dir", str(highd), "--episodes", "3",
                 "--num-envs", "2", "--speed-scale", "0.3333", "--out", str(slow), "--no-progress"]) == 0
    summary = json.loads(slow.with_suffix(".json").read_text())
    assert "0.3333" in summary["highd"]["replay"]
    assert [r["AS"] for r in read_csv(slow)] != [r["AS"] for r in rows]
    capsys.readouterr()
    for bad in (["--speed-scale", "1.5", "--scenario", "highd", "--highd-dir", str(highd)],
                ["--speed-scale", "0.5"]):
        assert main(["evaluate", "--algo", "rule", "--episodes", "1", "--no-progress", *bad]) == 2
    err = capsys.readouterr().err
    assert "--speed-scale 1.5: ReplayConfig.speed_scale must be a number in (0, 1]" in err
    assert "--speed-scale only applies to --scenario highd" in err


def test_help_explains_every_option(capsys):
    parser = build_parser()
    for cmd, options in (("train", ["--algo", "--preset", "--steps", "--num-envs", "--seed", "--out", "--set",
                                    "--env-set", "--checkpoint-every", "--resume", "--progress", "--device"]),
                         ("evaluate", ["--episodes", "--seed", "--num-envs", "--out", "--algo", "--scenario",
                                       "--env-set", "--batch-invariant"])):
        with pytest.raises(SystemExit):
            parser.parse_args([cmd, "--help"])
        text = capsys.readouterr().out
        for opt in options:
            assert opt in text, (cmd, opt)
        if cmd == "train":
            assert "sac-h (SAC-H)" in text and "rule (Rule-based" in text


def test_sac_c_decides_every_tick_and_a_user_key_wins():
    from hpamoec.envs.config import resolve_config, ticks_per_decision
    from hpamoec.agents.methods import env_config_for

    cfg = resolve_config(env_config_for("sac-c", {"preset": "free-flow"}))
    assert cfg["action"]["decide_every_tick"] and ticks_per_decision(cfg) == 1 and cfg["preset"] == "free-flow"
    assert ticks_per_decision(resolve_config(env_config_for("sac-c", {"action": {"decide_every_tick": False}}))) == 15
    assert not resolve_config(env_config_for("sac-h"))["action"]["decide_every_tick"]
    assert parse_env_overrides(["preset=free-flow"]) == {"preset": "free-flow"}
    with pytest.raises(ValueError, match="decide_every_tick"):
        resolve_config({"action": {"type": "hybrid", "decide_every_tick": True}})


def test_evaluate_into_a_run_folder_another_process_writes_is_refused(sac_run, capsys):
    """A run folder has one writer: while another process holds it (a sweep or train still on it),
    `hpamoec evaluate RUN` fails at once in one line instead of writing into its eval/ beside it."""
    import subprocess
    import sys as _sys

    from hpamoec.utils.runlog import LOCK_FILE

    holder = subprocess.Popen([_sys.executable, "-c", "import sys, time; from filelock import FileLock; "
                               f"lock = FileLock({str(sac_run / LOCK_FILE)!r}); lock.acquire(); print('held', flush=True); "
                               "time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(["evaluate", str(sac_run), "--episodes", "1", "--num-envs", "1", "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "is in use by another hpamoec process" in err, err
    finally:
        holder.kill()
        holder.wait()
    assert main(["evaluate", str(sac_run), "--episodes", "1", "--num-envs", "1", "--no-progress"]) == 0
