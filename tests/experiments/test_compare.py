"""`hpamoec compare`: the claims of several reports side by side, from their claims.csv."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from _cli import one_line_error
from hpamoec.cli import main
from hpamoec.experiments import report as rp
from hpamoec.experiments.stats import CLAIMS, mean_ci, paired_difference


@pytest.fixture()
def two_reports(stats_sweep, tmp_path):
    """``paper``: the fixture sweep's report. ``authors``: the same runs, whose best checkpoint's
    test (``sim_best``) is the final one's with SAC-H and HPA-MoEC swapped, so HPA-MoEC's AR lead
    over SAC-H turns into a deficit on the best checkpoint only."""
    rp.make_report(stats_sweep, tmp_path / "paper", figures=False)
    other = tmp_path / "authors_runs"
    shutil.copytree(stats_sweep, other)
    for seed in range(3):
        for mine, theirs in (("hpa-moec", "sac-h"), ("sac-h", "hpa-moec")):
            src = stats_sweep / theirs / f"seed{seed}" / "eval"
            pd.read_csv(src / "sim.csv").assign(method=mine).to_csv(other / mine / f"seed{seed}" / "eval" / "sim_best.csv",
                                                                    index=False)
            shutil.copy(src / "sim.json", other / mine / f"seed{seed}" / "eval" / "sim_best.json")
    rp.make_report(other, tmp_path / "authors", figures=False)
    return tmp_path / "paper", tmp_path / "authors"


@pytest.fixture()
def compared(two_reports, tmp_path):
    """``(paper, authors, out)``: the two reports compared into ``out``."""
    paper, authors = two_reports
    out = tmp_path / "cmp"
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(out)]) == 0
    return paper, authors, out


def test_compare_puts_each_reports_verdicts_side_by_side(two_reports, tmp_path, capsys):
    paper, authors = two_reports
    out = tmp_path / "cmp"
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(out)]) == 0
    df = pd.read_csv(out / "verdicts.csv")
    assert list(dict.fromkeys(zip(df["label"], df["checkpoint"]))) == [
        ("paper", "final"), ("authors", "final"), ("authors", "best")]
    assert len(df) == 3 * len(CLAIMS) and set(df["scenario"]) == {"sim"}
    ar = df[df["claim"] == "AR_best"].set_index(["label", "checkpoint"])
    # +0.1 AR over SAC-H on every seed, but the other three baselines are not in the sweep
    assert ar.loc[("paper", "final"), "verdict"] == "incomplete"
    assert ar.loc[("authors", "final"), "verdict"] == "incomplete" and ar["not_compared"].to_list() == [3, 3, 3]
    assert ar.loc[("authors", "best"), "verdict"] == "not reproduced"  # swapped: -0.1 on every seed
    assert (ar["contradicts"].to_list(), ar["seeds"].to_list()) == ([0, 0, 1], [3, 3, 3])
    # the cells are the reports' own: every claim's verdict as claims.csv's comparisons give it
    claims = pd.read_csv(paper / "claims.csv")
    for c in CLAIMS:
        got = df[(df["label"] == "paper") & (df["claim"] == c.key)].iloc[0]
        rows = claims[(claims["scenario"] == "sim") & (claims["claim"] == c.key)]
        assert got["supports"] == (rows["verdict"] == "supports").sum(), c.key
        assert got["contradicts"] + got["inconclusive"] + got["supports"] == len(rows), c.key
    md = (out / "verdicts.md").read_text()
    assert "| claim | metric | paper, final (3 seeds) | authors, final (3 seeds) | authors, best (3 seeds) |" in md
    assert ("| HPA-MoEC has the highest AR | AR | **incomplete** ✓1 (3 not compared) | **incomplete** ✓1 (3 not "
            "compared) | **not reproduced** ✗1 (3 not compared) |" in md)
    assert "| each ablation has a lower AR than the full method | AR | not tested | not tested | not tested |" in md
    assert "Test in the HighD" not in md  # no highd rows in these reports


def test_compare_puts_each_methods_metrics_and_paired_differences_side_by_side(compared):
    paper, authors, out = compared
    df = pd.read_csv(out / "metrics.csv")
    ps = pd.read_csv(paper / "per_seed.csv").set_index(["method", "run_seed"])
    ar = lambda m: {s: ps.loc[(m, s), "AR"] for s in range(3)}  # noqa: E731  the final checkpoint's AR per seed
    rows = df[(df["metric"] == "AR") & (df["method"] == "hpa-moec")].set_index(["label", "checkpoint"])
    first = rows.loc[("paper", "final")]
    assert (first["mean"], first["ci_lo"], first["ci_hi"]) == pytest.approx(mean_ci(list(ar("hpa-moec").values())))
    assert first["vs"] != first["vs"] and first["pairs"] == 0  # the reference column: no difference (NaN vs)
    same = rows.loc[("authors", "final")]  # the same runs: a zero difference
    assert (same["delta"], same["delta_lo"], same["delta_hi"], same["pairs"]) == (0.0, 0.0, 0.0, 3)
    best = rows.loc[("authors", "best")]  # HPA-MoEC's best checkpoint is tested as SAC-H's final one
    want = paired_difference(ar("sac-h"), ar("hpa-moec"))
    assert (best["delta"], best["delta_lo"], best["delta_hi"], best["p_paired_t"]) == pytest.approx(
        (want["delta"], want["lo"], want["hi"], want["p"]))
    assert best["vs"] == "paper, final" and best["delta"] == pytest.approx(-0.1, abs=1e-3)
    md = (out / "metrics.md").read_text()
    assert "| method | paper, final | authors, final | authors, best | Δ authors, final | Δ authors, best |" in md
    hpa = next(line for line in md.split("**AR**")[1].splitlines() if line.startswith("| HPA-MoEC |"))
    assert hpa.endswith(f"| -0.100 [{want['lo']:.3f}, {want['hi']:.3f}] (p = {want['p']:.2g}, 3 pairs) |")


def test_compare_reports_every_seeds_pair(compared):
    paper, authors, out = compared
    df = pd.read_csv(out / "pairs.csv")
    ps = pd.read_csv(paper / "per_seed.csv").set_index(["method", "run_seed"])
    ar = df[(df["metric"] == "AR") & (df["method"] == "hpa-moec")].set_index(["run_seed", "label", "checkpoint"])
    assert len(ar) == 3 * 3  # 3 seeds x (paper final, authors final, authors best)
    for seed in range(3):
        mine, theirs = ps.loc[("hpa-moec", seed), "AR"], ps.loc[("sac-h", seed), "AR"]
        first = ar.loc[(seed, "paper", "final")]
        assert first["value"] == pytest.approx(mine) and first["delta"] != first["delta"] and first["vs"] != first["vs"]
        assert ar.loc[(seed, "authors", "final"), "delta"] == 0.0
        best = ar.loc[(seed, "authors", "best")]  # tested as SAC-H's final checkpoint of the same seed
        assert (best["value"], best["delta"]) == pytest.approx((theirs, theirs - mine))
        assert best["vs"] == "paper, final"
    rule = df[df["method"] == "rule"]  # the rule driver has no best checkpoint: its two final columns only
    assert set(zip(rule["label"], rule["checkpoint"])) == {("paper", "final"), ("authors", "final")}
    md = (out / "pairs.md").read_text()
    assert "| method | seed | paper, final | authors, final | authors, best | Δ authors, final | Δ authors, best |" in md
    section = md.split("**AR**")[1]
    row = next(line for line in section.splitlines() if line.startswith("| HPA-MoEC | 1 |"))
    d = ps.loc[("sac-h", 1), "AR"] - ps.loc[("hpa-moec", 1), "AR"]
    assert row.endswith(f"| 0.000 | {d:.3f} |")


def test_a_metric_no_column_has_gets_one_line_not_an_empty_table(two_reports, tmp_path):
    """Runs logged before NL counted completed changes have an empty NL (report.legacy_nl)."""
    for report in two_reports:
        ps = pd.read_csv(report / "per_seed.csv")
        ps.assign(NL=float("nan")).to_csv(report / "per_seed.csv", index=False)
    paper, authors = two_reports
    out = tmp_path / "cmp"
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(out)]) == 0
    for name in ("pairs.md", "metrics.md"):
        md = (out / name).read_text()
        assert "**NL**: no values in any column." in md, name
        assert "**NL**\n" not in md and "**NL crossings**\n" in md, name


def test_compare_heads_the_verdicts_with_the_settings_the_sweeps_differ_in(two_reports, tmp_path, capsys):
    paper, authors = two_reports
    st = json.loads((authors / "settings.json").read_text())  # what the report wrote: its sweep.json
    assert st["sweeps"] == [str(Path(st["sweeps"][0]))] and st["seeds"] == [0, 1, 2] and st["episodes"] == 200
    (authors / "settings.json").write_text(json.dumps({**st, "recipe": "authors", "eval_every": 10000}))
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(tmp_path / "cmp")]) == 0
    md = (tmp_path / "cmp" / "verdicts.md").read_text()
    # the fixture's sweep.json predates --recipe: it counts as the paper recipe without validation
    assert ("The columns' sweeps differ in: recipe: \"paper\" (paper), \"authors\" (authors); eval_every: 0 (paper), "
            "10000 (authors).") in md
    assert "Settings not known" not in md and "note" not in capsys.readouterr().err
    (paper / "settings.json").unlink()  # a report made before settings.json: compared, with a note
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(tmp_path / "cmp2")]) == 0
    assert "paper's report has no settings.json" in capsys.readouterr().err
    assert "Settings not known for paper" in (tmp_path / "cmp2" / "verdicts.md").read_text()


def test_compare_heads_the_verdicts_with_a_methods_other_overrides(two_reports, tmp_path):
    paper, authors = two_reports
    st = json.loads((authors / "settings.json").read_text())
    (authors / "settings.json").write_text(json.dumps({**st, "overrides": {"sac-h": {"learning_rate": "3e-4"}}}))
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(tmp_path / "cmp")]) == 0
    md = (tmp_path / "cmp" / "verdicts.md").read_text()
    assert 'The columns\' sweeps differ in: overrides.sac-h: {} (paper), {"learning_rate": "3e-4"} (authors).' in md


def test_compare_names_a_columns_unfinished_runs(stats_sweep, two_reports, tmp_path, capsys):
    """A report made while a run was unfinished left it out and said so in settings.json; compare
    repeats that under the column's label (stderr and verdicts.md), since its seeds are fewer."""
    paper, _ = two_reports
    runs = tmp_path / "partial_runs"
    shutil.copytree(stats_sweep, runs)
    (runs / "sac-h" / "seed2" / "done.json").unlink()
    rp.make_report(runs, tmp_path / "partial", figures=False)
    assert json.loads((tmp_path / "partial" / "settings.json").read_text())["unfinished"] == [
        "sac-h seed 2 (training, 0 of 100)"]
    capsys.readouterr()
    assert main(["compare", f"paper={paper}", f"partial={tmp_path / 'partial'}", "--out", str(tmp_path / "cmp")]) == 0
    err = capsys.readouterr().err
    assert "hpamoec compare: note: partial: 1 of its sweep's runs are not finished and not in its column " \
           "(sac-h seed 2 (training, 0 of 100); all in" in err and "paper:" not in err
    md = (tmp_path / "cmp" / "verdicts.md").read_text()
    assert "Unfinished runs, partial: 1 of its sweep's runs are not finished" in md
    ar = pd.read_csv(tmp_path / "cmp" / "verdicts.csv").set_index(["label", "claim"]).loc[("partial", "AR_best")]
    assert ar["seeds"] == 2  # SAC-H seed 2 is not paired


