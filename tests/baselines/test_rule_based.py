"""The IDM + MOBIL reference driver: hand-computed IDM/MOBIL decisions on scripted scenes, the
hybrid-action encoding, save/load, and driving quality against a random policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hpamoec.agents.rule_based import CONFIG_FORMAT, RuleBasedDriver, RuleConfig, make_rule_config
from hpamoec.envs import HighwayVectorEnv
from hpamoec.experiments.evaluate import evaluate

LLC, LK, RLC = 0, 1, 2
W = 4.0


def idm_by_hand(v, v0, gap=None, v_front=None, delta=4.0):
    """highway-env IDM (a = 3, b = 5, d0 = 10 m, T = 1.5 s), written out independently."""
    a = 3.0 * (1.0 - (v / v0) ** delta)
    if gap is not None:
        dv = v - v_front
        d_star = 10.0 + v * 1.5 + v * dv / (2.0 * math.sqrt(15.0))
        a -= 3.0 * (d_star / gap) ** 2
    return a


def scene(env, x, lane, speed, target_speed=None, target_lane=None, ego_target_lane=None):
    """Place vehicles on road 0 (entry 0 = ego) and sync the hybrid mode's last decision."""
    sim = env.core.sim
    y = [l * W for l in lane]
    sim.set_road(0, x=x, y=y, speed=speed, target_speed=target_speed, target_lane=target_lane)
    env.core.action_mode.reset(np.array([0]), sim)
    if ego_target_lane is not None:  # pretend the last decision aimed at another lane
        env.core.action_mode.y_end[0] = ego_target_lane * W


@pytest.fixture(scope="module")
def env():
    e = HighwayVectorEnv(1, config={"action": {"type": "hybrid"}})
    e.reset(seed=0)
    return e


def test_idm_acceleration_and_mobil_order(env):
    # Ego in the middle lane at 15 m/s behind a 10 m/s leader 30 m ahead; both side lanes empty.
    scene(env, x=[100.0, 130.0], lane=[1, 1], speed=[15.0, 10.0], target_speed=[18.0, 10.0])
    drv = RuleBasedDriver(env)
    option, l_param, acc_param = drv.decide()
    a_current = idm_by_hand(15.0, 18.0, gap=30.0, v_front=10.0)
    a_free = idm_by_hand(15.0, 18.0)
    assert a_free - a_current > 0.2  # MOBIL incentive holds on both sides
    # highway-env tries the left lane, then the right one; the last one that passes wins.
    assert option[0] == RLC
    # During a lane change the acceleration is min(IDM current lane, IDM target lane).
    assert acc_param[0] == pytest.approx(np.clip(min(a_current, a_free) / 3.0, -1, 1), abs=1e-12)


def test_idm_only_when_no_incentive(env):
    # Leader far ahead: the gain of a free side lane is below the 0.2 m/s^2 threshold -> keep lane.
    scene(env, x=[100.0, 300.0], lane=[1, 1], speed=[15.0, 15.0], target_speed=[18.0, 15.0])
    option, _, acc_param = RuleBasedDriver(env).decide()
    assert option[0] == LK
    assert acc_param[0] == pytest.approx(idm_by_hand(15.0, 18.0, gap=200.0, v_front=15.0) / 3.0, abs=1e-12)


def test_mobil_safety_criterion(env):
    # A slow leader, but a fast follower right behind in each side lane: it would have to brake
    # harder than 2 m/s^2 -> no lane change.
    scene(env, x=[100.0, 130.0, 92.0, 92.0], lane=[1, 1, 0, 2], speed=[15.0, 10.0, 22.0, 22.0],
          target_speed=[18.0, 10.0, 22.0, 22.0])
    new_follower_a = idm_by_hand(22.0, 22.0, gap=8.0, v_front=15.0)
    assert new_follower_a < -2.0
    option, _, _ = RuleBasedDriver(env).decide()
    assert option[0] == LK


def test_left_when_only_left_is_free(env):
    scene(env, x=[100.0, 130.0, 92.0], lane=[1, 1, 2], speed=[15.0, 10.0, 22.0], target_speed=[18.0, 10.0, 22.0])
    option, _, _ = RuleBasedDriver(env).decide()
    assert option[0] == LLC


