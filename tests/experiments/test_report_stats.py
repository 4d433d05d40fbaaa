"""`hpamoec report`: intervals, claims and the budget table from hand-made sweep files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hpamoec.experiments import report as rp
from hpamoec.experiments.stats import mean_ci, paired_difference


def _eval_csv(path: Path, method: str, episodes: int, ar: np.ndarray, cr: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame({"method": method, "seed": 1_000_000 + np.arange(episodes), "episode": np.arange(episodes),
                       "collision": cr, "offroad": 0.0, "steps": 200.0, "AR": ar, "AS": 10.0 * ar, "NL": 2.0,
                       "VS": 0.001, "VA": 1.0, "CR_episode": 100.0 * cr})
    df.to_csv(path, index=False)
    path.with_suffix(".json").write_text(json.dumps({"episodes": episodes}))


@pytest.fixture()
def sweep_dir(tmp_path: Path) -> Path:
    """hpa-moec and sac-h x seeds 0-2 (200 final episodes, milestones 20 and 50 of 100 episodes), rule."""
    out = tmp_path / "runs"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"methods": ["hpa-moec", "sac-h", "rule"], "seeds": [0, 1, 2],
                                                "steps": 100, "episodes": 200, "eval_at": [20, 50],
                                                "eval_at_episodes": 100, "scenarios": ["sim"]}))
    rng = np.random.default_rng(0)
    for method, base in (("hpa-moec", 0.9), ("sac-h", 0.8)):
        for seed in range(3):
            run = out / method / f"seed{seed}"
            ar = base + 0.01 * seed + 0.001 * rng.standard_normal(200)
            cr = (rng.random(200) < (0.2 if method == "hpa-moec" else 0.1)).astype(float)
            _eval_csv(run / "eval" / "sim.csv", method, 200, ar, cr)
            for m, shift in ((20, -0.2), (50, -0.1)):
                _eval_csv(run / "eval" / "steps" / f"sim_{m:08d}.csv", method, 100, ar[:100] + shift, cr[:100])
            pd.DataFrame({"step": [10, 20, 30], "return_base": [1.0 + seed, 2.0, 3.0 + (method == "hpa-moec")],
                          "collision": 0.0, "offroad": 0.0}).to_csv(run / "episodes.csv", index=False)
    _eval_csv(out / "rule" / "seed0" / "eval" / "sim.csv", "rule", 200, np.full(200, 0.95), np.zeros(200))
    return out


def test_budget_table_uses_milestones_and_the_final_runs_first_episodes(sweep_dir):
    runs = rp.discover_runs(sweep_dir)
    eps = rp.load_budget_episodes(sweep_dir, runs)
    learned = eps[eps["method"] != "rule"]
    assert sorted(learned["budget"].unique()) == [20.0, 50.0, 100.0]
    assert (learned.groupby(["method", "run_seed", "budget"]).size() == 100).all()  # the final: its first 100
    tab = rp.budget_table(eps)
    for method in ("hpa-moec", "sac-h"):
        per_seed = []
        for seed in range(3):
            df = pd.read_csv(sweep_dir / method / f"seed{seed}" / "eval" / "sim.csv")
            per_seed.append(df["AR"].iloc[:100].mean())
        row = tab[(tab["method"] == method) & (tab["budget"] == 100) & (tab["metric"] == "AR")].iloc[0]
        assert (row["mean"], row["ci_lo"], row["ci_hi"]) == pytest.approx(mean_ci(per_seed))
        early = tab[(tab["method"] == method) & (tab["budget"] == 20) & (tab["metric"] == "AR")].iloc[0]
        assert early["mean"] == pytest.approx(np.mean(per_seed) - 0.2)
    rule = tab[(tab["method"] == "rule") & (tab["metric"] == "AR")]
    assert len(rule) == 1 and rule["budget"].isna().all() and rule["mean"].iloc[0] == pytest.approx(0.95)
    md = rp.budget_markdown(tab)
    head = md.splitlines()[0]
    assert head.startswith("| Method | AR @ 20 | AR @ 50 | AR @ 100 | CR_episode @ 20 |")
    assert "| Rule-based |" in md or "| rule" in md.lower()


def test_no_eval_at_means_no_budget_rows(sweep_dir):
    s = json.loads((sweep_dir / "sweep.json").read_text())
    s["eval_at"] = []
    (sweep_dir / "sweep.json").write_text(json.dumps(s))
    assert rp.load_budget_episodes(sweep_dir, rp.discover_runs(sweep_dir)).empty


def test_report_writes_intervals_claims_and_budget(sweep_dir, tmp_path):
    res = rp.make_report(sweep_dir, tmp_path / "rep")
    names = {Path(f).name for f in res["files"]}
    assert {"intervals.csv", "claims.csv", "claims_sim.md", "budget.csv", "table_budget.md",
            "fig_budget_comparison.png", "fig_budget_ablation.png"} <= names
    claims = pd.read_csv(tmp_path / "rep" / "claims.csv")
    ar = claims[(claims["claim"] == "AR_best")]
    assert list(ar["other"]) == ["sac-h"]  # the only baseline in this sweep
    a = {s: pd.read_csv(sweep_dir / "hpa-moec" / f"seed{s}" / "eval" / "sim.csv")["AR"].mean() for s in range(3)}
    b = {s: pd.read_csv(sweep_dir / "sac-h" / f"seed{s}" / "eval" / "sim.csv")["AR"].mean() for s in range(3)}
    want = paired_difference(a, b)
    row = ar.iloc[0]
    assert (row["delta"], row["ci_lo"], row["ci_hi"]) == pytest.approx((want["delta"], want["lo"], want["hi"]))
    assert row["verdict"] == "supports"  # +0.1 on every seed
    cr = claims[claims["claim"] == "CR_low"].iloc[0]
    assert cr["verdict"] in ("contradicts", "inconclusive") and cr["delta"] > 0  # HPA-MoEC crashes more here
    text = (tmp_path / "rep" / "claims_sim.md").read_text()
    assert "HPA-MoEC has the highest AR | AR | **reproduced**" in text
    assert "| HPA-MoEC has the smallest VS | VS | **inconclusive** |" in text  # equal VS: zero-width CI at 0
    iv = pd.read_csv(tmp_path / "rep" / "intervals.csv")
    r = iv[(iv["method"] == "hpa-moec") & (iv["metric"] == "AR")].iloc[0]
    assert (r["mean"], r["ci_lo"], r["ci_hi"]) == pytest.approx(mean_ci([a[s] for s in range(3)]))
    assert np.isnan(r["iqm"])  # 3 seeds: no IQM


def test_training_returns_are_the_mean_training_episode_reward(sweep_dir):
    tr = rp.training_returns(rp.discover_runs(sweep_dir))
    assert tr["hpa-moec"][1] == pytest.approx(np.mean([2.0, 2.0, 4.0]))
    assert tr["sac-h"][0] == pytest.approx(2.0)
    assert "rule" not in tr
