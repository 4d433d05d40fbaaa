"""`hpamoec report`: intervals, claims and the budget table from hand-made sweep files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _sweeps import write_eval_csv
from hpamoec.experiments import report as rp
from hpamoec.experiments.stats import mean_ci, paired_difference


def test_budget_table_uses_milestones_and_the_final_runs_first_episodes(stats_sweep):
    runs, settings = rp.discover_sweeps(stats_sweep)
    eps = rp.load_budget_episodes(settings, runs)
    learned = eps[eps["method"] != "rule"]
    assert sorted(learned["budget"].unique()) == [20.0, 50.0, 100.0]
    assert (learned.groupby(["method", "run_seed", "budget"]).size() == 100).all()  # the final: its first 100
    tab = rp.budget_table(eps)
    for method in ("hpa-moec", "sac-h"):
        per_seed = []
        for seed in range(3):
            df = pd.read_csv(stats_sweep / method / f"seed{seed}" / "eval" / "sim.csv")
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


def test_late_window_averages_the_checkpoints_of_the_last_tenth(stats_sweep, tmp_path):
    """A milestone at 90 of 100 steps: each seed's late value is the mean of its 90 and 100 checkpoints'
    values, and the report writes the sensitivity table and claims from them."""
    s = json.loads((stats_sweep / "sweep.json").read_text())
    s["eval_at"] = [20, 50, 90]
    (stats_sweep / "sweep.json").write_text(json.dumps(s))
    want = {}
    for method in ("hpa-moec", "sac-h"):
        for seed in range(3):
            run = stats_sweep / method / f"seed{seed}"
            final = pd.read_csv(run / "eval" / "sim.csv").iloc[:100]
            shift = -0.3 if method == "hpa-moec" else 0.0  # HPA-MoEC's checkpoint at 90 is much worse
            write_eval_csv(run / "eval" / "steps" / "sim_00000090.csv", method, 100, final["AR"].to_numpy() + shift,
                      final["collision"].to_numpy())
            want[(method, seed)] = final["AR"].mean() + shift / 2
    runs, settings = rp.discover_sweeps(stats_sweep)
    late = rp.late_window_per_seed(rp.load_budget_episodes(settings, runs), 100)
    for (method, seed), ar in want.items():
        row = late[(late["method"] == method) & (late["run_seed"] == seed)].iloc[0]
        assert row["AR"] == pytest.approx(ar) and row["checkpoints"] == 2 and row["episodes"] == 200
    rule = late[late["method"] == "rule"].iloc[0]
    assert rule["checkpoints"] == 1 and rule["AR"] == pytest.approx(0.95)
    res = rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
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


def test_a_milestone_file_of_an_earlier_eval_at_is_left_out_with_a_note(stats_sweep, capsys):
    """The folder once ran --eval-at 20,50 and now plans 50 only: its 20 files stay on disk but are
    not this sweep's, so the budget table and the trend start at 50."""
    s = json.loads((stats_sweep / "sweep.json").read_text())
    (stats_sweep / "sweep.json").write_text(json.dumps({**s, "eval_at": [50]}))
    runs, settings = rp.discover_sweeps(stats_sweep)
    eps = rp.load_budget_episodes(settings, runs)
    assert sorted(eps.loc[eps["method"] != "rule", "budget"].unique()) == [50.0, 100.0]
    err = capsys.readouterr().err
    assert "note: 6 milestone evaluation(s) not in the sweep's --eval-at [50] are left out" in err
    assert {r["first"] for r in rp.trend_rows(eps)} == {50}


def test_no_eval_at_means_no_budget_rows(stats_sweep):
    s = json.loads((stats_sweep / "sweep.json").read_text())
    s["eval_at"] = []
    (stats_sweep / "sweep.json").write_text(json.dumps(s))
    runs, settings = rp.discover_sweeps(stats_sweep)
    assert rp.load_budget_episodes(settings, runs).empty


