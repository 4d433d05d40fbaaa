"""The highway-env engine (hpamoec.envs.highway_engine): highway-env's own Road/IDMVehicle/Vehicle
behind TrafficSim's API, the highway-env-native classes, and cross-engine checks against our
simulator (docs/engines.md)."""

from __future__ import annotations

import copy
import math

import gymnasium as gym
import numpy as np
import pytest
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from hpamoec.envs.actions import make_action_mode
from hpamoec.envs.config import resolve_config
from hpamoec.envs.highway_engine import (
    HighwayEngineConfig,
    HighwayEnvTraffic,
    make_env,
    make_vector_env,
    register,
)
from hpamoec.envs.highway_engine.scene import RoadScene
from hpamoec.sim import SimConfig, TrafficSim, idm_acceleration, steering_control

# Cross-engine tolerances (justified in docs/engines.md, "Cross-engine comparison").
TRAJ_TOL = 1e-6  # [m], [rad], [m/s]: same scene, same commands, no collision, nothing near the window's cut
AS_TOL = 0.5  # [m/s] per-episode mean speed, same seed in both engines
NL_TOL = 1.0  # [-] per-episode lane changes


def _rel(x, x0, L=None):
    d = np.asarray(x) - x0
    return d if L is None else (d + 0.5 * L) % L - 0.5 * L


# ------------------------------------------------------------------------------------------------
# configuration and construction
# ------------------------------------------------------------------------------------------------
def test_config_open_road_and_validation():
    cfg = HighwayEngineConfig()
    assert cfg.road_length == math.inf
    assert (cfg.lanes_count, cfg.lane_width, cfg.dt) == (3, 4.0, 1 / 15)
    assert cfg.window == 320.0 and cfg.max_vehicles == 31
    # the ego at 40 m/s for 200 s keeps the window on the road
    assert cfg.open_road_length >= cfg.ego_start + 40.0 * 200.0 + cfg.window
    with pytest.raises(ValueError, match="neighbours"):
        HighwayEngineConfig(neighbours="nearest")
    with pytest.raises(ValueError, match="duration"):
        HighwayEngineConfig(duration=-1.0)
    with pytest.raises(ValueError, match="unknown config key 'road'"):
        HighwayEngineConfig.from_dict({"road": 1})
    with pytest.raises(ValueError, match="vc_ratio"):
        HighwayEngineConfig.from_dict(scenario={"vc_ratio": 3.0})
    with pytest.raises(TypeError, match="HighwayEngineConfig"):
        HighwayEnvTraffic(config={"lanes_count": 3})
    with pytest.raises(ValueError, match="num_roads"):
        HighwayEnvTraffic(num_roads=0)


def test_roads_are_highway_env_objects():
    t = HighwayEnvTraffic(num_roads=2, seed=0)
    for road, ego in zip(t.roads, t.egos):
        assert isinstance(road, Road) and type(ego) is Vehicle and road.vehicles[0] is ego
        assert all(type(v) is IDMVehicle for v in road.vehicles[1:])
        assert len(road.network.graph["0"]["1"]) == 3
        assert road.network.get_lane(("0", "1", 2)).width == 4.0
        assert road.np_random is t.rngs[t.roads.index(road)]
        assert ego.target_speed == 18.0  # read by SVs' MOBIL (HighwayEngineConfig.ego_target_speed)
    assert t.x.shape == (2, 31) and t.active.all()
    with pytest.raises(ValueError):
        t.x[0, 0] = 1.0  # read-only views


def test_other_lane_width_builds_lanes_of_that_width():
    t = HighwayEnvTraffic(HighwayEngineConfig.from_dict(scenario={"lane_width": 3.5}), seed=0)
    lanes = t.roads[0].network.graph["0"]["1"]
    assert [ln.width for ln in lanes] == [3.5] * 3
    assert sorted({round(float(y), 6) for y in t.y[0]}) == [0.0, 3.5, 7.0]


