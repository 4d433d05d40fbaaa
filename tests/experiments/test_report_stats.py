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
    blocks = md.split("\n\n")  # one table per metric, each after its caption
    assert blocks[0] == "*AR*" and blocks[1].splitlines()[0] == "| Method | 20 | 50 | 100 | seeds |"
    assert blocks[2] == "*CR per episode [%]*"
    rule_row = next(line for line in blocks[1].splitlines() if line.startswith("| Rule-based |"))
    assert rule_row == "| Rule-based | 0.950 | 0.950 | 0.950 | 1 |"
    assert rp.late_window_per_seed(eps, 100).empty  # only the final checkpoint lies in [90, 100]


def test_late_window_averages_the_checkpoints_of_the_last_tenth(sweep_dir, tmp_path):
    """A milestone at 90 of 100 steps: each seed's late value is the mean of its 90 and 100 checkpoints'
    values, and the report writes the sensitivity table and claims from them."""
    s = json.loads((sweep_dir / "sweep.json").read_text())
    s["eval_at"] = [20, 50, 90]
    (sweep_dir / "sweep.json").write_text(json.dumps(s))
    want = {}
    for method in ("hpa-moec", "sac-h"):
        for seed in range(3):
            run = sweep_dir / method / f"seed{seed}"
            final = pd.read_csv(run / "eval" / "sim.csv").iloc[:100]
            shift = -0.3 if method == "hpa-moec" else 0.0  # HPA-MoEC's checkpoint at 90 is much worse
            _eval_csv(run / "eval" / "steps" / "sim_00000090.csv", method, 100, final["AR"].to_numpy() + shift,
                      final["collision"].to_numpy())
            want[(method, seed)] = final["AR"].mean() + shift / 2
    late = rp.late_window_per_seed(rp.load_budget_episodes(sweep_dir, rp.discover_runs(sweep_dir)), 100)
    for (method, seed), ar in want.items():
        row = late[(late["method"] == method) & (late["run_seed"] == seed)].iloc[0]
        assert row["AR"] == pytest.approx(ar) and row["checkpoints"] == 2 and row["episodes"] == 200
    rule = late[late["method"] == "rule"].iloc[0]
    assert rule["checkpoints"] == 1 and rule["AR"] == pytest.approx(0.95)
    res = rp.make_report(sweep_dir, tmp_path / "rep", figures=False)
    assert {"late_per_seed.csv", "claims_late.csv", "claims_late_sim.md"} <= {Path(f).name for f in res["files"]}
    claims = pd.read_csv(tmp_path / "rep" / "claims_late.csv")
    ar = claims[claims["claim"] == "AR_best"].iloc[0]
    a = {s: want[("hpa-moec", s)] for s in range(3)}
    b = {s: want[("sac-h", s)] for s in range(3)}
    assert ar["delta"] == pytest.approx(paired_difference(a, b)["delta"])  # +0.1 - 0.15 = -0.05 per seed
    assert ar["verdict"] == "contradicts"
    text = (tmp_path / "rep" / "claims_late_sim.md").read_text()
    assert text.startswith("**Checkpoint sensitivity: the last 10 % of training**")
    assert "each seed's metrics averaged over its 2 step checkpoints" in text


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
