"""Events inside a decision step: a trip off the road on a middle tick, the crashed SV's braking."""

import numpy as np
import pytest

from hpamoec.envs.core import HighwayMDP

CFG = {"action": {"type": "continuous"}, "sim": {"enable_lane_change": False}, "reward": {"normalize": False}}


def _scene(x, y, speed, heading=None):
    m = HighwayMDP(1, CFG, seed=0)
    m.reset(seed=0)
    m.sim.set_road(0, x=x, y=y, speed=speed, heading=heading)
    m.metrics.reset(np.array([0]))
    m._prev_lane[:] = m.sim.lane[:, 0]
    return m


def test_offroad_on_a_middle_tick_is_penalised_terminal_and_in_the_metrics():
    # Ego 5 cm inside the left road edge (y = -2 m), heading 0.6 rad outward, full steering back:
    # the bicycle leaves the road on tick 1, re-enters on tick 3 and ends the step in lane 1.
    m = _scene([100.0], [-1.95], [10.0], heading=[-0.6])
    flags = []
    step = m.sim.step

    def record(*a, **k):
        step(*a, **k)
        flags.append(bool(m.sim.offroad[0]))

    m.sim.step = record
    _, r, terminated, truncated, terms = m.step(np.array([[1.0, 0.0]]))
    assert flags[:2] == [True, True] and not any(flags[2:]) and len(flags) == 15
    assert not m.sim.offroad[0]  # the last tick is back on the road: the old bug read only this
    assert terms["unsafe"][0] == -10.0
    assert terminated[0] and not truncated[0]
    assert r[0, 0] == pytest.approx(-10.0 + terms["ttc"][0])
    met = m.finish(np.array([0]))
    assert met["offroad"][0] == 1.0 and met["CR_episode"][0] == 100.0 and met["collision"][0] == 0.0
    # the episode ends at the tick of the event: that tick is counted, the later ones are not
    assert met["duration"][0] == pytest.approx(1 / 15)


def test_crashed_sv_braking_is_not_in_r_int():
    # The ego (20 m/s) runs into an SV 8 m ahead (12 m/s) on the first step: both crash and the
    # SV brakes with a = -v (|a| ~ 11.5 m/s^2 > IDM's 6), which must not enter R_int.
    m = _scene([100.0, 108.0], [0.0, 0.0], [20.0, 12.0])
    _, _, terminated, _, terms = m.step(np.array([[0.0, 0.0]]))
    assert terminated[0] and m.sim.vehicle_crashed[0, 1]
    assert abs(m.sim.acceleration[0, 1]) > 6.0
    assert terms["interaction"][0] == 0.0


def test_r_int_per_sv_bound_with_a_live_sv():
    # A live SV that brakes hard behind a slow leader: its |acc| (<= 6) enters, bound -0.1 * 6 / 3.
    m = _scene([100.0, 140.0, 180.0], [0.0, 0.0, 0.0], [10.0, 20.0, 0.0])
    _, _, terminated, _, terms = m.step(np.array([[0.0, 0.0]]))
    nb = m._neighbours[0]
    assert not terminated[0] and nb[0] == 1  # the SV ahead of the ego is observed
    a1 = abs(m.sim.acceleration[0, 1])
    assert 3.0 < a1 <= 6.0 and not m.sim.vehicle_crashed[0].any()
    expected = -0.1 * sum(abs(m.sim.acceleration[0, j]) for j in nb if j >= 0) / 3.0
    assert terms["interaction"][0] == pytest.approx(expected)
    assert terms["interaction"][0] >= -0.2 * (nb >= 0).sum() - 1e-12