def test_lane_change_in_progress_is_kept_and_can_abort(env):
    # The last decision aimed at lane 2; no incentive now, but highway-env finishes the change.
    scene(env, x=[100.0, 300.0], lane=[1, 1], speed=[15.0, 15.0], target_speed=[18.0, 15.0], ego_target_lane=2)
    option, _, _ = RuleBasedDriver(env).decide()
    assert option[0] == RLC
    # Abort: a vehicle 10 m ahead (within the desired gap 10 + 1.5 v = 32.5 m) merges into lane 2 too.
    scene(env, x=[100.0, 110.0], lane=[1, 1], speed=[15.0, 15.0], target_speed=[18.0, 15.0],
          target_lane=[1, 2], ego_target_lane=2)
    option, _, _ = RuleBasedDriver(env).decide()
    assert option[0] == LK


def test_path_length_parameter_decodes_to_v_times_lane_change_time(env):
    scene(env, x=[100.0, 300.0], lane=[1, 1], speed=[15.0, 15.0], target_speed=[18.0, 15.0])
    cfg = RuleConfig(lane_change_time=2.0)
    _, l_param, _ = RuleBasedDriver(env, cfg).decide()
    l_min, l_max = env.core.action_mode.path_length_bounds(np.array([15.0]))
    length = l_min + 0.5 * (l_param + 1.0) * (l_max - l_min)  # the hybrid mode's decoding
    assert length[0] == pytest.approx(30.0, abs=1e-9)


def test_predict_formats_and_validation(env):
    env.reset(seed=1)
    drv = RuleBasedDriver(env)
    (o, boxes), state = drv.predict(np.zeros((1, 42), np.float32))
    assert state is None and o.shape == (1,) and len(boxes) == 3 and boxes[0].shape == (1, 2)
    assert np.all(np.abs(boxes[0]) <= 1.0)
    (o1, boxes1), _ = drv.predict(np.zeros(42, np.float32))
    assert isinstance(o1, int) and boxes1[0].shape == (2,)
    with pytest.raises(ValueError, match="road"):
        drv.predict(np.zeros((3, 42), np.float32))
    with pytest.raises(ValueError, match="hybrid"):
        RuleBasedDriver(HighwayVectorEnv(1, config={"action": {"type": "meta"}}))
    with pytest.raises(TypeError, match="hpamoec env"):
        RuleBasedDriver(object())
    with pytest.raises(ValueError, match="unknown config key"):
        make_rule_config({"lane_change_tim": 2.0})
    with pytest.raises(ValueError, match="lane_change_time"):
        RuleConfig(lane_change_time=0.0)


def test_save_load_roundtrip(tmp_path, env):
    drv = RuleBasedDriver(env, make_rule_config({"lane_change_time": "3.0"}))
    drv.save(tmp_path / "rule.pt")
    back = RuleBasedDriver.load(tmp_path / "rule.pt", env=env)
    assert back.config == drv.config and back.config.lane_change_time == 3.0
    env.reset(seed=2)
    a, _ = drv.predict(None)
    b, _ = back.predict(None)
    assert np.array_equal(a[0], b[0]) and all(np.array_equal(x, y) for x, y in zip(a[1], b[1]))
    (tmp_path / "bad.pt").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="not a rule-based driver"):
        RuleBasedDriver.load(tmp_path / "bad.pt")
    # a damaged config is one line naming the file and the key, never a bare KeyError/TypeError
    for text, needle in (('{"format": "%s"}' % CONFIG_FORMAT, "RuleConfig must be a JSON object"),
                         ('{"format": "%s", "config": {"lane_change_tim": 2}}' % CONFIG_FORMAT, "unknown RuleConfig keys"),
                         ("[1, 2]", "format 'list'")):
        (tmp_path / "bad.pt").write_text(text)
        with pytest.raises(ValueError, match=needle) as err:
            RuleBasedDriver.load(tmp_path / "bad.pt")
        assert str(tmp_path / "bad.pt") in str(err.value)


class RandomHybrid:
    def __init__(self, space, seed=0):
        self.space = space
        self.space.seed(seed)

    def predict(self, obs, deterministic=True):
        acts = [self.space.sample() for _ in range(len(obs))]
        return (np.array([a[0] for a in acts]), tuple(np.stack([a[1][k] for a in acts]) for k in range(3))), None


def test_rule_driver_beats_random_with_low_collision_rate():
    cfg = {"duration": 40.0}
    rule = evaluate(RuleBasedDriver(), "rule", cfg, episodes=16, seed=100, num_envs=16)["summary"]
    space = HighwayVectorEnv(1, config={"action": {"type": "hybrid"}}).single_action_space
    rand = evaluate(RandomHybrid(space), "rule", cfg, episodes=16, seed=100, num_envs=16)["summary"]
    # measured (paper operating point, normalised rewards): rule AR 0.93, CR 0 %, AS 11.2; random AR 0.76, CR 100 %
    assert rule["AR"] > rand["AR"] + 0.1
    assert rule["CR_episode"] <= 100.0 / 16 + 1e-9  # at most one of 16 episodes unsafe
    assert rule["CR_step"] < 0.5
    assert rule["AS"] > 8.0  # it drives, not parks (the paper's slow traffic: ~10.5 m/s over 200 s)


