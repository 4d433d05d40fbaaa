"""HPAMoEC agent: spaces, env formats, determinism, persistence, resume, errors, variants."""

import copy
import csv
import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch
from _toy import ToyParamEnv

from hpamoec.agents import VARIANTS, HPAMoEC, make_config
from hpamoec.bench.update import ReferenceUpdate

torch.set_num_threads(1)
SMALL = {"hidden_sizes": (16, 16), "batch_size": 16, "buffer_size": 2000, "learning_starts": 32,
         "device": "cpu", "log_interval": 50, "checkpoint_every": 100, "num_critics": 3}


def cfg(variant="hpa-moec", **kw):
    return make_config(variant, "cpu", {**SMALL, **kw})


def actor_vector(agent):
    return torch.cat([p.detach().flatten() for p in agent.actor.parameters()]).numpy()


def test_wrong_action_space_raises_type_error_naming_layout():
    env = ToyParamEnv()
    env.action_space = gym.spaces.Box(-1, 1, (3,))
    with pytest.raises(TypeError, match=r"Tuple\(Discrete\(K\), Tuple\(Box_1"):
        HPAMoEC(env, cfg())
    env = ToyParamEnv()
    env.action_space = gym.spaces.Tuple((gym.spaces.Discrete(3), gym.spaces.Tuple([env.boxes[0]] * 2)))
    with pytest.raises(TypeError, match="Tuple of 3 Boxes"):
        HPAMoEC(env, cfg())


def test_omega_length_must_match_reward_dim():
    with pytest.raises(ValueError, match="omega has 2 weights but the env's reward has 1"):
        HPAMoEC(ToyParamEnv(vector_reward=False), cfg())
    with pytest.raises(ValueError, match="sum to 1"):
        cfg(omega=(0.5, 0.6))
    with pytest.raises(ValueError, match="unknown config key"):
        make_config("hpa-moec", "paper", {"nope": 1})


def test_next_step_vector_env_is_refused():
    venv = gym.vector.SyncVectorEnv([lambda: ToyParamEnv(vector_reward=False)])
    with pytest.raises(ValueError, match="same-step autoreset"):
        HPAMoEC(venv, cfg(omega=(1.0,)))


def test_paper_preset_is_the_paper_table():
    c = make_config("hpa-moec", "paper")
    assert (c.num_critics, c.omega, c.gamma, c.critic_lr, c.actor_lr) == (6, (0.4, 0.6), 0.9, 0.01, 0.001)
    assert (c.loss_weights, c.num_candidates, c.tau, c.total_timesteps) == ((0.5, 0.2, 0.2, 0.1), 10, 0.005, 200_000)
    assert (c.varsigma_start, c.varsigma_end, c.hidden_sizes, c.activation) == (1.0, 0.001, (256, 256, 256), "tanh")
    assert (c.buffer_size, c.batch_size) == (40_000, 256)


def test_determinism_same_seed_same_actions_and_losses():
    runs = []
    for _ in range(2):
        agent = HPAMoEC(ToyParamEnv(), cfg(seed=3))
        agent.learn(200)
        obs = np.eye(4, dtype=np.float32)[:3]
        runs.append((actor_vector(agent), agent.last_log, agent.predict(obs)[0], agent.predict(obs, False)[0]))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    for k in ("train/critic_loss", "train/L_ij", "train/actor_loss", "train/sigma2_e"):
        assert runs[0][1][k] == runs[1][1][k]
    for a, b in ((runs[0][2], runs[1][2]), (runs[0][3], runs[1][3])):
        np.testing.assert_array_equal(a[0], b[0])
        for x, y in zip(a[1], b[1]):
            np.testing.assert_array_equal(x, y)


def test_predict_formats_single_and_batched():
    env = ToyParamEnv(dims=(1, 3), bounds=[(-2.0, 2.0), (0.0, 5.0)])
    agent = HPAMoEC(env, cfg())
    (o, params), state = agent.predict(env.reset(seed=0)[0])
    assert state is None and isinstance(o, int) and 0 <= o < 2
    assert [p.shape for p in params] == [(1,), (3,)] and params[1].dtype == np.float32
    assert env.action_space.contains((o, params))
    (o, params), _ = agent.predict(np.zeros((5, 3), np.float32))
    assert o.shape == (5,) and [p.shape for p in params] == [(5, 1), (5, 3)]
    assert (params[1] >= 0).all() and (params[1] <= 5).all()


