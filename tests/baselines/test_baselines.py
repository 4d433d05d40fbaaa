"""SB3 baselines: configs, network shapes, run folder, save/load/predict, resume, registry."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from hpamoec.agents.baselines import SB3Agent
from hpamoec.agents.sb3_config import DQNConfig, PPOConfig, SACConfig, make_sb3_config, sb3_config_from_dict
from hpamoec.agents.registry import config_class, load_agent, make_agent, make_method_config
from hpamoec.agents.runloop import predict_each_row
from hpamoec.envs import HighwayVectorEnv
from hpamoec.agents.methods import METHODS, env_config_for
from hpamoec.utils.config import field_docs

torch.set_num_threads(1)
BASELINES = ("dqn", "sac-c", "sac-h", "ppo-h")
SHORT = {"duration": 15.0}


def make_env(method, n=8, seed=0):
    return HighwayVectorEnv(n, config=env_config_for(method, SHORT), seed=seed)


# ------------------------------------------------------------------ configs
def test_configs_paper_values_and_method_specifics():
    for m in BASELINES:
        cfg = make_sb3_config(m)
        assert cfg.variant == m
        assert cfg.gamma == 0.9 and cfg.learning_rate == 1e-3 and cfg.batch_size == 256
        assert cfg.hidden_sizes == (256, 256, 256) and cfg.activation == "tanh"
        assert cfg.total_timesteps == 200_000
        if m != "ppo-h":
            assert cfg.buffer_size == 40_000 and cfg.tau == 0.005
        assert all(field_docs(type(cfg)).values()), f"{type(cfg).__name__} has an undocumented field"
    assert isinstance(make_sb3_config("dqn"), DQNConfig)
    assert isinstance(make_sb3_config("ppo-h"), PPOConfig)
    assert make_sb3_config("sac-c").action_noise_std == 0.1  # SAC-C: entropy + Gaussian action noise
    assert make_sb3_config("sac-h").action_noise_std == 0.0
    cpu = make_sb3_config("sac-h", "cpu")
    assert cpu.hidden_sizes == (64, 64) and cpu.buffer_size == 20_000
    assert make_sb3_config("ppo-h", "cpu").rollout_steps == 512


def test_config_overrides_and_errors():
    cfg = make_sb3_config("sac-h", overrides={"learning_rate": "3e-4", "hidden_sizes": "128,128"})
    assert cfg.learning_rate == 3e-4 and cfg.hidden_sizes == (128, 128)
    assert sb3_config_from_dict(json.loads(json.dumps(cfg.__dict__))) == cfg
    with pytest.raises(ValueError, match="unknown config key 'lr'"):
        make_sb3_config("dqn", overrides={"lr": 1e-3})
    with pytest.raises(ValueError, match="unknown preset"):
        make_sb3_config("dqn", "huge")
    with pytest.raises(ValueError, match="gamma"):
        make_sb3_config("dqn", overrides={"gamma": 1.5})
    with pytest.raises(ValueError, match="ent_coef"):
        SACConfig(ent_coef="lots")
    with pytest.raises(ValueError, match="buffer_size"):
        make_sb3_config("sac-h", overrides={"buffer_size": 10})
    with pytest.raises(ValueError, match="unknown SB3 baseline"):
        make_sb3_config("a2c")


def _layers(module):
    lin = [m for m in module.modules() if isinstance(m, torch.nn.Linear)]
    acts = {type(m) for m in module.modules() if isinstance(m, (torch.nn.Tanh, torch.nn.ReLU))}
    return [m.out_features for m in lin], acts


@pytest.mark.parametrize("method", BASELINES)
def test_paper_network_shape(method):
    agent = SB3Agent(make_env(method, 2), make_sb3_config(method))
    pol = agent.model.policy
    if method == "dqn":
        nets = [pol.q_net.q_net]
    elif method.startswith("sac"):
        nets = [pol.actor.latent_pi, *pol.critic.q_networks]
    else:
        nets = [pol.mlp_extractor.policy_net, pol.mlp_extractor.value_net]
    for net in nets:
        sizes, acts = _layers(net)
        assert sizes[:3] == [256, 256, 256] and acts == {torch.nn.Tanh}
    assert agent.model.gamma == 0.9


def test_dqn_soft_update_per_transition():
    # SB3's DQN updates its target once per vector step; tau' = 1 - (1 - tau)^B keeps the rate per transition.
    agent = SB3Agent(make_env("dqn", 8), make_sb3_config("dqn", "cpu"))
    assert agent.model.tau == pytest.approx(1 - (1 - 0.005) ** 8)
    assert agent.model.target_update_interval == 8


def test_sac_c_action_noise_and_wrong_env():
    agent = SB3Agent(make_env("sac-c", 2), make_sb3_config("sac-c", "cpu"))
    from stable_baselines3.common.noise import NormalActionNoise

    assert isinstance(agent.model.action_noise, NormalActionNoise)
    assert np.allclose(agent.model.action_noise._sigma, 0.1)
    with pytest.raises(ValueError, match="drives the 'box-hybrid' action mode"):
        SB3Agent(make_env("sac-c", 2), make_sb3_config("sac-h", "cpu"))
    with pytest.raises(TypeError, match="HighwayVectorEnv"):
        from hpamoec.envs.wrappers import ScalarizeVectorReward

        SB3Agent(ScalarizeVectorReward(make_env("sac-h", 2)), make_sb3_config("sac-h", "cpu"))


def test_an_sb3_agent_is_built_without_the_render_mode_warning():
    """SB3's VecEnv warned on every SB3 train that the env has no render_mode (None is right: we
    render the vector env); the adapter silences that message alone, not other warnings."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        agent = SB3Agent(make_env("sac-h", 2), make_sb3_config("sac-h", "cpu"))
        warnings.warn("another UserWarning", UserWarning)
    assert agent.model.get_env().render_mode is None
    assert [str(w.message) for w in caught] == ["another UserWarning"]


