"""Unit tests of hpamoec.sim: config validation, spawning/density, reproducibility, per-road reset,
the periodic road (wrap), neighbours, off-road and crash detection, step input checks."""

from __future__ import annotations

import numpy as np
import pytest

from hpamoec.sim.config import FREE_FLOW_TRAFFIC
from hpamoec.sim import (
    KP_A,
    SimConfig,
    TrafficSim,
    bicycle_step,
    idm_acceleration,
    speed_control,
    steering_control,
)

DT = 1.0 / 15.0


def drive(sim: TrafficSim) -> tuple[np.ndarray, np.ndarray]:
    """A simple ego driver: keep the lane centre, IDM toward 18 m/s behind its leader."""
    nb = sim.neighbours(front=150.0, rear=1.0)
    B = sim.num_roads
    lead = nb[:, 0]
    rows = np.arange(B)
    L = sim.config.road_length
    gap = np.where(lead >= 0, (sim.x[rows, np.maximum(lead, 0)] - sim.x[:, 0]) % L, np.inf)
    dv = np.where(lead >= 0, sim.speed[:, 0] - sim.speed[rows, np.maximum(lead, 0)], 0.0)
    acc = np.clip(idm_acceleration(sim.speed[:, 0], 18.0, gap, dv, 4.0, 30.0), -6, 6)
    steer = steering_control(sim.y[:, 0], sim.heading[:, 0], sim.speed[:, 0], sim.lane[:, 0] * 4.0)
    return steer, acc


# --- config ----------------------------------------------------------------------------------------
def test_defaults_and_density_by_hand():
    cfg = SimConfig()
    k = 0.5 * 2000 / 3600 / 18  # veh/m/lane
    assert cfg.density == pytest.approx(k)
    assert cfg.vehicles_per_lane == round(k * 640) == 10
    assert cfg.max_vehicles == 31
    assert cfg.dt == pytest.approx(1 / 15)


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"lanes_count": 0}, "lanes_count"),
        ({"vc_ratio": 0.0}, "vc_ratio"),
        ({"vc_ratio": 1.6}, "vc_ratio"),
        ({"simulation_frequency": 0.0}, "simulation_frequency"),
        ({"simulation_frequency": -15.0}, "simulation_frequency"),
        ({"road_length": 300.0}, "road_length"),  # < 2 (160 + 5)
        ({"road_length": 400.0, "vc_ratio": 1.5, "min_spacing": 25.0}, "road_length"),  # no room
        ({"lane_width": 0.0}, "lane_width"),
        ({"min_spacing": 3.0}, "min_spacing"),
        ({"sv_target_speed_range": (1.2, 0.8)}, "sv_target_speed_range"),
        ({"delta_range": (0.0, 1.0)}, "delta_range"),
        ({"sv_collision": "bounce"}, "sv_collision"),
        ({"speed_limit": float("nan")}, "speed_limit"),
    ],
)
def test_config_validation_names_the_key(overrides, key):
    with pytest.raises(ValueError, match=key):
        SimConfig.from_dict(overrides)


def test_config_unknown_key_and_string_coercion():
    with pytest.raises(ValueError, match="unknown config key 'lanes'"):
        SimConfig.from_dict({"lanes": 3})
    cfg = SimConfig.from_dict({"lanes_count": "2", "vc_ratio": "1.0", "sv_target_speed_range": "0.9,1.1"})
    assert cfg.lanes_count == 2 and cfg.vc_ratio == 1.0 and cfg.sv_target_speed_range == (0.9, 1.1)
    assert SimConfig.from_dict({"delta_range": [3.0, 5.0]}).delta_range == (3.0, 5.0)  # lists become tuples


