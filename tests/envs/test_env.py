"""The Gymnasium faces of the MDP: spaces, checker, vector env, SB3 adapter, bad input."""

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hpamoec  # noqa: F401  (registers the envs)
from hpamoec.envs import HighwayEnv, HighwayVectorEnv, ScalarizeReward
from hpamoec.envs.config import ACTION_TYPES, resolve_config
from hpamoec.envs.observation import OBS_DIM

SHORT = {"duration": 20.0}


class _FreshInfo(gym.Wrapper):
    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, copy.deepcopy(info)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return obs, r, term, trunc, copy.deepcopy(info)


@pytest.mark.parametrize("mode", ACTION_TYPES)
def test_check_env_scalar_mode(mode):
    env = gym.make("hpamoec/HighwayScalar-v0", config={**SHORT, "action": {"type": mode}})
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize("mode", ACTION_TYPES)
def test_check_env_vector_reward_in_linear_reward(mode):
    from mo_gymnasium.wrappers import LinearReward

    env = HighwayEnv(config={**SHORT, "action": {"type": mode}})
    assert env.reward_dim == 2 and env.reward_space.shape == (2,)
    env.reset(seed=0)
    _, r, *_ = env.step(env.action_space.sample())
    assert r.dtype == np.float32 and r.shape == (2,)
    linear = LinearReward(env, weight=np.array([0.4, 0.6]))
    _, rs, *_ = linear.step(env.action_space.sample())
    assert isinstance(float(rs), float) and np.ndim(rs) == 0
    # MO-Gymnasium's LinearReward puts the same weight array into every info dict, which the
    # checker's "infos share an object" test rejects; copy infos so the checker judges our env.
    check_env(_FreshInfo(linear), skip_render_check=True)


def test_observation_layout_and_bounds():
    env = HighwayEnv(config=SHORT)
    obs, info = env.reset(seed=3)
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float32
    assert np.all(np.abs(obs) <= 1.0)
    slots = obs[6:].reshape(6, 6)
    assert set(np.unique(slots[:, 0])) <= {0.0, 1.0}
    assert np.all(slots[slots[:, 0] == 0] == 0.0)  # an empty slot is all zeros
    assert slots[:, 0].sum() >= 2  # at V/C = 0.5 some neighbours are always visible
    # lane id feature matches the ego lane
    lane = info["lane"]
    assert obs[0] == pytest.approx(2 * lane / 2 - 1)


def test_reward_terms_in_info_and_vector_reward_consistent():
    env = HighwayEnv(config=SHORT)
    env.reset(seed=1)
    _, r, _, _, info = env.step(env.action_space.sample())
    t = info["rewards"]
    assert set(t) == {"unsafe", "ttc", "speed", "low_speed", "comfort_steer", "comfort_acc", "interaction"}
    # default: each objective mapped onto [0, 1] by its attainable range (docs/mdp.md)
    raw_safe = t["unsafe"] + t["ttc"]
    raw_gen = t["speed"] + t["low_speed"] + t["comfort_steer"] + t["comfort_acc"] + t["interaction"]
    assert r[0] == pytest.approx((raw_safe + 10.0) / 10.5, abs=1e-6)
    assert r[1] == pytest.approx((raw_gen + 3.2) / 4.2, abs=1e-6)
    raw = HighwayEnv(config={**SHORT, "reward": {"normalize": False}})
    raw.reset(seed=1)
    _, r_raw, _, _, info_raw = raw.step(env.action_space.sample())
    t = info_raw["rewards"]
    assert r_raw[0] == pytest.approx(t["unsafe"] + t["ttc"], abs=1e-5)
    assert r_raw[1] == pytest.approx(t["speed"] + t["low_speed"] + t["comfort_steer"] + t["comfort_acc"] + t["interaction"], abs=1e-5)
    scalar = ScalarizeReward(HighwayEnv(config=SHORT))
    scalar.reset(seed=1)
    _, rs, _, _, info2 = scalar.step(env.action_space.sample())
    assert isinstance(rs, float)
    assert rs == pytest.approx(float(np.dot([0.4, 0.6], info2["vector_reward"])), abs=1e-6)


@pytest.mark.parametrize("bad, rule", [
    ((5, (np.zeros(2), np.zeros(2), np.zeros(2))), r"action\[0\]: option \[5\] outside 0..2"),
    ((1, (np.zeros(2), np.array([0.0, 1.5]), np.zeros(2))), r"action\[1\]\[1\]: \[0.0, 1.5\] outside \[-1, 1\]"),
    ((1, (np.zeros(2), np.array([np.nan, 0.0]), np.zeros(2))), r"action\[1\]\[1\]: non-finite value"),
    ((1, (np.zeros(3), np.zeros(2), np.zeros(2))), r"action\[1\]\[0\]: shape \(3,\), expected \(2,\)"),
    ((1, (np.zeros(2), np.zeros(2))), r"expected three parameter boxes"),
    ("LK", r"expected a pair \(option, \(params_LLC, params_LK, params_RLC\)\)"),
])
def test_bad_hybrid_action_names_the_space(bad, rule):
    # each bad action is refused by its own rule, and the message names the action space
    env = HighwayEnv(config=SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"{rule}.*Tuple\(Discrete\(3\)"):
        env.step(bad)


