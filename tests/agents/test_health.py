"""Training-health signals (core.training_health): numbers against hand-set networks, and the
columns every HPA-MoEC progress row carries."""

import csv
import math

import pytest
import torch
from _toy import ToyParamEnv

from hpamoec.agents import HPAMoEC, make_config, core

torch.set_num_threads(1)
SMALL = {"hidden_sizes": (8,), "batch_size": 8, "buffer_size": 200, "learning_starts": 16, "device": "cpu",
         "num_critics": 2, "log_interval": 40, "checkpoint_every": 0}


def agent_with(first_layer_weight: float, actor_out: float = 0.0) -> HPAMoEC:
    agent = HPAMoEC(ToyParamEnv(), make_config("hpa-moec", "cpu", SMALL))
    with torch.no_grad():
        agent.critic.net.weights[0].fill_(first_layer_weight)
        agent.critic.net.biases[0].zero_()
        for w, b in zip(agent.critic.net.weights[1:], agent.critic.net.biases[1:]):
            w.fill_(0.1)
            b.zero_()
        last = agent.actor.body[-1]
        last.weight.zero_()
        last.bias.fill_(actor_out)  # mu(s) = tanh(actor_out) everywhere
    return agent


def test_saturated_inputs_dead_units_collapse_and_pinned_parameters_by_hand():
    obs = torch.ones(5, ToyParamEnv().observation_space.shape[0])
    S = obs.shape[1]
    # weights +1, mu = 0: every first-layer input is sum(s) = S > 3 -> all saturated, none dead;
    # all options have the same Q, so argmax picks option 0 for every row
    h = core.training_health(*(lambda a: (a.critic, a.actor))(agent_with(1.0)), obs, torch.tensor([0.4, 0.6]))
    assert S > 3 and h["critic_w1_abs"] == pytest.approx(1.0)
    assert h["critic_saturated"] == 1.0 and h["critic_dead_units"] == 0.0
    assert h["top_option_share"] == 1.0 and h["pinned_params"] == 0.0
    # weights -1: every input is -S -> every unit dead (and saturated); mu = tanh(5) > 0.99 -> pinned
    a = agent_with(-1.0, actor_out=5.0)
    h = core.training_health(a.critic, a.actor, obs, torch.tensor([0.4, 0.6]))
    assert h["critic_dead_units"] == 1.0 and h["critic_saturated"] == 1.0 and h["pinned_params"] == 1.0
    # weights 0.01: inputs S * 0.01 (+ masked params 0) -> inside +-3, positive: neither
    a = agent_with(0.01)
    h = core.training_health(a.critic, a.actor, obs, torch.tensor([0.4, 0.6]))
    assert h["critic_saturated"] == 0.0 and h["critic_dead_units"] == 0.0
    assert h["actor_w1_abs"] == pytest.approx(float(a.actor.body[0].weight.detach().abs().mean()))


def test_every_progress_row_has_the_health_columns(tmp_path):
    agent = HPAMoEC(ToyParamEnv(), make_config("hpa-moec", "cpu", SMALL), run_dir=tmp_path)
    rng_before = agent.rng.bit_generator.state
    assert agent.health() == {} and agent.rng.bit_generator.state == rng_before  # empty buffer, no draw
    agent.learn(120)
    with open(tmp_path / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3
    for key in ("critic_w1_abs", "actor_w1_abs", "critic_saturated", "critic_dead_units", "top_option_share",
                "pinned_params"):
        values = [float(r[f"health/{key}"]) for r in rows]
        assert all(0.0 <= v for v in values), key
    assert all(1 / 3 <= float(r["health/top_option_share"]) <= 1.0 for r in rows)
    assert float(rows[-1]["train/critic_lr"]) == agent.config.critic_lr


def test_pinned_share_per_parameter_by_hand():
    import torch

    from hpamoec.agents.core import option_parameter_names, pinned_by_parameter

    names = option_parameter_names((2, 2, 2))
    assert names == ("LLC_l", "LLC_acc", "LK_l", "LK_acc", "RLC_l", "RLC_acc")
    assert option_parameter_names((1, 1, 1)) == ("LLC_acc", "LK_acc", "RLC_acc")
    mu = torch.tensor([[-1.0, 0.0, 0.995, -0.5, 1.0, 0.99],
                       [-0.999, 0.2, 0.0, -0.5, 1.0, -0.995],
                       [0.0, 0.0, 0.0, -0.5, 1.0, 0.0],
                       [-1.0, 0.0, 0.0, -0.5, 0.999, 0.0]])
    got = pinned_by_parameter(mu, names)
    assert got == {"pinned_LLC_l": 0.75, "pinned_LLC_acc": 0.0, "pinned_LK_l": 0.25, "pinned_LK_acc": 0.0,
                   "pinned_RLC_l": 1.0, "pinned_RLC_acc": 0.25}  # 0.99 itself is not beyond the bound


def test_every_health_signal_is_range_checked_by_the_report():
    """A signal added to core.training_health (or the SB3 twin) must be declared where the report
    checks progress.csv (experiments/report/inputs.py PROGRESS_RANGES), or a damaged value would pass."""
    from hpamoec.experiments.report import HEALTH_SIGNALS, PROGRESS_RANGES

    obs = torch.ones(4, ToyParamEnv().observation_space.shape[0])
    keys = set(core.training_health(*(lambda a: (a.critic, a.actor))(agent_with(0.5)), obs, torch.tensor([0.4, 0.6])))
    keys |= {f"pinned_{p}" for p in ("l", "acc", "steering")}  # agents/baselines.py sb3_training_health's extra names
    missing = sorted(k for k in keys if f"health/{k}" not in PROGRESS_RANGES)
    assert not missing, f"health signals the report does not range-check: {missing}"
    assert {k for k, _, _ in HEALTH_SIGNALS} <= keys  # health.md's columns are all logged


@pytest.mark.parametrize("dims", [(2, 2, 2), (1, 1, 1), (1, 2, 1)])  # the hybrid action, DA-Mo's, the toy's
def test_every_measured_signal_is_declared_in_agents_health(dims):
    """agents/health.py declares each signal once: a key core.training_health measures that is not
    declared there fails here (the SB3 twin: tests/baselines/test_baselines.py), and the report's
    health.md columns and progress.csv ranges are the declared ones."""
    from hpamoec.agents import health
    from hpamoec.experiments.report import HEALTH_SIGNALS, PROGRESS_RANGES

    agent = HPAMoEC(ToyParamEnv(dims=dims), make_config("hpa-moec", "cpu", SMALL))
    obs = torch.ones(4, agent.obs_dim)
    keys = set(core.training_health(agent.critic, agent.actor, obs, torch.tensor([0.4, 0.6])))
    assert not keys - set(health.SIGNALS), f"measured, not declared in agents/health.py: {keys - set(health.SIGNALS)}"
    assert {s.key for s in health.TABLE} <= keys
    assert [k for k, _, _ in HEALTH_SIGNALS] == [s.key for s in health.TABLE]
    assert {k: PROGRESS_RANGES[k] for k in health.PROGRESS_RANGES} == health.PROGRESS_RANGES
    assert health.SIGNALS["critic_w1_abs"].range == (0, math.inf, "a mean |w|")
    assert health.SIGNALS["pinned_LK_l"].range == (0, 1, "a share")