def test_the_driver_needs_an_hpamoec_env_bare_or_wrapped():
    import gymnasium as gym

    from hpamoec.envs import HighwayEnv

    with pytest.raises(TypeError, match="the rule-based driver needs an hpamoec env .*got CartPoleEnv"):
        RuleBasedDriver(gym.make("CartPole-v1").unwrapped)
    wrapped = gym.wrappers.RecordEpisodeStatistics(HighwayEnv(config={"action": {"type": "hybrid"}}))
    drv = RuleBasedDriver(wrapped)
    assert drv.core is wrapped.unwrapped.core


@pytest.mark.parametrize("manoeuvre", [{}, {"target_lane": "persistent", "path_length_offset": "remaining"}])
def test_scripted_hybrid_driver_from_the_state_matches_the_rule_driver(manoeuvre):
    """rule-hybrid reads only the 42-number state and drives through the hybrid action: on the same
    16 seeded 60-s episodes it is within 0.01 AR of the privileged rule driver and changes lanes
    about as often (docs/baselines.md gives the 200-episode figures)."""
    from hpamoec.agents.methods import method_spec

    cfg = {"duration": 60.0, "action": manoeuvre}
    rule = evaluate(RuleBasedDriver(), "rule", cfg, episodes=16, seed=100, num_envs=16)["summary"]
    scripted = method_spec("rule-hybrid").build(None)
    got = evaluate(scripted, "rule-hybrid", cfg, episodes=16, seed=100, num_envs=16)["summary"]
    assert abs(got["AR"] - rule["AR"]) < 0.01
    assert got["NL"] >= 1.0 and got["NL"] >= 0.6 * rule["NL"]  # completed changes per 60 s
    assert got["CR_episode"] <= 100.0 / 16 + 1e-9
    with pytest.raises(ValueError, match="decides from the observation"):
        scripted.predict(None)


def _state(lane: int, vx: float, slots: dict[str, tuple[float, float]], cfg: dict) -> np.ndarray:
    """A 42-number state: the ego centred in ``lane`` at ``vx`` [m/s], and SVs ``slot: (dx [m],
    their speed [m/s])`` in the same frame as envs/observation.py."""
    from hpamoec.envs.observation import SV_SLOTS

    lanes, w, v_ref = cfg["lanes_count"], cfg["lane_width"], cfg["speed_limit"]
    obs = np.zeros(42)
    obs[0] = 2 * lane / (lanes - 1) - 1
    obs[2] = (lane * w - 0.5 * (lanes - 1) * w) / (0.5 * lanes * w)
    obs[4] = vx / (2 * v_ref)
    for name, (dx, v) in slots.items():
        k = 6 + 6 * SV_SLOTS.index(name)
        rng = cfg["observation"]["front_range"] if dx >= 0 else cfg["observation"]["rear_range"]
        obs[k], obs[k + 1], obs[k + 4] = 1.0, dx / rng, (v - vx) / v_ref
    return obs


def test_the_scripted_drivers_safety_check_refuses_a_change_that_makes_the_new_follower_brake_hard():
    """ObservedRuleDriver.safe_options: MOBIL's safety criterion on the state alone. A follower 6 m
    behind at 23 m/s against the ego's 15 m/s would brake far beyond 2 m/s^2 (IDM with its own
    speed as desired speed: -3 (s*/s)^2 with s* = 10 + 23 * 1.5 + 23 * 8 / (2 sqrt(15)) = 68.3 m,
    s = 6 m); one 60 m behind at the ego's speed brakes 3 (38.3 / 60)^2 = 1.2 m/s^2, under 2."""
    from hpamoec.agents.rule_hybrid import ObservedRuleDriver
    from hpamoec.envs import make_vector_env

    env = make_vector_env(1, {}, seed=0)
    driver = ObservedRuleDriver(env)
    cfg = driver.cfg
    close = _state(1, 15.0, {"left_behind": (-6.0, 23.0), "right_behind": (-60.0, 15.0)}, cfg)
    edge = _state(0, 15.0, {}, cfg)
    free = _state(2, 15.0, {}, cfg)
    got = driver.safe_options(np.stack([close, edge, free]))
    assert got.tolist() == [[False, True, True], [False, True, True], [True, True, False]]