# --- spawning ---------------------------------------------------------------------------------------
def test_spawn_density_spacing_and_ranges():
    cfg = SimConfig()
    sim = TrafficSim(cfg, num_roads=20, seed=1)
    L = cfg.road_length
    for b in range(20):
        assert sim.active[b].all()
        lanes = sim.lane[b]
        ego_lane = lanes[0]
        for lane in range(3):
            xs = np.sort(sim.x[b, 1:][lanes[1:] == lane])
            assert xs.size == 10
            gaps = np.diff(np.append(xs, xs[0] + L))
            assert gaps.min() >= cfg.min_spacing - 1e-9
            if lane == ego_lane:
                g = ((sim.x[b, 1:][lanes[1:] == lane] - sim.x[b, 0] + L / 2) % L) - L / 2
                assert (g >= cfg.ego_clearance_front - 1e-9).sum() + (g <= -cfg.ego_clearance_rear + 1e-9).sum() == 10
        np.testing.assert_array_equal(sim.y[b], lanes * 4.0)
        np.testing.assert_array_equal(sim.target_lane[b], lanes)
        ts = sim.target_speed[b, 1:]
        # the paper's operating point (docs/simulator.md): desired = initial speed ~ U(0.3, 0.9) x 18,
        # the ego at 10 m/s
        assert ((ts >= 0.3 * 18) & (ts <= 0.9 * 18)).all()
        np.testing.assert_array_equal(sim.speed[b, 1:], ts)
        assert sim.speed[b, 0] == 10.0
        assert ((sim.delta[b, 1:] >= 3.5) & (sim.delta[b, 1:] <= 4.5)).all()
        # highway-env's IDMVehicle timer: (x + y) pi mod 1
        np.testing.assert_allclose(sim.timer[b, 1:], ((sim.x[b, 1:] + sim.y[b, 1:]) * np.pi) % 1.0)
    assert not sim.crashed.any() and not sim.offroad.any()
    assert (sim.time == 0).all() and (sim.ego_distance == 0).all()


def test_state_views_are_read_only():
    sim = TrafficSim(SimConfig(), num_roads=2, seed=0)
    with pytest.raises(ValueError):
        sim.x[0, 0] = 1.0


# --- reproducibility and per-road reset -----------------------------------------------------------
def run_k(sim: TrafficSim, k: int) -> None:
    for _ in range(k):
        sim.step(*drive(sim))


def snapshot(sim: TrafficSim, roads=slice(None)) -> list[np.ndarray]:
    names = ("x", "y", "heading", "speed", "lane", "target_lane", "acceleration", "steering", "timer",
             "target_speed", "crashed", "offroad", "time", "ego_distance")
    return [getattr(sim, n)[roads].copy() for n in names]


def assert_same(a, b):
    for u, v in zip(a, b):
        np.testing.assert_array_equal(u, v)


def test_same_seed_same_arrays_after_k_steps_serial_and_parallel():
    a = TrafficSim(SimConfig(), num_roads=4, seed=123)
    b = TrafficSim(SimConfig(), num_roads=4, seed=123)
    c = TrafficSim(SimConfig(parallel=True, parallel_min_roads=1), num_roads=4, seed=123)
    for s in (a, b, c):
        run_k(s, 300)
    assert_same(snapshot(a), snapshot(b))
    assert_same(snapshot(a), snapshot(c))
    d = TrafficSim(SimConfig(), num_roads=4, seed=124)
    assert not np.array_equal(d.x, TrafficSim(SimConfig(), num_roads=4, seed=123).x)
    # reset(seed) reproduces the constructor's scenes
    a.reset(seed=123)
    assert_same(snapshot(a), snapshot(TrafficSim(SimConfig(), num_roads=4, seed=123)))


def test_per_road_reset_leaves_other_roads_untouched():
    sim = TrafficSim(SimConfig(), num_roads=3, seed=5)
    run_k(sim, 50)
    before = snapshot(sim, [0, 2])
    sim.reset(roads=[1])
    assert_same(before, snapshot(sim, [0, 2]))
    assert sim.time[1] == 0 and sim.time[0] == pytest.approx(50 * DT)
    # bool mask and int forms
    sim.reset(roads=np.array([False, False, True]))
    assert sim.time[2] == 0 and sim.time[0] > 0
    # the other roads keep stepping identically to a sim that never reset road 1
    ref = TrafficSim(SimConfig(), num_roads=3, seed=5)
    run_k(ref, 50)
    sim2 = TrafficSim(SimConfig(), num_roads=3, seed=5)
    run_k(sim2, 50)
    sim2.reset(roads=1)
    run_k(ref, 40)
    run_k(sim2, 40)
    assert_same(snapshot(ref, [0, 2]), snapshot(sim2, [0, 2]))


def test_seed_forms():
    sim = TrafficSim(SimConfig(), num_roads=3, seed=0)
    sim.reset(seed=9)
    full = snapshot(sim)
    sim.reset(seed=9, roads=[2])  # an int seed gives road b the same scene whichever roads reset
    assert_same([s[2] for s in full], snapshot(sim, 2))
    sim.reset(seed=[4, 4], roads=[0, 1])  # one seed per reset road
    np.testing.assert_array_equal(sim.x[0], sim.x[1])
    with pytest.raises(ValueError, match="one seed per reset road"):
        sim.reset(seed=[1, 2, 3], roads=[0])
    with pytest.raises(ValueError, match="roads"):
        sim.reset(roads=[3])