# ------------------------------------------------------------------------------------------------
# the scenario: the same spawn as our simulator, from the road's np_random
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("vc", [0.5, 1.0])
def test_same_seed_same_scene_as_trafficsim(vc):
    scen = SimConfig(vc_ratio=vc)
    t = HighwayEnvTraffic(scen, num_roads=3, seed=None)
    s = TrafficSim(scen, num_roads=3, seed=None)
    t.reset(seed=[11, 12, 13])
    s.reset(seed=[11, 12, 13])
    L = scen.road_length
    for b in range(3):
        assert t.active[b].sum() == s.active[b].sum() == scen.max_vehicles
        np.testing.assert_allclose(_rel(t.x[b], t.x[b, 0]), _rel(s.x[b], s.x[b, 0], L), atol=1e-9)
        for name in ("y", "speed", "heading", "target_speed"):
            np.testing.assert_array_equal(getattr(t, name)[b, 1:], getattr(s, name)[b, 1:])
        np.testing.assert_array_equal(t.lane[b], s.lane[b])
        road = t.roads[b]
        np.testing.assert_array_equal([v.DELTA for v in road.vehicles[1:]], s.delta[b, 1:])
        np.testing.assert_array_equal([v.timer for v in road.vehicles[1:]], s.timer[b, 1:])
        assert t.x[b, 0] == t.config.ego_start


def test_reproducible_and_seed_dependent():
    def run(seed):
        t = HighwayEnvTraffic(num_roads=1, seed=seed)
        for _ in range(30):
            t.step(np.zeros(1), np.ones(1))
        return t.x.copy(), t.y.copy()

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.allclose(a[0], c[0])


def test_one_tick_is_highway_envs_tick():
    """step() == ego.act(command); road.act(); road.step(dt) on the same highway-env road."""
    t = HighwayEnvTraffic(num_roads=1, seed=3)
    for _ in range(5):
        t.step(np.array([0.01]), np.array([0.5]))
    ref = copy.deepcopy(t.roads[0])
    t.step(np.array([-0.02]), np.array([1.2]))
    ref.vehicles[0].act({"steering": -0.02, "acceleration": 1.2})
    ref.act()
    ref.step(1 / 15)
    for v, w, i in zip(ref.vehicles, t.roads[0].vehicles, range(31)):
        np.testing.assert_array_equal(v.position, w.position)
        assert (v.heading, v.speed) == (w.heading, w.speed)
        assert t.x[0, i] == v.position[0] and t.speed[0, i] == v.speed
        assert t.acceleration[0, i] == v.action["acceleration"] and t.lane[0, i] == v.lane_index[2]
    assert t.time[0] == pytest.approx(6 / 15)


def test_step_input_errors():
    t = HighwayEnvTraffic(num_roads=2, seed=0)
    with pytest.raises(ValueError, match="shape"):
        t.step(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        t.step(np.array([np.nan, 0.0]), np.zeros(2))
    with pytest.raises(ValueError, match="roads"):
        t.reset(roads=[5])
    with pytest.raises(ValueError, match="one seed per reset road"):
        t.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="1..31 vehicles"):
        t.set_road(0, np.arange(40.0) * 10 + 400, np.zeros(40), np.full(40, 10.0))
    with pytest.raises(ValueError, match="open road"):
        t.set_road(0, [-5.0, 100.0], [0.0, 0.0], [10.0, 10.0])
    with pytest.raises(ValueError, match=">= 0"):
        t.neighbours(front=-1.0)


def test_per_road_reset_leaves_other_roads():
    t = HighwayEnvTraffic(num_roads=2, seed=0)
    for _ in range(3):
        t.step(np.zeros(2), np.zeros(2))
    x1 = t.x[1].copy()
    t.reset(roads=[0], seed=[9])
    np.testing.assert_array_equal(t.x[1], x1)
    assert t.time.tolist() == [0.0, pytest.approx(0.2)]
    assert t.ego_distance[0] == 0.0 and t.ego_distance[1] > 0


# ------------------------------------------------------------------------------------------------
# density upkeep on the open road
# ------------------------------------------------------------------------------------------------
def lane_follow(t):
    return steering_control(t.y[:, 0], t.heading[:, 0], t.speed[:, 0], t.lane[:, 0] * 4.0)


