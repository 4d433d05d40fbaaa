"""`hpamoec sweep --eval-at`: each learning run's step checkpoint at the chosen
training budgets is evaluated on sim into RUN/eval/steps/sim_{m:08d}.csv / .json.

One tiny sweep (hpa-moec as a population of 2 seeds, sac-h as 2 single runs; 64 transitions on
B = 2 roads with a checkpoint every 16, so step checkpoints at 16, 32, 48, 64; 5 s episodes; 4
final and 2 milestone test episodes) with --eval-at 16,48,64: milestone 16 evaluates
step_00000016.pt, 48 step_00000048.pt, and 64 (the final budget) has no file of its own. A
milestone off the checkpoint grid (20 with a checkpoint every 16) is refused: it would be tested
on step 32 under the label 20.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from _cli import copy_sweep, mtimes, one_line_error
from hpamoec.cli import main
from hpamoec.experiments import runs
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED

TINY = ["--num-envs", "2", "--episodes", "4", "--env-set", "duration=5", "--eval-num-envs", "2",
        "--set", "hidden_sizes=8", "--set", "batch_size=8", "--set", "buffer_size=64", "--set", "learning_starts=8",
        "--set", "log_interval=16", "--set", "hpa-moec:num_critics=2", "--set", "hpa-moec:num_candidates=2",
        "--device", "cpu", "--workers", "1"]
RUNS = [(m, s) for m in ("hpa-moec", "sac-h") for s in (0, 1)]
EXPECTED_STEP = {16: 16, 48: 48}  # the kept step at each milestone on the grid 16, 32, 48, 64


def _tiny(methods: str) -> list[str]:
    """TINY without the --set METHOD:... of methods not in ``methods``."""
    out: list[str] = []
    for flag, value in zip(TINY[::2], TINY[1::2]):
        if ":" not in value.split("=")[0] or value.split(":")[0] in methods.split(","):
            out += [flag, value]
    return out


def _sweep(out: Path, *extra: str, methods: str = "hpa-moec,sac-h", seeds: str = "0-1") -> int:
    return main(["sweep", "--methods", methods, "--seeds", seeds, "--steps", "64", "--checkpoint-every", "16",
                 "--out", str(out), *_tiny(methods), *extra])


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("evalat") / "s"
    assert _sweep(out, "--eval-at", "16,48,64", "--eval-at-episodes", "2") == 0
    return out


def _stamps(root: Path) -> dict[Path, int]:
    """mtimes of every evaluation file and done.json."""
    return mtimes(root, "*/seed*/eval/**/*.*", "*/seed*/done.json")


def _metrics(rows: pd.DataFrame) -> pd.DataFrame:
    return rows.drop(columns=["method"]).reset_index(drop=True)


@pytest.mark.slow  # the tiny sweep: ~25 s on 1 core
def test_milestone_files_name_the_checkpoint_they_evaluated(swept):
    settings = json.loads((swept / "sweep.json").read_text())
    assert settings["eval_at"] == [16, 48, 64] and settings["eval_at_episodes"] == 2
    for method, seed in RUNS:
        run = swept / method / f"seed{seed}"
        assert json.loads((run / "done.json").read_text())["num_timesteps"] == 64
        assert sorted(runs.step_checkpoints(run)) == [16, 32, 48, 64]
        assert sorted(p.name for p in (run / "eval" / "steps").iterdir()) == [
            "sim_00000016.csv", "sim_00000016.json", "sim_00000048.csv", "sim_00000048.json"]  # none for 64
        for m, step in EXPECTED_STEP.items():
            info = json.loads((run / "eval" / "steps" / f"sim_{m:08d}.json").read_text())
            assert (info["milestone"], info["num_timesteps"], info["episodes"]) == (m, step, 2)
            assert info["checkpoint"] == f"checkpoints/step_{step:08d}.pt"  # relative to the run folder
            assert (run / info["checkpoint"]).is_file()
            assert info["scenario"] == "sim" and info["run_seed"] == seed and info["env_config"]["duration"] == 5
            rows = pd.read_csv(run / "eval" / "steps" / f"sim_{m:08d}.csv")
            assert list(rows["seed"]) == [DEFAULT_EVAL_SEED, DEFAULT_EVAL_SEED + 1]
        assert runs.is_finished(run, method, settings)
    assert "as one population of 2" in (swept / "hpa-moec" / "seed0" / "train.log").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("method", ["hpa-moec", "sac-h"])
def test_first_n_episodes_of_a_longer_evaluation_equal_an_n_episode_one(swept, method):
    """Evaluation is batch-invariant and seeded by episode: the final 4-episode eval/sim.csv (2
    roads) starts with the rows of a 2-episode evaluation of latest.pt on 1 road, and a milestone
    CSV is the first 2 rows of a 4-episode evaluation of its step checkpoint on 3 roads. A step
    checkpoint loads without any replay buffer."""
    from hpamoec.agents.registry import load_agent, run_env_config
    from hpamoec.experiments.evaluate import evaluate

    run = swept / method / "seed0"
    env_config, _ = run_env_config(run / "checkpoints" / "latest.pt")
    final = load_agent(run / "checkpoints" / "latest.pt", env=None, device="cpu")
    short = evaluate(final, method, env_config, episodes=2, num_envs=1)
    full = pd.read_csv(run / "eval" / "sim.csv")
    assert len(full) == 4
    pd.testing.assert_frame_equal(_metrics(full.head(2)), _metrics(pd.DataFrame(short["rows"])), check_exact=True,
                                  check_like=True)

    step = load_agent(run / "checkpoints" / "step_00000048.pt", env=None, device="cpu")
    assert step.num_timesteps == 48
    buffer = step.buffer if method == "hpa-moec" else step.model.replay_buffer
    assert (len(buffer) if method == "hpa-moec" else buffer.size()) == 0  # networks only
    longer = pd.DataFrame(evaluate(step, method, env_config, episodes=4, num_envs=3)["rows"])
    milestone = pd.read_csv(run / "eval" / "steps" / "sim_00000048.csv")
    pd.testing.assert_frame_equal(_metrics(milestone), _metrics(longer.head(2)), check_exact=True, check_like=True)
    assert not _metrics(milestone).equals(_metrics(full.head(2)))  # another checkpoint, other episodes


@pytest.mark.slow  # the tiny sweep: ~25 s on 1 core
def test_rerun_skips_milestones_and_a_deleted_one_is_made_again(swept, tmp_path, capsys):
    out = copy_sweep(swept, tmp_path)
    stamps = _stamps(out)
    assert _sweep(out, "--eval-at", "16,48,64", "--eval-at-episodes", "2") == 0
    assert "4 of 4 runs already finished" in capsys.readouterr().out
    assert _stamps(out) == stamps
    gone = out / "sac-h" / "seed0" / "eval" / "steps" / "sim_00000016.csv"
    before = gone.read_text()
    gone.unlink()
    settings = runs.load_settings(out)
    assert [runs.is_finished(out / m / f"seed{s}", m, settings) for m, s in RUNS] == [True, True, False, True]
    assert _sweep(out) == 0  # --eval-at omitted: the folder's milestones
    assert "3 of 4 runs already finished" in capsys.readouterr().out
    assert gone.read_text() == before  # the same checkpoint on the same episodes
    now, redone = _stamps(out), (gone, gone.with_suffix(".json"))
    assert {p: now[p] for p in stamps if p not in redone} == {p: t for p, t in stamps.items() if p not in redone}
    assert now[gone.with_suffix(".json")] != stamps[gone.with_suffix(".json")]
    log = (out / "sac-h" / "seed0" / "train.log").read_text()
    assert "trained already (done.json), skipping training" in log
    assert "eval/steps/sim_00000048.csv exists, skipping" in log and "eval/sim.csv exists, skipping" in log


@pytest.mark.slow  # the tiny sweep: ~25 s on 1 core
def test_changed_milestones_evaluate_without_retraining(swept, tmp_path, capsys):
    """A new budget and another episode count into a finished sweep: no run trains again; the
    new milestone is evaluated, and files of the old episode count are evaluated again."""
    out = copy_sweep(swept, tmp_path)
    run = out / "sac-h" / "seed0"
    done = (run / "done.json").stat().st_mtime_ns
    assert _sweep(out, "--eval-at", "32,48", methods="sac-h", seeds="0") == 0
    settings = runs.load_settings(out)
    assert settings["eval_at"] == [32, 48] and settings["eval_at_episodes"] == 2  # given: replaced; omitted: kept
    info = json.loads((run / "eval" / "steps" / "sim_00000032.json").read_text())
    assert (info["num_timesteps"], info["milestone"]) == (32, 32)
    assert (run / "done.json").stat().st_mtime_ns == done
    assert not runs.is_finished(out / "hpa-moec" / "seed0", "hpa-moec", settings)  # lacks milestone 32
    capsys.readouterr()
    assert _sweep(out, "--eval-at-episodes", "3", methods="sac-h", seeds="0") == 0
    for m in (32, 48):
        assert len(pd.read_csv(run / "eval" / "steps" / f"sim_{m:08d}.csv")) == 3
    assert (run / "done.json").stat().st_mtime_ns == done
    assert _sweep(out, "--eval-at", "none", methods="sac-h", seeds="0") == 0
    assert runs.load_settings(out)["eval_at"] == [] and runs.is_finished(out / "hpa-moec" / "seed0", "hpa-moec",
                                                                      runs.load_settings(out))


@pytest.mark.parametrize("argv, needles", [
    (["--eval-at", "20,abc"], ["--eval-at '20,abc'", "integers"]),
    (["--eval-at", "0,20"], ["--eval-at 0,20", "0 is outside [1, --steps 64]"]),
    (["--eval-at", "20,65"], ["--eval-at 20,65", "65 is outside [1, --steps 64]"]),
    (["--eval-at", "40,20"], ["--eval-at 40,20", "sorted and unique"]),
    (["--eval-at", "20,20"], ["--eval-at 20,20", "sorted and unique"]),
    (["--eval-at", ","], ["--eval-at ','", "no budget given"]),
    (["--eval-at", "20,32", "--eval-at-episodes", "2"],
     ["--eval-at 20 is not a multiple of hpa-moec's checkpoint_every 16", "near 32 and labelled 20"]),
    (["--eval-at", "20", "--eval-at-episodes", "0"], ["--eval-at-episodes must be >= 1 and <= --episodes 4", "got 0"]),
    (["--eval-at", "20", "--eval-at-episodes", "5"], ["--eval-at-episodes must be >= 1 and <= --episodes 4", "got 5"]),
    (["--eval-at", "20"], ["--eval-at-episodes 100 must be <= --episodes 4", "default is 100"]),
    (["--eval-at", "20", "--eval-at-episodes", "2", "--checkpoint-every", "0"],
     ["--eval-at needs step checkpoints", "hpa-moec keeps none", "checkpoint_every = 0", "--checkpoint-every N > 0"]),
    (["--eval-at", "32", "--eval-at-episodes", "2", "--set", "sac-h:save_step_checkpoints=false"],
     ["--eval-at needs step checkpoints", "sac-h keeps none", "save_step_checkpoints = False"]),
])
def test_bad_eval_at_flags_are_one_line_errors(tmp_path, capsys, argv, needles):
    out = tmp_path / "s"
    args = ["sweep", "--methods", "hpa-moec,sac-h", "--seeds", "0", "--steps", "64", "--out", str(out), *TINY, *argv]
    if "--checkpoint-every" not in argv:
        args += ["--checkpoint-every", "16"]
    assert main(args) == 2
    one_line_error(capsys, *needles)
    assert not out.exists()


def test_the_checkpoint_of_a_milestone_is_the_first_at_or_after_it(tmp_path):
    run = tmp_path / "hpa-moec" / "seed0"
    (run / "checkpoints").mkdir(parents=True)
    for name in ("step_00005008.pt", "step_00010000.pt", "step_00015008.pt", "latest.pt", ".step_00020000.pt.x.tmp"):
        (run / "checkpoints" / name).write_bytes(b"")
    assert runs.checkpoint_for_milestone(run, 10000) == (10000, run / "checkpoints" / "step_00010000.pt")
    assert runs.checkpoint_for_milestone(run, 10001)[0] == 15008
    assert runs.checkpoint_for_milestone(run, 1)[0] == 5008
    with pytest.raises(ValueError) as err:
        runs.checkpoint_for_milestone(run, 20000)
    msg = str(err.value)
    assert str(run) in msg and "milestone 20000" in msg and "5008, 10000, 15008" in msg and "--checkpoint-every" in msg
    assert len(msg.splitlines()) == 1


def test_is_finished_wants_every_milestone_below_the_final_step_count(tmp_path):
    """Milestones below done.json's num_timesteps need their CSV with a JSON of the current episode
    count; one at the final budget needs nothing (eval/sim.csv stands for it)."""
    run = tmp_path / "sac-h" / "seed0"
    (run / "eval").mkdir(parents=True)
    (run / "done.json").write_text(json.dumps({"num_timesteps": 64}))
    (run / "eval" / "sim.csv").write_text("x\n")
    (run / "eval" / "sim.json").write_text(json.dumps({"episodes": 200}))
    settings = {"steps": 64, "scenarios": ["sim"], "eval_at": [20, 64], "eval_at_episodes": 2}
    assert not runs.is_finished(run, "sac-h", settings)
    csv = runs.milestone_csv(run, 20)
    assert csv == run / "eval" / "steps" / "sim_00000020.csv"
    csv.parent.mkdir()
    csv.write_text("x\n")
    assert not runs.is_finished(run, "sac-h", settings)  # no JSON
    csv.with_suffix(".json").write_text(json.dumps({"episodes": 3}))
    assert not runs.is_finished(run, "sac-h", settings)  # another episode count
    csv.with_suffix(".json").write_text(json.dumps({"episodes": 2}))
    assert runs.is_finished(run, "sac-h", settings)
    assert runs.milestones_to_evaluate(settings, 64) == [20]
    assert runs.is_finished(run, "sac-h", {**settings, "eval_at": [64]})
    assert not runs.is_finished(run, "sac-h", {**settings, "eval_at": [20, 40]})
    assert runs.is_finished(tmp_path / "rule" / "seed0", "rule", {**settings, "scenarios": []})  # no milestones
