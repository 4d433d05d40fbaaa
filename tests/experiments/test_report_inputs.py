"""`hpamoec report` validates what it reads: numeric columns, physical ranges, whole
rows; every refusal is one line naming the file, the line and the column, with the rule."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from _cli import one_line_error
from hpamoec.cli import main
from hpamoec.experiments import report
from hpamoec.experiments.report.figures import training_curves


@pytest.mark.parametrize("value, needle", [
    ("1e300", "line 2: column 'AS' = 1e+300 is outside [-100, 100] (a signed speed in m/s)"),
    ("-150", "line 2: column 'AS' = -150.0 is outside [-100, 100] (a signed speed in m/s)"),
    ("abc", "line 2: column 'AS' = abc is not a number"),
    ("inf", "line 2: column 'AS' = inf is not finite"),
])
def test_report_refuses_impossible_eval_cells(rule_sweep, tmp_path, capsys, value, needle):
    sweep = tmp_path / "s"
    shutil.copytree(rule_sweep, sweep)
    csv = sweep / "rule" / "seed0" / "eval" / "sim.csv"
    df = pd.read_csv(csv).astype({"AS": object})
    df.loc[0, "AS"] = value
    csv.write_text(df.to_csv(index=False))
    assert main(["report", str(sweep), "--no-figures"]) == 2
    one_line_error(capsys, str(csv), needle)
    assert not (sweep / "report").exists()


@pytest.mark.parametrize("column, values, needle", [
    ("collision", [0, 2], "line 3: column 'collision' = 2 is outside [0, 1] (a flag)"),
    ("collision", [0.5, 0], "line 2: column 'collision' = 0.5 is neither 0 nor 1 (a flag"),
    ("offroad", [0, 0.25], "line 3: column 'offroad' = 0.25 is neither 0 nor 1 (a flag"),
])
def test_report_refuses_flags_other_than_0_or_1(rule_sweep, tmp_path, capsys, column, values, needle):
    sweep = tmp_path / "s"
    shutil.copytree(rule_sweep, sweep)
    csv = sweep / "rule" / "seed0" / "eval" / "sim.csv"
    csv.write_text(pd.read_csv(csv).assign(**{column: values}).to_csv(index=False))
    assert main(["report", str(sweep), "--no-figures"]) == 2
    one_line_error(capsys, str(csv), needle)
    assert not (sweep / "report").exists()


EPISODES = "step,return_base,collision,offroad,CR_episode\n5,1.5,0,0,0\n10,2.0,1,0,100\n15,2.5,0,0,0\n"
PROGRESS = ("step,train/sigma2_e,train/sigma2_e_o0,train/sigma2_e_o1,train/sigma2_e_o2,train/varsigma,"
            "train/explore_share\n8,0.1,0.1,0.1,0.1,1.0,0.5\n16,0.05,0.05,0.05,0.05,0.5,0.25\n")


@pytest.mark.parametrize("text, needle", [
    (EPISODES[:-9], "ends mid-line (truncated"),
    (EPISODES.split("\n")[0] + "\n", "holds no episode rows (truncated?)"),
    (EPISODES + "20,3.0\n", "line 5: column 'collision' is empty (truncated?)"),
    (EPISODES.replace("10,2.0", "10,abc"), "line 3: column 'return_base' = abc is not a number"),
    # an edited or damaged file: every metric in its range, the columns read present, rows in step order
    (EPISODES.replace("CR_episode\n", "CR_episode,AR\n").replace(",0\n", ",0,0.5\n").replace(",100\n", ",100,7\n"),
     "line 3: column 'AR' = 7.0 is outside [0, 1] (R_base mapped onto [0, 1])"),
    ("step,collision,offroad,CR_episode\n5,0,0,0\n", "lacks the column(s) ['return_base']"),
    ("step,return_base\n5,1.5\n", "lacks both 'collision' and 'CR_episode'"),
    ("step,return_base,collision\n15,2.5,0\n10,2.0,1\n5,1.5,0\n",
     "line 3: column 'step' = 10 is below the row before it (15); steps must not decrease"),
])
def test_damaged_episodes_csv_is_refused(tmp_path, text, needle):
    run = tmp_path / "seed0"
    run.mkdir()
    (run / "episodes.csv").write_text(text)
    with pytest.raises(ValueError) as exc:
        training_curves({0: run})
    assert str(run / "episodes.csv") in str(exc.value) and needle in str(exc.value)
    (run / "episodes.csv").write_text(EPISODES)
    assert len(training_curves({0: run})["reward"]) == 1  # intact: one curve


@pytest.mark.parametrize("text, needle", [
    (PROGRESS[:-12], "ends mid-line (truncated"),
    (PROGRESS.replace("16,0.05,0.05", "16,0.0.5,0.05"), "line 3: column 'train/sigma2_e' = 0.0.5 is not a number"),
    (PROGRESS.replace(",0.25\n", ",1.5\n"), "line 3: column 'train/explore_share' = 1.5 is outside [0, 1]"),
    (PROGRESS.replace("16,", ",", 1), "line 3: column 'step' is empty"),
])
def test_damaged_progress_csv_is_refused(tmp_path, text, needle):
    run = tmp_path / "seed0"
    run.mkdir()
    (run / "progress.csv").write_text(text)
    with pytest.raises(ValueError) as exc:
        report.figure_exploration({0: run}, tmp_path / "fig.png", threshold=0.01)
    assert str(run / "progress.csv") in str(exc.value) and needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_report_refuses_a_damaged_episodes_csv_of_a_sweep(stats_sweep, capsys):
    """Through the CLI: rows in reverse step order, then a dropped return_base column, then AR = 7;
    each one line naming the file, nothing written; the intact file reports."""
    csv = stats_sweep / "sac-h" / "seed1" / "episodes.csv"
    intact = pd.read_csv(csv)
    for df, needle in ((intact.iloc[::-1], "line 3: column 'step' = 20 is below the row before it (30)"),
                       (intact.drop(columns=["return_base"]), "lacks the column(s) ['return_base']"),
                       (intact.assign(AR=[0.5, 7.0, 0.5]), "line 3: column 'AR' = 7.0 is outside [0, 1]")):
        csv.write_text(df.to_csv(index=False))
        assert main(["report", str(stats_sweep), "--no-figures"]) == 2
        one_line_error(capsys, str(csv), needle)
        assert not (stats_sweep / "report").exists()
    csv.write_text(intact.assign(AR=[0.5, 1.0, 0.0]).to_csv(index=False))
    assert main(["report", str(stats_sweep), "--no-figures"]) == 0


def test_progress_csv_rows_out_of_step_order_are_refused(tmp_path):
    run = tmp_path / "seed0"
    run.mkdir()
    lines = PROGRESS.splitlines()
    (run / "progress.csv").write_text("\n".join([lines[0], lines[2], lines[1]]) + "\n")
    with pytest.raises(ValueError, match=r"progress.csv line 3: column 'step' = 8 is below the row before it \(16\)"):
        report.read_progress(run / "progress.csv")


def test_eval_csv_from_before_nl_crossings_is_read_as_crossings(tmp_path):
    """An eval CSV without NL_crossings (written when NL counted boundary crossings) gives its NL
    to NL_crossings and leaves the completed-change count NL unmeasured (NaN), never guessed."""
    import math

    from hpamoec.experiments.report import read_eval_csv

    head = "method,seed,episode,AR,AS,NL,VS,VA,CR_step,CR_episode,collision,offroad,steps,duration\n"
    old = tmp_path / "old.csv"
    old.write_text(head + "rule,7,0,0.9,10,3,0,0.1,0,0,0,0,200,200\nrule,8,1,0.9,10,5,0,0.1,0,0,0,0,200,200\n")
    df = read_eval_csv(old)
    assert df["NL_crossings"].tolist() == [3, 5] and all(math.isnan(v) for v in df["NL"])
    new = tmp_path / "new.csv"
    new.write_text(head.replace("NL,", "NL,NL_crossings,") + "rule,7,0,0.9,10,1,3,0,0.1,0,0,0,0,200,200\n")
    df = read_eval_csv(new)
    assert df["NL"].tolist() == [1] and df["NL_crossings"].tolist() == [3]


def test_report_checks_every_lane_change_signal_the_env_counts():
    from hpamoec.envs.actions import LANE_EVENTS
    from hpamoec.experiments.report import LANE_EVENT_KEYS, PROGRESS_RANGES

    assert LANE_EVENT_KEYS == LANE_EVENTS
    assert all(f"lane/{k}" in PROGRESS_RANGES for k in LANE_EVENTS)
