"""HighD replay (``hpamoec.data.replay``): recorded traffic as the MDP's traffic source.

Two kinds of data, both written in the test with the HighD writer:
- simulator traffic (``hpamoec.data.synth.simulate``, 30 s) for the round trip
  simulate -> write HighD files -> read -> replay, and for ego selection / env checks;
- a hand-made recording with constant-speed vehicles and unequal lane widths, where collision,
  road-departure and end-of-section times can be computed by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hpamoec.data.egos import min_samples
from hpamoec.data.highd import load_recording
from hpamoec.data.replay import (
    ReplayConfig,
    ReplayTraffic,
    assign_slots,
    boxes_overlap,
    load_recordings,
    make_env,
    make_vector_env,
)
from hpamoec.data.writer import RoadLayout, RoadTracks, write_recording
from hpamoec.envs import ScalarizeReward
from hpamoec.envs.metrics import METRIC_KEYS
from hpamoec.sim import bicycle_step_scalar, boxes_intersect

try:
    from hpamoec.data.synth import SynthConfig, simulate
except ImportError:  # pragma: no cover
    pytest.skip("hpamoec.data.synth is not importable", allow_module_level=True)

FR = 25.0  # frame rate of the written files [Hz]


# ------------------------------------------------------------------------------------------------
# data
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """30 s of simulator traffic (both directions) written as recording 1."""
    root = tmp_path_factory.mktemp("synth")
    traffic = simulate(SynthConfig(seconds=30.0, warmup=10.0, recordings=1, seed=4))
    write_recording(root, 1, traffic.tracks[0], traffic.layout, speed_limit=traffic.speed_limit)
    return root, traffic.tracks[0]


# Hand-made recording 2: direction 2 with lane widths 3.5, 3.75, 4.0 (centres 0, 3.625, 7.5;
# carriageway y in [-1.75, 9.5]); (id, direction, x0, lane centre y, vx, seconds, length, width)
WIDTHS = (3.5, 3.75, 4.0)
HAND = (
    (1, 2, 10.0, 0.0, 20.0, 12.0, 4.0, 1.8),    # A: lane 0 alone, 12 s -> truncation / road departure
    (2, 2, 10.0, 3.625, 20.0, 12.0, 2.5, 1.8),  # B (2.5 m): lane 1 behind the truck -> forced collision
    (3, 2, 40.0, 3.625, 20.0, 16.0, 12.0, 2.5),  # truck ahead of B, same speed
    (4, 2, 10.0, 7.5, 10.0, 41.0, 4.0, 1.8),    # C: lane 2, slow and long -> leaves the section when accelerating
    (5, 1, 30.0, 0.0, 25.0, 10.0, 4.5, 1.9),    # direction 1: one car (10 s: exactly the minimum)
)


def _hand_tracks() -> RoadTracks:
    cols = {k: [] for k in ("frame", "id", "direction", "x", "y", "vx", "vy", "ax", "ay", "length", "width")}
    for vid, d, x0, y, vx, sec, length, width in HAND:
        n = int(round(sec * FR)) + 1
        f = np.arange(n)
        for k, v in (("frame", f + 1), ("id", np.full(n, vid)), ("direction", np.full(n, d)),
                     ("x", x0 + vx * f / FR), ("y", np.full(n, y)), ("vx", np.full(n, vx)), ("vy", np.zeros(n)),
                     ("ax", np.zeros(n)), ("ay", np.zeros(n)), ("length", np.full(n, length)),
                     ("width", np.full(n, width))):
            cols[k].append(v)
    return RoadTracks(**{k: np.concatenate(v) for k, v in cols.items()})


@pytest.fixture(scope="module")
def hand(tmp_path_factory):
    root = tmp_path_factory.mktemp("hand")
    write_recording(root, 2, _hand_tracks(), RoadLayout(lane_widths_upper=WIDTHS, lane_widths_lower=WIDTHS))
    return root


def _continuous_env(root, ego, **config):
    cfg = {"action": {"type": "continuous"}, **config}
    return make_env(cfg, highd_dir=root, recordings=[2], egos=[ego])


# ------------------------------------------------------------------------------------------------
# round trip: simulate -> HighD files -> read -> replay
# ------------------------------------------------------------------------------------------------
def _egos_per_direction(root, frequency):
    tr = ReplayTraffic(load_recordings(root, [1], frequency), num_roads=1)
    refs = tr.pool_refs()
    out = {}
    for d in (1, 2):
        mine = [r for r in refs if r.direction == d]
        assert mine, f"no ego candidate in direction {d}"
        out[d] = mine[len(mine) // 2]
    return out


@pytest.mark.parametrize("frequency", [25.0, 15.0])
def test_round_trip_svs_follow_the_simulated_trajectories(synth, frequency):
    root, sim_tracks = synth
    egos = _egos_per_direction(root, frequency)
    # one road per direction, each with a pool of one ego
    roads = [ReplayTraffic(load_recordings(root, [1], frequency), egos=[egos[d]]) for d in (1, 2)]
    # ground truth per (direction, id): time t = (frame - 1) / 25 and the simulated x, y
    truth = {}
    for vid in np.unique(sim_tracks.id):
        r = sim_tracks.id == vid
        truth[int(vid)] = (int(sim_tracks.direction[r][0]), (sim_tracks.frame[r] - 1) / FR, sim_tracks.x[r], sim_tracks.y[r])
    ticks = min(tr.episode(0)["ticks"] for tr in roads)
    worst = 0.0
    for tick in range(ticks + 1):
        for tr in roads:
            ep = tr.episode(0)
            d, ego_id = ep["direction"], ep["ego_id"]
            assert ep["tick"] == tick
            t = (ep["first_step"] + tick) / frequency
            act = np.flatnonzero(tr.active[0])
            act = act[act > 0]
            ids = tr.vehicle_id[0, act]
            assert ego_id not in ids  # the recorded ego is not an SV
            expected = {v for v, (dd, tt, _, _) in truth.items()
                        if dd == d and v != ego_id and tt[0] - 1e-9 <= t <= tt[-1] + 1e-9}
            assert set(ids.tolist()) == expected  # every recorded vehicle of the section, nothing else
            for i, vid in zip(act, ids):
                _, tt, xx, yy = truth[int(vid)]
                ex, ey = np.interp(t, tt, xx), np.interp(t, tt, yy)
                worst = max(worst, abs(tr.x[0, i] - ex), abs(tr.y[0, i] - ey))
            tr.step(np.zeros(1), np.zeros(1))
    assert worst <= 0.05, worst
    assert ticks >= 10 * frequency


def test_ego_starts_at_its_recorded_state(synth):
    root, sim_tracks = synth
    tr = ReplayTraffic(load_recordings(root, [1], 25.0), num_roads=3, seed=1)
    same = ReplayTraffic.from_dir(root, [1], num_roads=3, seed=1, frequency=25.0)  # the one-call constructor
    assert [same.episode(b) for b in range(3)] == [tr.episode(b) for b in range(3)]
    np.testing.assert_array_equal(same.x, tr.x)
    for b in range(3):
        ep = tr.episode(b)
        r = (sim_tracks.id == ep["ego_id"]) & (sim_tracks.frame == ep["first_step"] + 1)
        assert r.sum() == 1
        assert tr.x[b, 0] == pytest.approx(sim_tracks.x[r][0], abs=0.05)
        assert tr.y[b, 0] == pytest.approx(sim_tracks.y[r][0], abs=0.05)
        assert tr.speed[b, 0] == pytest.approx(math.hypot(sim_tracks.vx[r][0], sim_tracks.vy[r][0]), abs=0.05)
        assert tr.heading[b, 0] == pytest.approx(math.atan2(sim_tracks.vy[r][0], sim_tracks.vx[r][0]), abs=0.01)
        assert tr.vehicle_id[b, 0] == ep["ego_id"] and tr.time[b] == 0 and tr.ego_distance[b] == 0
        assert not (tr.crashed[b] or tr.offroad[b] or tr.truncated[b])
    # the ego then follows the bicycle model under the commands, from that state
    b0 = (tr.x[0, 0], tr.y[0, 0], tr.heading[0, 0], tr.speed[0, 0])
    tr.step(np.array([0.1, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    x, y, h, v, _, _ = bicycle_step_scalar(*b0, 0.1, 1.0, 1 / 25.0, False)
    np.testing.assert_allclose([tr.x[0, 0], tr.y[0, 0], tr.heading[0, 0], tr.speed[0, 0]], [x, y, h, v], atol=1e-12)
    assert tr.ego_distance[0] == pytest.approx(x - b0[0]) and tr.time[0] == pytest.approx(1 / 25.0)


def test_sv_state_lane_acceleration_and_neighbours(synth):
    root, _ = synth
    tr = ReplayTraffic(load_recordings(root, [1], 15.0), num_roads=4, seed=2)
    for _ in range(40):
        tr.step(np.zeros(4), np.zeros(4))
        nb = tr.neighbours(160.0, 80.0)
        for b in range(4):
            ep = tr.episode(b)
            sc = [s for s in tr.scenes if s.direction == ep["direction"]][0]
            k = ep["first_step"] + ep["tick"]
            at = sc.at(k)
            act = np.flatnonzero(tr.active[b])[1:] if tr.active[b, 0] else None
            for i in act:
                j = int(np.flatnonzero(at["ids"] == tr.vehicle_id[b, i])[0])
                assert tr.x[b, i] == at["x"][j] and tr.y[b, i] == at["y"][j]
                assert tr.acceleration[b, i] == at["ax"][j]  # recorded ax along travel (R_int)
                assert tr.speed[b, i] == pytest.approx(math.hypot(at["vx"][j], at["vy"][j]))
                assert tr.length[b, i] == sc.length[at["index"][j]] and tr.width[b, i] == sc.width[at["index"][j]]
                assert tr.lane[b, i] == int(np.argmin(np.abs(at["y"][j] - sc.lane_centres)))
            # brute-force neighbours
            expect = [-1] * 6
            best = [np.inf] * 6
            for i in act:
                dl = tr.lane[b, i] - tr.lane[b, 0]
                if dl not in (0, -1, 1):
                    continue
                base = {0: 0, -1: 2, 1: 4}[int(dl)]
                g = tr.x[b, i] - tr.x[b, 0]
                slot, dist = (base, g) if 0 <= g <= 160 else ((base + 1, -g) if -80 <= g < 0 else (None, None))
                if slot is not None and dist < best[slot]:
                    best[slot], expect[slot] = dist, int(i)
            assert nb[b].tolist() == expect


def test_boxes_overlap_matches_the_simulator_for_5x2_and_uses_real_sizes():
    rng = np.random.default_rng(0)
    dx, dy = rng.uniform(-7, 7, 4000), rng.uniform(-4, 4, 4000)
    ha, hb = rng.uniform(-0.6, 0.6, 4000), rng.uniform(-0.6, 0.6, 4000)
    ours = np.array([boxes_overlap(*p, 5.0, 2.0, q, 5.0, 2.0) for p, q in zip(zip(dx, dy, ha), hb)])
    np.testing.assert_array_equal(ours, boxes_intersect(dx, dy, ha, hb))
    assert 200 < ours.sum() < 3800
    # axis-aligned, real sizes: a 4 m car and a 12 m truck touch at dx = 8 m
    assert boxes_overlap(8.0, 0.0, 0.0, 4.0, 1.8, 0.0, 12.0, 2.5)
    assert not boxes_overlap(8.01, 0.0, 0.0, 4.0, 1.8, 0.0, 12.0, 2.5)
    assert boxes_overlap(0.0, 2.15, 0.0, 4.0, 1.8, 0.0, 12.0, 2.5)
    assert not boxes_overlap(0.0, 2.16, 0.0, 4.0, 1.8, 0.0, 12.0, 2.5)
    # rotated by 90 degrees, the truck's half length becomes its lateral extent
    assert boxes_overlap(0.0, 6.9, 0.0, 4.0, 1.8, math.pi / 2, 12.0, 2.5)
    assert not boxes_overlap(0.0, 6.91, 0.0, 4.0, 1.8, math.pi / 2, 12.0, 2.5)


def test_slots_never_shared_by_overlapping_intervals():
    rng = np.random.default_rng(1)
    start = rng.integers(0, 100, 300)
    end = start + rng.integers(1, 30, 300)
    slots = assign_slots(start, end)
    for i in range(300):
        same = (slots == slots[i]) & (np.arange(300) != i)
        assert not np.any((start[same] < end[i]) & (start[i] < end[same]))
    alive = max(int(((start <= t) & (t < end)).sum()) for t in range(130))
    assert slots.min() == 1 and slots.max() == alive  # as many slots as vehicles alive at once


# ------------------------------------------------------------------------------------------------
# episode ends (hand-made recording: exact times)
# ------------------------------------------------------------------------------------------------
def test_hand_recording_geometry(hand):
    sc = load_recording(hand, 2, frequency=15.0).scenes[2]
    np.testing.assert_allclose(sc.lane_centres, [0.0, 3.625, 7.5], atol=1e-9)
    env = _continuous_env(hand, (2, 2, 1))
    assert env.config["lane_width"] == pytest.approx(3.75) and env.core.sim.config.lane_width == pytest.approx(3.75)
    assert env.config["lanes_count"] == 3 and math.isinf(env.core.sim.config.road_length)


def _bicycle_ticks(x, y, v, steer, acc, dt, until, limit=2000):
    """First tick at which ``until(x, y)`` holds for the bicycle started at (x, y, 0, v)."""
    h = 0.0
    for n in range(1, limit):
        x, y, h, v, _, _ = bicycle_step_scalar(x, y, h, v, steer, acc, dt, False)
        if until(n, x, y):
            return n
    raise AssertionError("never")


def test_forced_collision_terminates_with_collision(hand):
    dt = 1 / 15.0
    # ego B (2.5 m) accelerates at 3 m/s^2 behind the 12 m truck, same speed: contact at centre gap (2.5 + 12) / 2
    n = _bicycle_ticks(10.0, 3.625, 20.0, 0.0, 3.0, dt, lambda n, x, y: (40.0 + 20.0 * n * dt) - x <= 7.25)
    tr = ReplayTraffic(load_recordings(hand, [2], 15.0), egos=[(2, 2, 2)])
    for tick in range(1, n + 1):
        tr.step(np.zeros(1), np.full(1, 3.0))
        assert tr.crashed[0] == (tick == n), tick
    env = _continuous_env(hand, (2, 2, 2))
    env.reset(seed=0)
    for step in range(1, 20):
        _, _, term, trunc, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
        if term or trunc:
            break
    assert term and not trunc and step == math.ceil(n / 15)
    assert info["metrics"]["collision"] == 1.0 and info["metrics"]["offroad"] == 0.0 and info["crashed"]
    # the simulator's 5 m ego box touches earlier: contact at (5 + 12) / 2 = 8.5 m
    n5 = _bicycle_ticks(10.0, 3.625, 20.0, 0.0, 3.0, dt, lambda n, x, y: (40.0 + 20.0 * n * dt) - x <= 8.5)
    tr = ReplayTraffic(load_recordings(hand, [2], 15.0), egos=[(2, 2, 2)], ego_size="simulator")
    for tick in range(1, n5 + 1):
        tr.step(np.zeros(1), np.full(1, 3.0))
        assert tr.crashed[0] == (tick == n5), tick
    assert n5 < n


def test_road_departure_terminates_with_offroad(hand):
    dt = 1 / 15.0
    steer = -math.pi / 4  # full left from lane 0: out past the left edge y = -1.75 (real width 3.5 m)
    n = _bicycle_ticks(10.0, 0.0, 20.0, steer, 0.0, dt, lambda n, x, y: y < -1.75)
    tr = ReplayTraffic(load_recordings(hand, [2], 15.0), egos=[(2, 2, 1)])
    for tick in range(1, n + 1):
        tr.step(np.full(1, steer), np.zeros(1))
        assert tr.offroad[0] == (tick == n) and not tr.crashed[0], tick
    env = _continuous_env(hand, (2, 2, 1))
    env.reset(seed=0)
    _, _, term, trunc, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
    assert n <= 15 and term and not trunc
    assert info["metrics"]["offroad"] == 1.0 and info["metrics"]["collision"] == 0.0


def test_end_of_the_recorded_track_truncates(hand):
    env = make_env({"action": {"type": "hybrid"}}, highd_dir=hand, recordings="2", egos=[(2, 2, 1)])
    env.reset(seed=3)
    lk = (1, tuple(np.zeros(2, np.float32) for _ in range(3)))  # Stanley lane keeping, acc 0
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(lk)
        steps += 1
        if term or trunc:
            break
    # 12 s of track at 15 Hz = 181 samples = 180 ticks = 12 decision steps
    assert trunc and not term and steps == 12 and info["time"] == pytest.approx(12.0)
    m = info["metrics"]
    assert set(METRIC_KEYS) <= set(m) and m["steps"] == 12 and m["collision"] == 0 and m["offroad"] == 0
    assert m["AS"] == pytest.approx(20.0, abs=1e-6) and m["NL"] == 0


def test_leaving_the_section_truncates(hand):
    dt = 1 / 15.0
    x_end = load_recording(hand, 2, frequency=15.0).x_extent
    assert x_end == pytest.approx(10.0 + 10.0 * 41.0 + 2.0, abs=0.01)  # C's last front bumper
    # ego C (10 m/s, 41 s track) accelerating at 1.5 m/s^2 passes x_extent long before its track ends
    n = _bicycle_ticks(10.0, 7.5, 10.0, 0.0, 1.5, dt, lambda n, x, y: x > x_end)
    env = _continuous_env(hand, (2, 2, 4))
    env.reset(seed=0)
    for step in range(1, 100):
        _, _, term, trunc, info = env.step(np.array([0.0, 0.5], dtype=np.float32))
        if term or trunc:
            break
    assert trunc and not term and step == math.ceil(n / 15) and step < 41
    assert info["metrics"]["collision"] == 0


def test_duration_caps_the_episode(hand):
    env = make_env({"action": {"type": "continuous"}, "duration": 5.0}, highd_dir=hand, recordings=[2],
                   egos=[(2, 2, 4)])
    env.reset(seed=0)
    out = [env.step(np.zeros(2, np.float32)) for _ in range(5)]
    assert [o[3] for o in out] == [False] * 4 + [True] and not any(o[2] for o in out)


# ------------------------------------------------------------------------------------------------
# ego selection
# ------------------------------------------------------------------------------------------------
def test_ego_selection_reproducible_min_duration_and_lane_changes(synth):
    root, _ = synth
    recs = load_recordings(root, [1], 15.0)
    tr = ReplayTraffic(recs, num_roads=3, seed=0, decision_ticks=15)
    # the pool = every car with at least min_duration of track (both directions)
    expected = sorted((sc.direction, int(sc.ids[v])) for sc in recs[0].scenes.values()
                      for v in range(sc.num_vehicles)
                      if sc.num_samples[v] >= min_samples(15.0, 10.0) and sc.vehicle_class[v] == "Car")
    assert sorted((r.direction, r.vehicle_id) for r in tr.pool_refs()) == expected
    assert {r.direction for r in tr.pool_refs()} == {1, 2}
    # reset(seed=[s]) draws with default_rng(s); reset without seed continues that road's generator
    refs = tr.pool_refs()
    rng = np.random.default_rng(11)
    draws = [refs[int(rng.integers(len(refs)))] for _ in range(3)]
    tr.reset(seed=[11], roads=[1])
    got = [tr.episode(1)]
    tr.reset(roads=[1])
    got.append(tr.episode(1))
    tr.reset(roads=np.array([False, True, False]))
    got.append(tr.episode(1))
    assert [(e["recording_id"], e["direction"], e["ego_id"]) for e in got] == [tuple(d) for d in draws]
    # an int seed re-seeds road b with child b of SeedSequence(seed), as TrafficSim.reset
    tr.reset(seed=9)
    children = np.random.SeedSequence(9).spawn(3)
    assert [tr.episode(b)["ego_id"] for b in range(3)] == [
        refs[int(np.random.default_rng(c).integers(len(refs)))].vehicle_id for c in children]
    # same seed on another road: same episode (episodes depend on the seed only)
    tr.reset(seed=[11], roads=[2])
    assert tr.episode(2)["ego_id"] == got[0]["ego_id"]
    for e in got:
        sc = recs[0].scenes[e["direction"]]
        v = sc.index_of(e["ego_id"])
        assert e["ticks"] == (sc.num_samples[v] - 1) // 15 * 15 and e["ticks"] >= 150
    # a longer minimum and the lane-change filter shrink the pool to exactly the qualifying vehicles
    long = ReplayTraffic(recs, min_duration=20.0)
    assert all(sc.num_samples[v] >= min_samples(15.0, 20.0) for sc, v in
               ((recs[0].scenes[r.direction], recs[0].scenes[r.direction].index_of(r.vehicle_id))
                for r in long.pool_refs()))
    assert 0 < len(long.pool) < len(tr.pool)
    lc = ReplayTraffic(recs, lane_changes_only=True)
    lc_expected = sorted(e for e in expected if recs[0].scenes[e[0]].num_lane_changes[recs[0].scenes[e[0]].index_of(e[1])] > 0)
    assert sorted((r.direction, r.vehicle_id) for r in lc.pool_refs()) == lc_expected
    assert 0 < len(lc_expected) < len(expected)
    with pytest.raises(ValueError, match="no recorded vehicle qualifies"):
        ReplayTraffic(recs, min_duration=1000.0)


def test_vector_env_as_the_evaluator_uses_it(synth):
    root, _ = synth
    env = make_vector_env(3, config={"action": {"type": "hybrid"}}, highd_dir=root, recordings="1", seed=0)
    obs, _ = env.reset(seed=[5, 6, 7])
    fresh = env.core.reset(roads=np.array([2]), seed=[5])
    assert env.core.sim.episode(2)["ego_id"] == env.core.sim.episode(0)["ego_id"]
    np.testing.assert_array_equal(fresh[2], obs[0])
    lk = (np.ones(3, dtype=np.int64), tuple(np.zeros((3, 2), np.float32) for _ in range(3)))
    seen = 0
    for _ in range(40):
        obs, reward, term, trunc, infos = env.step(lk)
        assert obs.shape == (3, 42) and reward.shape == (3, 2) and np.isfinite(obs).all()
        if (term | trunc).any():
            seen += int((term | trunc).sum())
            assert infos["_metrics"][term | trunc].all()
    assert seen >= 3  # every episode here lasts at most the ego's track (< 30 s)


def test_check_env_and_bad_input(synth, hand):
    root, _ = synth
    check_env(ScalarizeReward(make_env({"duration": 20.0}, highd_dir=root, recordings=[1])), skip_render_check=True)
    with pytest.raises(ValueError, match="highd_dir"):
        make_vector_env(2, config={})
    with pytest.raises(ValueError, match="lanes_count=2"):
        make_env({"lanes_count": 2}, highd_dir=hand)
    with pytest.raises(ValueError, match="recordings must be ids"):
        make_env(highd_dir=hand, recordings="a,b")
    with pytest.raises(ValueError, match="not among the replayed scenes"):
        make_env(highd_dir=hand, egos=[(9, 2, 1)])
    with pytest.raises(ValueError, match="ego_size"):
        ReplayConfig(ego_size="big")
    tr = ReplayTraffic(load_recordings(hand, [2], 15.0), num_roads=2)
    with pytest.raises(ValueError, match="shape"):
        tr.step(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="one seed per reset road"):
        tr.reset(seed=[1, 2, 3], roads=[0])


def test_speed_scale_plays_the_recording_in_slow_motion(hand):
    """The paper's protocol (ReplayConfig.speed_scale = 1/3): speeds / 3, the same geometry, 3 x the time."""
    env = make_env({"action": {"type": "hybrid"}}, highd_dir=hand, recordings="2", egos=[(2, 2, 1)],
                   replay={"speed_scale": 1 / 3})
    env.reset(seed=3)
    tr = env.unwrapped.core.sim
    assert tr.config.simulation_frequency == pytest.approx(15.0)
    assert tr.speed[0, 0] == pytest.approx(20.0 / 3)  # the ego starts at a third of its recorded speed
    sv = int(np.flatnonzero(tr.vehicle_id[0] == 2)[0])  # B: 20 m/s recorded, lane 1
    x0 = tr.x[0, sv]
    lk = (1, tuple(np.zeros(2, np.float32) for _ in range(3)))
    _, _, term, trunc, info = env.step(lk)
    assert tr.speed[0, sv] == pytest.approx(20.0 / 3) and tr.acceleration[0, sv] == 0.0
    assert tr.x[0, sv] - x0 == pytest.approx(20.0 / 3, abs=1e-6)  # 1 s of simulation = 1/3 s of recording
    steps = 1
    while not (term or trunc):
        _, _, term, trunc, info = env.step(lk)
        steps += 1
    # 12 s of recorded track last 36 s in slow motion; the ego keeps 20/3 m/s alongside
    assert trunc and not term and steps == 36 and info["time"] == pytest.approx(36.0)
    assert info["metrics"]["AS"] == pytest.approx(20.0 / 3, abs=1e-6)
    with pytest.raises(ValueError, match="speed_scale"):
        ReplayConfig(speed_scale=0.0)


