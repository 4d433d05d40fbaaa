"""HPA-MoEC learns a small parameterized-action task (contextual option + option-specific target)."""

import time

import pytest
import torch
from _toy import ToyParamEnv, evaluate

from hpamoec.agents import HPAMoEC, make_config

torch.set_num_threads(1)


@pytest.mark.slow
def test_hpa_moec_learns_the_toy_task():
    env = ToyParamEnv()  # K = 3 options with 1, 2, 1 parameters, vector reward [r_task, r_param]
    agent = HPAMoEC(env, make_config("hpa-moec", "cpu", {"device": "cpu", "seed": 0}))
    right0, err0 = evaluate(agent, env)
    t = time.perf_counter()
    agent.learn(2500)
    print(f"learned in {time.perf_counter() - t:.1f} s")
    right, err = evaluate(agent, env)
    # random policy: 1/3 right options, mean |a - t| ~ 0.5; thresholds stated in docs/agent.md
    assert right >= 0.95, (right0, right)
    assert err <= 0.10, (err0, err)