def test_report_writes_intervals_claims_and_budget(stats_sweep, tmp_path):
    res = rp.make_report(stats_sweep, tmp_path / "rep")
    names = {Path(f).name for f in res["files"]}
    assert {"intervals.csv", "claims.csv", "claims_sim.md", "budget.csv", "table_budget.md",
            "fig_budget_comparison.png", "fig_budget_ablation.png"} <= names
    claims = pd.read_csv(tmp_path / "rep" / "claims.csv")
    ar = claims[(claims["claim"] == "AR_best")]
    assert list(ar["other"]) == ["sac-h"]  # the only baseline in this sweep
    a = {s: pd.read_csv(stats_sweep / "hpa-moec" / f"seed{s}" / "eval" / "sim.csv")["AR"].mean() for s in range(3)}
    b = {s: pd.read_csv(stats_sweep / "sac-h" / f"seed{s}" / "eval" / "sim.csv")["AR"].mean() for s in range(3)}
    want = paired_difference(a, b)
    row = ar.iloc[0]
    assert (row["delta"], row["ci_lo"], row["ci_hi"]) == pytest.approx((want["delta"], want["lo"], want["hi"]))
    assert row["verdict"] == "supports"  # +0.1 on every seed
    cr = claims[claims["claim"] == "CR_low"].iloc[0]
    assert cr["verdict"] in ("contradicts", "inconclusive") and cr["delta"] > 0  # HPA-MoEC crashes more here
    text = (tmp_path / "rep" / "claims_sim.md").read_text()
    # only SAC-H of the four baselines is in this sweep: supported, but not a reproduction
    assert ("HPA-MoEC has the highest AR | AR | **incomplete** | ✓ vs SAC-H: " in text
            and "vs DQN: not compared (no runs)" in text)
    # claims that nothing here can test are not rows: they are named once under the table
    assert "| each ablation has a lower AR than the full method |" not in text
    assert text.count("Not tested here (") == 1 and "each ablation has a lower AR than the full method" in text
    assert "| HPA-MoEC has the smallest VS | VS | **inconclusive** |" in text  # equal VS: zero-width CI at 0
    iv = pd.read_csv(tmp_path / "rep" / "intervals.csv")
    r = iv[(iv["method"] == "hpa-moec") & (iv["metric"] == "AR")].iloc[0]
    assert (r["mean"], r["ci_lo"], r["ci_hi"]) == pytest.approx(mean_ci([a[s] for s in range(3)]))
    assert np.isnan(r["iqm"])  # 3 seeds: no IQM


def test_training_returns_are_the_mean_training_episode_reward(stats_sweep):
    tr = rp.training_returns(rp.discover_runs(stats_sweep))
    assert tr["hpa-moec"][1] == pytest.approx(np.mean([2.0, 2.0, 4.0]))
    assert tr["sac-h"][0] == pytest.approx(2.0)
    assert "rule" not in tr


# ---------------------------------------------------------------------------------------------
# one report of several sweep folders (seeds 0-2 in one, 3-5 in another)
# ---------------------------------------------------------------------------------------------
def _split(stats_sweep: Path, tmp_path: Path) -> tuple[Path, Path]:
    """The fixture's sweep moved into two folders: seeds 0-1 and the rule driver in ``a``, seed 2 in
    ``b``, each with its own sweep.json (``b``'s names only its seed and the two learners; both
    ran the cpu preset)."""
    import shutil

    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(stats_sweep, a)
    settings = {**json.loads((stats_sweep / "sweep.json").read_text()), "preset": "cpu"}
    (a / "sweep.json").write_text(json.dumps(settings))
    b.mkdir()
    (b / "sweep.json").write_text(json.dumps({**settings, "methods": ["hpa-moec", "sac-h"], "seeds": [2],
                                              "created": "later"}))
    for method in ("hpa-moec", "sac-h"):
        (b / method).mkdir()
        shutil.move(str(a / method / "seed2"), str(b / method / "seed2"))
    return a, b