# --- density over an episode ----------------------------------------------------------------------
@pytest.mark.parametrize("traffic, most, window_hi", [({}, 30, 2.2), (FREE_FLOW_TRAFFIC, 25, 1.8)])
def test_density_stays_constant_over_200_s(traffic, most, window_hi):
    # `most`, `window_hi`: at the paper's operating point faster SVs queue behind the slow ego
    # (this driver never changes lanes), so more SVs can be in view at once
    cfg = SimConfig(**traffic)
    B = 8
    sim = TrafficSim(cfg, num_roads=B, seed=2)
    expected = cfg.density * 3 * 240  # SVs expected in [-80, 160] over 3 lanes (~11.1)
    counts = []
    for t in range(200 * 15):
        sim.step(*drive(sim))
        if t % 15 == 0:
            g = ((sim.x[:, 1:] - sim.x[:, :1] + cfg.road_length / 2) % cfg.road_length) - cfg.road_length / 2
            counts.append(((g >= -80) & (g <= 160)).sum(axis=1))
        assert sim.active.sum() == B * cfg.max_vehicles
    counts = np.array(counts)  # [200, B]
    assert not sim.offroad.any()
    assert abs(counts.mean() - expected) < 0.25 * expected
    assert counts.min() >= 2 and counts.max() <= most
    # per 50 s window the mean never drifts: no running out of traffic
    for w in counts.reshape(4, 50, B).mean(axis=1).ravel():
        assert 0.4 * expected <= w <= window_hi * expected
    assert sim.time == pytest.approx(np.full(B, 200.0))


# --- periodic road: wrap, neighbours -----------------------------------------------------------
def test_x_wraps_and_distance_unwrapped():
    sim = TrafficSim(SimConfig(enable_lane_change=False), num_roads=1, seed=0)
    sim.set_road(0, x=[639.9], y=[0.0], speed=[10.0])
    sim.step(np.zeros(1), np.zeros(1))
    assert sim.x[0, 0] == pytest.approx(639.9 + 10 / 15 - 640)
    assert sim.ego_distance[0] == pytest.approx(10 / 15)
    assert not sim.active[0, 1:].any()


def test_neighbours_across_the_wrap():
    sim = TrafficSim(SimConfig(), num_roads=2, seed=0)
    # road 0: ego at 630 in lane 1; ahead across the wrap at 10 (gap 20) and 100 (gap 110), behind at
    # 600; left lane: behind across nothing at 500 (gap -130: outside rear 80), ahead at 700-640=60;
    # right lane: ahead at 625 (gap -5 -> behind), nothing ahead within 160.
    x = [630.0, 10.0, 100.0, 600.0, 500.0, 60.0, 625.0, 400.0]
    y = [4.0, 4.0, 4.0, 4.0, 0.0, 0.0, 8.0, 8.0]
    sim.set_road(0, x=x, y=y, speed=[10.0] * 8)
    # road 1: ego at 5 in lane 0 (no left lane); behind across the wrap at 620 (gap -25)
    sim.set_road(1, x=[5.0, 620.0, 100.0], y=[0.0, 0.0, 4.0], speed=[10.0] * 3)
    nb = sim.neighbours(front=160.0, rear=80.0)
    np.testing.assert_array_equal(nb[0], [1, 3, 5, -1, -1, 6])
    np.testing.assert_array_equal(nb[1], [-1, 1, -1, -1, 2, -1])
    with pytest.raises(ValueError, match="front and rear"):
        sim.neighbours(front=400.0)


def test_idm_leader_across_the_wrap():
    """An SV at x = 635 follows a leader at x = 5 (gap 10 m across x = 0): exact IDM value."""
    sim = TrafficSim(SimConfig(enable_lane_change=False, lane_speed_limit=30.0), num_roads=1, seed=0)
    sim.set_road(0, x=[300.0, 635.0, 5.0], y=[8.0, 0.0, 0.0], speed=[18.0, 20.0, 15.0],
                 target_speed=[18.0, 25.0, 25.0], delta=[4.0, 4.0, 4.0])
    sim.step(np.zeros(1), np.zeros(1))
    # by hand: d* = 10 + 1.5 * 20 + 20 * 5 / (2 sqrt(15)); a = 3 (1 - (20/25)^4) - 3 (d*/10)^2, clip -6
    d_star = 10 + 1.5 * 20 + 20 * 5 / (2 * np.sqrt(15))
    a = 3 * (1 - (20 / 25) ** 4) - 3 * (d_star / 10) ** 2
    assert sim.acceleration[0, 1] == pytest.approx(max(a, -6.0))
    assert sim.acceleration[0, 1] == -6.0
    # the leader sees nobody ahead within half the road: free-road IDM
    assert sim.acceleration[0, 2] == pytest.approx(3 * (1 - (15 / 25) ** 4))


