"""`hpamoec report` validates what it reads: numeric columns, physical ranges, whole
rows; every refusal is one line naming the file, the line and the column, with the rule."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from _cli import one_line_error
from hpamoec.cli import main
from hpamoec.experiments import report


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


def test_report_refuses_shares_outside_0_1(rule_sweep, tmp_path, capsys):
    sweep = tmp_path / "s"
    shutil.copytree(rule_sweep, sweep)
    csv = sweep / "rule" / "seed0" / "eval" / "sim.csv"
    csv.write_text(pd.read_csv(csv).assign(collision=[0, 2]).to_csv(index=False))
    assert main(["report", str(sweep), "--no-figures"]) == 2
    one_line_error(capsys, str(csv), "line 3: column 'collision' = 2", "outside [0, 1] (a share)")


EPISODES = "step,return_base,collision,offroad,CR_episode\n5,1.5,0,0,0\n10,2.0,1,0,100\n15,2.5,0,0,0\n"
PROGRESS = ("step,train/sigma2_e,train/sigma2_e_o0,train/sigma2_e_o1,train/sigma2_e_o2,train/varsigma,"
            "train/explore_share\n8,0.1,0.1,0.1,0.1,1.0,0.5\n16,0.05,0.05,0.05,0.05,0.5,0.25\n")


@pytest.mark.parametrize("text, needle", [
    (EPISODES[:-9], "ends mid-line (truncated"),
    (EPISODES.split("\n")[0] + "\n", "holds no episode rows (truncated?)"),
    (EPISODES + "20,3.0\n", "line 5: column 'collision' is empty (truncated?)"),
    (EPISODES.replace("10,2.0", "10,abc"), "line 3: column 'return_base' = abc is not a number"),
])
def test_damaged_episodes_csv_is_refused(tmp_path, text, needle):
    run = tmp_path / "seed0"
    run.mkdir()
    (run / "episodes.csv").write_text(text)
    with pytest.raises(ValueError) as exc:
        report._training_curves({0: run})
    assert str(run / "episodes.csv") in str(exc.value) and needle in str(exc.value)
    (run / "episodes.csv").write_text(EPISODES)
    assert len(report._training_curves({0: run})["reward"]) == 1  # intact: one curve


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