def _scene(xs_rel, lanes, speeds=None):
    cfg = HighwayEngineConfig()
    scene = RoadScene(cfg, np.random.default_rng(0))
    n = len(xs_rel)
    speeds = np.full(n, 18.0) if speeds is None else np.asarray(speeds, float)
    scene.set_vehicles(cfg.ego_start + np.asarray(xs_rel, float), np.asarray(lanes, float) * 4.0, speeds)
    return cfg, scene


def test_recycling_is_the_periodic_image():
    D = 320.0
    cfg, scene = _scene([0.0, -D - 1.0, D + 2.0, 50.0], [1, 0, 2, 1], [18.0, 15.0, 21.0, 17.0])
    scene.maintain()
    v = scene.road.vehicles
    x0 = cfg.ego_start
    assert v[1].position[0] - x0 == pytest.approx(D - 1.0) and v[1].lane_index[2] == 0 and v[1].speed == 15.0
    assert v[2].position[0] - x0 == pytest.approx(-D + 2.0) and v[2].lane_index[2] == 2 and v[2].speed == 21.0
    assert v[3].position[0] - x0 == 50.0
    assert scene.recycled == 2


def test_recycling_conflict_goes_to_a_free_far_gap():
    D = 320.0
    cfg, scene = _scene([0.0, -D - 1.0, D - 2.0], [1, 1, 1], [18.0, 15.0, 19.0])
    scene.maintain()
    sv = scene.road.vehicles[1]
    off = sv.position[0] - cfg.ego_start
    s = cfg.scenario.min_spacing
    assert cfg.scenario.view_front + s <= off < D  # the front band, outside the view
    others = [w.position[0] - cfg.ego_start for w in scene.road.vehicles if w is not sv and w.lane_index[2] == sv.lane_index[2]]
    assert all(abs(off - o) >= s for o in others)
    assert sv.speed == 15.0 and sv.position[1] == sv.lane_index[2] * 4.0


@pytest.mark.slow
def test_density_around_the_ego_holds_on_the_open_road():
    """A fast ego (IDM, desired 25 m/s) for 60 s on 2 roads: SVs are recycled across the window,
    which always holds all 30 SVs; the mean count in the observed [-80, 160] m agrees with our
    periodic simulator's on the same seeds (same initial scenes) and with k x 3 x 240 = 11.1."""

    def run(t, L):
        counts = []
        for k in range(60 * 15):
            nb = t.neighbours()[:, 0]
            rows = np.arange(2)
            f = np.where(nb >= 0, nb, 0)
            gap = np.where(nb >= 0, _rel(t.x[rows, f], t.x[:, 0], L), np.inf)
            dv = np.where(nb >= 0, t.speed[:, 0] - t.speed[rows, f], 0.0)
            acc = idm_acceleration(t.speed[:, 0], np.full(2, 25.0), gap, dv)
            t.step(lane_follow(t), np.clip(acc, -6, 6))
            dx = _rel(t.x[:, 1:], t.x[:, :1], L)
            if L is None:
                assert np.all((dx >= -320.0) & (dx < 320.0))
            if k % 15 == 0:
                counts.append(np.sum((dx >= -80) & (dx <= 160), axis=1))
        assert not t.crashed.any()
        return np.mean(counts)

    hw = HighwayEnvTraffic(num_roads=2, seed=1)
    ours = TrafficSim(SimConfig(), num_roads=2, seed=1)
    m_hw, m_ours = run(hw, None), run(ours, 640.0)
    assert hw.recycled.min() >= 1 and hw.recycled.sum() > 20
    expected = hw.config.scenario.density * 3 * 240  # 11.1
    assert abs(m_hw - m_ours) <= 1.5, (m_hw, m_ours)
    assert abs(m_hw - expected) <= 3.5, (m_hw, expected)
    print(f"SVs in view: highway-env {m_hw:.2f}, ours {m_ours:.2f}, expected {expected:.2f}; recycled {hw.recycled}")


