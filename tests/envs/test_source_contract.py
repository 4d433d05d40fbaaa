"""The declared traffic-source contract (hpamoec.sim.source) and the helpers its sources share.

- one neighbour kernel (hpamoec.sim.kernels.ego_neighbours) serves the simulator (periodic road)
  and the HighD replay (open road): both agree with a brute-force reference of the rule;
- one periodic wrap (hpamoec.sim.wrap_gap / wrap_gap_array), bit-identical between them;
- the MDP refuses an object that is not a traffic source, naming what it lacks, and passes the
  declared ``ego_target_lane`` to every source.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hpamoec.envs.core import HighwayMDP
from hpamoec.envs.vector import HighwayVectorEnv
from hpamoec.sim import TrafficSim, wrap_gap, wrap_gap_array
from hpamoec.sim.source import TrafficSource, missing_members


def _reference_neighbours(x, lane, active, front, rear, length):
    """The rule, one SV at a time: nearest ahead (0 <= gap <= front) / behind (-rear <= gap < 0) in
    the ego's lane, the lane - 1 and the lane + 1; the lowest slot wins a tie; -1 where none."""
    B, N = x.shape
    out = np.full((B, 6), -1, dtype=np.int64)
    for b in range(B):
        best = [math.inf] * 6
        for i in range(1, N):
            if not active[b, i] or abs(int(lane[b, i]) - int(lane[b, 0])) > 1:
                continue
            k = {0: 0, -1: 2, 1: 4}[int(lane[b, i]) - int(lane[b, 0])]
            g = float(x[b, i] - x[b, 0])
            if math.isfinite(length):
                g = g - length * math.floor((g + 0.5 * length) / length)
            if 0 <= g <= front and g < best[k]:
                best[k], out[b, k] = g, i
            elif -rear <= g < 0 and -g < best[k + 1]:
                best[k + 1], out[b, k + 1] = -g, i
    return out


def _drive(env, steps, check):
    env.reset(seed=3)
    lk = env.action_space.sample()
    for _ in range(steps):
        env.step(lk)
        check(env.core.sim)


def test_simulator_neighbours_follow_the_rule_with_the_wrap():
    env = HighwayVectorEnv(4, config={"action": {"type": "hybrid"}, "duration": 10.0}, seed=1)
    env.action_space.seed(0)
    seen = []

    def check(sim):
        for front, rear in ((160.0, 80.0), (30.0, 10.0)):
            got = sim.neighbours(front=front, rear=rear)
            np.testing.assert_array_equal(
                got, _reference_neighbours(sim.x, sim.lane, sim.active, front, rear, sim.config.road_length))
            seen.append(got)

    _drive(env, 30, check)
    seen = np.array(seen)
    assert (seen >= 0).any(axis=(0, 1)).all()  # every one of the six slots was filled at some point


@pytest.mark.parametrize("speed_scale", [1.0, 1 / 3])  # real time and the paper's slow motion (docs/highd.md)
def test_replay_neighbours_unchanged_by_the_shared_kernel(tmp_path, speed_scale):
    from hpamoec.data.replay import make_vector_env
    from hpamoec.data.synth import SynthConfig, simulate
    from hpamoec.data.writer import write_recording

    traffic = simulate(SynthConfig(seconds=30.0, warmup=10.0, recordings=1, seed=4))
    write_recording(tmp_path, 1, traffic.tracks[0], traffic.layout, speed_limit=traffic.speed_limit)
    env = make_vector_env(3, config={"action": {"type": "hybrid"}}, highd_dir=tmp_path, recordings="1", seed=0,
                          replay={"speed_scale": speed_scale})
    assert env.core.sim.replay_config.speed_scale == speed_scale
    env.action_space.seed(0)
    assert math.isinf(env.core.sim.config.road_length)
    seen = []

    def check(sim):
        got = sim.neighbours(front=160.0, rear=80.0)
        np.testing.assert_array_equal(got, _reference_neighbours(sim.x, sim.lane, sim.active, 160.0, 80.0, math.inf))
        seen.append(got)

    _drive(env, 40, check)
    assert (np.array(seen) >= 0).sum() > 40


def test_one_periodic_wrap_bit_identical_and_no_wrap_on_an_open_road():
    rng = np.random.default_rng(0)
    L = 1234.5
    d = np.concatenate([rng.uniform(-3 * L, 3 * L, 500), [-L / 2, L / 2, 0.0, L, -L, 1e-12]])
    got = wrap_gap_array(d, L)
    assert np.array_equal(got, np.array([wrap_gap(float(v), L) for v in d]))
    assert ((got >= -L / 2) & (got < L / 2)).all()
    np.testing.assert_allclose(np.cos(2 * np.pi * got / L), np.cos(2 * np.pi * d / L), atol=1e-9)
    assert np.array_equal(wrap_gap_array(d, math.inf), d) and np.array_equal(wrap_gap_array(d, None), d)


class _Recorder:
    """A TrafficSim behind the contract that records the ego target lanes it is given."""

    def __init__(self, sim):
        self._sim, self.given = sim, []

    def __getattr__(self, name):
        return getattr(self._sim, name)

    def step(self, ego_steering, ego_acceleration, ego_target_lane=None):
        self.given.append(None if ego_target_lane is None else np.array(ego_target_lane))
        self._sim.step(ego_steering, ego_acceleration, ego_target_lane)


def test_mdp_passes_ego_target_lane_to_every_source():
    from hpamoec.envs.core import sim_config_from
    from hpamoec.envs.config import resolve_config

    cfg = {"action": {"type": "hybrid"}}
    rec = _Recorder(TrafficSim(sim_config_from(resolve_config(cfg)), num_roads=2, seed=0))
    assert isinstance(rec, TrafficSource)
    mdp = HighwayMDP(2, cfg, traffic=rec)
    mdp.reset(seed=[1, 2])
    lane0 = mdp.sim.lane[:, 0].copy()
    option = np.array([0, 2])  # LLC on road 0, RLC on road 1
    mdp.step((option, tuple(np.zeros((2, 2), np.float32) for _ in range(3))))
    assert len(rec.given) == mdp.ticks and all(g is not None for g in rec.given)
    expected = [max(int(lane0[0]) - 1, 0), min(int(lane0[1]) + 1, 2)]  # the lane the option heads for
    assert all(g.tolist() == expected for g in rec.given)


def test_mdp_refuses_an_object_that_is_not_a_traffic_source():
    sim = TrafficSim(num_roads=2, seed=0)

    class NoTruncated:
        def __init__(self):
            self.__dict__.update({k: getattr(sim, k) for k in ("config", "num_roads", "x", "y", "heading", "speed",
                                                                "acceleration", "target_speed", "lane", "target_lane",
                                                                "active", "crashed", "offroad", "time",
                                                                "ego_distance", "length", "vehicle_crashed")})
            self.reset, self.step, self.neighbours = sim.reset, sim.step, sim.neighbours

    assert missing_members(NoTruncated()) == ["truncated"]
    with pytest.raises(TypeError, match=r"lacks \['truncated'\].*TrafficSource"):
        HighwayMDP(2, traffic=NoTruncated())
    with pytest.raises(ValueError, match="traffic has 2 roads, expected num_roads=3"):
        HighwayMDP(3, traffic=sim)
