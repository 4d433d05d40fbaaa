"""The Pareto maths of a front over omega (``hpamoec front``, docs/experiments.md): hypervolume,
the non-dominated set and the expected utility of a set of (R_safe, R_gen) points, both objectives
maximised; and those indicators per method and seed, with their intervals over seeds and paired
comparisons (experiments/stats.py's rules).

Hypervolume and the non-dominated filter are pymoo's (an optional extra: ``pip install -e
.[front]``); the expected utility is morl-baselines' definition over uniformly distributed
weights.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.experiments.stats import mean_ci, paired_difference
from hpamoec.utils.extras import install_hint

EU_WEIGHTS = 101  # omega_safe ~ U[0, 1], on a grid of 101 points (0, 0.01, ..., 1)
INDICATORS = ("hypervolume", "expected_utility")


def load_pymoo(module: str, name: str) -> Any:
    """``name`` of pymoo's ``module``; pymoo missing: a one-line ValueError naming the extra."""
    try:
        return getattr(__import__(module, fromlist=[name]), name)
    except ImportError:
        raise ValueError(f"the front's indicators need pymoo: {install_hint('front')} (or pip install pymoo)") from None


def hypervolume(points: np.ndarray, ref_point: Sequence[float]) -> float:
    """The area dominated by ``points`` ([n, 2] of (R_safe, R_gen), both maximised) above
    ``ref_point``, by pymoo's HV indicator (which minimises: both are negated). Points that do not
    dominate the reference point strictly add nothing."""
    HV = load_pymoo("pymoo.indicators.hv", "HV")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ref = np.asarray(ref_point, dtype=np.float64)
    pts = pts[np.all(pts > ref, axis=1)]
    if len(pts) == 0:
        return 0.0
    return float(HV(ref_point=-ref)(-pts))


def non_dominated(points: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points (both objectives maximised; pymoo's non-dominated
    filter); equal points are all kept."""
    find_non_dominated = load_pymoo("pymoo.util.nds.non_dominated_sorting", "find_non_dominated")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return np.sort(np.asarray(find_non_dominated(-pts), dtype=np.int64))


def expected_utility(points: np.ndarray, weights: int = EU_WEIGHTS) -> float:
    """EU = mean over omega_safe ~ U[0, 1] (a grid of ``weights`` points) of the best linear utility
    ``max_p w R_safe_p + (1 - w) R_gen_p`` of the points (morl-baselines' expected utility)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    w = np.linspace(0.0, 1.0, int(weights))
    return float((w[:, None] * pts[None, :, 0] + (1.0 - w[:, None]) * pts[None, :, 1]).max(axis=1).mean())


def seed_indicators(points, ref_point: Sequence[float]) -> dict[str, dict[str, dict[int, float]]]:
    """``{indicator: {method: {seed: value}}}``: hypervolume and expected utility of each seed's
    points (over omega), methods in the points' order, seeds ascending."""
    out: dict[str, dict[str, dict[int, float]]] = {k: {} for k in INDICATORS}
    for m, g in points.groupby("method", sort=False):
        for s, gs in g.groupby("seed"):
            pts = gs[["R_safe", "R_gen"]].to_numpy(float)
            out["hypervolume"].setdefault(m, {})[int(s)] = hypervolume(pts, ref_point)
            out["expected_utility"].setdefault(m, {})[int(s)] = expected_utility(pts)
    return out


def indicators(points, ref_point: Sequence[float],
               per_seed: Mapping[str, Mapping[str, Mapping[int, float]]] | None = None):
    """Per method: hypervolume and expected utility of each seed's points (over omega), their mean
    and bootstrap CI over seeds, and the same of the seed-mean points; and the non-dominated sets
    (per seed and of the seed-mean points, ``seed = "mean"``). ``per_seed``: :func:`seed_indicators`
    of the same points, when the caller has it."""
    import pandas as pd

    per_seed = per_seed if per_seed is not None else seed_indicators(points, ref_point)
    ind_rows, nd_rows = [], []
    for m, g in points.groupby("method", sort=False):
        sets = [(int(s), gs) for s, gs in g.groupby("seed")]
        mean = g.groupby("omega_safe", as_index=False)[["R_safe", "R_gen"]].mean()
        for tag, gs in [*((str(s), gs) for s, gs in sets), ("mean", mean)]:
            pts = gs[["R_safe", "R_gen"]].to_numpy(float)
            for i in non_dominated(pts):
                r = gs.iloc[int(i)]
                nd_rows.append({"method": m, "seed": tag, "omega_safe": float(r["omega_safe"]),
                                "R_safe": float(r["R_safe"]), "R_gen": float(r["R_gen"])})
        mean_pts = mean[["R_safe", "R_gen"]].to_numpy(float)
        of_mean = {"hypervolume": hypervolume(mean_pts, ref_point), "expected_utility": expected_utility(mean_pts)}
        for key in INDICATORS:
            vals = list(per_seed[key][m].values())
            _, lo, hi = mean_ci(vals)
            ind_rows.append({"method": m, "indicator": key, "mean": float(np.mean(vals)), "ci_lo": lo, "ci_hi": hi,
                             "seeds": len(vals), "of_seed_mean_front": of_mean[key],
                             "per_seed": " ".join(f"{v:.6g}" for v in vals)})
    return pd.DataFrame(ind_rows), pd.DataFrame(nd_rows, columns=["method", "seed", "omega_safe", "R_safe", "R_gen"])


def compare_methods(points, ref_point: Sequence[float],
                    per_seed: Mapping[str, Mapping[str, Mapping[int, float]]] | None = None):
    """Paired-by-seed differences of each indicator between every two methods (in the points'
    order): ``indicator, method, other, delta, ci_lo, ci_hi, p_paired_t, seeds`` with the Student-t
    95 % CI and paired t-test of experiments/stats.py (seed s of every method trains on the same
    roads and is tested on the same episodes). ``per_seed``: as in :func:`indicators`."""
    import pandas as pd

    per = per_seed if per_seed is not None else seed_indicators(points, ref_point)
    rows = []
    for key, by_method in per.items():
        methods = list(by_method)
        for i, a in enumerate(methods):
            for b in methods[i + 1:]:
                r = paired_difference(by_method[a], by_method[b])
                rows.append({"indicator": key, "method": a, "other": b, "delta": r["delta"], "ci_lo": r["lo"],
                             "ci_hi": r["hi"], "p_paired_t": r["p"], "seeds": len(r["seeds"])})
    return pd.DataFrame(rows, columns=["indicator", "method", "other", "delta", "ci_lo", "ci_hi", "p_paired_t",
                                       "seeds"])
