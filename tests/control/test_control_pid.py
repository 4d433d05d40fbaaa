"""The batched lane-following and speed controllers equal highway-env's ControlledVehicle exactly."""

import numpy as np
import pytest
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.controller import ControlledVehicle

from hpamoec.control import lane_follow_steering, speed_control
from hpamoec.control import pid


@pytest.fixture(scope="module")
def road():
    return Road(network=RoadNetwork.straight_road_network(lanes=3, length=10000.0))


def _random_states(n=400, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 9000.0, n)
    y = rng.uniform(-2.0, 10.0, n)
    heading = np.concatenate([rng.uniform(-0.6, 0.6, n - 40), rng.uniform(-4.0, 4.0, 40)])
    speed = rng.uniform(-5.0, 40.0, n)
    speed[:10] = [0.0, 1e-3, -1e-3, 0.01, -0.01, 0.02, 0.5, 1.0, 40.0, -40.0]  # not_zero branches
    target_lane = rng.integers(0, 3, n)
    target_speed = rng.uniform(0.0, 40.0, n)
    return x, y, heading, speed, target_lane, target_speed


def test_constants_are_highway_envs():
    assert pid.KP_LATERAL == ControlledVehicle.KP_LATERAL
    assert pid.KP_HEADING == ControlledVehicle.KP_HEADING
    assert pid.KP_A == ControlledVehicle.KP_A
    assert pid.MAX_STEERING_ANGLE == ControlledVehicle.MAX_STEERING_ANGLE
    assert pid.VEHICLE_LENGTH == ControlledVehicle.LENGTH


@pytest.mark.parity
def test_lane_follow_steering_matches_highway_env_exactly(road):
    x, y, heading, speed, lane, _ = _random_states()
    ours = lane_follow_steering(y, heading, speed, lane * 4.0)
    ref = np.empty_like(ours)
    for i in range(len(x)):
        v = ControlledVehicle(road, np.array([x[i], y[i]]), heading=heading[i], speed=speed[i])
        ref[i] = v.steering_control(("0", "1", int(lane[i])))
    np.testing.assert_array_equal(ours, ref)
    assert np.abs(ref).max() == pytest.approx(np.pi / 3)  # the clip branch is exercised


@pytest.mark.parity
def test_speed_control_matches_highway_env_exactly(road):
    x, y, heading, speed, _, target_speed = _random_states(seed=1)
    ours = speed_control(speed, target_speed)
    ref = np.array([
        ControlledVehicle(road, np.array([x[i], y[i]]), heading=heading[i], speed=speed[i]).speed_control(target_speed[i])
        for i in range(len(x))
    ])
    np.testing.assert_array_equal(ours, ref)


def test_lane_follow_sign_and_batch_shapes():
    # Left of the target lane (y smaller) -> steer right (positive), and vice versa.
    d = lane_follow_steering(np.array([[0.0, 8.0]]), np.zeros((1, 2)), np.full((1, 2), 20.0), 4.0)
    assert d.shape == (1, 2)
    assert d[0, 0] > 0 > d[0, 1]
    # On the centre line with zero heading: no steering.
    assert lane_follow_steering(4.0, 0.0, 20.0, 4.0) == 0.0