# ------------------------------------------------------------------ train, save, load, predict
@pytest.mark.parametrize("method", BASELINES)
def test_train_save_load_predict(tmp_path, method):
    env = make_env(method, 8)
    cfg = make_sb3_config(method, "cpu", {"log_interval": 100, "checkpoint_every": 160, "total_timesteps": 320})
    agent = SB3Agent(env, cfg, run_dir=tmp_path)
    agent.learn(320)
    n = agent.num_timesteps
    assert n >= 320 and (method == "ppo-h" or n == 320)
    # run folder layout and contents
    assert {p.name for p in tmp_path.iterdir()} >= {"checkpoints", "config.json", "episodes.csv", "progress.csv", "tb",
                                                    ".hpamoec-run"}  # the folder is marked as a run folder
    ckpts = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert "latest.pt" in ckpts and f"step_{n:08d}.pt" in ckpts
    conf = json.loads((tmp_path / "config.json").read_text())
    assert conf["method"] == method and conf["agent"]["variant"] == method and conf["env"]["num_envs"] == 8
    with open(tmp_path / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows, "15 s episodes on 8 roads for 320 transitions must finish some"
    for key in ("step", "env", "episode", "length", "return_0", "return_1", "return_total", "AR", "AS", "NL",
                "VS", "VA", "CR_step", "CR_episode"):
        assert key in rows[0]
    r = rows[0]
    assert float(r["return_total"]) == pytest.approx(float(r["return_base"]), abs=1e-3)
    assert float(r["return_total"]) == pytest.approx(0.4 * float(r["return_0"]) + 0.6 * float(r["return_1"]), abs=1e-3)
    with open(tmp_path / "progress.csv") as fh:
        prog = list(csv.DictReader(fh))
    assert prog and "train/steps_per_second" in prog[0] and "objective/AR" in prog[-1]
    health = {k: float(prog[-1][f"health/{k}"]) for k in ("critic_w1_abs", "actor_w1_abs", "critic_saturated",
                                                        "critic_dead_units", "top_option_share", "pinned_params")}
    for k, v in health.items():  # the HPA family's signals (docs/baselines.md); NaN where a method has no such part
        no_part = (method == "dqn" and k in ("actor_w1_abs", "pinned_params")) or (method == "sac-c" and k == "top_option_share")
        assert math.isnan(v) if no_part else (v > 0 if k.endswith("w1_abs") else 0.0 <= v <= 1.0), (k, v)
    # identical predictions after load (full checkpoint, step checkpoint, registry)
    obs = np.random.default_rng(0).uniform(-1, 1, (5, 42)).astype(np.float32)
    a0, _ = agent.predict(obs)
    for path in (tmp_path / "checkpoints" / "latest.pt", tmp_path / "checkpoints" / f"step_{n:08d}.pt", tmp_path):
        back = load_agent(path, device="cpu")
        assert isinstance(back, SB3Agent) and back.num_timesteps == n
        assert dataclasses.replace(back.config, device="auto") == agent.config
        np.testing.assert_array_equal(back.predict(obs)[0], a0)
    # evaluation's road-by-road prediction (SB3's per-call set-up done once) gives model.predict's
    # bits on each row alone, also where SB3 rescales (SAC) or clips (PPO) the raw output
    wide = np.random.default_rng(1).uniform(-3, 3, (64, 42)).astype(np.float32)
    np.testing.assert_array_equal(agent.predict_rows(wide), predict_each_row(agent.predict, wide))
    one, _ = agent.predict(obs[0])  # a single observation: same action up to batch-size rounding
    np.testing.assert_allclose(np.asarray(one, dtype=np.float64), np.asarray(a0[0], dtype=np.float64), atol=1e-6)
    # save() anywhere, load without an env: prediction only
    agent.save(tmp_path / "copy.pt")
    back = SB3Agent.load(tmp_path / "copy.pt", device="cpu")
    np.testing.assert_array_equal(back.predict(obs)[0], a0)


def test_training_health_signals_by_hand():
    from hpamoec.agents.baselines import sb3_training_health

    obs = np.ones((5, 42), dtype=np.float32)
    nan = math.isnan
    with torch.no_grad():
        # DQN, first-layer weights -1: every input is -42 -> saturated and dead; one greedy action (ties -> 0)
        a = SB3Agent(make_env("dqn", 2), make_sb3_config("dqn", "cpu"))
        a.model.q_net.q_net[0].weight.fill_(-1.0)
        a.model.q_net.q_net[0].bias.zero_()
        h = sb3_training_health(a.model, "dqn", obs, 1 / 3)
        assert h["critic_w1_abs"] == 1.0 and h["critic_saturated"] == 1.0 and h["critic_dead_units"] == 1.0
        assert h["top_option_share"] == 1.0 and nan(h["actor_w1_abs"]) and nan(h["pinned_params"])
        # SAC-H, actor output tanh(5) everywhere: pinned l and acc, b > 1/3 -> one option (RLC)
        a = SB3Agent(make_env("sac-h", 2), make_sb3_config("sac-h", "cpu"))
        a.model.actor.mu.weight.zero_()
        a.model.actor.mu.bias.fill_(5.0)
        q0 = a.model.critic.q_networks[0][0]
        q0.weight.fill_(0.01)
        q0.bias.zero_()  # inputs 0.01 * (42 + 3 * tanh(5)) in (0, 3): neither saturated nor dead
        h = sb3_training_health(a.model, "sac-h", obs, 1 / 3)
        assert h["pinned_params"] == 1.0 and h["top_option_share"] == 1.0
        assert h["critic_saturated"] == 0.0 and h["critic_dead_units"] == 0.0
        assert h["critic_w1_abs"] == pytest.approx(0.01)
        assert h["actor_w1_abs"] == pytest.approx(float(a.model.actor.latent_pi[0].weight.abs().mean()))
        # SAC-C: both actions are parameters, no options
        a = SB3Agent(make_env("sac-c", 2), make_sb3_config("sac-c", "cpu"))
        a.model.actor.mu.weight.zero_()
        a.model.actor.mu.bias.copy_(torch.tensor([5.0, 0.0]))
        h = sb3_training_health(a.model, "sac-c", obs, 1 / 3)
        assert h["pinned_params"] == 0.5 and nan(h["top_option_share"])
        # PPO-H, Gaussian mean b = -5 (clipped to -1: LLC), l = acc = 0: b is not a parameter
        a = SB3Agent(make_env("ppo-h", 2), make_sb3_config("ppo-h", "cpu"))
        a.model.policy.action_net.weight.zero_()
        a.model.policy.action_net.bias.copy_(torch.tensor([-5.0, 0.0, 0.0]))
        h = sb3_training_health(a.model, "ppo-h", obs, 1 / 3)
        assert h["pinned_params"] == 0.0 and h["top_option_share"] == 1.0
        first = a.model.policy.mlp_extractor.value_net[0]
        assert h["critic_w1_abs"] == pytest.approx(float(first.weight.abs().mean()))
    from hpamoec.agents import core

    assert core.option_share(torch.tensor([0, 0, 1, 2]), 3) == 0.5  # the most common option's share


def test_every_sb3_health_signal_is_declared_in_agents_health():
    """sb3_training_health measures only signals agents/health.py declares, and every one of
    health.md's columns (NaN where a method has none)."""
    from hpamoec.agents import health
    from hpamoec.agents.baselines import sb3_training_health

    obs = np.ones((5, 42), dtype=np.float32)
    for m in BASELINES:
        a = SB3Agent(make_env(m, 2), make_sb3_config(m, "cpu"))
        keys = set(sb3_training_health(a.model, m, obs, 1 / 3))
        assert not keys - set(health.SIGNALS), (m, keys - set(health.SIGNALS))
        assert {s.key for s in health.TABLE} <= keys, m


def test_resume_continues_counters_and_buffer(tmp_path):
    env = make_env("sac-h", 8)
    cfg = make_sb3_config("sac-h", "cpu", {"log_interval": 80, "checkpoint_every": 80})
    agent = SB3Agent(env, cfg, run_dir=tmp_path)
    agent.learn(160)
    buf = agent.model.replay_buffer
    back = SB3Agent.load(tmp_path / "checkpoints" / "latest.pt")  # env snapshot: exact resume
    assert back.env is not None and back.num_timesteps == 160
    assert back.model.replay_buffer.pos == buf.pos
    np.testing.assert_array_equal(back.model.replay_buffer.observations[: buf.pos], buf.observations[: buf.pos])
    episodes_before = back.num_episodes
    back.learn(320)
    assert back.num_timesteps == 320 and back.num_episodes >= episodes_before
    assert back.model.replay_buffer.pos == 320 // 8
    with open(tmp_path / "progress.csv") as fh:
        steps = [int(r["step"]) for r in csv.DictReader(fh)]
    assert steps == sorted(steps) and steps[-1] == 320
    # a fresh env given at load: continues from a seeded reset
    again = SB3Agent.load(tmp_path / "checkpoints" / "latest.pt", env=make_env("sac-h", 8, seed=3), run_dir=None)
    assert again.num_timesteps == 320
    again.learn(336)
    assert again.num_timesteps == 336


def test_user_callback_stops_and_learn_is_idempotent(tmp_path):
    env = make_env("dqn", 8)
    agent = SB3Agent(env, make_sb3_config("dqn", "cpu", {"checkpoint_every": 0}), run_dir=tmp_path)
    seen = []

    def cb(a):
        seen.append(a.num_timesteps)
        return a.num_timesteps < 64

    agent.learn(800, callback=cb)
    assert agent.num_timesteps == 64 and seen[-1] == 64
    assert (tmp_path / "checkpoints" / "latest.pt").exists()
    agent.learn(64)  # already there: nothing to do
    assert agent.num_timesteps == 64


# ------------------------------------------------------------------ registry
def test_registry_builds_every_method(tmp_path):
    from hpamoec.agents import HPAMoEC
    from hpamoec.agents.rule_based import RuleBasedDriver

    expected = {"hpamoec": HPAMoEC, "sb3": SB3Agent, "rule": RuleBasedDriver}
    for method, spec in METHODS.items():
        agent = make_agent(method, make_env(method, 2), preset="cpu")
        assert isinstance(agent, expected[spec.family]), method
        assert agent.config.variant == method
        assert isinstance(make_method_config(method, "cpu"), config_class(method))
    with pytest.raises(ValueError, match="unknown method"):
        make_agent("td3", None)
    with pytest.raises(ValueError, match="unknown preset"):
        make_method_config("sac-h", "stable")
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_agent(tmp_path / "nothing.pt")
    with pytest.raises(FileNotFoundError, match="run folder"):
        load_agent(tmp_path)


def test_hpamoec_family_through_registry(tmp_path):
    env = make_env("hpa-moec", 4)
    agent = make_agent("hpa-moec", env, {"learning_starts": 16, "batch_size": 16, "checkpoint_every": 0},
                       run_dir=tmp_path, preset="cpu")
    agent.learn(48)
    back = load_agent(tmp_path, device="cpu")
    obs = np.random.default_rng(1).uniform(-1, 1, (3, 42)).astype(np.float32)
    (o1, p1), _ = agent.predict(obs)
    (o2, p2), _ = back.predict(obs)
    assert np.array_equal(o1, o2) and all(np.array_equal(a, b) for a, b in zip(p1, p2))
    assert math.isfinite(float(p1[0].sum()))