def test_a_named_recording_with_no_direction_of_the_envs_lanes_is_refused(hand, tmp_path):
    """Recording 2 has 3 lanes, recording 7 (the same cars without lane 2) has 2: with the default
    lanes_count = 3, naming 7 is refused (it used to be dropped without a word), and replaying the
    whole folder says which directions it leaves out."""
    import shutil
    import warnings

    root = tmp_path / "mixed"
    shutil.copytree(hand, root)
    t = _hand_tracks()
    keep = t.id != 4  # C drives in lane 2
    two = RoadTracks(**{k: getattr(t, k)[keep] for k in ("frame", "id", "direction", "x", "y", "vx", "vy", "ax",
                                                          "ay", "length", "width")})
    write_recording(root, 7, two, RoadLayout(lane_widths_upper=WIDTHS[:2], lane_widths_lower=WIDTHS[:2]))
    with pytest.raises(ValueError, match=r"recording 07 is named in recordings but has no driving direction with "
                                         r"lanes_count=3 \(dir 1: 2 lanes, dir 2: 2 lanes\)"):
        make_vector_env(2, config={}, highd_dir=root, recordings=[2, 7])
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        make_vector_env(2, config={}, highd_dir=root)
    assert [str(w.message) for w in got] == [f"{root}: 2 driving direction(s) without lanes_count=3 are not replayed "
                                             f"(07/dir 1: 2 lanes, 07/dir 2: 2 lanes)"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_vector_env(2, config={}, highd_dir=root, recordings=[2])  # nothing skipped: nothing said
