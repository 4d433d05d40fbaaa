"""The authors' exploration items as options (docs/paper-notes.md "Training recipes" R7, R8): the
epsilon gate (``exploration='authors-gate'``) and the least-uncertain option at test time
(``test_option='least-uncertain'``): the rules on hand-made tensors, their wiring in the agent, and
a population of one acting as the agent alone."""

import numpy as np
import pytest
import torch

from hpamoec.agents import HPAMoEC, core
from hpamoec.agents.config import HPAMoECConfig
from hpamoec.agents.population import HPAMoECPopulation
from test_population import STEPS, nets, setup

torch.set_num_threads(1)

# sigma^2_e(s, o, mu(s)_o) of five states, K = 3 (hand-made)
SIGMA2 = np.array([
    [0.01, 0.02, 0.03],  # mean tanh 0.0200 < 0.1: the gate's random option
    [0.10, 0.50, 0.20],  # mean tanh 0.2531 >= 0.1: the most uncertain option, 1
    [0.10, 0.50, 0.20],  # the same state outside the epsilon draw: greedy
    [0.00, 0.001, 0.304],  # mean 0.1017 > 0.1, but mean tanh 0.0987 < 0.1: random (the gate uses tanh)
    [0.40, 0.30, 0.05],  # mean tanh 0.2404: the most uncertain option, 0
])
GREEDY = np.array([2, 0, 2, 2, 1])
RANDOM = np.array([1, 2, 0, 1, 2])
U = np.array([0.1, 0.2, 0.9, 0.3, 0.0])  # epsilon 0.5: rows 0, 1, 3, 4 explore


def test_hand_computed_tanh_means():
    np.testing.assert_allclose(np.tanh(SIGMA2).mean(axis=-1), [0.02, 0.2531, 0.2531, 0.0987, 0.2404], atol=1e-4)


def test_authors_gate_random_below_threshold_most_uncertain_above_greedy_outside_the_draw():
    options, explored = core.epsilon_options("authors-gate", U, RANDOM, GREEDY, SIGMA2, 0.5, 0.1)
    np.testing.assert_array_equal(explored, [True, True, False, True, True])
    np.testing.assert_array_equal(options, [1, 1, 2, 1, 0])
    assert options.dtype == np.int64
    # the ablations' epsilon-greedy on the same draws: the random option wherever u < epsilon
    options, explored = core.epsilon_options("random", U, RANDOM, GREEDY, SIGMA2, 0.5, 0.1)
    np.testing.assert_array_equal(options, [1, 2, 2, 1, 2])
    # epsilon 0: always greedy; epsilon 1: always explore
    np.testing.assert_array_equal(core.epsilon_options("authors-gate", U, RANDOM, GREEDY, SIGMA2, 0.0, 0.1)[0],
                                  GREEDY)
    np.testing.assert_array_equal(core.epsilon_options("authors-gate", U, RANDOM, GREEDY, SIGMA2, 1.0, 0.1)[0],
                                  [1, 1, 1, 1, 0])


def test_authors_gate_threshold_is_inclusive_and_any_leading_shape_works():
    at = float(np.tanh(SIGMA2[0]).mean())  # the authors take the random option only below the threshold
    np.testing.assert_array_equal(core.gate_uncertain(SIGMA2[:1], at), [True])
    np.testing.assert_array_equal(core.gate_uncertain(SIGMA2[:1], np.nextafter(at, 1.0)), [False])
    # a population's [P, B, K]: each member's rows as alone
    opts, explored = core.epsilon_options("authors-gate", np.stack([U, U[::-1]]), np.stack([RANDOM, RANDOM[::-1]]),
                                          np.stack([GREEDY, GREEDY[::-1]]), np.stack([SIGMA2, SIGMA2[::-1]]), 0.5, 0.1)
    np.testing.assert_array_equal(opts, [[1, 1, 2, 1, 0], [0, 1, 2, 1, 1]])


def test_least_uncertain_above_threshold_greedy_below():
    sigma2 = np.array([
        [0.30, 0.10, 0.20],  # mean 0.2 > 0.1: argmin 1
        [0.05, 0.01, 0.20],  # mean 0.0867: greedy
        [0.00, 0.001, 0.304],  # mean 0.1017 > 0.1 (mean tanh 0.0987: no tanh at test time): argmin 0
    ])
    greedy = np.array([0, 2, 2])
    np.testing.assert_array_equal(core.deterministic_options("least-uncertain", greedy, sigma2, 0.1), [1, 2, 0])
    np.testing.assert_array_equal(core.deterministic_options("greedy", greedy, sigma2, 0.1), greedy)
    # strictly above: a mean equal to the threshold stays greedy
    at = np.array([[0.125, 0.25, 0.0]])  # mean 0.125 exactly, argmin 2
    np.testing.assert_array_equal(core.deterministic_options("least-uncertain", np.array([1]), at, 0.125), [1])
    np.testing.assert_array_equal(core.deterministic_options("least-uncertain", np.array([1]), at,
                                                             np.nextafter(0.125, 0.0)), [2])