def test_sv_collision_respawn_and_crash_modes():
    for mode in ("respawn", "crash"):
        cfg = HighwayEngineConfig.from_dict(scenario={"sv_collision": mode})
        t = HighwayEnvTraffic(cfg, seed=0)
        x0 = cfg.ego_start
        t.set_road(0, [x0, x0 + 200.0, x0 + 203.0], [4.0, 0.0, 0.0], [18.0, 20.0, 10.0])
        t.step(np.zeros(1), np.zeros(1))
        svs = t.roads[0].vehicles[1:]
        if mode == "respawn":
            assert t.sv_collisions[0] == 2 and not any(v.crashed for v in svs)
            for v in svs:
                off = v.position[0] - x0
                assert off >= 160 + 20 or off <= -(80 + 20)
        else:
            assert t.sv_collisions[0] == 0 and all(v.crashed for v in svs)
        assert not t.crashed[0]


def test_ego_collision_and_offroad_flags():
    t = HighwayEnvTraffic(seed=0)
    x0 = t.config.ego_start
    t.set_road(0, [x0, x0 + 6.0], [4.0, 4.0], [20.0, 5.0])
    for _ in range(3):
        t.step(np.zeros(1), np.zeros(1))
    assert t.crashed[0] and t.vehicle_crashed[0, 1]
    t.set_road(0, [x0], [-2.5], [10.0])
    assert t.offroad[0] and not t.crashed[0]


# ------------------------------------------------------------------------------------------------
# neighbours
# ------------------------------------------------------------------------------------------------
def test_neighbours_closest_lane_equals_trafficsim_and_highway_env_mode_equals_road():
    s = TrafficSim(SimConfig(), num_roads=4, seed=4)
    for b in range(4):
        t = HighwayEnvTraffic(HighwayEngineConfig(neighbours="closest-lane"), seed=0)
        t.copy_from(s, road=b, into=0)
        np.testing.assert_array_equal(t.neighbours(160.0, 80.0)[0], s.neighbours(160.0, 80.0)[b])
    t = HighwayEnvTraffic(seed=2)
    nb = t.neighbours(math.inf, math.inf)[0]
    road, ego = t.roads[0], t.egos[0]
    for k, dl in enumerate((0, -1, 1)):
        lane = ego.lane_index[2] + dl
        if not 0 <= lane < 3:
            assert nb[2 * k] == nb[2 * k + 1] == -1
            continue
        f, r = road.neighbour_vehicles(ego, ("0", "1", lane))
        assert nb[2 * k] == (road.vehicles.index(f) if f else -1)
        assert nb[2 * k + 1] == (road.vehicles.index(r) if r else -1)


def test_neighbours_highway_env_mode_sees_a_straddling_vehicle_in_two_lanes():
    x0 = HighwayEngineConfig().ego_start
    scene_args = ([x0, x0 + 30.0], [4.0, 6.5], [18.0, 18.0])  # SV 2.5 m right of lane 1's centre
    t = HighwayEnvTraffic(seed=0)
    t.set_road(0, *scene_args)
    assert t.neighbours()[0].tolist() == [1, -1, -1, -1, 1, -1]  # ahead in lane 1 and in lane 2
    t = HighwayEnvTraffic(HighwayEngineConfig(neighbours="closest-lane"), seed=0)
    t.set_road(0, *scene_args)
    assert t.neighbours()[0].tolist() == [-1, -1, -1, -1, 1, -1]  # its closest lane only


# ------------------------------------------------------------------------------------------------
# the MDP on highway-env
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["hybrid", "discrete-acc", "meta", "continuous", "box-hybrid"])
def test_every_action_mode_runs_with_metrics(mode):
    env = make_vector_env(2, {"action": {"type": mode}, "duration": 2.0}, seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 42) and env.core.sim.config.road_length == math.inf
    env.action_space.seed(0)
    finished = np.zeros(2, dtype=bool)
    for _ in range(2):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert r.shape == (2, 2) and set(info["rewards"]) >= {"unsafe", "ttc", "speed", "interaction"}
        done = term | trunc
        if done.any():
            assert np.array_equal(info["_metrics"], done)
        finished |= done
    assert finished.all()  # truncated at 2 s at the latest


def test_check_env_on_scalarized_make_env():
    from gymnasium.utils.env_checker import check_env

    from hpamoec.envs import ScalarizeReward

    env = ScalarizeReward(make_env({"duration": 3.0}, seed=0))
    check_env(env, skip_render_check=True)


