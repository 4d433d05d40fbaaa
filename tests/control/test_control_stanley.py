"""Stanley steering: sign convention, wrap, clip, and closed-loop behaviour on highway-env's bicycle.

The closed loop runs highway-env's own ``Vehicle.step`` (kinematic bicycle, 15 Hz), with the
steering of all vehicles computed in one batched call every tick.
"""

import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

from hpamoec.control import StanleyConfig, cross_track_error, quintic_coefficients, stanley_steering

DT = 1.0 / 15.0
SPEEDS = (10.0, 18.0, 25.0)

# Test-proven bounds (docs/control.md, default gains k = 2 1/s, k_soft = 1 m/s).
OVERSHOOT_BOUND = 0.05  # m, recovery from a 1.5 m offset (observed: 0.0)
SETTLE_TIME_BOUND = 2.5  # s, |y - y_path| < 0.1 m and |heading| < 0.02 rad from then on (observed <= 2.2)
LANE_CHANGE_TIME_BOUND = 4.5  # s, |y - y_end| < 0.2 m and |heading| < 0.02 rad (observed <= 4.07)
SHORT_LANE_CHANGE_TIME_BOUND = 2.5  # s, same with l = w_r * v / 4 (observed <= 2.13)
LANE_CHANGE_OVERSHOOT_BOUND = 0.1  # m, past y_end (observed <= 0.01 for l_max, 0.041 for l_max / 4)
LANE_CHANGE_TRACKING_BOUND = 0.15  # m, |y - y_path(x)| during the manoeuvre (observed <= 0.09)


def _straight_path(y_line, b):
    """A straight path y = y_line (all coefficients zero except c0) starting far behind."""
    c = np.zeros((b, 6))
    c[:, 0] = y_line
    return c, np.full(b, 1.0), np.full(b, y_line, dtype=float), np.full(b, -1e3)


def _closed_loop(vehicles, x0, coeffs, l, y_end, seconds, config=StanleyConfig()):
    """Run the batch for `seconds`; returns y, heading histories [T, B] (after each tick)."""
    ys, hs = [], []
    for _ in range(int(round(seconds / DT))):
        x = np.array([v.position[0] for v in vehicles])
        y = np.array([v.position[1] for v in vehicles])
        psi = np.array([v.heading for v in vehicles])
        spd = np.array([v.speed for v in vehicles])
        delta = stanley_steering(x, y, psi, spd, x0, coeffs, l, y_end, config)
        for v, d in zip(vehicles, delta):
            v.act({"steering": float(d), "acceleration": 0.0})
            v.step(DT)
        ys.append([v.position[1] for v in vehicles])
        hs.append([v.heading for v in vehicles])
    return np.array(ys), np.array(hs)


def _settle_time(ok):
    """First time after which `ok` [T, B] holds at every later tick, per column (inf if never)."""
    t = np.full(ok.shape[1], np.inf)
    for j in range(ok.shape[1]):
        bad = np.flatnonzero(~ok[:, j])
        if len(bad) == 0:
            t[j] = DT
        elif bad[-1] < ok.shape[0] - 1:
            t[j] = (bad[-1] + 2) * DT
    return t


def test_sign_convention_steers_toward_the_path():
    c, l, y_end, x0 = _straight_path(0.0, 4)
    # Right of the path (y > 0) -> steer left (negative); left of it -> steer right.
    # Heading to the right of the path's heading -> steer left.
    y = np.array([1.0, -1.0, 0.0, 0.0])
    psi = np.array([0.0, 0.0, 0.1, -0.1])
    delta = stanley_steering(np.zeros(4), y, psi, np.full(4, 20.0), x0, c, l, y_end)
    assert delta[0] < 0 < delta[1]
    assert delta[2] < 0 < delta[3]
    # Exact value: e = (0 - 1) cos(0) at the front axle (heading 0), delta = atan2(-2, 1 + 20).
    assert delta[0] == pytest.approx(np.arctan2(-2.0, 21.0), abs=1e-15)


def test_cross_track_error_uses_the_front_axle_and_path_heading():
    c = quintic_coefficients(0.0, 0.0, 40.0, 4.0)
    x, y, psi = np.array([17.5]), np.array([0.0]), np.array([0.0])
    e, th = cross_track_error(x, y, psi, np.array([0.0]), c[None], np.array([40.0]), np.array([4.0]))
    # front axle at x = 20 = l / 2: path y = 2, slope = 4 * 30 / 16 / 40 = 0.1875.
    th_ref = np.arctan(0.1875)
    assert th[0] == pytest.approx(th_ref, abs=1e-12)
    assert e[0] == pytest.approx(2.0 * np.cos(th_ref), abs=1e-12)


