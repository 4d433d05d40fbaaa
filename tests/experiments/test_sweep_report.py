"""End-to-end: `hpamoec sweep` (local and Ray), resumability, failures, `hpamoec report`, `hpamoec render`.

Tiny settings everywhere (16-120 transitions, B = 2, 10 s episodes, 3 test episodes): the tests check
the pipeline's plumbing and arithmetic, not learning.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from hpamoec.cli import main
from hpamoec.experiments import flags
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED
from hpamoec.experiments.paper_results import PAPER_RESULTS

TINY = ["--num-envs", "2", "--episodes", "3", "--env-set", "duration=10", "--eval-num-envs", "3"]


def _sweep(out: Path, *extra: str) -> int:
    return main(["sweep", "--out", str(out), *TINY, *extra])


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """2 methods x 2 seeds (+ the rule driver) trained and evaluated through the CLI."""
    out = tmp_path_factory.mktemp("sweep") / "runs"
    rc = _sweep(out, "--methods", "hpa-moec,sac-h,rule", "--seeds", "0-1", "--steps", "64", "--workers", "2",
                "--set", "learning_starts=32", "--set", "log_interval=16", "--checkpoint-every", "32")
    assert rc == 0
    return out


# ---------------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------------
def test_parse_seeds_and_methods():
    assert flags.parse_seeds("0-5") == [0, 1, 2, 3, 4, 5]
    assert flags.parse_seeds("3,0-1") == [0, 1, 3]
    for bad in ("", "a", "5-2", "-1"):
        with pytest.raises(ValueError, match="--seeds"):
            flags.parse_seeds(bad)
    for twice in ("3,0-1,3", "0-2,1", "0,0"):  # a seed given twice would be one run counted once, silently
        with pytest.raises(ValueError, match=r"--seeds .*: seed \d is given twice"):
            flags.parse_seeds(twice)
    assert flags.parse_methods("sac-h,hpa-moec") == ["hpa-moec", "sac-h"]  # METHODS order
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        flags.parse_methods("hpa-moec,nope")


def test_method_scoped_overrides():
    over = flags.parse_method_overrides(["log_interval=10", "sac-h:learning_rate=0.001", "device=cuda:0"],
                                     ["hpa-moec", "sac-h", "rule"])
    assert over == {"hpa-moec": {"log_interval": "10", "device": "cuda:0"},
                    "sac-h": {"log_interval": "10", "learning_rate": "0.001", "device": "cuda:0"}}
    with pytest.raises(ValueError, match="not a learning method of this sweep"):
        flags.parse_method_overrides(["dqn:tau=0.1"], ["hpa-moec"])
    with pytest.raises(ValueError, match="key=value"):
        flags.parse_method_overrides(["novalue"], ["hpa-moec"])


def test_bad_settings_fail_before_any_run(tmp_path, capsys):
    out = tmp_path / "runs"
    assert _sweep(out, "--methods", "hpa-moec", "--seeds", "0", "--steps", "8", "--set", "bogus_key=1") == 2
    err = capsys.readouterr().err
    assert "unknown config key 'bogus_key'" in err and "hpa-moec" in err
    assert _sweep(out, "--methods", "rule", "--seeds", "0", "--steps", "8", "--scenarios", "sim,mars") == 2
    assert "unknown scenario 'mars'" in capsys.readouterr().err
    assert not (out / "hpa-moec").exists()


# ---------------------------------------------------------------------------------------------
# the sweep layout
# ---------------------------------------------------------------------------------------------
def test_sweep_layout(swept):
    settings = json.loads((swept / "sweep.json").read_text())
    assert settings["methods"] == ["hpa-moec", "sac-h", "rule"] and settings["seeds"] == [0, 1]
    assert settings["steps"] == 64 and settings["env_overrides"] == {"duration": 10}
    for method in ("hpa-moec", "sac-h"):
        for seed in (0, 1):
            run = swept / method / f"seed{seed}"
            done = json.loads((run / "done.json").read_text())
            assert done["num_timesteps"] >= 64 and done["how"] == "trained"
            cfg = json.loads((run / "config.json").read_text())
            assert cfg["method"] == method and cfg["train"]["seed"] == seed and cfg["env_config"]["duration"] == 10
            assert (run / "checkpoints" / "latest.pt").exists()
            ep = pd.read_csv(run / "eval" / "sim.csv")
            assert list(ep["episode"]) == [0, 1, 2]
            assert list(ep["seed"]) == [DEFAULT_EVAL_SEED + k for k in range(3)]  # shared test episodes
            summary = json.loads((run / "eval" / "sim.json").read_text())
            assert summary["episodes"] == 3 and summary["run_seed"] == seed
            log = (run / "train.log").read_text()
            assert "training 64 transitions" in log and "100%" in log  # the run's progress bar
    assert sorted(p.name for p in (swept / "rule").iterdir()) == ["seed0"]  # one deterministic run
    assert (swept / "rule" / "seed0" / "eval" / "sim.csv").exists()
    assert not (swept / "rule" / "seed0" / "done.json").exists()


def test_rerun_skips_finished_runs(swept, capsys):
    stamps = {p: p.stat().st_mtime_ns for p in swept.glob("*/seed*/*.json")}
    stamps.update({p: p.stat().st_mtime_ns for p in swept.glob("*/seed*/eval/*.csv")})
    rc = _sweep(swept, "--methods", "hpa-moec,sac-h,rule", "--seeds", "0-1", "--steps", "64",
                "--set", "learning_starts=32", "--set", "log_interval=16", "--checkpoint-every", "32")
    assert rc == 0
    assert "5 of 5 runs already finished" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    # other settings into the same folder are refused
    assert _sweep(swept, "--methods", "hpa-moec", "--seeds", "0", "--steps", "200") == 2
    assert "other settings (steps: 64 in the folder vs 200 now" in capsys.readouterr().err


def test_interrupted_run_resumes_from_its_checkpoint(tmp_path, capsys):
    """A run that died after its checkpoint at 40 transitions (logs already past it) is resumed by the
    re-run and finished; nothing else is redone."""
    import torch

    from hpamoec.experiments.train import train

    out = tmp_path / "runs"
    run = out / "hpa-moec" / "seed0"

    class Killed(Exception):
        pass

    def die(agent):
        if agent.num_timesteps >= 56:  # past the checkpoint at 40, before the end at 120
            raise Killed

    over = {"learning_starts": "16", "batch_size": "16", "log_interval": "8"}
    with pytest.raises(Killed):  # exactly what the sweep's worker would have run, interrupted
        train("hpa-moec", preset="cpu", steps=120, num_envs=2, seed=0, out=run, overrides=over,
              env_overrides={"duration": 10}, checkpoint_every=40, callback=die)
    ckpt = run / "checkpoints" / "latest.pt"
    assert torch.load(ckpt, map_location="cpu", weights_only=False)["counters"]["num_timesteps"] == 40
    assert pd.read_csv(run / "progress.csv")["step"].max() > 40  # rows written after the checkpoint
    args = ["--methods", "hpa-moec,rule", "--seeds", "0", "--steps", "120", "--checkpoint-every", "40",
            "--set", "learning_starts=16", "--set", "batch_size=16", "--set", "log_interval=8"]
    assert _sweep(out, *args) == 0
    done = json.loads((run / "done.json").read_text())
    assert done["how"] == "resumed" and done["num_timesteps"] == 120
    assert "resuming from checkpoints/latest.pt" in (run / "train.log").read_text()
    assert torch.load(ckpt, map_location="cpu", weights_only=False)["counters"]["num_timesteps"] == 120
    progress = pd.read_csv(run / "progress.csv")
    assert progress["step"].is_unique and progress["step"].is_monotonic_increasing  # no duplicated rows
    assert progress["step"].max() == 120
    assert (run / "eval" / "sim.csv").exists()
    # a finished run is not redone; a lost evaluation is
    (run / "eval" / "sim.csv").unlink()
    stamp = (run / "done.json").stat().st_mtime_ns
    assert _sweep(out, *args) == 0
    assert (run / "done.json").stat().st_mtime_ns == stamp and (run / "eval" / "sim.csv").exists()
    assert "trained already (done.json), skipping training" in (run / "train.log").read_text()


def test_failed_runs_are_listed_with_their_logs(tmp_path, capsys):
    out = tmp_path / "runs"
    # passes config validation, fails in the worker (a 10^12-transition buffer does not fit in memory)
    rc = _sweep(out, "--methods", "hpa-moec,rule", "--seeds", "0", "--steps", "8", "--set", "buffer_size=1000000000000")
    assert rc == 1
    err = capsys.readouterr().err
    log = out / "hpa-moec" / "seed0" / "train.log"
    assert "1 of 2 runs failed" in err and f"hpa-moec/seed0: see {log}" in err
    assert "Traceback" in log.read_text() and "but this machine has" in log.read_text()
    assert not (out / "hpa-moec" / "seed0" / "done.json").exists()
    assert (out / "rule" / "seed0" / "eval" / "sim.csv").exists()  # the other run was not affected


@pytest.mark.slow
def test_ray_backend(tmp_path, capsys):
    pytest.importorskip("ray")
    out = tmp_path / "runs"
    rc = _sweep(out, "--methods", "hpa-moec,rule", "--seeds", "0-1", "--steps", "16", "--backend", "ray",
                "--workers", "2")
    assert rc == 0
    assert "3 runs on ray in 2 processes" in capsys.readouterr().out  # hpa-moec's two seeds: one population task
    for s in (0, 1):
        assert json.loads((out / "hpa-moec" / f"seed{s}" / "done.json").read_text())["num_timesteps"] >= 16
        assert len(pd.read_csv(out / "hpa-moec" / f"seed{s}" / "eval" / "sim.csv")) == 3
    assert len(pd.read_csv(out / "rule" / "seed0" / "eval" / "sim.csv")) == 3


# ---------------------------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------------------------
def _expected(swept: Path) -> dict[tuple[str, str], tuple[float, float]]:
    """(method, metric) -> (mean, std over seeds), recomputed from the per-episode CSVs."""
    out = {}
    for method in ("hpa-moec", "sac-h", "rule"):
        per_seed = {k: [] for k in ("AR", "AS", "NL", "NL_crossings", "VS", "VA", "CR_step", "CR_episode")}
        for csv in sorted((swept / method).glob("seed*/eval/sim.csv")):
            ep = pd.read_csv(csv)
            for k in ("AR", "AS", "NL", "NL_crossings", "VS", "VA", "CR_episode"):
                per_seed[k].append(ep[k].mean())
            unsafe = np.maximum(ep["collision"], ep["offroad"]).sum()
            per_seed["CR_step"].append(100.0 * unsafe / ep["steps"].sum())
        for k, v in per_seed.items():
            out[(method, k)] = (float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else math.nan)
    return out


def test_report_tables_equal_the_episode_csvs(swept, tmp_path):
    rep = tmp_path / "report"
    assert main(["report", str(swept), "--out", str(rep)]) == 0
    names = {p.name for p in rep.iterdir()}
    for f in ("report.md", "summary.csv", "per_seed.csv", "table_sim_comparison.md", "table_sim_comparison.tex",
              "table_sim_ablation.md", "table_sim_ablation.tex", "fig_train_comparison.png",
              "fig_train_ablation.png", "fig_test_sim_comparison.png", "fig_test_sim_ablation.png", "fig_eu.png"):
        assert f in names, f
    assert not any("highd" in n for n in names)  # no HighD evaluation in this sweep
    for png in rep.glob("*.png"):
        with Image.open(png) as im:
            assert im.size[0] > 800 and im.size[1] > 300
    summary = pd.read_csv(rep / "summary.csv")
    expected = _expected(swept)
    for (method, metric), (mean, std) in expected.items():
        row = summary[(summary.method == method) & (summary.metric == metric) & (summary.scenario == "sim")]
        assert len(row) == 1
        assert row["mean"].iloc[0] == pytest.approx(mean, rel=1e-12, abs=1e-12)
        if math.isnan(std):
            assert math.isnan(row["std"].iloc[0])
        else:
            assert row["std"].iloc[0] == pytest.approx(std, rel=1e-12, abs=1e-12)
    # the Markdown table shows the same numbers, rounded, in the paper's row order, with the paper's rows
    lines = (rep / "table_sim_comparison.md").read_text().splitlines()
    body = [ln for ln in lines if ln.startswith("| ") and not ln.startswith("| Method")]
    names_in_order = [ln.split("|")[1].strip() for ln in body]
    assert names_in_order == ["SAC-H", "*↳ SAC-H (paper)*", "HPA-MoEC", "*↳ HPA-MoEC (paper)*", "Rule-based"]
    hpa = body[2].split("|")[2:-1]
    m, s = expected[("hpa-moec", "AR")]
    assert hpa[0].strip() == f"{m:.3f} ± {s:.3f}"
    m, s = expected[("hpa-moec", "NL_crossings")]
    assert hpa[3].strip() == f"{m:.2f} ± {s:.2f}"
    m, s = expected[("hpa-moec", "CR_step")]
    assert hpa[6].strip() == f"{m:.3f} ± {s:.3f}"
    assert hpa[8].strip() == "2"  # seeds
    paper = [c.strip() for c in body[3].split("|")[2:-1]]
    # the paper reports NL only (its NL crossings cell is empty)
    assert paper[:7] == ["*0.932*", "*10.87*", "*7.14*", "–", "*0.0019*", "*0.181*", "*0.04*"]
    assert PAPER_RESULTS["sim"]["hpa-moec"]["AR"] == 0.932
    rule = [c.strip() for c in body[4].split("|")[2:-1]]
    assert rule[0] == f"{expected[('rule', 'AR')][0]:.3f}"  # one run: no ± part
    tex = (rep / "table_sim_comparison.tex").read_text()
    assert r"\label{table:test comp}" in tex and r"\textit{paper}" in tex and r"$\pm$" in tex


# ---------------------------------------------------------------------------------------------
# render
# ---------------------------------------------------------------------------------------------
def test_render_frames_every_tick(tmp_path):
    import gymnasium as gym

    import hpamoec.envs  # noqa: F401
    from hpamoec.experiments.render import RandomPolicy, record_episode

    env = gym.make("hpamoec/Highway-v0", config={"duration": 3.0}, render_mode="rgb_array")
    frames, info = record_episode(RandomPolicy(env, seed=1), env, seed=1)
    ticks_per_decision = env.unwrapped.config["simulation_frequency"] // env.unwrapped.config["policy_frequency"]
    assert len(frames) == 1 + info["decisions"] * ticks_per_decision
    assert all(f.shape == frames[0].shape and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # the scene moves between ticks
    assert "step" not in vars(env.unwrapped.core.sim)  # the tick hook is removed afterwards


def test_render_command_rule_and_checkpoint(swept, tmp_path, capsys):
    gif = tmp_path / "rule.gif"
    assert main(["render", "--algo", "rule", "--seconds", "2", "--out", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 10
    assert "rule: 2 decisions" in capsys.readouterr().out
    gif = tmp_path / "hpa.gif"
    assert main(["render", str(swept / "hpa-moec" / "seed0"), "--seconds", "2", "--out", str(gif)]) == 0
    assert gif.exists() and "hpa-moec:" in capsys.readouterr().out
    assert main(["render", "--algo", "sac-h", "--out", str(gif)]) == 2
    assert "needs a checkpoint" in capsys.readouterr().err


def test_exploration_figure_from_progress(tmp_path):
    """The uncertainty-branch figure reads the logged columns and the run's sigma^2_th; a run
    without them (e.g. a baseline) gives no figure."""
    from hpamoec.experiments.report import figure_exploration

    run = tmp_path / "hpa-moec" / "seed0"
    run.mkdir(parents=True)
    steps = np.arange(500, 5001, 500)
    pd.DataFrame({"step": steps, "train/varsigma": np.geomspace(1, 0.01, len(steps)),
                  "train/sigma2_e": np.linspace(0.01, 0.2, len(steps)),
                  "train/explore_share": np.linspace(0.9, 0.0, len(steps)),
                  "train/option_entropy": [0.8] * 9 + [np.nan],
                  "train/picked_most_uncertain": [0.6] * 9 + [np.nan]}).to_csv(run / "progress.csv", index=False)
    (run / "config.json").write_text(json.dumps({"agent": {"sigma_threshold": 0.01}}))
    out = figure_exploration({0: run}, tmp_path / "fig.png")
    assert out == tmp_path / "fig.png"
    w, h = Image.open(out).size
    assert w > 300 and h > 200
    other = tmp_path / "sac-h" / "seed0"
    other.mkdir(parents=True)
    pd.DataFrame({"step": steps, "train/actor_loss": 0.0}).to_csv(other / "progress.csv", index=False)
    assert figure_exploration({0: other}, tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()


def _tree(run: Path) -> list[str]:
    return sorted(str(p.relative_to(run)) for p in run.rglob("*") if p.is_file() and "tb" not in p.parts)


def test_population_sweep_gives_the_folders_of_one_process_per_run(tmp_path, capsys):
    """2 methods x 3 seeds: the default (each method's seeds as one population process) writes the
    same per-seed folders as --one-process-per-run, with the same step rows and (float32 tolerance)
    the same weights; resuming and the failure listing work per seed."""
    import torch

    args = ["--methods", "hpa-moec,hpa-mo", "--seeds", "0-2", "--steps", "48", "--workers", "2",
            "--set", "learning_starts=16", "--set", "batch_size=16", "--set", "log_interval=16",
            "--checkpoint-every", "32"]
    assert _sweep(tmp_path / "pop", *args) == 0
    assert "6 runs on local in 2 processes" in capsys.readouterr().out
    assert _sweep(tmp_path / "one", *args, "--one-process-per-run") == 0
    assert "6 runs on local in 6 processes" in capsys.readouterr().out
    for method in ("hpa-moec", "hpa-mo"):
        for seed in (0, 1, 2):
            a, b = tmp_path / "pop" / method / f"seed{seed}", tmp_path / "one" / method / f"seed{seed}"
            assert _tree(a) == _tree(b)
            ca, cb = (json.loads((r / "config.json").read_text()) for r in (a, b))
            assert ca == cb
            assert list(pd.read_csv(a / "progress.csv")["step"]) == list(pd.read_csv(b / "progress.csv")["step"])
            assert json.loads((a / "done.json").read_text())["num_timesteps"] == 48
            wa, wb = (torch.load(r / "checkpoints" / "latest.pt", map_location="cpu", weights_only=False)
                      for r in (a, b))
            for k in wa["actor"]:
                torch.testing.assert_close(wa["actor"][k], wb["actor"][k], rtol=1e-4, atol=1e-5)
            assert "as one population of 3" in (a / "train.log").read_text()
            assert len(pd.read_csv(a / "eval" / "sim.csv")) == 3
    # one more seed per method into the same folder: only the new runs train
    assert _sweep(tmp_path / "pop", *[x if x != "0-2" else "0-3" for x in args]) == 0
    out = capsys.readouterr().out
    assert "6 of 8 runs already finished" in out and "2 runs on local in 2 processes" in out
    assert json.loads((tmp_path / "pop" / "hpa-mo" / "seed3" / "done.json").read_text())["how"] == "trained"


def test_population_task_failure_lists_every_seed(tmp_path, capsys):
    out = tmp_path / "runs"
    rc = _sweep(out, "--methods", "hpa-moec", "--seeds", "0-1", "--steps", "8", "--set", "buffer_size=1000000000000")
    assert rc == 1
    err = capsys.readouterr().err
    assert "2 of 2 runs failed" in err
    for s in (0, 1):
        log = out / "hpa-moec" / f"seed{s}" / "train.log"
        assert f"hpa-moec/seed{s}: see {log}" in err and "Traceback" in log.read_text()


def test_resume_population_groups_by_checkpoint_step(tmp_path):
    """Two seeds stopped at their checkpoint at 32 resume as one population, a third with no
    checkpoint starts fresh (its own population): all finish with one row per step."""
    from hpamoec.experiments.train import train_population

    out = tmp_path / "runs"
    args = ["--methods", "hpa-moec", "--seeds", "0-2", "--steps", "64", "--checkpoint-every", "32",
            "--set", "learning_starts=16", "--set", "batch_size=16", "--set", "log_interval=16"]
    assert _sweep(out, *args, "--workers", "1", "--seeds", "9") == 0  # writes sweep.json (seed 9 only)

    class Killed(Exception):
        pass

    def die(member):
        if member.num_timesteps >= 40:
            raise Killed

    over = {"learning_starts": "16", "batch_size": "16", "log_interval": "16"}
    with pytest.raises(Killed):
        train_population("hpa-moec", [0, 1], [out / "hpa-moec" / "seed0", out / "hpa-moec" / "seed1"],
                         preset="cpu", steps=64, num_envs=2, overrides=over, env_overrides={"duration": 10},
                         checkpoint_every=32, callback=die)
    assert _sweep(out, *args) == 0
    for s, how in ((0, "resumed"), (1, "resumed"), (2, "trained")):
        run = out / "hpa-moec" / f"seed{s}"
        assert json.loads((run / "done.json").read_text())["how"] == how
        steps = pd.read_csv(run / "progress.csv")["step"]
        assert steps.is_unique and steps.max() == 64


def test_a_resumed_run_trains_on_the_sweeps_device(tmp_path, monkeypatch):
    """The sweep's --device reaches the resume of an interrupted run, as it reaches a fresh run (a
    resume used to keep the checkpoint's device while sweep.json recorded the new one)."""
    import hpamoec.experiments.train as tr
    from hpamoec.experiments import worker

    class Resumed(Exception):
        pass

    seen = {}

    def fake_resume(run_dir, **kw):
        seen.update(kw)
        raise Resumed

    monkeypatch.setattr(tr, "resume", fake_resume)
    run = tmp_path / "hpa-moec" / "seed0"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "latest.pt").write_bytes(b"")
    with pytest.raises(Resumed):
        worker._run_one(tmp_path, {"steps": 10, "device": "cuda:1", "torch_threads": 1}, "hpa-moec", 0)
    assert seen["device"] == "cuda:1" and seen["steps"] == 10