def test_registered_ids():
    register()
    env = gym.make("hpamoec/HighwayEnvEngine-v0", config={"duration": 2.0})
    obs, _ = env.reset(seed=1)
    assert obs.shape == (42,) and env.unwrapped.core.sim.config.road_length == math.inf
    env2 = gym.make("hpamoec/PaperHighwayEnv-v0", config={"duration": 2})
    obs2, _ = env2.reset(seed=1)
    np.testing.assert_array_equal(obs, obs2)


# ------------------------------------------------------------------------------------------------
# highway-env-native classes
# ------------------------------------------------------------------------------------------------
def test_native_env_equals_our_mdp_on_highway_env():
    """PaperHighwayEnv (highway-env's HighwayEnv with our ActionType / ObservationType / rewards)
    gives exactly the observations, rewards and metrics of our MDP on HighwayEnvTraffic."""
    from hpamoec.envs.highway_engine import GuidedVehicle, PaperHighwayEnv

    native = PaperHighwayEnv(config={"duration": 4, "reward": {"mode": "vector"}})
    ours = make_env({"duration": 4.0})
    o1, _ = native.reset(seed=7)
    o2, _ = ours.reset(seed=7)
    assert isinstance(native.vehicle, GuidedVehicle) and native.action_space == ours.action_space
    np.testing.assert_array_equal(o1, o2)
    box = np.zeros(2, np.float32)
    steers = []
    act = native.vehicle.act

    def spy(action=None):
        act(action)
        steers.append(native.vehicle.action["steering"])

    native.vehicle.act = spy
    for option in (0, 1, 2, 1):
        a = (option, (box + 0.3, box, box - 0.2))
        o1, r1, t1, tr1, i1 = native.step(a)
        o2, r2, t2, tr2, i2 = ours.step(a)
        np.testing.assert_allclose(o1, o2, atol=1e-6)
        np.testing.assert_allclose(r1, r2, atol=1e-6)
        assert i1["rewards"] == pytest.approx(i2["rewards"], abs=1e-6)
    assert tr1 and tr2
    for k, v in i2["metrics"].items():
        assert i1["metrics"][k] == pytest.approx(v, abs=1e-6), k
    # Stanley at every tick: 15 distinct steering commands within the lane-change decision step
    assert len(steers) == 60 and len(set(np.round(steers[:15], 12))) == 15


def test_native_actiontype_and_observationtype_in_highway_v0():
    import highway_env  # noqa: F401  (registers highway-v0)

    from hpamoec.envs.highway_engine import (
        GuidedVehicle,
        HybridParameterizedAction,
        PaperStateObservation,
        use_hpamoec_types,
    )

    # path_length_bound "min": the 8.6 m shortest path finishes the change within one decision
    # step at highway-v0's speeds (the default "max" bound needs v^2/10 m, several steps)
    cfg = {"action": {"type": "HybridParameterizedAction", "path_length_bound": "min"},
           "observation": {"type": "PaperState"}, "lanes_count": 3, "vehicles_count": 8, "duration": 5}
    with pytest.raises(ValueError, match="Unknown (action|observation) type"):
        gym.make("highway-v0", config=cfg)
    use_hpamoec_types()
    try:
        env = gym.make("highway-v0", config=cfg)
        obs, _ = env.reset(seed=0)
        u = env.unwrapped
        assert isinstance(u.action_type, HybridParameterizedAction) and isinstance(u.observation_type, PaperStateObservation)
        assert isinstance(u.vehicle, GuidedVehicle) and obs.shape == (42,)
        y0 = u.vehicle.position[1]
        lane0 = u.vehicle.lane_index[2]
        option = 0 if lane0 > 0 else 2
        short = np.array([-1.0, 0.0], np.float32)  # l = l_min: the change is done within the decision step
        for _ in range(3):
            obs, r, term, trunc, info = env.step((option, (short,) * 3))
            assert not term, "the ego crashed during its lane change (seed 0's scene has room for it)"
            option = 1
        assert abs(u.vehicle.position[1] - y0) == pytest.approx(4.0, abs=0.5)  # one lane width over
        assert u.vehicle.lane_index[2] == lane0 + (-1 if lane0 > 0 else 1)
        assert np.all(np.abs(obs) <= 1.0)
    finally:
        use_hpamoec_types(False)
    with pytest.raises(ValueError, match="Unknown (action|observation) type"):
        gym.make("highway-v0", config=cfg)


