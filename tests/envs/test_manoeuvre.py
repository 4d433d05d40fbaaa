"""The lane-change manoeuvre's switches (action.target_lane, action.path_length_offset) and the
lane-change events every option mode counts (envs/actions.py), on an ego alone on the road."""

import math

import numpy as np
import pytest

from hpamoec.envs.actions import LK, LLC, RLC
from hpamoec.envs.config import resolve_config, turning_radius
from hpamoec.envs.core import HighwayMDP


def alone(action: dict, lane: int = 1, speed: float = 10.0, roads: int = 1) -> HighwayMDP:
    """An MDP whose roads hold only the ego, in ``lane`` at ``speed``, acc 0."""
    mdp = HighwayMDP(roads, {"action": action, "duration": 60.0}, seed=0)
    mdp.reset()
    w = mdp.cfg["lane_width"]
    for r in range(roads):
        mdp.sim.set_road(r, x=[100.0], y=[lane * w], speed=[speed])
    idx = np.arange(roads)
    mdp.action_mode.reset(idx, mdp.sim)
    mdp.metrics.reset(idx)
    mdp._prev_lane[:] = lane
    return mdp


def hybrid(option: int, l_param: float = 1.0, roads: int = 1):
    p = np.tile(np.array([[l_param, 0.0]], dtype=np.float32), (roads, 1))
    return (np.full(roads, option), (p, p, p))


@pytest.mark.parametrize("target_lane, lane_after, completed, aborted", [
    ("closest", 1, 0, 1),  # LK before the boundary is crossed sends the ego back: an aborted change
    ("persistent", 0, 1, 0),  # LK keeps the target: the change goes on and completes
])
def test_lk_mid_change(target_lane, lane_after, completed, aborted):
    mdp = alone({"target_lane": target_lane})
    mdp.step(hybrid(LLC, l_param=1.0))  # the longest path: one second does not reach the boundary
    assert mdp.sim.lane[0, 0] == 1 and mdp.action_mode.target_lane()[0] == 0
    for _ in range(8):
        mdp.step(hybrid(LK))
    ev = mdp.action_mode.events
    assert mdp.sim.lane[0, 0] == lane_after
    assert (ev["requests"][0], ev["completed"][0], ev["aborted"][0], ev["offroad_requests"][0]) == (1, completed, aborted, 0)
    out = mdp.finish(np.array([0]))
    assert out["NL"][0] == completed  # settled in lane 0 (persistent) or never left lane 1 (closest)


def test_persistent_target_moves_from_the_last_target_and_stays_on_the_road():
    mdp = alone({"target_lane": "persistent"}, lane=1)
    mdp.step(hybrid(RLC))
    assert mdp.action_mode.target_lane()[0] == 2
    mdp.step(hybrid(RLC))  # from target 2 a further right change would leave the road: the target stays
    assert mdp.action_mode.target_lane()[0] == 2
    mdp.step(hybrid(LLC))  # from the *target* 2, not the closest lane 1: back to 1
    assert mdp.action_mode.target_lane()[0] == 1
    ev = mdp.action_mode.events
    assert (ev["requests"][0], ev["offroad_requests"][0], ev["aborted"][0]) == (3, 1, 1)


def test_offroad_request_from_an_edge_lane_is_lane_keeping():
    for target_lane in ("closest", "persistent"):
        mdp = alone({"target_lane": target_lane}, lane=0)
        mdp.step(hybrid(LLC))
        assert mdp.action_mode.target_lane()[0] == 0 and mdp.action_mode.events["offroad_requests"][0] == 1
        assert mdp.action_mode.events["requests"][0] == 1 and mdp.action_mode.events["aborted"][0] == 0


def test_remaining_offset_bounds_by_hand():
    """l_min = max(sqrt(4 R0 d - d^2), v^2 / (2 b)) floored at 5 m; l_max = max(l_min, d v)."""
    cfg = resolve_config({"action": {"path_length_offset": "remaining", "brake_max": 3.7}})
    mdp = alone({"path_length_offset": "remaining", "brake_max": 3.7}, speed=10.0)
    r0 = turning_radius(cfg)
    mode = mdp.action_mode
    vx = np.array([10.0, 10.0, 10.0])
    d = np.array([4.0, 1.5, 0.0])
    l_min, l_max = mode.path_length_bounds(vx, d)
    want_min = [max(math.sqrt(4 * r0 * x - x * x), 100 / 7.4, 5.0) for x in d]
    assert l_min == pytest.approx(want_min)
    assert l_max == pytest.approx([max(m, x * 10.0) for m, x in zip(want_min, d)])
    # the lane-width bounds ignore the offset
    lane_mode = alone({}).action_mode
    lw_min, lw_max = lane_mode.path_length_bounds(vx, d)
    assert lw_min == pytest.approx([max(math.sqrt(4 * r0 * 4 - 16), 10.0, 5.0)] * 3)
    assert lw_max == pytest.approx([40.0] * 3)
    # the decision's path uses the offset to the target lane's centre: from y = 4 m to lane 0 (y = 0)
    mdp.step(hybrid(LLC, l_param=1.0))
    assert mode.length[0] == pytest.approx(max(want_min[0], 4.0 * 10.0), rel=1e-6)


def test_discrete_acc_and_meta_share_the_target_rule():
    da = alone({"type": "discrete-acc", "target_lane": "persistent"})
    p = np.zeros((1, 1), dtype=np.float32)
    da.step((np.array([LLC]), (p, p, p)))
    da.step((np.array([LK]), (p, p, p)))
    assert da.action_mode.target_lane()[0] == 0  # LK keeps the persistent target
    meta = alone({"type": "meta"})  # highway-env's meta actions are persistent whatever target_lane says
    meta.step(np.array([LLC]))
    meta.step(np.array([LK]))
    assert meta.action_mode.target_lane()[0] == 0 and meta.action_mode.events["requests"][0] == 1


@pytest.mark.parametrize("key, value", [("target_lane", "previous"), ("path_length_offset", "offset")])
def test_bad_manoeuvre_keys_name_the_key(key, value):
    with pytest.raises(ValueError, match=rf"action\.{key}.*one of"):
        resolve_config({"action": {key: value}})