# --- off-road and crashes ---------------------------------------------------------------------------
@pytest.mark.parametrize("y0, off", [(-2.1, True), (-1.9, False), (9.9, False), (10.1, True)])
def test_offroad_predicate(y0, off):
    sim = TrafficSim(SimConfig(), num_roads=1, seed=0)
    sim.set_road(0, x=[100.0], y=[y0], speed=[10.0])
    sim.step(np.zeros(1), np.zeros(1))
    assert sim.offroad[0] == off


def test_offroad_when_steering_out():
    sim = TrafficSim(SimConfig(), num_roads=1, seed=0)
    sim.set_road(0, x=[100.0], y=[0.0], speed=[15.0])
    for _ in range(45):
        sim.step(np.array([-0.1]), np.zeros(1))  # negative steering turns left (toward -y)
        if sim.y[0, 0] < -2.0:
            break
        assert not sim.offroad[0]
    assert sim.offroad[0]


def test_crash_detection_is_sticky_until_reset():
    cfg = SimConfig(enable_lane_change=False)
    sim = TrafficSim(cfg, num_roads=2, seed=0)
    # road 0: ego 6.5 m behind a stopped SV (centre to centre), closing at 10 m/s -> overlap in < 1 s
    sim.set_road(0, x=[100.0, 106.5], y=[0.0, 0.0], speed=[10.0, 0.0], target_speed=[18.0, 0.0])
    # road 1: same lane, far apart
    sim.set_road(1, x=[100.0, 300.0], y=[0.0, 0.0], speed=[10.0, 10.0])
    hit_tick = None
    for t in range(15):
        sim.step(np.zeros(2), np.zeros(2))
        gap = sim.x[0, 1] - sim.x[0, 0]
        if hit_tick is None and sim.crashed[0]:
            hit_tick = t
            assert gap <= 5.0 + 1e-9  # rectangles of length 5 overlap only now
        if hit_tick is None:
            assert gap > 5.0
    assert hit_tick is not None and not sim.crashed[1]
    assert sim.vehicle_crashed[0, 0] and sim.vehicle_crashed[0, 1]
    # the crashed ego brakes to a stop as highway-env's (acceleration overridden to -speed)
    v = sim.speed[0, 0]
    sim.step(np.zeros(2), np.full(2, 3.0))
    assert sim.acceleration[0, 0] == pytest.approx(-v)
    assert sim.crashed[0]
    sim.reset(roads=[0])
    assert not sim.crashed[0]


def test_sv_sv_collision_respawns_outside_view():
    cfg = SimConfig(enable_lane_change=False)
    sim = TrafficSim(cfg, num_roads=1, seed=0)
    sim.set_road(0, x=[100.0, 300.0, 304.0, 450.0], y=[4.0, 0.0, 0.0, 8.0], speed=[10.0, 10.0, 10.0, 10.0])
    sim.step(np.zeros(1), np.zeros(1))
    assert sim.sv_collisions[0] == 2 and not sim.crashed[0]
    assert not sim.vehicle_crashed[0].any()
    for i in (1, 2):
        g = ((sim.x[0, i] - sim.x[0, 0] + 320) % 640) - 320
        assert not -80 <= g <= 160
        assert sim.y[0, i] == sim.lane[0, i] * 4.0
    # nobody within min_spacing of a respawned SV in its lane
    for i in (1, 2):
        same = (sim.lane[0] == sim.lane[0, i]) & sim.active[0]
        same[i] = False
        d = np.abs(((sim.x[0, same] - sim.x[0, i] + 320) % 640) - 320)
        assert (d >= cfg.min_spacing).all()