def test_native_action_options_are_validated():
    from hpamoec.envs.highway_engine import PaperHighwayEnv

    with pytest.raises(ValueError, match="unknown action option"):
        PaperHighwayEnv(config={"action": {"type": "HybridParameterizedAction", "gain": 1.0}})
    with pytest.raises(ValueError, match="reward"):
        PaperHighwayEnv(config={"reward": {"mode": "both"}})
    env = PaperHighwayEnv(config={"action": {"type": "HybridParameterizedAction", "mode": "meta"}, "duration": 2})
    assert env.action_space == gym.spaces.Discrete(5)
    env.reset(seed=0)
    _, r, *_ = env.step(3)
    assert isinstance(r, float)


# ------------------------------------------------------------------------------------------------
# cross-engine checks
# ------------------------------------------------------------------------------------------------
def _scripted(traffic, cfg, actions, ticks=15):
    mode = make_action_mode(cfg, 1)
    mode.reset(np.array([0]), traffic)
    traj = []
    for a in actions:
        mode.decide(mode.parse(a, batched=False), traffic)
        for _ in range(ticks):
            steer, acc = mode.command(traffic)
            traffic.step(np.atleast_1d(steer).astype(float), np.atleast_1d(acc).astype(float))
            traj.append([traffic.ego_distance[0], traffic.y[0, 0], traffic.heading[0, 0], traffic.speed[0, 0]])
    return np.array(traj)


@pytest.mark.slow
def test_cross_engine_same_scene_same_script_same_trajectory():
    """(a) The same scene in both engines (our TrafficSim's state copied into highway-env vehicles)
    and the same scripted hybrid actions for 10 s: ego and SV trajectories agree to TRAJ_TOL.
    (l_min bound "min" so that the scripted 1 s lane changes complete: the script is about the
    engines, not the bound.)"""
    cfg = resolve_config({"action": {"type": "hybrid", "path_length_bound": "min"}})
    sim = TrafficSim(SimConfig(), num_roads=1, seed=0)
    x0 = 100.0
    # ego in lane 1; in lane 0 an SV behind a slow leader (MOBIL: it changes lanes); SVs in lane 2
    sim.set_road(0, x=[x0, x0 + 60, x0 + 20, x0 + 50, x0 - 60, x0 + 90], y=[4.0, 4.0, 0.0, 0.0, 8.0, 8.0],
                 speed=[18.0, 18.0, 17.0, 14.0, 17.0, 18.0], target_speed=[18.0, 18.0, 20.0, 14.0, 17.0, 18.0])
    hw = HighwayEnvTraffic(HighwayEngineConfig(neighbours="closest-lane"), seed=0)
    hw.copy_from(sim)
    box = lambda l, a: np.array([l, a], np.float32)  # noqa: E731
    script = [(1, (box(0, 0),) * 3)] * 2 + [(2, (box(-0.7, 0.3),) * 3)] + [(1, (box(0, 0.5),) * 3)] * 3 \
        + [(0, (box(-0.7, -0.2),) * 3)] + [(1, (box(0, 0),) * 3)] * 3
    ta = _scripted(sim, cfg, script)
    tb = _scripted(hw, cfg, script)
    assert ta.shape == (150, 4)
    np.testing.assert_allclose(tb, ta, atol=TRAJ_TOL)
    assert np.ptp(ta[:, 1]) > 3.5  # the ego did change lanes
    n = int(sim.active[0].sum())
    L = sim.config.road_length
    np.testing.assert_allclose(_rel(hw.x[0, :n], hw.x[0, 0]), _rel(sim.x[0, :n], sim.x[0, 0], L), atol=TRAJ_TOL)
    np.testing.assert_allclose(hw.y[0, :n], sim.y[0, :n], atol=TRAJ_TOL)
    np.testing.assert_allclose(hw.speed[0, :n], sim.speed[0, :n], atol=TRAJ_TOL)
    assert not sim.crashed[0] and not hw.crashed[0]
    assert np.any(sim.lane[0, 1:n] != np.array([1, 0, 0, 2, 2]))  # an SV changed lanes (MOBIL) in both


