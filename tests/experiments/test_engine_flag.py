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


@pytest.mark.slow
def test_trained_checkpoint_agrees_across_engines(tmp_path):
    """The same trained checkpoint on the same seeded episodes: AS, NL and CR agree across engines
    (tolerances of docs/engines.md: the engines share the scene, models and MDP; they differ in the
    open road's recycling and in highway-env's one-tick-early crash test)."""
    from hpamoec.agents.registry import load_agent
    from hpamoec.experiments.evaluate import evaluate

    run = tmp_path / "run"
    assert main(["train", "--algo", "hpa-mo", "--preset", "cpu", "--steps", "600", "--num-envs", "4",
                 "--out", str(run), "--env-set", "duration=20", "--no-progress"]) == 0
    cfg = json.loads((run / "config.json").read_text())["env_config"]
    out = {}
    for engine in ("ours", "highway-env"):
        agent = load_agent(run / "checkpoints" / "latest.pt", device="cpu")
        out[engine] = evaluate(agent, "hpa-mo", cfg, episodes=4, num_envs=4, engine=engine)["summary"]
    a, b = out["ours"], out["highway-env"]
    assert abs(a["AS"] - b["AS"]) <= 0.5
    assert abs(a["NL"] - b["NL"]) <= 1.0
    assert abs(a["CR_episode"] - b["CR_episode"]) <= 25.0  # at most one of the four episodes differs
