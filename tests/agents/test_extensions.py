"""The extensions beyond the paper (docs/agent.md, "Extensions beyond the paper"): the MOBIL
guard on exploration (``exploration_guard='mobil'``) and the scripted driver's warm-up
(``warmup='rule-hybrid'``), each against the same agent without it, draw for draw."""

import numpy as np
import pytest
import torch

from hpamoec.agents import HPAMoEC
from hpamoec.agents.config import make_config
from hpamoec.envs import make_vector_env
from hpamoec.envs.actions import LK

torch.set_num_threads(1)
B = 16


def agent(steps: int = 0, **overrides) -> tuple[HPAMoEC, np.ndarray]:
    """An HPA-MoEC agent (cpu preset) on B roads after ``steps`` decisions of the rule driver
    (traffic around the ego, so that some lane changes are unsafe), and the roads' observations."""
    env = make_vector_env(B, {"duration": 60.0}, seed=5)
    a = HPAMoEC(env, make_config("hpa-moec", "cpu", {"seed": 3, **overrides}))
    obs, _ = env.reset(seed=5)
    for _ in range(steps):
        act = a.scripted_driver.predict(obs)[0]
        obs, *_ = env.step(act)
    return a, np.asarray(obs, np.float32)


@pytest.mark.parametrize("warmup", [True, False])
def test_the_guard_turns_exactly_the_unsafe_drawn_lane_changes_into_lk(warmup):
    plain, obs = agent(steps=8, exploration="random", epsilon_start=1.0)
    guarded, _ = agent(steps=8, exploration="random", epsilon_start=1.0, exploration_guard="mobil")
    o0, p0, i0 = plain._act_members(obs[None], explore=True, warmup=warmup)
    o1, p1, i1 = guarded._act_members(obs[None], explore=True, warmup=warmup)
    safe = guarded.scripted_driver.safe_options(obs)
    unsafe = ~safe[np.arange(B), o0[0]]
    assert unsafe.any() and not unsafe.all()  # the scene has both
    np.testing.assert_array_equal(o1[0], np.where(unsafe, LK, o0[0]))
    np.testing.assert_array_equal(i1[0]["vetoed"], unsafe)
    np.testing.assert_array_equal(p1, p0)  # parameters and every draw unchanged
    assert safe[np.arange(B), o1[0]].all()


def test_the_guard_leaves_greedy_options_alone():
    plain, obs = agent(steps=8)
    guarded, _ = agent(steps=8, exploration_guard="mobil")
    for a in (plain, guarded):
        a.rng = np.random.default_rng(0)
    np.testing.assert_array_equal(plain._act_members(obs[None], explore=False)[0],
                                  guarded._act_members(obs[None], explore=False)[0])


def test_the_scripted_warmup_acts_as_the_scripted_driver_and_keeps_the_other_draws():
    plain, obs = agent(steps=8)
    seeded, _ = agent(steps=8, warmup="rule-hybrid")
    o0, p0, _ = plain._act_members(obs[None], explore=True, warmup=True)
    o1, p1, _ = seeded._act_members(obs[None], explore=True, warmup=True)
    option, l_param, acc_param = seeded.scripted_driver.decide_from(obs)
    np.testing.assert_array_equal(o1[0], option)
    env_params = seeded.pspace.to_env(p1[0])  # one [B, 2] box per option
    for b in range(B):
        np.testing.assert_allclose(env_params[option[b]][b], [l_param[b], acc_param[b]], atol=1e-6)
        for k, sl in enumerate(seeded.pspace.slices):
            if k != option[b]:
                np.testing.assert_array_equal(p1[0][b, sl], p0[0][b, sl])


def test_a_run_with_both_extensions_logs_the_vetoes(tmp_path):
    env = make_vector_env(4, {"duration": 20.0}, seed=1)
    cfg = make_config("hpa-moec", "cpu", {"seed": 1, "exploration_guard": "mobil", "warmup": "rule-hybrid",
                                          "learning_starts": 128, "batch_size": 32, "log_interval": 64})
    a = HPAMoEC(env, cfg, run_dir=tmp_path / "run").learn(256)
    import pandas as pd

    progress = pd.read_csv(tmp_path / "run" / "progress.csv")
    shares = progress["train/guard_veto_share"].dropna()
    assert len(shares) and ((shares >= 0) & (shares <= 1)).all()
    assert a.num_timesteps == 256