@pytest.mark.slow
def test_cross_engine_rule_driver_metrics_agree():
    """(b) The registry's rule-based driver, 3 episodes of 30 s per engine with the same seeds (so
    the same initial scenes): per-episode AS within AS_TOL, NL within NL_TOL, the same outcome."""
    from hpamoec.agents.registry import make_agent
    from hpamoec.envs.vector import HighwayVectorEnv
    from hpamoec.experiments.evaluate import run_episodes, summarize
    from hpamoec.agents.methods import env_config_for

    cfg = env_config_for("rule", {"duration": 30.0})
    results = {}
    for name, env in (("ours", HighwayVectorEnv(3, config=cfg, seed=0)), ("highway-env", make_vector_env(3, cfg, seed=0))):
        agent = make_agent("rule", env)
        results[name] = run_episodes(agent, env, 3, seed=100, method="rule", batch_invariant=False)
    for a, b in zip(results["ours"], results["highway-env"]):
        assert abs(a["AS"] - b["AS"]) <= AS_TOL, (a["AS"], b["AS"])
        assert abs(a["NL"] - b["NL"]) <= NL_TOL, (a["NL"], b["NL"])
        assert a["CR_episode"] == b["CR_episode"]
    sa, sb = summarize(results["ours"]), summarize(results["highway-env"])
    assert sa["AS"] > 10.0 and abs(sa["AS"] - sb["AS"]) <= AS_TOL


@pytest.mark.parametrize("hz, ticks", [(0.2, 75), (0.1, 150), (1.0, 15)])
def test_native_env_steps_the_ticks_of_our_env_per_decision(hz, ticks):
    """One helper (hpamoec.envs.config.ticks_per_decision, rounding with decision_ticks) for both
    engines: at 0.2 Hz a decision is 15 / 0.2 = 75 ticks of 15 Hz, where ``15 // 0.2`` gave 74 (0.2
    is not exact in binary)."""
    from hpamoec.envs.config import decision_ticks, resolve_config, ticks_per_decision

    assert 15 // 0.2 == 74.0 and decision_ticks(15, hz) == ticks
    register()
    env = gym.make("hpamoec/PaperHighwayEnv-v0", config={"policy_frequency": hz, "duration": 40})
    env.reset(seed=1)
    native = env.unwrapped
    before = native.steps
    env.step(env.action_space.sample())
    assert native.steps - before == ticks
    assert ticks_per_decision(resolve_config({"policy_frequency": hz})) == ticks  # our engine's
    env.close()


def test_native_env_deciding_every_tick_is_our_mdp_tick_for_tick():
    """The continuous mode with ``action.decide_every_tick`` (SAC-C's setting): the native env steps
    one tick a decision and truncates at ``duration`` of simulated time, as our MDP on highway-env's
    road does, with the same observations, rewards and reward terms to the bit (both engines step
    through hpamoec.envs.core's DecisionTicks, step_reward_terms and step_rewards). Before, the
    native env stepped 15 ticks a decision whatever the config said, and ended after 4 decisions."""
    from hpamoec.envs.highway_engine import PaperHighwayEnv

    native = PaperHighwayEnv(config={"duration": 4, "reward": {"mode": "vector"}, "action": {
        "type": "HybridParameterizedAction", "mode": "continuous", "decide_every_tick": True}})
    ours = make_env({"duration": 4.0, "action": {"type": "continuous", "decide_every_tick": True}})
    native.reset(seed=7)
    ours.reset(seed=7)
    rng = np.random.default_rng(0)
    for k in range(60):  # 4 s of 15 Hz ticks
        a = np.array([0.0, rng.uniform(-0.5, 0.5)], np.float32)  # straight on, speeding up and slowing down
        before = native.steps
        o1, r1, t1, tr1, i1 = native.step(a)
        o2, r2, t2, tr2, i2 = ours.step(a)
        assert native.steps - before == 1
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        assert i1["rewards"] == i2["rewards"]
        assert (t1, tr1) == (t2, tr2) == (False, k == 59)
    assert i1["metrics"] == i2["metrics"]
