"""The report's analyses of the per-seed numbers (experiments/stats.py does the statistics): the
intervals over seeds, the paper's claims and each learning method against the reference drivers;
with ``hpamoec sweep --eval-at`` milestones, the test
metrics against the training budget, the checkpoint window of the last 10 % of training and the
trend ("does training help?")."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.experiments.report.tables import (CI_METRICS, TABLE_COLUMNS, TABLE_METRICS, fmt_metric,
                                               per_seed_metrics, plain_label)
from hpamoec.experiments.scenarios import base_scenario


def interval_table(per_seed) -> Any:
    """Long table ``scenario, method, metric, mean, ci_lo, ci_hi, iqm, seeds, per_seed``: the mean
    over seeds with its 95 % percentile-bootstrap CI and (4+ seeds) the IQM (experiments/stats.py)."""
    import pandas as pd

    from hpamoec.experiments.stats import iqm, mean_ci

    rows = []
    for (scenario, method), g in per_seed.groupby(["scenario", "method"], sort=False):
        g = g.sort_values("run_seed")
        for key in TABLE_METRICS:
            v = g[key].to_numpy(float)
            mean, lo, hi = mean_ci(v)
            rows.append({"scenario": scenario, "method": method, "metric": key, "mean": mean, "ci_lo": lo,
                         "ci_hi": hi, "iqm": iqm(v), "seeds": len(v),
                         "per_seed": " ".join(f"{x:.6g}" for x in v)})
    return pd.DataFrame(rows, columns=["scenario", "method", "metric", "mean", "ci_lo", "ci_hi", "iqm", "seeds",
                                       "per_seed"])


def interval_markdown(intervals, scenario: str) -> str:
    """Methods x :data:`CI_METRICS`, cells ``mean [lo, hi]`` (learning methods with 2+ seeds)."""
    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    df = intervals[intervals["scenario"] == scenario]
    methods = [m for m in METHODS if (df["method"] == m).any() and method_spec(m).learns]
    lines = ["| Method | " + " | ".join(heads[k] for k in CI_METRICS) + " | seeds |",
             "|---|" + ":---:|" * len(CI_METRICS) + ":---:|"]
    for m in methods:
        cells, n = [], 0
        for k in CI_METRICS:
            r = df[(df["method"] == m) & (df["metric"] == k)].iloc[0]
            n = int(r["seeds"])
            ci = f" [{fmt_metric(r['ci_lo'], k)}, {fmt_metric(r['ci_hi'], k)}]" if math.isfinite(r["ci_lo"]) else ""
            cells.append(fmt_metric(r["mean"], k) + ci)
        lines.append(f"| {plain_label(m)} | " + " | ".join(cells) + f" | {n} |")
    return "\n".join(lines)


def claims_for(per_seed, train_ret: Mapping[str, Mapping[int, float]], scenario: str):
    """The paper's claims (experiments/stats.py CLAIMS) on one scenario's per-seed values."""
    from hpamoec.experiments.stats import evaluate_claims

    values: dict[tuple[str, str], dict[int, float]] = {}
    for _, r in per_seed[per_seed["scenario"] == scenario].iterrows():
        for key in TABLE_METRICS:
            values.setdefault((r["method"], key), {})[int(r["run_seed"])] = float(r[key])
    for method, by_seed in train_ret.items():
        values[(method, "train_return")] = dict(by_seed)
    return evaluate_claims(values)


def claims_markdown(comp_rows: Sequence[Mapping[str, Any]], claim_rows: Sequence[Mapping[str, Any]]) -> str:
    """One row per claim that could be tested (verdict, then each comparison's paired difference,
    CI and p-value); the claims that could not be tested at all are listed once, under the table."""
    lines = ["| claim | metric | verdict | paired differences: method − other, mean [95 % CI] (p, paired t) |",
             "|---|---|---|---|"]
    untested = [c for c in claim_rows if c["verdict"] == "not tested"]
    for c in (c for c in claim_rows if c["verdict"] != "not tested"):
        parts = []
        for r in (r for r in comp_rows if r["claim"] == c["claim"]):
            p = f"p = {r['p_paired_t']:.2g}" if math.isfinite(r["p_paired_t"]) else "p –"
            mark = {"supports": "✓", "contradicts": "✗", "inconclusive": "?"}[r["verdict"]]
            parts.append(f"{mark} vs {plain_label(r['other'])}: "
                         f"{fmt_metric(r['delta'], r['metric'])} [{fmt_metric(r['ci_lo'], r['metric'])}, "
                         f"{fmt_metric(r['ci_hi'], r['metric'])}] ({p})")
        unrun = set(c.get("unrun", ()))
        parts += [f"vs {plain_label(m)}: not compared ({'no runs' if m in unrun else 'fewer than 2 shared seeds'})"
                  for m in c.get("missing", ())]
        lines.append(f"| {c['text']} | {c['metric']} | **{c['verdict']}** | {'; '.join(parts) or '–'} |")
    if len(lines) == 2:
        lines = []
    if untested:
        lines += ["", f"Not tested here ({len(untested)} of the paper's {len(claim_rows)} claims: a method they "
                      f"compare has no runs in this report, or fewer than 2 seeds in common): "
                  + "; ".join(c["text"] for c in untested) + "."]
    return "\n".join(lines).strip("\n")


# (metric, the side a learner would want to be on, the words for that side and the other)
REFERENCE_METRICS = (("AR", "higher", ("better", "worse")), ("NL", "higher", ("more", "fewer")),
                     ("CR_episode", "lower", ("better", "worse")))


def reference_rows(per_seed) -> list[dict[str, Any]]:
    """Each learning method against each reference driver (a method that does not learn: the rule
    drivers), per scenario and metric of :data:`REFERENCE_METRICS`: the mean over the method's seeds
    of ``m(method, s) - m(reference)``, its Student-t 95 % CI and t-test p (stats.paired_difference
    against the reference's value at every seed). A reference does not learn, so its value is the
    mean over whatever seeds it ran (one, usually) and is the same for every seed of the method; a
    ``*_best`` scenario (the best checkpoint on the same test episodes) is compared with the
    reference's value on the scenario itself. ``verdict``: the side the CI lies on, or
    *inconclusive*."""
    from hpamoec.experiments.stats import comparison_verdict, paired_difference

    rows = []
    present = [m for m in METHODS if (per_seed["method"] == m).any()]
    refs = [m for m in present if not method_spec(m).learns]
    learners = [m for m in present if method_spec(m).learns]
    for scenario in per_seed["scenario"].unique():
        base = base_scenario(scenario).name
        for ref in refs:
            ref_rows = per_seed[(per_seed["scenario"] == base) & (per_seed["method"] == ref)]
            if not len(ref_rows):
                continue
            ref_value = {metric: float(ref_rows[metric].astype(float).mean()) for metric, _, _ in REFERENCE_METRICS}
            for method in learners:
                g = per_seed[(per_seed["scenario"] == scenario) & (per_seed["method"] == method)]
                if not len(g):
                    continue
                for metric, side, words in REFERENCE_METRICS:
                    value = ref_value[metric]
                    a = dict(zip(g["run_seed"].astype(int), g[metric].astype(float)))
                    r = paired_difference(a, dict.fromkeys(a, value))
                    verdict = comparison_verdict(r["lo"], r["hi"], side)
                    rows.append({"scenario": scenario, "method": method, "reference": ref, "metric": metric,
                                 "mean_method": float(np.mean(list(a.values()))), "value_reference": value,
                                 "delta": r["delta"], "ci_lo": r["lo"], "ci_hi": r["hi"], "p_t": r["p"],
                                 "seeds": len(a), "verdict": {"supports": words[0], "contradicts": words[1]}.get(
                                     verdict, "inconclusive")})
    return rows


def beats_reference(mine: Mapping[str, Mapping[str, Any]]) -> str:
    """The summary of one method against one reference: *beats it* when AR is better and CR per
    episode is better (both CIs on the good side of 0); else on which of the two it is better or
    worse, or that no difference was detected."""
    ar, cr = mine["AR"]["verdict"], mine["CR_episode"]["verdict"]
    if ar == "better" and cr == "better":
        return "**beats it** (AR and CR)"
    parts = [f"{word} on {' and '.join(k for k, v in (('AR', ar), ('CR', cr)) if v == word)}"
             for word in ("better", "worse") if word in (ar, cr)]
    return ", ".join(parts) or "no difference detected"


def reference_markdown(rows: Sequence[Mapping[str, Any]], scenario: str) -> str:
    """One row per (method, reference) of ``scenario``: each metric's difference [95 % CI] and its
    side, and :func:`beats_reference`."""
    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    mine = [r for r in rows if r["scenario"] == scenario]
    lines = ["| Method | against | " + " | ".join(f"{heads[m]}: method − it [95 % CI]" for m, _, _ in REFERENCE_METRICS)
             + " | in short | seeds |", "|---|---|" + "---|" * (len(REFERENCE_METRICS) + 1) + ":---:|"]
    for method, ref in dict.fromkeys((r["method"], r["reference"]) for r in mine):
        by = {r["metric"]: r for r in mine if r["method"] == method and r["reference"] == ref}
        cells = []
        for metric, _, _ in REFERENCE_METRICS:
            r = by[metric]
            ci = (f" [{fmt_metric(r['ci_lo'], metric)}, {fmt_metric(r['ci_hi'], metric)}]"
                  if math.isfinite(r["ci_lo"]) else "")
            word = f" {r['verdict']}" if math.isfinite(r["delta"]) else ""
            cells.append(f"{fmt_metric(r['delta'], metric)}{ci}{word}")
        lines.append(f"| {plain_label(method)} | {plain_label(ref)} | " + " | ".join(cells)
                     + f" | {beats_reference(by)} | {by['AR']['seeds']} |")
    return "\n".join(lines)


def budget_table(budget_episodes) -> Any:
    """Long table ``method, budget, metric, mean, ci_lo, ci_hi, seeds, episodes`` of the budget episodes."""
    import pandas as pd

    from hpamoec.experiments.stats import mean_ci

    per_seed = per_seed_metrics(budget_episodes.fillna({"budget": -1.0}), keys=("method", "budget", "run_seed"))
    rows = []
    for (method, budget), g in per_seed.groupby(["method", "budget"], sort=False):
        for key in TABLE_METRICS:
            mean, lo, hi = mean_ci(g[key].to_numpy(float))
            rows.append({"method": method, "budget": int(budget) if budget >= 0 else None, "metric": key,
                         "mean": mean, "ci_lo": lo, "ci_hi": hi, "seeds": len(g), "episodes": int(g["episodes"].iloc[0])})
    df = pd.DataFrame(rows)
    df["_order"] = df["method"].map({m: i for i, m in enumerate(METHODS)})
    return df.sort_values(["_order", "budget"], kind="stable").drop(columns="_order").reset_index(drop=True)


def budget_markdown(btab, metrics: Sequence[str] = ("AR", "CR_episode")) -> str:
    """One table per metric: methods x budgets, cells ``mean [lo, hi]`` (the rule driver's one
    evaluation in every column)."""
    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    learned = btab[btab["budget"].notna()]
    budgets = sorted({int(b) for b in learned["budget"]})
    cols = [f"{b / 1000:g}k" if b >= 1000 else f"{b}" for b in budgets]
    blocks = []
    for k in metrics:
        lines = [f"*{heads.get(k, k)}*", "", "| Method | " + " | ".join(cols) + " | seeds |",
                 "|---|" + ":---:|" * len(cols) + ":---:|"]
        for m in [m for m in METHODS if (btab["method"] == m).any()]:
            sel = btab[(btab["method"] == m) & (btab["metric"] == k)]
            cells = []
            for b in budgets:
                r = sel[sel["budget"] == b] if method_spec(m).learns else sel
                if r.empty:
                    cells.append("–")
                    continue
                r = r.iloc[0]
                ci = f" [{fmt_metric(r['ci_lo'], k)}, {fmt_metric(r['ci_hi'], k)}]" if math.isfinite(r["ci_lo"]) else ""
                cells.append(fmt_metric(r["mean"], k) + ci)
            lines.append(f"| {plain_label(m)} | " + " | ".join(cells) + f" | {int(sel['seeds'].max())} |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


LATE_FRACTION = 0.9  # the checkpoint-sensitivity analysis: checkpoints in the last 10 % of training


def late_window_per_seed(budget_episodes, steps: int, fraction: float = LATE_FRACTION) -> Any:
    """Per (method, seed), scenario ``sim``: each table metric averaged over that seed's evaluated
    checkpoints at budgets >= ``fraction * steps`` (each checkpoint's value over its own test
    episodes), with ``checkpoints`` = how many were averaged; the rule driver's one evaluation as
    it is. Empty unless some learning method has 2+ checkpoints in the window (a sweep whose
    ``--eval-at`` reaches into the last 10 % of training)."""
    import pandas as pd

    if not len(budget_episodes):
        return pd.DataFrame()
    eps = budget_episodes.fillna({"budget": -1.0})
    eps = eps[(eps["budget"] < 0) | (eps["budget"] >= fraction * steps)]
    per_ckpt = per_seed_metrics(eps, keys=("method", "budget", "run_seed"))
    if not (per_ckpt[per_ckpt["budget"] >= 0].groupby(["method", "run_seed"]).size() >= 2).any():
        return pd.DataFrame()
    rows = []
    for (method, seed), g in per_ckpt.groupby(["method", "run_seed"], sort=False):
        rows.append({"scenario": "sim", "method": method, "run_seed": int(seed), "checkpoints": len(g),
                     "episodes": int(g["episodes"].sum()), **{k: float(g[k].mean()) for k in TABLE_METRICS}})
    return pd.DataFrame(rows)


# (metric, the direction in which it is better): what "does training help?" is asked of
TREND_METRICS = (("AR", "higher"), ("AS", "higher"), ("CR_episode", "lower"))
TREND_WORDS = {"supports": "improves", "contradicts": "worsens", "inconclusive": "inconclusive"}


def trend_rows(budget_episodes) -> list[dict[str, Any]]:
    """Does training help? For each learning method with 2+ evaluated budgets and each metric of
    :data:`TREND_METRICS` (scenario ``sim``): the paired-by-seed difference final budget − first
    milestone, both on the same first ``eval_at_episodes`` test episodes (:func:`load_budget_episodes`),
    with its Student-t 95 % CI and paired-t p (stats.paired_difference). ``verdict``: *improves* when
    the CI lies on the metric's better side of 0, *worsens* on the other, else *inconclusive*."""
    from hpamoec.experiments.stats import comparison_verdict, paired_difference

    learned = budget_episodes[budget_episodes["budget"].notna()] if len(budget_episodes) else budget_episodes
    if not len(learned):  # none, or only the rule driver's one evaluation
        return []
    per = per_seed_metrics(learned, keys=("method", "budget", "run_seed"))
    rows = []
    for method in [m for m in METHODS if (per["method"] == m).any()]:
        g = per[per["method"] == method]
        budgets = sorted(g["budget"].unique())
        if len(budgets) < 2:
            continue
        first, last = g[g["budget"] == budgets[0]], g[g["budget"] == budgets[-1]]
        for metric, better in TREND_METRICS:
            a = dict(zip(last["run_seed"].astype(int), last[metric].astype(float)))
            b = dict(zip(first["run_seed"].astype(int), first[metric].astype(float)))
            r = paired_difference(a, b)
            rows.append({"method": method, "metric": metric, "first": int(budgets[0]), "final": int(budgets[-1]),
                         "mean_first": float(np.mean([b[s] for s in r["seeds"]])) if r["seeds"] else math.nan,
                         "mean_final": float(np.mean([a[s] for s in r["seeds"]])) if r["seeds"] else math.nan,
                         "delta": r["delta"], "ci_lo": r["lo"], "ci_hi": r["hi"], "p_paired_t": r["p"],
                         "seeds": len(r["seeds"]),
                         "verdict": TREND_WORDS[comparison_verdict(r["lo"], r["hi"], better)]})
    return rows


def trend_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """One row per method: first milestone -> final budget, then per metric the mean paired difference
    final − first [95 % CI] and its verdict."""
    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    lines = ["| Method | budgets | " + " | ".join(f"{heads[m]}: final − first [95 % CI]" for m, _ in TREND_METRICS)
             + " | seeds |", "|---|---|" + "---|" * len(TREND_METRICS) + ":---:|"]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = {r["metric"]: r for r in rows if r["method"] == method}
        r0 = next(iter(mine.values()))
        cells = []
        for metric, _ in TREND_METRICS:
            r = mine[metric]
            ci = (f" [{fmt_metric(r['ci_lo'], metric)}, {fmt_metric(r['ci_hi'], metric)}]"
                  if math.isfinite(r["ci_lo"]) else "")
            cells.append(f"{fmt_metric(r['delta'], metric)}{ci} {r['verdict']}")
        budgets = f"{r0['first'] / 1000:g}k → {r0['final'] / 1000:g}k" if r0["first"] >= 1000 else f"{r0['first']} → {r0['final']}"
        lines.append(f"| {plain_label(method)} | {budgets} | " + " | ".join(cells) + f" | {r0['seeds']} |")
    return "\n".join(lines)