@pytest.mark.parametrize("mode,bad,rule", [
    ("continuous", [0.0, 2.0], r"\[0.0, 2.0\] outside \[-1, 1\]; expected an element of Box"),
    ("continuous", [0.0], r"shape \(1,\), expected \(2,\)"),
    ("meta", 7, r"option \[7\] outside 0..4; expected an element of Discrete\(5\)"),
    ("meta", 1.5, r"1.5 is not an integer option"),
    ("box-hybrid", [np.inf, 0, 0], r"non-finite value in \[inf, 0.0, 0.0\]")])
def test_bad_actions_other_modes(mode, bad, rule):
    env = HighwayEnv(config={**SHORT, "action": {"type": mode}})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rule):
        env.step(bad)


@pytest.mark.parametrize("cfg,key", [
    ({"policy_frequency": 30}, "policy_frequency"),
    ({"policy_frequency": 4}, "policy_frequency"),  # not a divisor of 15
    ({"lanes_count": 0}, "lanes_count"),
    ({"vc_ratio": 2.0}, "vc_ratio"),
    ({"action": {"type": "teleport"}}, "action.type"),
    ({"action": {"nope": 1}}, "action.nope"),
    ({"reward": {"weights": (0.5, 0.6)}}, "reward.weights"),
    ({"colour": "red"}, "colour"),
])
def test_conflicting_config_refused(cfg, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        resolve_config(cfg)
    with pytest.raises(ValueError):
        HighwayEnv(config=cfg)


def test_episode_end_metrics_and_truncation():
    env = HighwayEnv(config={"duration": 5.0, "action": {"type": "meta"}})
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(1)  # IDLE: keep lane and speed
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and steps == 5
    m = info["metrics"]
    assert m["steps"] == 5 and m["duration"] == pytest.approx(5.0)
    assert 0.0 <= m["AR"] <= 1.0 and m["CR_episode"] == 0.0
    assert m["AS"] > 0


def test_metrics_match_a_recomputation_from_the_ticks():
    """AS/VS/VA/NL equal what the per-tick commands and speeds give (the env's own bookkeeping)."""
    env = HighwayEnv(config={"duration": 6.0, "action": {"type": "continuous"}})
    env.reset(seed=4)
    core = env.core
    speeds, steers, accs, lanes = [], [], [], [core.sim.lane[0, 0]]
    orig = core.sim.step

    def spy(steering, acceleration, **kw):
        orig(steering, acceleration, **kw)
        speeds.append(core.sim.speed[0, 0]); steers.append(steering[0]); accs.append(acceleration[0]); lanes.append(core.sim.lane[0, 0])

    core.sim.step = spy
    rng = np.random.default_rng(0)
    done, info, k = False, {}, 0
    while not done:  # small alternating steering keeps the ego on the road
        _, _, term, trunc, info = env.step(np.array([0.02 * (1, -1, -1, 1)[k % 4], rng.uniform(-1, 1)], np.float32))
        done, k = term or trunc, k + 1
    assert trunc and not term
    m = info["metrics"]
    assert m["AS"] == pytest.approx(np.mean(speeds))
    assert m["VS"] == pytest.approx(np.var(steers))
    assert m["VA"] == pytest.approx(np.var(accs))
    assert m["NL"] == int(np.sum(np.diff(lanes) != 0))


def test_vector_env_same_step_autoreset_and_metrics():
    env = HighwayVectorEnv(4, config={"duration": 3.0, "action": {"type": "meta"}}, seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, OBS_DIM)
    for t in range(3):
        obs, r, term, trunc, infos = env.step(np.ones(4, dtype=np.int64))
        assert r.shape == (4, 2) and r.dtype == np.float32
    assert np.all(trunc | term)
    assert infos["_metrics"].all() and infos["_final_obs"].all()
    assert infos["metrics"]["steps"].tolist() == [3, 3, 3, 3]
    # the returned observation is already a fresh episode's
    assert np.all(env.core.sim.time == 0.0)
    assert not np.allclose(infos["final_obs"], obs)


def test_vector_env_seeding_reproducible():
    def roll():
        env = HighwayVectorEnv(3, config=SHORT)
        env.reset(seed=11)
        env.action_space.seed(5)
        out = []
        for _ in range(4):
            o, r, *_ = env.step(env.action_space.sample())
            out.append((o.copy(), r.copy()))
        return out

    a, b = roll(), roll()
    for (oa, ra), (ob, rb) in zip(a, b):
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)


