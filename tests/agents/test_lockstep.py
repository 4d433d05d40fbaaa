"""The one acting and cadence path of the agent and the population (agents/lockstep.py): a change
made there reaches both, and the branches' diagnostics are what they say."""

import numpy as np
import torch

from hpamoec.agents import HPAMoEC
from hpamoec.agents.lockstep import Lockstep
from hpamoec.agents.population import HPAMoECPopulation
from test_population import setup

torch.set_num_threads(1)


def test_uncertainty_branch_logs_sigma2_at_mu():
    """info["sigma2"] of the uncertainty branch is sigma^2_e(s, o, mu(s)_o), the deterministic
    policy's, not sigma^2_e at the selected a_o (the softmax's input)."""
    env, cfg = setup(3, (0.4, 0.6))
    agent = HPAMoEC(env, cfg)
    obs = np.asarray(env.reset(seed=4)[0], dtype=np.float32)
    _, params, info = agent._act(obs, explore=True)
    _, mu, at_mu = agent._act(obs, explore=False)
    np.testing.assert_allclose(info["sigma2"], at_mu["sigma2"], rtol=1e-5, atol=1e-9)
    assert not np.allclose(params, mu)  # the branch moved the parameters, so the two sigma^2_e differ


def test_a_warmup_policy_written_once_drives_the_agent_and_the_population(monkeypatch):
    """Lockstep._warmup_actions is the warm-up of both: replaced there, the single agent and every
    population member store its actions (here: option 1, parameters 0.25, no draw)."""
    def scripted(self, obs):
        P, B = obs.shape[:2]
        D = self.members[0].pspace.param_dim
        return np.ones((P, B), np.int64), np.full((P, B, D), 0.25), [{"warmup": np.ones(B, bool)}] * P

    monkeypatch.setattr(Lockstep, "_warmup_actions", scripted)
    env, cfg = setup(3, (0.4, 0.6))
    n = cfg.learning_starts - env.num_envs  # the last vector step before the first update
    single = HPAMoEC(env, cfg)
    rng = single.rng.bit_generator.state
    single.learn(n)
    pop = HPAMoECPopulation.build(*zip(setup(3, (0.4, 0.6)), setup(5, (0.7, 0.3)))).learn(n)
    for agent in (single, *pop.members):
        np.testing.assert_array_equal(agent.buffer.option[:n], 1)
        np.testing.assert_array_equal(agent.buffer.params[:n], 0.25)
    assert single.rng.bit_generator.state == rng and single.num_updates == 0