def test_sv_sv_collision_crash_mode_is_highway_env():
    sim = TrafficSim(SimConfig(enable_lane_change=False, sv_collision="crash"), num_roads=1, seed=0)
    sim.set_road(0, x=[100.0, 300.0, 304.0], y=[4.0, 0.0, 0.0], speed=[10.0, 10.0, 10.0])
    sim.step(np.zeros(1), np.zeros(1))
    assert sim.vehicle_crashed[0, 1] and sim.vehicle_crashed[0, 2] and not sim.crashed[0]
    for _ in range(150):
        sim.step(np.zeros(1), np.zeros(1))
    assert sim.speed[0, 1] < 0.01 and sim.speed[0, 2] < 0.01


# --- step inputs and exported helpers ---------------------------------------------------------------
def test_step_rejects_bad_commands():
    sim = TrafficSim(SimConfig(), num_roads=2, seed=0)
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        sim.step(0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.zeros(2), np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match="ego_target_lane"):
        sim.step(np.zeros(2), np.zeros(2), ego_target_lane=np.array([0, 3]))
    with pytest.raises(ValueError, match="num_roads"):
        TrafficSim(SimConfig(), num_roads=0)


def test_ego_follows_the_command_by_hand():
    sim = TrafficSim(SimConfig(), num_roads=1, seed=0)
    sim.set_road(0, x=[100.0], y=[4.0], speed=[10.0])
    sim.step(np.array([0.0]), np.array([1.5]))
    assert sim.x[0, 0] == pytest.approx(100.0 + 10.0 / 15)
    assert sim.speed[0, 0] == pytest.approx(10.0 + 1.5 / 15)
    assert sim.acceleration[0, 0] == 1.5 and sim.steering[0, 0] == 0.0
    # and equals the exported bicycle step for a steering command
    st = sim.x[0, 0], sim.y[0, 0], sim.heading[0, 0], sim.speed[0, 0]
    sim.step(np.array([0.2]), np.array([-1.0]))
    ref = bicycle_step(*st, 0.2, -1.0, DT)
    assert (sim.x[0, 0], sim.y[0, 0], sim.heading[0, 0], sim.speed[0, 0]) == pytest.approx(tuple(r.item() for r in ref[:4]))
    assert speed_control(10.0, 18.0) == pytest.approx(KP_A * 8.0)


def test_sv_changes_lane_to_overtake():
    """MOBIL: a fast SV stuck behind a slow one in lane 1 moves to a free lane."""
    sim = TrafficSim(SimConfig(), num_roads=1, seed=0)
    sim.set_road(0, x=[10.0, 200.0, 240.0], y=[8.0, 4.0, 4.0], speed=[18.0, 25.0, 10.0],
                 target_speed=[18.0, 30.0, 10.0], timer=[0.0, 0.99, 0.0])
    sim.step(np.zeros(1), np.zeros(1))  # timer 0.99 + 1/15 > 1 -> decide at the next act
    sim.step(np.zeros(1), np.zeros(1))
    assert sim.target_lane[0, 1] in (0, 2) and sim.lane[0, 1] == 1
    for _ in range(45):
        sim.step(np.zeros(1), np.zeros(1))
    assert sim.lane[0, 1] == sim.target_lane[0, 1] != 1
    assert not sim.crashed[0] and sim.sv_collisions[0] == 0


def test_lane_change_share_flags_and_only_flagged_svs_run_mobil():
    cfg = SimConfig(sv_collision="crash")
    assert cfg.lane_change_share == 0.25 and cfg.lane_speed_limit == 18.0
    sim = TrafficSim(cfg, num_roads=8, seed=3)
    flags = sim.lane_change[:, 1:]
    share = flags.mean()  # 240 SVs: sd of the share ~0.028
    assert 0.15 < share < 0.35, share
    started = np.zeros(flags.shape, dtype=bool)
    for _ in range(900):  # 60 s
        sim.step(np.zeros(8), np.zeros(8))
        changing = sim.target_lane[:, 1:] != sim.lane[:, 1:]
        assert not (changing & ~flags).any()  # an SV without the flag never heads for another lane
        started |= changing
    assert started.sum() >= 10  # flagged SVs do change lanes
    np.testing.assert_array_equal(sim.lane_change[:, 1:], flags)  # no respawns in crash mode: flags kept
    for share, expected in ((1.0, True), (0.0, False)):
        s = TrafficSim(SimConfig(lane_change_share=share), num_roads=2, seed=0)
        assert (s.lane_change[:, 1:] == expected).all()
    with pytest.raises(ValueError, match="lane_change_share"):
        SimConfig(lane_change_share=1.5)