def test_save_load_round_trip_identical_predictions(tmp_path):
    agent = HPAMoEC(ToyParamEnv(), cfg())
    agent.learn(150)
    obs = np.random.default_rng(0).uniform(0, 1, (6, 4)).astype(np.float32)
    before = agent.predict(obs)[0]
    agent.save(tmp_path / "a.pt")
    for env in (None, ToyParamEnv()):
        loaded = HPAMoEC.load(tmp_path / "a.pt", env=env)
        after = loaded.predict(obs)[0]
        np.testing.assert_array_equal(before[0], after[0])
        for x, y in zip(before[1], after[1]):
            np.testing.assert_array_equal(x, y)
        assert loaded.num_timesteps == 150 and len(loaded.buffer) == 150


def test_resume_gives_the_same_final_result(tmp_path):
    straight = HPAMoEC(ToyParamEnv(), cfg(seed=5))
    straight.learn(400)
    # interrupted after the checkpoint at 300, then resumed from it
    run = tmp_path / "run"
    a = HPAMoEC(ToyParamEnv(), cfg(seed=5), run_dir=run)
    def crash(ag):
        if ag.num_timesteps >= 350:
            raise RuntimeError("simulated crash")

    with pytest.raises(RuntimeError, match="simulated crash"):
        a.learn(400, callback=crash)
    assert a.num_timesteps == 350
    b = HPAMoEC.load(run / "checkpoints" / "latest.pt")
    assert b.num_timesteps == 300 and b.run_dir == run
    b.learn(400)
    np.testing.assert_array_equal(actor_vector(straight), actor_vector(b))
    assert straight.num_updates == b.num_updates
    steps = [int(r["step"]) for r in csv.DictReader(open(run / "progress.csv"))]
    assert steps == sorted(set(steps)) and steps[-1] == 400  # rows after 300 from the first try were dropped
    assert (run / "checkpoints" / "step_00000300.pt").exists() and (run / "config.json").exists()
    assert any((run / "tb").iterdir())


def test_non_finite_loss_raises_and_keeps_last_checkpoint(tmp_path):
    agent = HPAMoEC(ToyParamEnv(), cfg(), run_dir=tmp_path)
    agent.learn(200)
    latest = tmp_path / "checkpoints" / "latest.pt"
    good = latest.read_bytes()
    agent.buffer.reward[:] = np.nan
    with pytest.raises(FloatingPointError, match=r"non-finite critic loss L_Q_ij .* at update step \d+"):
        agent.learn(400)
    assert latest.read_bytes() == good
    assert HPAMoEC.load(latest).num_timesteps == 200


def test_truncation_bootstraps_and_final_obs_is_the_next_state():
    env = ToyParamEnv(horizon=2, terminate=False)
    agent = HPAMoEC(env, cfg())
    agent.learn(10)
    buf = agent.buffer
    assert (buf.terminated[:10] == 0).all()  # truncated only: bootstrap
    np.testing.assert_array_equal(buf.next_obs[1:10:2, -1], 1.0)  # final obs (t = 2 of 2), not the reset obs
    agent = HPAMoEC(ToyParamEnv(horizon=50), cfg(seed=1))
    agent.learn(60)
    crash = agent.buffer.option[:60] == (agent.buffer.obs[:60, :3].argmax(1) + 1) % 3
    np.testing.assert_array_equal(agent.buffer.terminated[:60] == 1, crash)


