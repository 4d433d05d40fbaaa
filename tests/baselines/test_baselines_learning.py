"""Each SB3 baseline learns something in a short run: after 2,000 transitions (16 roads, 20 s
episodes, the cpu preset) its deterministic policy beats a uniform random policy on AR over the
same 32 seeded test episodes.

Measured on this project's 2-core CI machine (seed 0 of the agent; the default env: the paper's
operating point, rewards normalised to [0, 1] per objective, SAC-C deciding every tick):

========  =================  ==========
method    AR trained         AR random
========  =================  ==========
dqn       0.913              0.766
sac-c     0.928              0.838
sac-h     0.889              0.825
ppo-h     0.926              0.825
========  =================  ==========

(Random SAC-C steers off the road within seconds; the short-run SAC-C still leaves the road in
about a third of the 20 s episodes: the paper's SAC-C also ends episodes early. Deciding every
tick, random steering averages out more than when held for 1 s, hence its higher random AR.)
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hpamoec.agents.baselines import SB3Agent
from hpamoec.agents.sb3_config import make_sb3_config
from hpamoec.envs import HighwayVectorEnv
from hpamoec.experiments.evaluate import evaluate
from hpamoec.agents.methods import env_config_for

torch.set_num_threads(1)
ENV = {"duration": 20.0}
MARGIN = {"dqn": 0.08, "sac-c": 0.05, "sac-h": 0.04, "ppo-h": 0.06}


class RandomPolicy:
    def __init__(self, space, seed=0):
        self.space = space
        self.space.seed(seed)

    def predict(self, obs, deterministic=True):
        return np.stack([self.space.sample() for _ in range(len(obs))]), None


@pytest.mark.slow
@pytest.mark.parametrize("method", sorted(MARGIN))
def test_short_run_beats_random(method):
    env = HighwayVectorEnv(16, config=env_config_for(method, ENV), seed=0)
    agent = SB3Agent(env, make_sb3_config(method, "cpu", {"log_interval": 10**9, "checkpoint_every": 0}))
    agent.learn(2000)
    trained = evaluate(agent, method, ENV, episodes=32, seed=1000, num_envs=16)["summary"]
    rand = evaluate(RandomPolicy(env.single_action_space), method, ENV, episodes=32, seed=1000,
                    num_envs=16, batch_invariant=False)["summary"]
    assert trained["AR"] > rand["AR"] + MARGIN[method], (trained, rand)
    if method != "sac-c":
        assert trained["CR_episode"] < rand["CR_episode"]
