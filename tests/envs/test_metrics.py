"""Episode metrics against a hand-computed episode."""

import numpy as np
import pytest

from hpamoec.envs.metrics import EpisodeMetrics, aggregate, settled_lane


def test_hand_computed_episode():
    m = EpisodeMetrics(2, r_base_range=(-5.92, 0.8))
    # road 0: two decision steps of two ticks each; road 1 runs alongside with other numbers.
    ticks = [  # speed, steering, acc, lane_changed for road 0
        (10.0, 0.0, 1.0, 0.0),
        (12.0, 0.1, 1.0, 1.0),
        (14.0, -0.1, -1.0, 0.0),
        (16.0, 0.0, 3.0, 1.0),
    ]
    for k, (v, d, a, lc) in enumerate(ticks):
        m.add_tick(np.array([True, True]), np.array([v, 5.0]), np.array([d, 0.0]), np.array([a, 0.0]), np.array([lc, 0.0]))
        if k % 2 == 1:
            m.add_step(np.array([[0.5, 1.0], [0.0, 0.0]]), np.array([0.4 * 0.5 + 0.6 * 1.0, 0.0]),
                       collision=np.array([False, k == 3]), offroad=np.array([False, False]))
    out = m.finish(np.array([0, 1]), dt=1 / 15)
    assert out["AS"][0] == pytest.approx(13.0)
    assert out["NL_crossings"][0] == 2
    assert out["NL"][0] == 0  # never settled in a lane: no completed change
    assert out["VS"][0] == pytest.approx(np.var([0.0, 0.1, -0.1, 0.0]))
    assert out["VA"][0] == pytest.approx(np.var([1.0, 1.0, -1.0, 3.0]))
    assert out["AR"][0] == pytest.approx((0.8 + 5.92) / 6.72)  # the best attainable R_base -> 1
    assert out["AR"][0] == pytest.approx(1.0)
    assert out["CR_step"][0] == 0.0 and out["CR_episode"][0] == 0.0
    assert out["steps"][0] == 2 and out["duration"][0] == pytest.approx(4 / 15)
    assert out["return_base"][0] == pytest.approx(1.6)
    # road 1 crashed at its last step: one collision over two steps
    assert out["CR_step"][1] == pytest.approx(50.0)
    assert out["CR_episode"][1] == 100.0 and out["collision"][1] == 1.0
    assert out["AR"][1] == pytest.approx(5.92 / 6.72)
    m.reset(np.array([0]))
    assert m.ticks[0] == 0 and m.ticks[1] == 4


def test_masked_ticks_are_not_counted():
    m = EpisodeMetrics(1, r_base_range=(0.0, 1.0))
    m.add_tick(np.array([True]), np.array([10.0]), np.array([0.0]), np.array([0.0]), np.array([0.0]))
    m.add_settled(np.array([True]), np.array([1]))
    m.add_tick(np.array([False]), np.array([99.0]), np.array([9.0]), np.array([9.0]), np.array([1.0]))
    m.add_settled(np.array([False]), np.array([2]))  # a masked (unsafe) road's settled lane is not counted
    out = m.finish(np.array([0]), dt=0.1)
    assert out["AS"][0] == 10.0 and out["NL"][0] == 0 and out["NL_crossings"][0] == 0 and out["VS"][0] == 0.0


def test_nl_counts_completed_changes_and_crossings_separately():
    """Lateral tracks on 4 m lanes (lane k's centre at y = 4k), one decision step each: road 0 changes
    0 -> 1 and settles; road 1 crosses into lane 1 and comes back without settling there (an aborted
    change); road 2 goes 0 -> 2 without settling in lane 1; road 3 oscillates across the boundary."""
    tracks = np.array([
        [0.0, 1.0, 2.5, 3.5, 4.0, 4.0],
        [0.0, 1.5, 2.2, 2.6, 1.5, 0.0],
        [0.0, 2.0, 4.5, 6.5, 7.5, 8.0],
        [0.0, 2.1, 1.9, 2.1, 1.9, 0.5],
    ])
    m = EpisodeMetrics(4, r_base_range=(0.0, 1.0))
    prev = np.zeros(4, dtype=np.int64)
    for y in tracks.T:
        lane = np.rint(y / 4.0).astype(np.int64)
        m.add_tick(np.ones(4, bool), np.full(4, 10.0), np.zeros(4), np.zeros(4), (lane != prev).astype(float))
        m.add_settled(np.ones(4, bool), settled_lane(lane, y, 4.0))
        prev = lane
    out = m.finish(np.arange(4), dt=0.1)
    assert out["NL"].tolist() == [1, 0, 2, 0]
    assert out["NL_crossings"].tolist() == [1, 2, 2, 4]
    assert settled_lane(np.array([1, 1]), np.array([5.0, 5.1]), 4.0).tolist() == [1, -1]  # 1 m = 0.25 w: the edge


def test_aggregate_pools_the_step_rate():
    eps = [
        {"AR": 0.9, "AS": 10.0, "collision": 1.0, "offroad": 0.0, "steps": 10.0, "CR_step": 10.0, "CR_episode": 100.0},
        {"AR": 0.7, "AS": 12.0, "collision": 0.0, "offroad": 0.0, "steps": 190.0, "CR_step": 0.0, "CR_episode": 0.0},
    ]
    agg = aggregate(eps)
    assert agg["AR"] == pytest.approx(0.8)
    assert agg["CR_step"] == pytest.approx(0.5)  # 1 unsafe step in 200, not mean(10 %, 0 %)
    assert agg["CR_episode"] == pytest.approx(50.0)
    with pytest.raises(ValueError):
        aggregate([])