def test_a_report_of_two_folders_is_the_report_of_the_whole_sweep(stats_sweep, tmp_path):
    a, b = _split(stats_sweep, tmp_path)
    runs, settings = rp.discover_sweeps([a, b])
    assert {m: sorted(s) for m, s in runs.items()} == {"hpa-moec": [0, 1, 2], "sac-h": [0, 1, 2], "rule": [0]}
    assert runs["sac-h"][2] == b / "sac-h" / "seed2" and settings["seeds"] == [0, 1, 2]
    whole = rp.make_report(stats_sweep, tmp_path / "whole", figures=False)
    merged = rp.make_report([a, b], tmp_path / "merged", figures=False)
    pd.testing.assert_frame_equal(whole["per_seed"], merged["per_seed"])
    for name in ("claims.csv", "intervals.csv", "budget.csv", "summary.csv"):
        assert (tmp_path / "whole" / name).read_text() == (tmp_path / "merged" / name).read_text(), name
    assert (tmp_path / "merged" / "report.md").read_text().startswith(f"# Report of `{a}` + `{b}`")


@pytest.mark.parametrize("change, needle", [
    ({"preset": "paper"}, "preset: 'cpu' in"),
    ({"recipe": "authors"}, "recipe: 'paper' in"),  # a folder from before --recipe ran the paper's
    ({"eval_at": [20]}, "eval_at: [20, 50] in"),
    ({"episodes": 100}, "episodes: 200 in"),
    ({"overrides": {"sac-h": {"learning_rate": "3e-4"}}}, "overrides.sac-h: {} in"),  # --set per method
])
def test_folders_of_other_settings_are_not_merged(stats_sweep, tmp_path, capsys, change, needle):
    from hpamoec.cli import main

    a, b = _split(stats_sweep, tmp_path)
    s = json.loads((b / "sweep.json").read_text())
    (b / "sweep.json").write_text(json.dumps({**s, **change}))
    assert main(["report", str(a), str(b), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert needle in err and f"{b} ran other settings than {a}" in err and "same sweep" in err
    assert not (tmp_path / "rep").exists()  # refused before anything is written


def test_overrides_of_a_method_one_folder_does_not_plan_do_not_block_a_merge(stats_sweep, tmp_path):
    a, b = _split(stats_sweep, tmp_path)
    s = json.loads((b / "sweep.json").read_text())
    (b / "sweep.json").write_text(json.dumps({**s, "overrides": {"hpa-moec": {}, "sac-h": {}, "dqn": {"learning_rate": "1"}}}))
    runs, _ = rp.discover_sweeps([a, b])  # dqn is planned in neither folder's methods list of both
    assert sorted(runs["sac-h"]) == [0, 1, 2]


def test_a_run_in_two_folders_or_a_missing_out_is_refused(stats_sweep, tmp_path, capsys):
    from hpamoec.cli import main

    a, b = _split(stats_sweep, tmp_path)
    import shutil
    shutil.copytree(b / "sac-h" / "seed2", a / "sac-h" / "seed2")
    assert main(["report", str(a), str(b), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert "sac-h seed 2 is in two folders" in err and str(a / "sac-h" / "seed2") in err
    shutil.rmtree(a / "sac-h" / "seed2")
    assert main(["report", str(a), str(b)]) == 2
    assert "needs --out" in capsys.readouterr().err
    (b / "sweep.json").unlink()
    assert main(["report", str(a), str(b), "--out", str(tmp_path / "rep")]) == 2
    assert f"{b} has no sweep.json" in capsys.readouterr().err


def test_trend_is_the_final_minus_the_first_milestone_paired_by_seed(stats_sweep, tmp_path):
    """The fixture's first milestone (20) has AR 0.2 below the final's first 100 episodes on every seed
    and the same collisions: AR and AS (= 10 AR) improve by exactly 0.2 and 2.0, CR does not move.
    Then HPA-MoEC's milestone at 20 is made collision-free: its CR per episode worsens with training
    by each seed's final collision share."""
    runs, settings = rp.discover_sweeps(stats_sweep)
    rows = {(r["method"], r["metric"]): r for r in rp.trend_rows(rp.load_budget_episodes(settings, runs))}
    assert {m for m, _ in rows} == {"hpa-moec", "sac-h"}  # the rule driver has one evaluation, no trend
    for method in ("hpa-moec", "sac-h"):
        ar, as_, cr = rows[(method, "AR")], rows[(method, "AS")], rows[(method, "CR_episode")]
        assert (ar["first"], ar["final"], ar["seeds"]) == (20, 100, 3)
        assert (ar["delta"], ar["ci_lo"], ar["ci_hi"]) == pytest.approx((0.2, 0.2, 0.2))
        assert ar["verdict"] == as_["verdict"] == "improves" and as_["delta"] == pytest.approx(2.0)
        assert (cr["delta"], cr["verdict"]) == (0.0, "inconclusive")
    for seed in range(3):
        run = stats_sweep / "hpa-moec" / f"seed{seed}"
        df = pd.read_csv(run / "eval" / "steps" / "sim_00000020.csv")
        write_eval_csv(run / "eval" / "steps" / "sim_00000020.csv", "hpa-moec", 100, df["AR"].to_numpy(), np.zeros(100))
    res = rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
    assert {"trend.csv", "trend.md"} <= {Path(f).name for f in res["files"]}
    trend = pd.read_csv(tmp_path / "rep" / "trend.csv")
    cr = trend[(trend["method"] == "hpa-moec") & (trend["metric"] == "CR_episode")].iloc[0]
    final = {s: 100.0 * pd.read_csv(stats_sweep / "hpa-moec" / f"seed{s}" / "eval" / "sim.csv")["collision"].iloc[:100].mean()
             for s in range(3)}
    want = paired_difference(final, {s: 0.0 for s in range(3)})
    assert (cr["delta"], cr["ci_lo"], cr["ci_hi"], cr["p_paired_t"]) == pytest.approx((want["delta"], want["lo"], want["hi"], want["p"]))
    assert want["lo"] > 0 and cr["verdict"] == "worsens"
    md = (tmp_path / "rep" / "trend.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| HPA-MoEC |"))
    assert row.startswith("| HPA-MoEC | 20 → 100 | 0.200 [0.200, 0.200] improves | 2.00 [2.00, 2.00] improves |")
    assert row.endswith(" worsens | 3 |")


def test_report_names_the_runs_it_leaves_out_because_they_are_not_finished(stats_sweep, tmp_path, capsys):
    """A finished sweep gives no note; then a run still training, one lacking a test and one never
    started are each named (stderr, report.md, settings.json), and their seeds are not in the tables."""
    rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
    assert "not finished" not in capsys.readouterr().err
    assert json.loads((tmp_path / "rep" / "settings.json").read_text())["unfinished"] == []
    (stats_sweep / "hpa-moec" / "seed1" / "done.json").unlink()  # still training
    pd.DataFrame({"step": [40], "train/critic_loss": [1.0]}).to_csv(stats_sweep / "hpa-moec" / "seed1" / "progress.csv",
                                                                    index=False)
    (stats_sweep / "sac-h" / "seed2" / "eval" / "steps" / "sim_00000050.csv").unlink()  # a milestone's test missing
    shutil.rmtree(stats_sweep / "hpa-moec" / "seed2")  # never started
    res = rp.make_report(stats_sweep, tmp_path / "rep2", figures=False)
    want = ["hpa-moec seed 1 (training, 40 of 100)", "hpa-moec seed 2 (not started)",
            "sac-h seed 2 (tests missing: sim@50)"]
    assert json.loads((tmp_path / "rep2" / "settings.json").read_text())["unfinished"] == want
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("hpamoec report: note: 3 of the sweep's 7 runs are not finished")
    assert "; ".join(want) in err
    assert f"({len(want)} of the sweep's 7 runs): " + "; ".join(want) + "." in (tmp_path / "rep2" / "report.md").read_text()
    # left out even where some of their tests exist (seed 1's sim.csv, sac-h seed 2's final test)
    seeds = res["per_seed"].groupby("method")["run_seed"].apply(lambda x: sorted(set(x))).to_dict()
    assert seeds == {"hpa-moec": [0], "sac-h": [0, 1], "rule": [0]}
    assert pd.read_csv(tmp_path / "rep2" / "claims.csv").empty  # one seed shared by the two methods: nothing to pair


def test_a_report_of_no_finished_run_is_refused(stats_sweep, tmp_path):
    for done in stats_sweep.glob("*/seed*/done.json"):
        done.unlink()
    (stats_sweep / "rule" / "seed0" / "eval" / "sim.csv").unlink()
    with pytest.raises(ValueError, match="holds no finished run yet"):
        rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
    assert not (tmp_path / "rep").exists()


@pytest.mark.parametrize("damage, needle", [
    ("episodes", "holds 50 test episodes, the sweep's are 200 (sweep.json)"),
    ("seed", "line 2: episode 0 ran seed 0, the sweep's is 1000000 (eval_seed + episode"),
    ("method", "holds episodes of 'sac-h', in a hpa-moec run folder"),
    ("milestone", "sim_00000020.csv line 2: episode 0 ran seed 1000100, the sweep's is 1000000"),
])
def test_an_evaluation_not_of_the_sweeps_test_episodes_is_refused(stats_sweep, tmp_path, capsys, damage, needle):
    """A hand-run `hpamoec evaluate` written into a run's eval/ (fewer episodes, other seeds) or a CSV of
    another method would be paired with the other runs' episodes: refused in one line, naming it."""
    from hpamoec.cli import main

    csv = stats_sweep / "hpa-moec" / "seed1" / "eval" / "sim.csv"
    df = pd.read_csv(csv)
    if damage == "episodes":
        write_eval_csv(csv, "hpa-moec", 50, df["AR"].to_numpy()[:50], df["collision"].to_numpy()[:50])
    elif damage == "seed":
        df.assign(seed=np.arange(200)).to_csv(csv, index=False)
    elif damage == "method":
        df.assign(method="sac-h").to_csv(csv, index=False)
    else:  # a milestone evaluated on the final test's episodes 100-199
        m = stats_sweep / "hpa-moec" / "seed1" / "eval" / "steps" / "sim_00000020.csv"
        steps = pd.read_csv(m)
        steps.assign(seed=steps["seed"] + 100).to_csv(m, index=False)
    assert main(["report", str(stats_sweep), "--out", str(tmp_path / "rep"), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err, err
    assert not (tmp_path / "rep").exists()


def test_a_report_whose_learning_runs_are_all_unfinished_gives_the_rule_driver_alone(stats_sweep, tmp_path, capsys):
    """Milestones of another --eval-at-episodes are not current: every learning run is unfinished and
    left out; the report is the rule driver's, with no budget trend (it used to fail on a KeyError)."""
    s = json.loads((stats_sweep / "sweep.json").read_text())
    (stats_sweep / "sweep.json").write_text(json.dumps({**s, "eval_at_episodes": 50}))
    res = rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
    assert set(res["per_seed"]["method"]) == {"rule"}
    assert "6 of the sweep's 7 runs are not finished" in capsys.readouterr().err
    assert not (tmp_path / "rep" / "trend.md").exists()


def test_a_folder_without_sweep_json_is_reported_with_a_note(stats_sweep, tmp_path, capsys):
    (stats_sweep / "sweep.json").unlink()
    (stats_sweep / "hpa-moec" / "seed2" / "done.json").unlink()  # not known to be unfinished without the plan
    res = rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
    assert sorted(set(res["per_seed"].loc[res["per_seed"]["method"] == "hpa-moec", "run_seed"])) == [0, 1, 2]
    err = capsys.readouterr().err
    assert f"note: {stats_sweep} has no sweep.json: its runs are reported as they are" in err


def test_a_report_again_into_its_folder_removes_what_it_no_longer_writes(stats_sweep, tmp_path, capsys):
    """A second report into the same folder (here without figures) leaves none of the first one's
    files behind, nor a file of a report name it does not write; a file of another name stays."""
    out = tmp_path / "rep"
    first = {Path(f).name for f in rp.make_report(stats_sweep, out, figures=True)["files"]}
    assert first <= rp.report_file_names()  # the list of the report's names is complete
    figures = {n for n in first if n.endswith(".png")}
    assert len(figures) >= 4
    other = sorted(rp.report_file_names() - first)[0]  # a report file this sweep never produces
    (out / other).write_text("an earlier report's table")
    (out / "notes.md").write_text("mine")
    capsys.readouterr()
    second = {Path(f).name for f in rp.make_report(stats_sweep, out, figures=False)["files"]}
    assert second == first - figures
    assert {p.name for p in out.iterdir()} == second | {"notes.md"}
    assert f"removed {len(figures) + 1} file(s) of an earlier report" in capsys.readouterr().err


def test_health_is_each_seeds_mean_over_its_last_tenth_of_training(stats_sweep, tmp_path):
    """HPA-MoEC seeds 0-1 log health rows at steps 10..100; each seed's value is the mean of its rows
    at steps >= 90 (of the last logged 100). Seed 2 trained before the signals existed (no column)
    and is not in the table; SAC-H logs no actor and so gets a dash there. A share above 1 is a
    one-line error naming the file, the line and the column."""
    steps = np.arange(10, 101, 10)
    want = {}
    for seed in range(2):
        sat = 0.01 * steps / 10 + 0.1 * seed  # 0.11 .. 0.2 on seed 1
        pd.DataFrame({"step": steps, "health/critic_w1_abs": 0.05 + 0.001 * steps, "health/critic_saturated": sat,
                      "health/top_option_share": 0.5}).to_csv(stats_sweep / "hpa-moec" / f"seed{seed}" / "progress.csv",
                                                             index=False)
        want[seed] = (np.mean(0.05 + 0.001 * steps[-2:]), np.mean(sat[-2:]))
    pd.DataFrame({"step": steps, "train/critic_loss": 1.0}).to_csv(stats_sweep / "hpa-moec" / "seed2" / "progress.csv",
                                                                  index=False)
    pd.DataFrame({"step": steps, "health/critic_w1_abs": 0.2, "health/actor_w1_abs": np.nan}).to_csv(
        stats_sweep / "sac-h" / "seed0" / "progress.csv", index=False)
    runs, _ = rp.discover_sweeps(stats_sweep)
    rows = {(r["method"], r["run_seed"], r["signal"]): r for r in rp.health_rows(rp.check_training_logs(runs))}
    assert {(m, s) for m, s, _ in rows} == {("hpa-moec", 0), ("hpa-moec", 1), ("sac-h", 0)}
    for seed, (w, sat) in want.items():
        assert rows[("hpa-moec", seed, "critic_w1_abs")]["value"] == pytest.approx(w)
        r = rows[("hpa-moec", seed, "critic_saturated")]
        assert (r["value"], r["rows"], r["from_step"], r["to_step"]) == (pytest.approx(sat), 2, 90, 100)
    assert ("sac-h", 0, "actor_w1_abs") not in rows and ("hpa-moec", 0, "pinned_params") not in rows
    res = rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
    assert {"health.csv", "health.md"} <= {Path(f).name for f in res["files"]}
    md = (tmp_path / "rep" / "health.md").read_text()
    hpa = next(line for line in md.splitlines() if line.startswith("| HPA-MoEC |"))
    sats = [100 * want[s][1] for s in range(2)]
    assert hpa == (f"| HPA-MoEC | {np.mean([want[s][0] for s in range(2)]):.3f} [{want[0][0]:.3f}, {want[1][0]:.3f}] | – | "
                   f"{np.mean(sats):.1f} [{sats[0]:.1f}, {sats[1]:.1f}] | – | 50.0 [50.0, 50.0] | – | 2: 0,1 |")
    assert next(line for line in md.splitlines() if line.startswith("| SAC-H |")) == "| SAC-H | 0.200 | – | – | – | – | – | 1: 0 |"
    assert "## Training health" in (tmp_path / "rep" / "report.md").read_text()
    bad = pd.read_csv(stats_sweep / "hpa-moec" / "seed1" / "progress.csv")
    bad.loc[3, "health/critic_saturated"] = 1.5
    bad.to_csv(stats_sweep / "hpa-moec" / "seed1" / "progress.csv", index=False)
    with pytest.raises(ValueError, match=r"seed1/progress.csv line 5: column 'health/critic_saturated' = 1.5 is outside \[0, 1\]"):
        rp.make_report(stats_sweep, tmp_path / "rep3", figures=False)


def test_each_learner_against_the_reference_drivers_is_a_t_interval_over_its_seeds(tmp_path):
    """By hand: AR 0.930, 0.931, 0.932 against the rule driver's 0.920 is +0.011 with half-width
    t_{0.975,2} * 0.001 / sqrt(3) = 0.00248 (better); CR 0, 0, 1 % against 1 % is -0.667 with
    half-width 4.303 * 0.577 / sqrt(3) = 1.434 (inconclusive). The best checkpoint's table is
    measured against the rule driver's value on the scenario itself; the reference's seeds are averaged."""
    rows = []
    for scenario, shift in (("sim", 0.0), ("sim_best", 0.01)):
        for s, (ar, cr, nl) in enumerate(((0.930, 0.0, 5.0), (0.931, 0.0, 6.0), (0.932, 1.0, 7.0))):
            rows.append({"scenario": scenario, "method": "hpa-moec", "run_seed": s, "AR": ar + shift, "NL": nl,
                         "CR_episode": cr})
    rows += [{"scenario": "sim", "method": "rule", "run_seed": s, "AR": ar, "NL": 6.0, "CR_episode": 1.0}
             for s, ar in ((0, 0.919), (1, 0.921))]
    got = {(r["scenario"], r["metric"]): r for r in rp.reference_rows(pd.DataFrame(rows))}
    ar = got[("sim", "AR")]
    assert ar["value_reference"] == pytest.approx(0.920) and ar["delta"] == pytest.approx(0.011)
    assert (ar["ci_lo"], ar["ci_hi"]) == pytest.approx((0.011 - 0.0024841, 0.011 + 0.0024841), abs=1e-6)
    assert ar["verdict"] == "better" and ar["seeds"] == 3
    cr = got[("sim", "CR_episode")]
    assert cr["delta"] == pytest.approx(-2 / 3) and cr["ci_hi"] == pytest.approx(-2 / 3 + 1.43424, abs=1e-4)
    assert cr["verdict"] == "inconclusive" and got[("sim", "NL")]["verdict"] == "inconclusive"
    assert got[("sim_best", "AR")]["delta"] == pytest.approx(0.021) and got[("sim_best", "AR")]["value_reference"] == pytest.approx(0.920)
    md = rp.reference_markdown(list(got.values()), "sim")
    assert "| HPA-MoEC | Rule-based | 0.011 [0.009, 0.013] better | 0.00 [-2.48, 2.48] inconclusive |" in md
    assert md.rstrip().endswith("| better on AR | 3 |")
    both = {"AR": {"verdict": "better"}, "CR_episode": {"verdict": "better"}}
    assert rp.beats_reference(both) == "**beats it** (AR and CR)"
    assert rp.beats_reference({"AR": {"verdict": "worse"}, "CR_episode": {"verdict": "worse"}}) == "worse on AR and CR"
    assert rp.beats_reference({"AR": {"verdict": "inconclusive"}, "CR_episode": {"verdict": "inconclusive"}}) == "no difference detected"
