"""Statistics of a sweep: intervals over seeds, and the paper's claims as paired comparisons.

Every number here is over *seeds* (independent training runs), the unit the field reports
(Agarwal et al., "Deep RL at the edge of the statistical precipice", NeurIPS 2021, whose rliable
library defines the interquartile mean used here); each seed's value is already a mean over its
test episodes. The rules are fixed before any full-budget result was seen (docs/results.md,
"How the verdicts are decided"):

- **Interval of a method's metric**: the mean over seeds and a 95 % percentile-bootstrap CI
  (:func:`scipy.stats.bootstrap`, 10,000 resamples of the seeds, seeded).
- **Interquartile mean** (rliable's IQM: the 25 %-trimmed mean, :func:`scipy.stats.trim_mean`)
  where there are at least 4 seeds; with fewer it trims nothing and equals the mean, so it is left
  out (NaN).
- **A claim "A is higher/lower than B on metric m"**: the paired difference ``d_s = m(A, s) - m(B,
  s)`` over the seeds s both ran. Seed s of every method trains on the same roads (the env seed is
  the run seed) and every run is tested on the same seeded episodes, so the pairs share their
  random numbers. Reported: the mean of ``d_s``, its 95 % Student-t CI and the paired t-test's
  two-sided p-value (:func:`scipy.stats.ttest_rel`; the CI excludes 0 exactly when p < 0.05). A
  comparison **supports** the claim when the CI lies entirely on the claimed side of 0,
  **contradicts** it when it lies entirely on the other side, and is **inconclusive** otherwise.
  A claim is *reproduced* when every one of its comparisons supports it, *not reproduced* when any
  contradicts it, *inconclusive* otherwise; *incomplete* when some of the comparisons it names
  could not be made (a method missing, or fewer than 2 shared seeds) and the others all support it.
- **Why the t interval for verdicts, not the bootstrap**: with 3 seeds the percentile bootstrap
  of a mean of three values spans exactly their range (each extreme is resampled three times with
  probability 1/27 > 2.5 %), so it would call a claim supported whenever three differences share
  the claimed sign, which happens by chance one time in eight. The t interval keeps its 95 % coverage at
  small n (for roughly normal differences); the per-method bootstrap intervals are descriptive.

rliable's own bootstrap (``rliable.library``) is not used: its pin ``arch < 8`` does not import
with pandas 3 (``deprecate_kwarg``), so the same percentile bootstrap comes from SciPy.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

CI_LEVEL = 0.95
RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
IQM_MIN_SEEDS = 4  # below this the 25 % trim removes nothing


def mean_ci(values: Sequence[float], level: float = CI_LEVEL, resamples: int = RESAMPLES,
            seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: the mean of ``values`` and its percentile-bootstrap CI (resampling the
    values with replacement). One value: ``(v, nan, nan)``; identical values: a zero-width CI."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        return math.nan, math.nan, math.nan
    m = float(v.mean())
    if v.size < 2:
        return m, math.nan, math.nan
    if np.all(v == v[0]):
        return m, m, m
    from scipy.stats import bootstrap

    with warnings.catch_warnings():  # few distinct values: scipy warns that the distribution is degenerate
        warnings.simplefilter("ignore")
        res = bootstrap((v,), np.mean, confidence_level=level, n_resamples=int(resamples), method="percentile",
                        vectorized=True, random_state=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return m, min(lo, m), max(hi, m)


def iqm(values: Sequence[float]) -> float:
    """rliable's interquartile mean (25 %-trimmed mean) for at least :data:`IQM_MIN_SEEDS` values, else NaN."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size < IQM_MIN_SEEDS:
        return math.nan
    from scipy.stats import trim_mean

    return float(trim_mean(v, 0.25))


def paired_difference(a: Mapping[int, float], b: Mapping[int, float], level: float = CI_LEVEL) -> dict[str, Any]:
    """Mean paired difference ``a[s] - b[s]`` over the seeds in both, its Student-t CI
    (``mean ± t_{n-1} sd / sqrt(n)``, the interval the paired t-test inverts) and the paired
    t-test's two-sided p-value. Fewer than 2 pairs: NaN interval; no spread: a zero-width one."""
    seeds = sorted(set(a) & set(b))
    d = np.array([float(a[s]) - float(b[s]) for s in seeds], dtype=np.float64)
    if d.size == 0:
        return {"delta": math.nan, "lo": math.nan, "hi": math.nan, "p": math.nan, "seeds": seeds}
    mean = float(d.mean())
    lo = hi = p = math.nan
    if d.size >= 2:
        sd = float(d.std(ddof=1))
        if sd == 0.0:
            lo = hi = mean
            p = 0.0 if mean != 0.0 else 1.0
        else:
            from scipy.stats import t as student_t, ttest_rel

            half = float(student_t.ppf(0.5 + level / 2.0, d.size - 1)) * sd / math.sqrt(d.size)
            lo, hi = mean - half, mean + half
            p = float(ttest_rel([float(a[s]) for s in seeds], [float(b[s]) for s in seeds]).pvalue)
    return {"delta": mean, "lo": lo, "hi": hi, "p": p, "seeds": seeds}


# ---------------------------------------------------------------------------------------------
# the paper's claims
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Claim:
    """One claim of the paper (§V) as comparisons "``method`` is ``direction`` than each of
    ``others`` on ``metric``" (test metrics of docs/mdp.md; ``train_return``: the mean total
    reward of all training episodes, the area under the training curve)."""

    key: str
    text: str
    metric: str
    method: str
    others: tuple[str, ...]
    direction: str  # "higher" | "lower"


