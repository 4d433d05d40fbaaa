"""Parity with highway-env 1.12.1 on identical scenes (SPEC §2): the proof that our traffic is
highway-env's traffic. Scenes are built from highway-env's own classes (``Road``,
``RoadNetwork.straight_road_network``, ``Vehicle``, ``IDMVehicle``) without its env."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("highway_env")

from highway_env import utils  # noqa: E402
from highway_env.road.road import Road, RoadNetwork  # noqa: E402
from highway_env.vehicle.behavior import IDMVehicle  # noqa: E402
from highway_env.vehicle.kinematics import Vehicle  # noqa: E402

from hpamoec.sim import SimConfig, TrafficSim, bicycle_step, boxes_intersect  # noqa: E402

pytestmark = pytest.mark.parity

DT = 1.0 / 15.0
LONG = 10000.0  # long enough that nothing wraps: our periodic road behaves as highway-env's open one


def hw_road(lanes: int) -> Road:
    return Road(RoadNetwork.straight_road_network(lanes, length=LONG, speed_limit=30.0),
                np_random=np.random.RandomState(0))


def our_sim(lanes: int) -> TrafficSim:
    cfg = SimConfig(lanes_count=lanes, road_length=LONG, lane_speed_limit=30.0, vc_ratio=0.1, sv_collision="crash")
    return TrafficSim(cfg, num_roads=1, seed=0)


# (a) -------------------------------------------------------------------------------------------
def test_bicycle_step_matches_vehicle_step():
    rng = np.random.default_rng(0)
    n = 400
    x = rng.uniform(-100, 100, n)
    y = rng.uniform(-10, 10, n)
    h = rng.uniform(-np.pi, np.pi, n)
    v = rng.uniform(-50, 50, n)  # beyond +-40 exercises clip_actions
    steer = rng.uniform(-np.pi / 2.2, np.pi / 2.2, n)
    acc = rng.uniform(-8, 8, n)
    crashed = rng.random(n) < 0.1
    ours = bicycle_step(x, y, h, v, steer, acc, DT, crashed)
    for k in range(n):
        veh = Vehicle(None, [x[k], y[k]], h[k], v[k])
        veh.crashed = bool(crashed[k])
        veh.act({"steering": steer[k], "acceleration": acc[k]})
        veh.step(DT)
        ref = (veh.position[0], veh.position[1], veh.heading, veh.speed,
               veh.action["steering"], veh.action["acceleration"])
        for a, r in zip(ours, ref):
            assert abs(a[k] - r) <= 1e-9, (k, a[k], r)


# (b) -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", range(3))
def test_idm_follower_tracks_highway_env(case):
    rng = np.random.default_rng(100 + case)
    x_l, v_l = 150.0, float(rng.uniform(10, 20))
    x_f, v_f = 100.0, float(rng.uniform(15, 25))
    v0 = float(rng.uniform(18, 28))
    delta = float(rng.uniform(3.5, 4.5))
    steps = 20 * 15
    t = np.arange(steps) * DT
    profile = 2.0 * np.sin(2 * np.pi * t / 8.0) + np.where((t > 9) & (t < 11), -4.0, 0.0)  # incl. a hard brake

    road = hw_road(1)
    leader = Vehicle(road, [x_l, 0.0], 0.0, v_l)
    follower = IDMVehicle(road, [x_f, 0.0], 0.0, v_f, target_speed=v0)
    follower.DELTA = delta
    road.vehicles = [leader, follower]

    sim = our_sim(1)
    sim.set_road(0, x=[x_l, x_f], y=[0.0, 0.0], speed=[v_l, v_f], target_speed=[18.0, v0], delta=[4.0, delta],
                 timer=[0.0, follower.timer])
    worst = 0.0
    for k in range(steps):
        leader.act({"steering": 0.0, "acceleration": float(profile[k])})
        road.act()
        road.step(DT)
        sim.step(np.zeros(1), profile[k:k + 1])
        assert not follower.crashed
        worst = max(worst, abs(sim.x[0, 1] - follower.position[0]), abs(sim.x[0, 0] - leader.position[0]))
        assert abs(sim.speed[0, 1] - follower.speed) < 0.1
    assert worst < 0.1
    assert worst < 1e-6  # in fact identical up to rounding


# (c) -------------------------------------------------------------------------------------------
def random_scene(rng, lanes=3, n_sv=14):
    """Ego + n_sv SVs in [300, 700] m, >= 8 m apart per lane; some SVs mid-lane-change."""
    xs, ys, lanes_, tls = [], [], [], []
    while len(xs) < n_sv + 1:
        lane = int(rng.integers(lanes))
        x = float(rng.uniform(300, 700))
        if any(abs(x - x2) < 8 and abs(lane - l2) == 0 for x2, l2 in zip(xs, lanes_)):
            continue
        changing = len(xs) > 0 and rng.random() < 0.3
        tl = int(np.clip(lane + rng.choice([-1, 1]), 0, lanes - 1)) if changing else lane
        y = lane * 4.0 + (rng.uniform(-1.5, 1.5) if changing else rng.uniform(-0.2, 0.2))
        xs.append(x)
        ys.append(y)
        lanes_.append(lane)
        tls.append(tl)
    m = n_sv + 1
    return dict(
        x=np.array(xs), y=np.array(ys), target_lane=np.array(tls),
        heading=rng.uniform(-0.05, 0.05, m), speed=rng.uniform(8, 30, m),
        target_speed=np.concatenate([[18.0], rng.uniform(15, 30, n_sv)]),
        delta=np.concatenate([[4.0], rng.uniform(3.5, 4.5, n_sv)]),
        timer=rng.uniform(0.05, 2.0, m),
    )


def build_hw(scene, lanes=3):
    road = hw_road(lanes)
    ego = Vehicle(road, [scene["x"][0], scene["y"][0]], scene["heading"][0], scene["speed"][0])
    ego.target_speed = scene["target_speed"][0]  # our ego's IDM target (docs: deviation)
    vehicles = [ego]
    for k in range(1, len(scene["x"])):
        v = IDMVehicle(road, [scene["x"][k], scene["y"][k]], scene["heading"][k], scene["speed"][k],
                       target_lane_index=("0", "1", int(scene["target_lane"][k])),
                       target_speed=scene["target_speed"][k], timer=scene["timer"][k])
        v.DELTA = scene["delta"][k]
        vehicles.append(v)
    road.vehicles = vehicles
    return road


def build_ours(scene, lanes=3):
    sim = our_sim(lanes)
    tl = scene["target_lane"].copy()
    sim.set_road(0, x=scene["x"], y=scene["y"], speed=scene["speed"], heading=scene["heading"],
                 target_speed=scene["target_speed"], target_lane=tl, delta=scene["delta"], timer=scene["timer"])
    return sim


def test_mobil_decisions_agree():
    rng = np.random.default_rng(7)
    agree = total = changes = 0
    for _ in range(250):
        scene = random_scene(rng)
        road = build_hw(scene)
        sim = build_ours(scene)
        road.act()
        sim.step(np.zeros(1), np.zeros(1))
        for k in range(1, len(scene["x"])):
            ref = road.vehicles[k].target_lane_index[2]
            total += 1
            agree += int(sim.target_lane[0, k] == ref)
            changes += int(ref != road.vehicles[k].lane_index[2])
            # the IDM acceleration and steering commands are highway-env's too
            if sim.target_lane[0, k] == ref:
                assert abs(sim.acceleration[0, k] - road.vehicles[k].action["acceleration"]) < 1e-9
                assert abs(sim.steering[0, k] - road.vehicles[k].action["steering"]) < 1e-9
    assert total >= 200 * 14
    assert changes > 0.05 * total  # the scenes do exercise lane changes
    assert agree / total >= 0.95
    assert agree == total  # in fact all agree


def test_multi_vehicle_trajectories_agree():
    """A whole 3-lane scene (IDM + MOBIL + steering, 15 vehicles) for 10 s, tick for tick."""
    rng = np.random.default_rng(11)
    lane_changes = 0
    for _ in range(3):
        scene = random_scene(rng, n_sv=14)
        scene["y"] = np.round(scene["y"] / 4.0) * 4.0  # start on lane centres
        scene["target_lane"] = np.round(scene["y"] / 4.0).astype(int)
        scene["heading"][:] = 0.0
        scene["x"] = np.sort(rng.choice(np.arange(0, 1200, 40.0), size=len(scene["x"]), replace=False)) + 100
        road = build_hw(scene)
        sim = build_ours(scene)
        ego = road.vehicles[0]
        lanes_before = [v.lane_index[2] for v in road.vehicles]
        for _ in range(150):
            ego.act({"steering": 0.0, "acceleration": 0.5 * (18.0 - ego.speed)})
            a0 = ego.action["acceleration"]
            road.act()
            road.step(DT)
            sim.step(np.zeros(1), np.array([a0]))
            hw_x = np.array([v.position[0] for v in road.vehicles])
            hw_y = np.array([v.position[1] for v in road.vehicles])
            assert np.abs(sim.x[0, :len(hw_x)] - hw_x).max() < 1e-9
            assert np.abs(sim.y[0, :len(hw_y)] - hw_y).max() < 1e-9
            assert not any(v.crashed for v in road.vehicles)
        lane_changes += sum(v.lane_index[2] != l0 for v, l0 in zip(road.vehicles, lanes_before))
    assert lane_changes >= 5  # MOBIL did act


# (d) -------------------------------------------------------------------------------------------
def test_collision_predicate_agrees():
    rng = np.random.default_rng(3)
    n = 3000
    dx = rng.uniform(-7, 7, n)
    dy = rng.uniform(-5, 5, n)
    ha = rng.uniform(-np.pi, np.pi, n)
    hb = rng.uniform(-np.pi, np.pi, n)
    ours = boxes_intersect(dx, dy, ha, hb)
    ref = np.empty(n, dtype=bool)
    for k in range(n):
        a = Vehicle(None, [0.0, 0.0], ha[k], 0.0)
        b = Vehicle(None, [dx[k], dy[k]], hb[k], 0.0)
        ref[k] = utils.are_polygons_intersecting(a.polygon(), b.polygon(), np.zeros(2), np.zeros(2))[0]
        assert a._is_colliding(b, 0.0)[0] == ref[k]
    assert 0.2 < ref.mean() < 0.8  # a balanced sample
    assert (ours == ref).mean() >= 0.99
    assert (ours == ref).all()


# exported controllers ------------------------------------------------------------------------------
def test_steering_and_speed_control_match_controlled_vehicle():
    from highway_env.vehicle.controller import ControlledVehicle

    from hpamoec.sim import speed_control, steering_control

    rng = np.random.default_rng(5)
    road = hw_road(3)
    n = 500
    y = rng.uniform(-3, 11, n)
    h = rng.uniform(-1.2, 1.2, n)
    v = np.concatenate([rng.uniform(-5, 35, n - 20), rng.uniform(-0.02, 0.02, 20)])  # incl. not_zero
    tl = rng.integers(0, 3, n)
    vt = rng.uniform(0, 30, n)
    ours_s = steering_control(y, h, v, tl * 4.0)
    ours_a = speed_control(v, vt)
    for k in range(n):
        cv = ControlledVehicle(road, [500.0, y[k]], h[k], v[k])
        assert abs(ours_s[k] - cv.steering_control(("0", "1", int(tl[k])))) <= 1e-12
        assert abs(ours_a[k] - cv.speed_control(vt[k])) <= 1e-12
