"""R_safe / R_gen terms against hand computations (SPEC §6)."""

import math

import numpy as np
import pytest

from hpamoec.envs.rewards import (
    GEN_TERMS,
    SAFE_TERMS,
    SV_ACC_BOUND,
    TERMS,
    objective_ranges,
    r_base_range,
    reward_terms,
    time_to_collision,
    vector_reward,
)

BASE = dict(target_speed=18.0, low_speed=5.0, ttc_max=5.0, steering_max=math.pi / 4, acc_max=3.0)


def terms(**kw):
    args = dict(unsafe=[0.0], ttc=[np.inf], speed=[18.0], steering=[0.0], acceleration=[0.0], sv_abs_acc_sum=[0.0])
    args.update({k: [v] for k, v in kw.items()})
    return {k: float(v[0]) for k, v in reward_terms(**{k: np.asarray(v, float) for k, v in args.items()}, **BASE).items()}


def test_ttc_cases():
    ttc = time_to_collision(np.array([20.0, 20.0, np.inf, -1.0, 10.0]), np.array([4.0, -1.0, 5.0, 3.0, 0.0]))
    np.testing.assert_allclose(ttc, [5.0, np.inf, np.inf, 0.0, np.inf])


def test_free_road_at_target_speed_is_best():
    t = terms()
    assert t == {"unsafe": 0.0, "ttc": 0.5, "speed": 1.0, "low_speed": 0.0, "comfort_steer": 0.0, "comfort_acc": 0.0, "interaction": 0.0}
    r = vector_reward({k: np.array([v]) for k, v in t.items()})
    np.testing.assert_allclose(r, [[0.5, 1.0]])
    assert r.dtype == np.float32


def test_hand_computed_mixture():
    # v = 12 m/s: speed = 1 - 6/18; ttc 2 s -> 0.5 * 0.4; |delta| = pi/8 -> -0.25; |acc| = 1.5 -> -0.25;
    # SVs |acc| sum 3 -> -0.1 * 3 / 3 = -0.1; crash -> -10.
    t = terms(unsafe=1.0, ttc=2.0, speed=12.0, steering=-math.pi / 8, acceleration=1.5, sv_abs_acc_sum=3.0)
    assert t["unsafe"] == -10.0
    assert t["ttc"] == pytest.approx(0.2)
    assert t["speed"] == pytest.approx(2.0 / 3.0)
    assert t["low_speed"] == 0.0
    assert t["comfort_steer"] == pytest.approx(-0.25)
    assert t["comfort_acc"] == pytest.approx(-0.25)
    assert t["interaction"] == pytest.approx(-0.1)
    r = vector_reward({k: np.array([v]) for k, v in t.items()})[0]
    assert r[0] == pytest.approx(-9.8)
    assert r[1] == pytest.approx(2.0 / 3.0 - 0.25 - 0.25 - 0.1, abs=1e-6)


def test_low_speed_penalty_and_overspeed():
    t = terms(speed=2.0)
    assert t["low_speed"] == pytest.approx(-0.6)
    assert t["speed"] == pytest.approx(2.0 / 18.0)
    assert terms(speed=40.0)["speed"] == 0.0  # saturated at 0, not negative


def test_comfort_terms_saturate():
    t = terms(steering=2.0, acceleration=-9.0)
    assert t["comfort_steer"] == -0.5 and t["comfort_acc"] == -0.5


def test_ranges_and_normalisation():
    rng = objective_ranges(3.0)
    np.testing.assert_allclose(rng, [[-10.0, 0.5], [-3.2, 1.0]])
    assert r_base_range((0.4, 0.6), 3.0) == pytest.approx((-5.92, 0.8))
    worst = {"unsafe": np.array([-10.0]), "ttc": np.array([0.0]), "speed": np.array([0.0]), "low_speed": np.array([-1.0]),
             "comfort_steer": np.array([-0.5]), "comfort_acc": np.array([-0.5]), "interaction": np.array([-1.2])}
    np.testing.assert_allclose(vector_reward(worst, normalize=True), [[0.0, 0.0]], atol=1e-7)
    best = {k: np.array([v]) for k, v in terms().items()}
    np.testing.assert_allclose(vector_reward(best, normalize=True), [[1.0, 1.0]], atol=1e-7)


def test_low_speed_term_saturates_for_a_reversing_ego():
    # v = 2.5 m/s: -(5 - 2.5) / 5 = -0.5; v = -3 m/s (the bicycle allows reversing): -1, not -1.6
    assert terms(speed=2.5)["low_speed"] == pytest.approx(-0.5)
    assert terms(speed=-3.0)["low_speed"] == -1.0
    assert terms(speed=-3.0)["speed"] == 0.0


@pytest.mark.parametrize("acc_max", [1.0, 2.5, 3.0, 5.0])
def test_objective_ranges_are_the_sums_of_the_declared_term_ranges(acc_max):
    """By hand (the module table): R_safe = unsafe + ttc in [-10 + 0, 0 + 0.5]; R_gen = speed +
    low_speed + comfort_steer + comfort_acc + interaction in [0 - 1 - 0.5 - 0.5 - 0.1 * 6 * 6 / acc_max, 1]
    (six SV slots, |acc| capped at 6 m/s^2). Exactly the numbers the env normalised by before the
    ranges were derived from the terms."""
    rng = objective_ranges(acc_max)
    assert rng.tolist() == [[-10.0, 0.5], [-1.0 - 1.0 - 0.1 * 6 * SV_ACC_BOUND / acc_max, 1.0]]
    assert rng[1, 0] == pytest.approx(-2.0 - 3.6 / acc_max, abs=1e-12)
    assert SAFE_TERMS == ("unsafe", "ttc")
    assert GEN_TERMS == ("speed", "low_speed", "comfort_steer", "comfort_acc", "interaction")
    # each term reaches both ends of its own range: the worst state and the best one of the module table
    worst = reward_terms(unsafe=np.ones(1), ttc=np.zeros(1), speed=np.zeros(1), steering=np.full(1, 9.0),
                         acceleration=np.full(1, 9.0), sv_abs_acc_sum=np.full(1, 6 * SV_ACC_BOUND),
                         **{**BASE, "acc_max": acc_max})
    best = reward_terms(unsafe=np.zeros(1), ttc=np.full(1, np.inf), speed=np.full(1, 18.0), steering=np.zeros(1),
                        acceleration=np.zeros(1), sv_abs_acc_sum=np.zeros(1), **{**BASE, "acc_max": acc_max})
    for k, term in TERMS.items():
        assert (worst[k][0], best[k][0]) == pytest.approx(term.range(acc_max), abs=1e-12), k


def test_every_term_reward_terms_returns_is_declared():
    assert set(terms()) == set(TERMS)


def test_a_term_without_a_declared_range_is_refused():
    t = {k: np.array([v]) for k, v in terms().items()}
    t["lane_keeping"] = np.array([0.3])  # computed, but not in TERMS: no objective, no range
    with pytest.raises(ValueError, match=r"\['lane_keeping'\] have no declared objective and range"):
        vector_reward(t, normalize=True)
