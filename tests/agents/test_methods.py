"""The method table (agents/methods.py): one omega, checkpoint headers, agent-class contract."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from hpamoec.agents import HPAMoEC
from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.agents.registry import checkpoint_method, load_agent
from hpamoec.envs import HighwayVectorEnv
from hpamoec.utils.runlog import read_checkpoint_header

torch.set_num_threads(1)
SMALL = {"hidden_sizes": (8,), "batch_size": 8, "buffer_size": 64, "learning_starts": 8, "num_critics": 2,
         "num_candidates": 2, "device": "cpu", "log_interval": 8, "checkpoint_every": 0}


def test_omega_follows_the_env_weights_and_back():
    spec = method_spec("hpa-moec")
    cfg, env = spec.resolve("cpu", {"omega": "0.3,0.7"}, {})
    assert cfg.omega == (0.3, 0.7) and env["reward"]["weights"] == (0.3, 0.7)
    cfg, env = spec.resolve("cpu", {}, {"reward": {"weights": [0.8, 0.2]}})
    assert cfg.omega == (0.8, 0.2) and env["reward"]["weights"] == (0.8, 0.2)
    cfg, env = spec.resolve("cpu", {"omega": "0.5,0.5"}, {"reward": {"weights": [0.5, 0.5]}})  # agreeing: fine
    assert cfg.omega == env["reward"]["weights"] == (0.5, 0.5)
    # SB3 baselines have no omega: the env's weights are their R_base
    _, env = method_spec("sac-h").resolve("cpu", {}, {"reward": {"weights": [0.8, 0.2]}})
    assert env["reward"]["weights"] == (0.8, 0.2)


def test_omega_mismatch_is_refused_naming_both_keys(capsys, tmp_path):
    with pytest.raises(ValueError, match=r"--set omega=0.5,0.5 and --env-set reward.weights=\[0.3, 0.7\] disagree"):
        method_spec("hpa").resolve("cpu", {"omega": "0.5,0.5"}, {"reward": {"weights": [0.3, 0.7]}})
    env = HighwayVectorEnv(1, config={"action": {"type": "hybrid"}, "reward": {"weights": (0.5, 0.5)}})
    with pytest.raises(ValueError, match=r"agent omega \(0.4, 0.6\) differs from the env's reward.weights \(0.5, 0.5\)"):
        HPAMoEC(env, method_spec("hpa-moec").make_config("cpu", SMALL))
    # a single env, bare or wrapped, is checked too (it used to be wrapped into a 1-road vector env
    # that declared no weights, so any omega passed)
    import gymnasium as gym

    from hpamoec.envs import HighwayEnv

    single = HighwayEnv(config={"action": {"type": "hybrid"}, "reward": {"weights": (0.7, 0.3)}})
    for e in (single, gym.wrappers.RecordEpisodeStatistics(single)):
        with pytest.raises(ValueError, match=r"agent omega \(0.4, 0.6\) differs from the env's reward.weights \(0.7, 0.3\)"):
            HPAMoEC(e, method_spec("hpa-moec").make_config("cpu", SMALL))
    HPAMoEC(single, method_spec("hpa-moec").make_config("cpu", {**SMALL, "omega": "0.7,0.3"}))  # agreeing: fine
    from hpamoec.cli import main

    rc = main(["train", "--algo", "hpa-moec", "--preset", "cpu", "--steps", "8", "--set", "omega=0.5,0.5",
               "--env-set", "reward.weights=[0.3,0.7]", "--out", str(tmp_path / "r"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "omega" in err and "reward.weights" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()  # refused before anything was written


def test_train_with_env_weights_trains_the_same_omega(tmp_path):
    from hpamoec.experiments.train import train

    own_flags = ("device", "checkpoint_every")  # train takes these as arguments (a --set of them is refused)
    agent, run = train("hpa-moec", preset="cpu", steps=16, num_envs=2, out=tmp_path / "r",
                       overrides={k: v for k, v in SMALL.items() if k not in own_flags},
                       env_overrides={"reward": {"weights": [0.7, 0.3]}}, device="cpu", checkpoint_every=0)
    saved = json.loads((run / "config.json").read_text())
    assert saved["agent"]["omega"] == [0.7, 0.3] and saved["env_config"]["reward"]["weights"] == [0.7, 0.3]
    assert agent.env.reward_weights == (0.7, 0.3) and tuple(agent.omega.tolist()) == pytest.approx((0.7, 0.3))


def test_checkpoint_method_reads_only_the_header(tmp_path, monkeypatch):
    env = HighwayVectorEnv(2, config={"action": {"type": "hybrid"}}, seed=0)
    agent = HPAMoEC(env, method_spec("hpa-mo").make_config("cpu", SMALL), run_dir=tmp_path)
    agent.learn(16)
    header = read_checkpoint_header(tmp_path / "checkpoints" / "latest.pt")
    assert header.pop("env_config") == json.loads(json.dumps(env.config, default=list))  # the env it trained on
    assert header == {"format": HPAMoEC.CHECKPOINT_FORMAT, "method": "hpa-mo", "num_timesteps": 16, "kind": "latest"}

    def no_load(*a, **k):
        raise AssertionError("the payload was unpickled")

    monkeypatch.setattr(torch, "load", no_load)
    assert checkpoint_method(tmp_path) == "hpa-mo"
    assert checkpoint_method(agent.save(tmp_path / "other.pt")) == "hpa-mo"  # save() writes the header too
    monkeypatch.undo()
    back = load_agent(tmp_path, device="cpu")
    obs = np.zeros((2, 42), np.float32)
    assert np.array_equal(back.predict(obs)[0][0], agent.predict(obs)[0][0])


def test_every_agent_class_offers_the_table_contract():
    for name, spec in METHODS.items():
        cls = spec.agent_class
        assert {"paper", "cpu"} <= set(spec.presets), name
        cfg = spec.make_config("cpu")
        assert isinstance(cfg, spec.config_class) and cfg.variant == name
        assert callable(cls.load)
    with pytest.raises(ValueError, match="unknown preset 'stable' for method 'hpa-moec'"):
        method_spec("hpa-moec").make_config("stable")


def test_every_agent_offers_the_instance_contract_and_loads_without_an_env(tmp_path):
    # the instance side (methods.Agent) that train/evaluate/sweep/render read without getattr defaults
    from hpamoec.agents.methods import Agent

    pytest.importorskip("stable_baselines3")
    for name, spec in METHODS.items():
        env = HighwayVectorEnv(2, config=spec.env_config(), seed=0)
        agent = spec.build(env, spec.make_config("cpu"), run_dir=tmp_path / name)
        assert isinstance(agent, Agent), name
        assert agent.config.variant == name and agent.num_timesteps == 0 and agent.env is not None, name
        fields = {f.name for f in dataclasses.fields(agent.config)}
        assert set(agent.config.unread_fields()) <= fields, name  # MethodConfig: names its own fields only
        defining = agent.config.variant_fields()
        assert set(defining) <= fields and all(getattr(agent.config, k) == v for k, v in defining.items()), name
        if spec.learns:
            back = spec.load(agent.save(tmp_path / f"{name}.pt"), device="cpu")
            assert isinstance(back, Agent) and back.config.variant == name and back.num_timesteps == 0, name
        env.close()


def test_envs_declare_reward_dim_weights_and_action_type():
    import gymnasium as gym

    import hpamoec  # noqa: F401  (registers hpamoec/Highway-v0)
    from hpamoec.agents.spaces import declared_reward_dim
    from hpamoec.envs import HighwayEnv, ScalarizeReward, SB3VecEnv

    cfg = {"action": {"type": "box-hybrid"}, "reward": {"weights": (0.3, 0.7)}}
    venv, env = HighwayVectorEnv(2, config=cfg), HighwayEnv(config=cfg)
    for e in (venv, env):
        assert (e.reward_dim, e.reward_weights, e.action_type) == (2, (0.3, 0.7), "box-hybrid")
    sb3 = SB3VecEnv(venv)
    assert (sb3.reward_dim, sb3.action_type) == (1, "box-hybrid") and sb3.weights.tolist() == [0.3, 0.7]
    wrapped = gym.make("hpamoec/Highway-v0", config=cfg)  # TimeLimit/OrderEnforcing wrappers
    assert declared_reward_dim(wrapped) == 2 and declared_reward_dim(ScalarizeReward(wrapped)) == 1
    assert declared_reward_dim(gym.make("CartPole-v1")) == 1