def test_single_env_equals_vector_env_road():
    """Road 0 of a vector env seeded like the single env behaves identically."""
    single = HighwayEnv(config=SHORT)
    o1, _ = single.reset(seed=7)
    vec = HighwayVectorEnv(2, config=SHORT)
    o2, _ = vec.reset(seed=[7, 8])
    np.testing.assert_array_equal(o1, o2[0])
    a = (1, (np.zeros(2, np.float32), np.array([0.0, 0.2], np.float32), np.zeros(2, np.float32)))
    s1 = single.step(a)
    s2 = vec.step((np.array([1, 1]), tuple(np.stack([p, p]) for p in a[1])))
    np.testing.assert_array_equal(s1[0], s2[0][0])
    np.testing.assert_array_equal(s1[1], s2[1][0])


def test_sb3_vec_env_adapter():
    from hpamoec.envs import SB3VecEnv

    venv = SB3VecEnv(HighwayVectorEnv(3, config={"duration": 2.0, "action": {"type": "box-hybrid"}}, seed=0))
    obs = venv.reset()
    assert obs.shape == (3, OBS_DIM)
    for _ in range(2):
        obs, rew, dones, infos = venv.step(np.zeros((3, 3), dtype=np.float32))
    assert rew.shape == (3,) and dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (OBS_DIM,)
        assert info["episode"]["l"] == 2 and "AR" in info["metrics"]
    with pytest.raises(TypeError, match="Box or Discrete"):
        SB3VecEnv(HighwayVectorEnv(1, config=SHORT))


def test_sb3_vecenv_attributes_belong_to_all_roads_at_once():
    """env_method runs once for the B roads (not B times over the same batched env), and set_attr or
    env_method for some roads only is one line, never silently applied to every road."""
    from hpamoec.envs import SB3VecEnv

    venv = SB3VecEnv(HighwayVectorEnv(3, config={"duration": 2.0, "action": {"type": "box-hybrid"}}, seed=0))
    calls = []
    venv.env.probe = lambda x: calls.append(x) or x + 1
    assert venv.env_method("probe", 4) == [5, 5, 5] and calls == [4]
    assert venv.env_method("probe", 1, indices=[2, 0, 1]) == [2, 2, 2] and calls == [4, 1]
    venv.set_attr("marker", 7)
    assert venv.get_attr("marker") == [7, 7, 7] and venv.get_attr("marker", indices=1) == [7]
    with pytest.raises(ValueError, match=r"set_attr\('marker'\): indices \[1\] name some of the 3 roads"):
        venv.set_attr("marker", 8, indices=1)
    with pytest.raises(ValueError, match=r"env_method\('probe'\)"):
        venv.env_method("probe", 0, indices=[0, 1])
    assert venv.env.marker == 7 and calls == [4, 1]


def test_traffic_stays_around_the_ego_for_200_s():
    """A 200 s episode under a rule-based ego (keep lane, IDM on the leader) keeps traffic in view."""
    from hpamoec.sim import idm_acceleration

    env = HighwayEnv(config={"action": {"type": "discrete-acc"}})
    env.reset(seed=2)
    sim = env.core.sim
    counts = []
    done = False
    while not done:
        front = env.core._neighbours[0, 0]
        gap = np.inf if front < 0 else (sim.x[0, front] - sim.x[0, 0]) % sim.config.road_length
        dv = 0.0 if front < 0 else sim.speed[0, 0] - sim.speed[0, front]
        acc = float(idm_acceleration(sim.speed[0, 0], 18.0, gap, dv))
        p = np.array([np.clip(acc / 3.0, -1, 1)], np.float32)
        obs, _, term, trunc, info = env.step((1, (p, p, p)))
        counts.append(int(obs[6:].reshape(6, 6)[:, 0].sum()))
        done = term or trunc
    assert trunc, "the rule-based ego should survive 200 s"
    assert len(counts) == 200
    # neighbours in view through the whole episode: never empty, and as many late as early
    assert min(counts) >= 1
    assert np.mean(counts[-50:]) >= 0.7 * np.mean(counts[:50])


