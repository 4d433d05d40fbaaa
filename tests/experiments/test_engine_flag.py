"""`--engine highway-env` trains and evaluates through the same commands as our engine."""

from __future__ import annotations

import json

import pytest

from hpamoec.cli import main


@pytest.mark.slow
def test_train_and_evaluate_on_highway_env(tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--algo", "hpa-mo", "--preset", "cpu", "--steps", "24", "--num-envs", "2",
                 "--engine", "highway-env", "--out", str(run), "--env-set", "duration=6",
                 "--set", "learning_starts=8", "--set", "batch_size=8", "--no-progress"]) == 0
    conf = json.loads((run / "config.json").read_text())
    assert conf["train"]["engine"] == "highway-env"
    out = tmp_path / "eval.csv"
    assert main(["evaluate", str(run), "--episodes", "2", "--num-envs", "2", "--engine", "highway-env",
                 "--env-set", "duration=4", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["engine"] == "highway-env" and summary["summary"]["episodes"] == 2


def test_unknown_engine_is_refused(tmp_path):
    from hpamoec.envs import make_vector_env

    with pytest.raises(ValueError, match="engine"):
        make_vector_env(1, engine="carla")
