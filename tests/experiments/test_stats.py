"""experiments/stats.py: intervals over seeds and the claim verdicts, against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import t as student_t

from hpamoec.experiments import stats as st


def test_mean_ci_of_three_values_spans_their_range():
    # each extreme is resampled three times with probability 1/27 > 2.5 %, so the percentile
    # interval of the mean of three values is exactly [min, max] (the reason verdicts use t)
    assert st.mean_ci([1.0, 2.0, 4.0]) == (pytest.approx(7 / 3), 1.0, 4.0)


def test_mean_ci_edge_cases_and_seeding():
    m, lo, hi = st.mean_ci([5.0])
    assert m == 5.0 and math.isnan(lo) and math.isnan(hi)
    assert st.mean_ci([2.0, 2.0, 2.0]) == (2.0, 2.0, 2.0)
    assert all(math.isnan(x) for x in st.mean_ci([]))
    v = [1.0, 2.0, 3.0, 10.0, 4.0, 0.5]
    m, lo, hi = st.mean_ci(v)
    assert m == pytest.approx(np.mean(v)) and 0.5 < lo < m < hi < 10.0
    assert st.mean_ci(v) == (m, lo, hi)  # seeded
    assert st.mean_ci(v, level=0.5)[1] > lo  # a narrower level gives a narrower interval


def test_iqm_is_the_quarter_trimmed_mean_from_four_seeds():
    assert math.isnan(st.iqm([1.0, 2.0, 3.0]))
    assert st.iqm([0.0, 1.0, 2.0, 100.0]) == pytest.approx(1.5)  # the middle two of four
    assert st.iqm([9.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -50.0]) == pytest.approx(np.mean([2, 3, 4, 5]))


def test_paired_difference_against_hand_t_interval():
    a = {0: 1.0, 1: 2.0, 2: 3.0, 7: 99.0}
    b = {0: 0.0, 1: 0.5, 2: 2.5}  # seed 7 has no partner: left out
    r = st.paired_difference(a, b)
    assert r["seeds"] == [0, 1, 2]
    d = np.array([1.0, 1.5, 0.5])  # mean 1, sd 0.5
    half = student_t.ppf(0.975, 2) * 0.5 / math.sqrt(3)  # 4.303 * 0.2887 = 1.242
    assert r["delta"] == pytest.approx(1.0)
    assert (r["lo"], r["hi"]) == (pytest.approx(1.0 - half), pytest.approx(1.0 + half))
    tstat = d.mean() / (d.std(ddof=1) / math.sqrt(3))  # 3.464
    assert r["p"] == pytest.approx(2 * student_t.sf(tstat, 2))  # 0.074: the CI contains 0
    assert r["lo"] < 0 < r["hi"] and r["p"] > 0.05
    one = st.paired_difference({0: 1.0}, {0: 0.0})
    assert one["delta"] == 1.0 and math.isnan(one["lo"]) and math.isnan(one["p"])
    same = st.paired_difference({0: 2.0, 1: 3.0}, {0: 1.0, 1: 2.0})
    assert (same["lo"], same["hi"], same["p"]) == (1.0, 1.0, 0.0)


def test_comparison_and_claim_verdicts():
    assert st.comparison_verdict(0.1, 0.5, "higher") == "supports"
    assert st.comparison_verdict(0.1, 0.5, "lower") == "contradicts"
    assert st.comparison_verdict(-0.5, -0.1, "lower") == "supports"
    assert st.comparison_verdict(-0.1, 0.5, "higher") == "inconclusive"
    assert st.comparison_verdict(math.nan, math.nan, "higher") == "inconclusive"
    assert st.claim_verdict(["supports", "supports"]) == "reproduced"
    assert st.claim_verdict(["supports", "inconclusive"]) == "inconclusive"
    assert st.claim_verdict(["supports", "contradicts", "inconclusive"]) == "not reproduced"
    assert st.claim_verdict([]) == "not tested"
    assert st.claim_verdict(["supports"], expected=4) == "incomplete"  # 3 of the 4 named never compared
    assert st.claim_verdict(["contradicts"], expected=4) == "not reproduced"  # one is enough
    assert st.claim_verdict(["supports", "supports"], expected=2) == "reproduced"


def test_a_claim_with_a_comparison_it_could_not_make_is_not_reproduced():
    """DQN (higher AR) shares one seed with HPA-MoEC: that comparison cannot be made, so beating
    SAC-H alone makes "the highest AR of the four baselines" incomplete, never reproduced."""
    values = {("hpa-moec", "AR"): {0: 0.80, 1: 0.82, 2: 0.81}, ("sac-h", "AR"): {0: 0.70, 1: 0.71, 2: 0.69},
              ("dqn", "AR"): {0: 0.9}}
    comps, claims = st.evaluate_claims(values)
    ar = next(c for c in claims if c["claim"] == "AR_best")
    assert ar["verdict"] == "incomplete" and ar["missing"] == ["dqn", "sac-c", "ppo-h"]
    assert [r["other"] for r in comps if r["claim"] == "AR_best"] == ["sac-h"]


def test_evaluate_claims_on_made_up_seeds():
    claim = st.Claim("c", "A has the lowest CR", "CR_episode", "a", ("b", "c", "absent"), "lower")
    values = {("a", "CR_episode"): {0: 10.0, 1: 12.0, 2: 11.0},
              ("b", "CR_episode"): {0: 30.0, 1: 31.0, 2: 29.5},  # clearly higher: supports
              ("c", "CR_episode"): {0: 5.0, 1: 20.0, 2: 9.0}}  # mixed: inconclusive
    comp, claims = st.evaluate_claims(values, [claim])
    assert [r["other"] for r in comp] == ["b", "c"]  # "absent" has no seeds: not compared
    assert [r["verdict"] for r in comp] == ["supports", "inconclusive"]
    assert comp[0]["delta"] == pytest.approx(np.mean([-20.0, -19.0, -18.5]))
    assert comp[0]["mean_method"] == pytest.approx(11.0) and comp[0]["mean_other"] == pytest.approx(30.1666667)
    assert claims == [{"claim": "c", "text": "A has the lowest CR", "metric": "CR_episode", "comparisons": 2,
                       "supports": 1, "contradicts": 0, "missing": ["absent"], "unrun": ["absent"], "verdict": "inconclusive"}]
    _, none = st.evaluate_claims({}, [claim])
    assert none[0]["verdict"] == "not tested"


def test_claims_name_known_methods_and_metrics():
    from hpamoec.agents.methods import METHODS
    from hpamoec.experiments.report import TABLE_METRICS

    for c in st.CLAIMS:
        assert c.method in METHODS and set(c.others) <= set(METHODS), c.key
        assert c.metric in (*TABLE_METRICS, "train_return"), c.key
        assert c.direction in ("higher", "lower"), c.key