def test_env_render_frame_is_not_blank():
    env = HighwayEnv(config=SHORT, render_mode="rgb_array")
    env.reset(seed=3)
    env.step((0, (np.array([0.5, 0.3], np.float32),) * 3))
    frame = env.render()
    assert frame.shape == (150, 600, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 6
    green = (frame[..., 1] > 150) & (frame[..., 0] < 120) & (frame[..., 2] < 120)
    assert green[:, 185:215].any(), "the ego (green) is drawn where the view puts it: 80 m of 240 m from the left"
    assert HighwayEnv(config=SHORT).render() is None  # no render_mode: nothing drawn


def test_scenario_presets_default_free_flow_and_user_keys_on_top():
    from hpamoec.envs.core import sim_config_from
    from hpamoec.envs.config import TRAFFIC_PRESETS

    paper = sim_config_from(resolve_config(None))
    assert resolve_config(None)["preset"] == "paper" and TRAFFIC_PRESETS["paper"] == {}
    assert (paper.sv_target_speed_range, paper.sv_initial_speed_range, paper.lane_speed_limit,
            paper.ego_initial_speed_range, paper.lane_change_share) == ((0.3, 0.9), (1.0, 1.0), 18.0, (10.0, 10.0), 0.25)
    free = sim_config_from(resolve_config({"preset": "free-flow", "sim": {"lane_change_share": 0.5}}))
    assert (free.sv_target_speed_range, free.sv_initial_speed_range, free.lane_speed_limit,
            free.ego_initial_speed_range) == ((0.8, 1.2), (0.8, 1.0), 30.0, (15.0, 20.0))
    assert free.lane_change_share == 0.5  # a user's sim key lands on top of the preset's, the rest kept
    # a key the env and the simulator share belongs at the top level: under 'sim' only the simulator saw it
    for key, value in (("lanes_count", 4), ("speed_limit", 30.0), ("simulation_frequency", 30), ("vc_ratio", 0.75)):
        with pytest.raises(ValueError, match=rf"config key 'sim.{key}': set '{key}' instead; the env and the simulator"):
            resolve_config({"sim": {key: value}})
    assert sim_config_from(resolve_config({"vc_ratio": 0.75})).vc_ratio == 0.75
    env = gym.make("hpamoec/Highway-v0", config={"preset": "free-flow"})
    assert env.unwrapped.core.sim.config.lane_speed_limit == 30.0
    with pytest.raises(ValueError, match=r"config key 'sim': unknown config key 'lanes_cout' for SimConfig"):
        resolve_config({"sim": {"lanes_cout": 3}})  # checked with the other keys, before any env exists
    with pytest.raises(ValueError, match="preset"):
        resolve_config({"preset": "rush-hour"})


def test_reward_space_reports_the_bounds_and_ar_is_the_mean_normalised_r_base():
    env = HighwayEnv(config=SHORT)
    np.testing.assert_array_equal(env.reward_space.low, [0.0, 0.0])
    np.testing.assert_array_equal(env.reward_space.high, [1.0, 1.0])
    assert env.r_base_range() == (0.0, 1.0)
    raw = HighwayEnv(config={**SHORT, "reward": {"normalize": False}})
    np.testing.assert_allclose(raw.reward_space.low, [-10.0, -3.2], rtol=1e-6)
    np.testing.assert_allclose(raw.reward_space.high, [0.5, 1.0])
    assert raw.r_base_range() == pytest.approx((0.4 * -10 + 0.6 * -3.2, 0.4 * 0.5 + 0.6 * 1.0))
    env.reset(seed=3)
    env.action_space.seed(3)
    rewards, done = [], False
    while not done:
        _, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.all((r >= 0.0) & (r <= 1.0))
        rewards.append(r.astype(np.float64))
        done = term or trunc
    r_base = np.array(rewards) @ np.array([0.4, 0.6])
    assert info["metrics"]["AR"] == pytest.approx(r_base.mean(), abs=1e-9)
    assert info["metrics"]["return_base"] == pytest.approx(r_base.sum(), abs=1e-6)


def test_on_road_factor_zeroes_both_objectives_off_the_road():
    from hpamoec.envs.core import HighwayMDP

    def offroad_step(reward_cfg):
        m = HighwayMDP(1, {"action": {"type": "continuous"}, "reward": reward_cfg}, seed=0)
        m.reset(seed=0)
        m.sim.set_road(0, x=[100.0], y=[1.0], speed=[15.0], heading=[-0.8])  # leaves the road to the left
        m.metrics.reset(np.array([0]))
        return m.step(np.array([[-1.0, 0.0]]))

    _, r, term, _, terms = offroad_step({"on_road_factor": True})
    assert term[0] and terms["unsafe"][0] == -10.0
    np.testing.assert_array_equal(r, [[0.0, 0.0]])
    _, r, _, _, terms = offroad_step({})
    raw_gen = sum(terms[k][0] for k in ("speed", "low_speed", "comfort_steer", "comfort_acc", "interaction"))
    assert r[0, 1] == pytest.approx((raw_gen + 3.2) / 4.2, abs=1e-6) and r[0, 1] > 0.0
    with pytest.raises(ValueError, match="on_road_factor"):
        resolve_config({"reward": {"normalize": False, "on_road_factor": True}})