def test_vector_env_batched_collection_and_metrics_from_final_info(tmp_path):
    venv = gym.vector.SyncVectorEnv([lambda: ToyParamEnv(vector_reward=False, horizon=4)] * 3,
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    agent = HPAMoEC(venv, cfg(omega=(1.0,), updates_per_step=0.5), run_dir=tmp_path)
    agent.learn(150)
    assert agent.num_timesteps == 150 and len(agent.buffer) == 150
    # 0.5 updates per transition = 1.5 per vector step, from vector step 11 (buffer 33 >= 32) to 50
    assert agent.num_updates == 60
    (o, params), _ = agent.predict(np.zeros((3, 4), np.float32))
    assert o.shape == (3,) and params[1].shape == (3, 2)
    rows = list(csv.DictReader(open(tmp_path / "episodes.csv")))
    assert rows and "correct_share" in rows[0] and "return_0" in rows[0] and "return_total" in rows[0]


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_variants_construct_and_run(variant):
    agent = HPAMoEC(ToyParamEnv(), cfg(variant, num_critics=VARIANTS[variant].get("num_critics", 3)))
    agent.learn(80)
    assert agent.num_updates > 0
    assert agent.critic.N == (1 if variant == "hpa" else 2)
    assert agent.critic.M == (1 if variant in ("hpa-mo", "hpa", "da-mo") else 3)
    assert "train/sigma2_e_o2" in agent.last_log
    if variant == "hpa":  # stored reward is R_base = omega . [r_task, r_param] (bounds are [-1, 1])
        b, env = agent.buffer, ToyParamEnv()
        c = b.obs[:80, :3].argmax(1)
        slices = [slice(0, 1), slice(1, 3), slice(3, 4)]
        r_param = [-np.mean(np.abs(b.params[n, slices[o]] - env.targets[o])) for n, o in enumerate(b.option[:80])]
        expected = 0.4 * (b.option[:80] == c) + 0.6 * np.array(r_param)
        assert b.reward.shape[1] == 1
        np.testing.assert_allclose(b.reward[:80, 0], expected, atol=1e-5)


def test_batched_update_equals_per_critic_reference():
    agent = HPAMoEC(ToyParamEnv(), cfg(num_critics=3, batch_size=32))
    agent.learn(64)  # fills the buffer (warm-up) and does some updates
    ref = ReferenceUpdate(agent.critic, agent.critic_target, copy.deepcopy(agent.actor),
                          copy.deepcopy(agent.actor_target), agent.omega, agent.config.gamma,
                          agent.config.loss_weights, agent.config.tau, agent.config.critic_lr, agent.config.actor_lr)
    # the reference's Adam starts fresh; give ours a fresh Adam too so both take identical steps
    agent.critic_opt = torch.optim.Adam(agent.critic.parameters(), lr=agent.config.critic_lr)
    agent.actor_opt = torch.optim.Adam(agent.actor.parameters(), lr=agent.config.actor_lr)
    for _ in range(3):
        state = copy.deepcopy(agent.rng.bit_generator.state)
        b = agent.buffer.sample(agent.config.batch_size, agent.rng)
        agent.rng.bit_generator.state = state
        stats = agent._update()
        t = {k: torch.as_tensor(v) for k, v in b.items()}
        r = ref.update(t["obs"], t["option"], t["params"], t["reward"], t["next_obs"], 1.0 - t["terminated"])
        assert stats.critic_loss == pytest.approx(r["critic_loss"], rel=1e-5)
        assert stats.actor_loss == pytest.approx(r["actor_loss"], rel=1e-5)
    for e in range(6):
        i, j = divmod(e, 3)
        for (w, bias), lin in zip(zip(agent.critic.net.weights, agent.critic.net.biases),
                                  [m for m in ref.critics[i][j] if isinstance(m, torch.nn.Linear)]):
            torch.testing.assert_close(w[e].T, lin.weight, atol=1e-5, rtol=1e-4)
            torch.testing.assert_close(bias[e, 0], lin.bias, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(torch.cat([p.flatten() for p in agent.actor.parameters()]),
                               torch.cat([p.flatten() for p in ref.actor.parameters()]), atol=1e-5, rtol=1e-4)


def test_env_snapshot_is_picklable_for_exact_resume():
    agent = HPAMoEC(ToyParamEnv(), cfg())
    assert pickle.loads(pickle.dumps(agent.env)).num_envs == 1


def test_an_env_that_cannot_be_pickled_is_said_once_and_kept_in_the_checkpoint(tmp_path, capsys):
    env = ToyParamEnv()
    env.unpicklable = lambda: None  # a local lambda: pickle refuses it
    agent = HPAMoEC(env, cfg(seed=5), run_dir=tmp_path / "run")
    agent.learn(300)  # checkpoints at 100, 200, 300
    err = capsys.readouterr().err
    assert err.count("note: HPA-MoEC: the env cannot be pickled (") == 1 and "not bit for bit" in err
    latest = tmp_path / "run" / "checkpoints" / "latest.pt"
    loaded = HPAMoEC.load(latest)
    assert loaded.env is None and loaded.env_snapshot_note.startswith("the env cannot be pickled (")
    assert HPAMoEC.load(latest, env=ToyParamEnv()).env_snapshot_note == loaded.env_snapshot_note
    exact = HPAMoEC(ToyParamEnv(), cfg(seed=5), run_dir=tmp_path / "ok")
    exact.learn(100)
    assert HPAMoEC.load(tmp_path / "ok" / "checkpoints" / "latest.pt").env_snapshot_note is None
