"""One run's settings (experiments/run_settings.py): the shared flags' help is its field docs, the
committed sweep.json / front.json files give their runs the settings they were trained with, and
train() takes a RunSettings or keywords, not both."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hpamoec.experiments import runs
from hpamoec.experiments.cli_args import ARGUMENTS
from hpamoec.experiments.run_settings import RunSettings
from hpamoec.experiments.train import train, train_population
from hpamoec.utils.config import field_docs

ROOT = Path(__file__).resolve().parents[2]

FLAGS = {"--preset": "preset", "--recipe": "recipe", "--steps": "steps", "--num-envs": "num_envs", "--seed": "seed",
         "--checkpoint-every": "checkpoint_every", "--eval-every": "eval_every", "--val-episodes": "val_episodes",
         "--device": "device", "--engine": "engine"}


@pytest.mark.parametrize("flag", sorted(FLAGS))
def test_a_shared_flags_help_starts_with_its_run_settings_field_doc(flag):
    text = field_docs(RunSettings)[FLAGS[flag]].rstrip(".")
    assert text and ARGUMENTS[flag]["help"].startswith(text)


def test_an_old_sweep_json_gives_its_runs_the_settings_from_before_recipes_and_validation():
    """results/cpu20k predates --recipe, --eval-every and --val-episodes (no keys): its runs counted
    as the paper recipe without validation, 20 validation episodes (runs.OLD_DEFAULTS)."""
    settings = runs.load_settings(ROOT / "results" / "cpu20k")
    assert not {"recipe", "eval_every", "val_episodes"} & set(settings)
    run = runs.run_settings_of(settings, "sac-h", settings["overrides"]["sac-h"], seed=2)
    assert run == RunSettings("sac-h", preset="cpu", recipe="paper", steps=20000, num_envs=16, seed=2, overrides={},
                              env_overrides={}, checkpoint_every=None, eval_every=0, val_episodes=20, device="auto",
                              engine="ours", torch_threads=1)


def test_a_newer_sweep_json_and_the_committed_front_json_give_what_they_hold():
    settings = runs.load_settings(ROOT / "results" / "size50k-paper")
    run = runs.run_settings_of(settings, "hpa-moec", {"lr": "1"})
    assert (run.preset, run.recipe, run.steps, run.eval_every, run.val_episodes, run.checkpoint_every) == (
        "paper", "authors", 50000, 10000, 20, 2000)
    assert run.overrides == {"lr": "1"} and run.seed == 0
    front = json.loads((ROOT / "results" / "front50k" / "front.json").read_text())
    run = runs.run_settings_of(front, "hpa", front["overrides"], seed=1)
    assert run == RunSettings("hpa", preset="cpu", steps=50000, num_envs=16, seed=1, overrides={}, env_overrides={})
    assert run.torch_threads is None  # a front.json has none: the process's threads stay


def test_train_takes_a_run_settings_or_keywords_not_both(tmp_path):
    run = RunSettings("hpa-moec", preset="cpu", steps=16, num_envs=2)
    for call in (lambda: train(run, out=tmp_path / "a", steps=32),
                 lambda: train_population(run, [0], [tmp_path / "b"], preset="paper")):
        with pytest.raises(TypeError, match="takes no settings keywords"):
            call()
    with pytest.raises(TypeError):
        train("hpa-moec", out=tmp_path / "c", stepz=16)  # not a RunSettings field
    assert not any(tmp_path.iterdir())  # refused before anything was written