BASELINES = ("dqn", "sac-c", "ppo-h", "sac-h")
ABLATIONS = ("hpa-mo", "hpa", "da-mo", "hpa-moec-no-eu")

#: The paper's claims (§V.B-C), in the order of docs/results.md. "Second only to SAC-C" (CR) is
#: tested against the other three baselines; the per-episode CR is used because SAC-C decides
#: every tick (its per-step CR is not comparable; docs/results.md).
CLAIMS: tuple[Claim, ...] = (
    Claim("AR_best", "HPA-MoEC has the highest AR", "AR", "hpa-moec", BASELINES, "higher"),
    Claim("AS_best", "HPA-MoEC has the highest AS", "AS", "hpa-moec", BASELINES, "higher"),
    Claim("VS_best", "HPA-MoEC has the smallest VS", "VS", "hpa-moec", BASELINES, "lower"),
    Claim("VA_best", "HPA-MoEC has the smallest VA", "VA", "hpa-moec", BASELINES, "lower"),
    Claim("CR_low", "HPA-MoEC has a low CR, second only to SAC-C", "CR_episode", "hpa-moec",
          ("dqn", "ppo-h", "sac-h"), "lower"),
    Claim("faster", "uncertainty-driven exploration learns faster than epsilon-greedy (HPA-MoEC vs HPA-Mo)",
          "train_return", "hpa-moec", ("hpa-mo",), "higher"),
    Claim("abl_AR", "each ablation has a lower AR than the full method", "AR", "hpa-moec", ABLATIONS, "higher"),
    Claim("abl_CR", "each ablation has a higher CR than the full method", "CR_episode", "hpa-moec", ABLATIONS,
          "lower"),
    Claim("HPA_CR", "HPA (one objective) has a higher CR than HPA-Mo", "CR_episode", "hpa", ("hpa-mo",), "higher"),
    Claim("DAMo_VS", "DA-Mo (no guiding path) has a larger VS than HPA-MoEC", "VS", "da-mo", ("hpa-moec",),
          "higher"),
)


def comparison_verdict(delta_lo: float, delta_hi: float, direction: str) -> str:
    """``supports`` / ``contradicts`` / ``inconclusive`` for a CI of ``method - other``."""
    if not (math.isfinite(delta_lo) and math.isfinite(delta_hi)):
        return "inconclusive"
    sign = 1.0 if direction == "higher" else -1.0
    lo, hi = sorted((sign * delta_lo, sign * delta_hi))
    if lo > 0:
        return "supports"
    if hi < 0:
        return "contradicts"
    return "inconclusive"


def claim_verdict(verdicts: Sequence[str], expected: int | None = None) -> str:
    """A claim's verdict from its comparisons' (``expected``: how many the claim names; None: as
    many as given). *reproduced* needs every named comparison made and supporting: when some could
    not be made (a method missing, or fewer than 2 shared seeds) and the rest support, the claim is
    *incomplete*; one contradiction is enough for *not reproduced* either way."""
    if not verdicts:
        return "not tested"
    if any(v == "contradicts" for v in verdicts):
        return "not reproduced"
    if all(v == "supports" for v in verdicts):
        return "reproduced" if expected is None or len(verdicts) >= expected else "incomplete"
    return "inconclusive"


#: The fields of one paired comparison (:func:`evaluate_claims`'s first result; the report's claims.csv
#: adds ``scenario`` in front).
COMPARISON_FIELDS = ("claim", "metric", "method", "other", "direction", "mean_method", "mean_other", "delta",
                     "ci_lo", "ci_hi", "p_paired_t", "seeds", "verdict")


def evaluate_claims(values: Mapping[tuple[str, str], Mapping[int, float]], claims: Sequence[Claim] = CLAIMS):
    """``values[(method, metric)] = {seed: value}`` -> (rows per comparison, rows per claim).

    A comparison needs at least 2 seeds that both methods ran; a claim with none is "not tested",
    and one whose other comparisons all support it is "incomplete" (:func:`claim_verdict`); its
    row names the others it could not compare (``missing``; those with no values at all also in
    ``unrun``).
    """
    comp_rows, claim_rows = [], []
    for c in claims:
        verdicts, missing, unrun = [], [], []
        a = values.get((c.method, c.metric), {})
        for other in c.others:
            b = values.get((other, c.metric), {})
            if len(set(a) & set(b)) < 2:
                missing.append(other)
                if not b:
                    unrun.append(other)
                continue
            r = paired_difference(a, b)
            v = comparison_verdict(r["lo"], r["hi"], c.direction)
            verdicts.append(v)
            comp_rows.append({"claim": c.key, "metric": c.metric, "method": c.method, "other": other,
                              "direction": c.direction, "mean_method": float(np.mean([a[s] for s in r["seeds"]])),
                              "mean_other": float(np.mean([b[s] for s in r["seeds"]])), "delta": r["delta"],
                              "ci_lo": r["lo"], "ci_hi": r["hi"], "p_paired_t": r["p"], "seeds": len(r["seeds"]),
                              "verdict": v})
        claim_rows.append({"claim": c.key, "text": c.text, "metric": c.metric, "comparisons": len(verdicts),
                           "supports": verdicts.count("supports"), "contradicts": verdicts.count("contradicts"),
                           "missing": missing, "unrun": unrun, "verdict": claim_verdict(verdicts, len(c.others))})
    return comp_rows, claim_rows