def test_periodic_road_wrap():
    c = quintic_coefficients(np.zeros(2), 0.0, np.full(2, 40.0), np.full(2, 4.0))
    args = dict(coeffs=c, l=np.full(2, 40.0), y_end=np.full(2, 4.0), road_length=1000.0)
    # Start at x0 = 990; a vehicle at x = 1000 + 5 wrapped to 5 is 15 m along the path.
    d_wrapped = stanley_steering(np.array([5.0, 5.0]), np.zeros(2), np.zeros(2), np.full(2, 15.0),
                                 x0=np.array([990.0, 990.0]), **args)
    d_plain = stanley_steering(np.array([15.0, 15.0]), np.zeros(2), np.zeros(2), np.full(2, 15.0),
                               x0=np.array([0.0, 0.0]), **args)
    np.testing.assert_allclose(d_wrapped, d_plain, atol=1e-12)
    with pytest.raises(ValueError, match="road_length"):
        stanley_steering(np.zeros(2), np.zeros(2), np.zeros(2), np.ones(2), np.zeros(2), c,
                         np.full(2, 40.0), np.full(2, 4.0), road_length=0.0)


def test_steering_is_clipped_and_finite_at_standstill():
    c, l, y_end, x0 = _straight_path(0.0, 3)
    cfg = StanleyConfig(max_steering=0.3)
    delta = stanley_steering(np.zeros(3), np.array([30.0, -30.0, 0.0]), np.array([0.0, 0.0, 3.0]),
                             np.array([0.0, -5.0, 0.0]), x0, c, l, y_end, cfg)
    np.testing.assert_array_equal(delta, [-0.3, 0.3, -0.3])
    assert StanleyConfig().max_steering == pytest.approx(np.pi / 4)


@pytest.mark.parametrize("field,value", [("gain", 0.0), ("softening", -1.0), ("max_steering", 2.0), ("front_axle", -1.0)])
def test_config_validation(field, value):
    with pytest.raises(ValueError, match=field):
        StanleyConfig(**{field: value})


def test_recovers_from_offset_without_overshoot():
    """1.5 m right of a straight path, with heading errors away from / toward it, at 10/18/25 m/s."""
    headings = (0.2, 0.1, 0.0, -0.1, -0.3)
    cases = [(v, h) for v in SPEEDS for h in headings]
    vehicles = [Vehicle(None, [0.0, 1.5], heading=h, speed=v) for v, h in cases]
    c, l, y_end, x0 = _straight_path(0.0, len(cases))
    ys, hs = _closed_loop(vehicles, x0, c, l, y_end, seconds=8.0)
    overshoot = np.maximum(-ys.min(axis=0), 0.0)  # started at y > 0: overshoot = most negative y
    assert overshoot.max() < OVERSHOOT_BOUND, dict(zip(cases, overshoot))
    settle = _settle_time((np.abs(ys) < 0.1) & (np.abs(hs) < 0.02))
    assert settle.max() < SETTLE_TIME_BOUND, dict(zip(cases, settle))
    # ... and then it stays on the path.
    assert np.abs(ys[-15:]).max() < 1e-3


@pytest.mark.parametrize("b", [4.0, -4.0])
@pytest.mark.parametrize("fraction,time_bound", [(1.0, LANE_CHANGE_TIME_BOUND), (0.25, SHORT_LANE_CHANGE_TIME_BOUND)])
def test_lane_change_on_quintic_path(b, fraction, time_bound):
    """A 4 m lane change (RLC +4, LLC -4) on the quintic path with l = w_r * v (l_max), and a
    short, sharp one with l = w_r * v / 4."""
    y0 = 4.0
    vehicles = [Vehicle(None, [0.0, y0], heading=0.0, speed=v) for v in SPEEDS]
    n = len(SPEEDS)
    l = fraction * 4.0 * np.array(SPEEDS)
    y_end = np.full(n, y0 + b)
    x0 = np.zeros(n)
    c = quintic_coefficients(np.full(n, y0), np.zeros(n), l, y_end)
    ys, hs = _closed_loop(vehicles, x0, c, l, y_end, seconds=8.0)
    done = _settle_time((np.abs(ys - y_end) < 0.2) & (np.abs(hs) < 0.02))
    assert done.max() < time_bound, dict(zip(SPEEDS, done))
    # Overshoot past the target lane centre.
    assert (np.sign(b) * (ys - y_end)).max() < LANE_CHANGE_OVERSHOOT_BOUND


def test_lane_change_tracks_the_path():
    from hpamoec.control import path_point

    vehicles = [Vehicle(None, [0.0, 0.0], heading=0.0, speed=v) for v in SPEEDS]
    n = len(SPEEDS)
    l = 4.0 * np.array(SPEEDS)
    y_end = np.full(n, 4.0)
    x0 = np.zeros(n)
    c = quintic_coefficients(np.zeros(n), np.zeros(n), l, y_end)
    worst = np.zeros(n)
    for _ in range(int(6.0 / DT)):
        x = np.array([v.position[0] for v in vehicles])
        y = np.array([v.position[1] for v in vehicles])
        delta = stanley_steering(x, y, np.array([v.heading for v in vehicles]),
                                 np.array([v.speed for v in vehicles]), x0, c, l, y_end)
        for v, d in zip(vehicles, delta):
            v.act({"steering": float(d), "acceleration": 0.0})
            v.step(DT)
        x = np.array([v.position[0] for v in vehicles])
        y = np.array([v.position[1] for v in vehicles])
        worst = np.maximum(worst, np.abs(y - path_point(c, l, y_end, x - x0)[0]))
    assert worst.max() < LANE_CHANGE_TRACKING_BOUND, dict(zip(SPEEDS, worst))