def test_config_fields_default_off_checked_and_said_unread():
    c = HPAMoECConfig()
    assert (c.exploration, c.test_option, c.gate_threshold, c.test_threshold) == ("uncertainty", "greedy", 0.1, 0.1)
    assert c.unread_fields()["gate_threshold"] == "exploration='authors-gate'"
    assert c.unread_fields()["test_threshold"] == "test_option='least-uncertain'"
    g = HPAMoECConfig(exploration="authors-gate", test_option="least-uncertain")
    assert {"gate_threshold", "test_threshold", "epsilon_start", "noise_std_end"}.isdisjoint(g.unread_fields())
    assert g.unread_fields()["sigma_threshold"] == "exploration='uncertainty'"
    with pytest.raises(ValueError, match=r"HPAMoECConfig.test_option = 'argmin'"):
        HPAMoECConfig(test_option="argmin")
    with pytest.raises(ValueError, match=r"HPAMoECConfig.gate_threshold = 1.5: expected a value in \[0, 1\]"):
        HPAMoECConfig(gate_threshold=1.5)


def test_agent_wires_the_gate_into_training_and_the_rule_into_predict():
    env, cfg = setup(3, (0.4, 0.6), exploration="authors-gate", test_option="least-uncertain", gate_threshold=0.0,
                     test_threshold=0.0, schedule="linear", epsilon_start=1.0, epsilon_end=1.0)
    agent = HPAMoEC(env, cfg)
    obs = np.asarray(env.reset(seed=4)[0], dtype=np.float32)
    options, params, info = agent._act(obs, explore=True)
    assert info["explored"].all()  # epsilon 1, threshold 0: every option the most uncertain one
    np.testing.assert_array_equal(options, info["sigma2"].argmax(axis=-1))
    (o, _), _ = agent.predict(obs)  # test threshold 0: every option the least uncertain one
    np.testing.assert_array_equal(o, info["sigma2"].argmin(axis=-1))
    assert not np.array_equal(info["sigma2"].argmin(axis=-1), info["sigma2"].argmax(axis=-1))


@pytest.mark.parametrize("gate_threshold", [0.0, 1.0])  # the gate always uncertain / always random
def test_population_of_one_acts_as_the_agent_alone_with_the_authors_items(gate_threshold):
    kw = {"exploration": "authors-gate", "test_option": "least-uncertain", "gate_threshold": gate_threshold,
          "test_threshold": 0.0}
    env, cfg = setup(3, (0.4, 0.6), **kw)
    single = HPAMoEC(env, cfg).learn(STEPS)
    pop = HPAMoECPopulation.build(*zip(setup(3, (0.4, 0.6), **kw))).learn(STEPS)
    member = pop.member(0)
    np.testing.assert_array_equal(member.buffer.option[:STEPS], single.buffer.option[:STEPS])
    np.testing.assert_allclose(member.buffer.params[:STEPS], single.buffer.params[:STEPS], atol=1e-4)
    assert member.rng.bit_generator.state == single.rng.bit_generator.state
    a, b = nets(single), nets(member)
    for k in a:
        torch.testing.assert_close(b[k], a[k], rtol=1e-4, atol=1e-5, msg=k)
    assert member.last_log["train/gate_uncertain_share"] == single.last_log["train/gate_uncertain_share"] == \
        (1.0 if gate_threshold == 0.0 else 0.0)
    obs = np.asarray(setup(3, (0.4, 0.6), **kw)[0].reset(seed=9)[0], dtype=np.float32)
    (o1, a1), _ = single.predict(obs)
    (o2, a2), _ = member.predict(obs)
    np.testing.assert_array_equal(o1, o2)
    for x, y in zip(a1, a2):
        np.testing.assert_allclose(x, y, atol=1e-5)
    # the population's own batched deterministic branch gives the same options
    options, _, _ = pop._act(obs[None], explore=False)
    np.testing.assert_array_equal(options[0], o1)