@pytest.mark.parametrize("key, value", [("eval_seed", 5), ("episodes", 100), ("env_overrides", {"duration": 40.0})])
def test_reports_of_other_test_episodes_are_not_paired(two_reports, tmp_path, capsys, key, value):
    paper, authors = two_reports
    st = json.loads((authors / "settings.json").read_text())
    (authors / "settings.json").write_text(json.dumps({**st, key: value}))
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(tmp_path / "cmp")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{authors} tested other episodes than {paper} ({key}: " in err, err
    assert err.endswith("their seeds cannot be paired") and not (tmp_path / "cmp").exists()


@pytest.mark.parametrize("argv, needle", [
    (["paper"], "expected LABEL=REPORT_DIR"),
    (["=x"], "expected LABEL=REPORT_DIR"),
    (["a={paper}", "a={authors}"], "label 'a' is given twice"),
    (["a={paper}", "b={paper}"], "is given twice ('a' and 'b')"),
    (["a={tmp}/nothing"], "claims.csv does not exist; make it with `hpamoec report"),
])
def test_bad_input_is_one_line(two_reports, tmp_path, capsys, argv, needle):
    paper, authors = two_reports
    argv = [a.format(paper=paper, authors=authors, tmp=tmp_path) for a in argv]
    assert main(["compare", *argv, "--out", str(tmp_path / "cmp")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and needle in err, err
    assert not (tmp_path / "cmp").exists()


def test_a_damaged_claims_csv_is_refused_naming_it(two_reports, tmp_path, capsys):
    paper, _ = two_reports
    df = pd.read_csv(paper / "claims.csv")
    df.loc[0, "verdict"] = "maybe"
    df.to_csv(paper / "claims.csv", index=False)
    assert main(["compare", f"p={paper}", "--out", str(tmp_path / "cmp")]) == 2
    err = capsys.readouterr().err
    assert f"{paper / 'claims.csv'}: verdict 'maybe' is none of supports, contradicts, inconclusive" in err
    df.drop(columns=["seeds"]).to_csv(paper / "claims.csv", index=False)
    assert main(["compare", f"p={paper}", "--out", str(tmp_path / "cmp")]) == 2
    assert "has no column 'seeds'" in capsys.readouterr().err


def test_a_missing_per_seed_csv_is_refused_before_anything_is_written(two_reports, tmp_path, capsys):
    paper, _ = two_reports
    (paper / "per_seed.csv").unlink()
    assert main(["compare", f"p={paper}", "--out", str(tmp_path / "cmp")]) == 2
    assert f"{paper / 'per_seed.csv'} does not exist" in capsys.readouterr().err
    assert not (tmp_path / "cmp").exists()


def test_reports_of_one_method_are_compared_seed_by_seed_with_no_claims(stats_sweep, tmp_path, capsys):
    """A sweep of HPA-MoEC alone (the size check's shape) has no claim to test: its report still
    writes claims.csv (the header, no rows), and `compare` of two such reports has no verdict table
    and pairs the metrics seed by seed. ``big`` is ``small`` with AR 0.05 higher."""
    small, big = tmp_path / "small", tmp_path / "big"
    for d, shift in ((small, 0.0), (big, 0.05)):
        shutil.copytree(stats_sweep / "hpa-moec", d / "hpa-moec")
        s = json.loads((stats_sweep / "sweep.json").read_text())
        (d / "sweep.json").write_text(json.dumps({**s, "methods": ["hpa-moec"]}))
        for seed in range(3):
            p = d / "hpa-moec" / f"seed{seed}" / "eval" / "sim.csv"
            df = pd.read_csv(p)
            df.assign(AR=df["AR"] + shift).to_csv(p, index=False)
        rp.make_report(d, tmp_path / f"rep_{d.name}", figures=False)
    claims = pd.read_csv(tmp_path / "rep_small" / "claims.csv")
    assert claims.empty and list(claims.columns)[:3] == ["scenario", "claim", "metric"]
    out = tmp_path / "cmp"
    assert main(["compare", f"cpu={tmp_path / 'rep_small'}", f"paper={tmp_path / 'rep_big'}", "--out", str(out)]) == 0
    assert pd.read_csv(out / "verdicts.csv").empty  # no claim had anything to compare
    md = (out / "verdicts.md").read_text()
    assert "**Test with rule-based SVs" not in md and "No claim could be tested in these reports" in md
    pairs = pd.read_csv(out / "pairs.csv")
    ar = pairs[(pairs["metric"] == "AR") & (pairs["label"] == "paper")].set_index("run_seed")
    assert ar["delta"].to_list() == pytest.approx([0.05, 0.05, 0.05])


@pytest.mark.parametrize("metric, value, needle", [
    ("AR", float("nan"), "line 2: column 'AR' is empty (truncated?)"),
    ("VS", float("inf"), "line 2: column 'VS' = inf is not finite"),
    ("AR", 7.0, "line 2: column 'AR' = 7.0 is outside [0, 1] (R_base mapped onto [0, 1])"),
    ("NL_crossings", float("nan"), "line 2: column 'NL_crossings' is empty (truncated?)"),
])
def test_a_per_seed_csv_with_a_value_not_measured_is_refused(two_reports, tmp_path, capsys, metric, value, needle):
    """A method's row must hold a measured number within its range for every metric: NaN in AR was
    left out of the pairs silently. NL alone may be empty (not measured before NL_crossings)."""
    paper, authors = two_reports
    df = pd.read_csv(paper / "per_seed.csv")
    assert df["NL"].isna().all()  # the fixture's evaluation CSVs are from before NL_crossings: NL empty, allowed
    df.loc[0, metric] = value
    df.to_csv(paper / "per_seed.csv", index=False)
    assert main(["compare", f"paper={paper}", f"authors={authors}", "--out", str(tmp_path / "cmp")]) == 2
    one_line_error(capsys, str(paper / "per_seed.csv"), needle, "make it again with `hpamoec report")
    assert not (tmp_path / "cmp").exists()
