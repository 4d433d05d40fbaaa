"""A tiny training run with the authors' exploration items on (docs/paper-notes.md "Training
recipes" R7, R8): it runs, config.json records them, progress.csv has the gate's signal, evaluate reads the run, and a --set of
a threshold whose option is off is said."""

from __future__ import annotations

import csv
import json

from hpamoec.cli import main
from test_run_folder_truth import TRAIN

AUTHORS = ["--set", "exploration=authors-gate", "--set", "test_option=least-uncertain", "--set", "gate_threshold=0.05",
           "--set", "test_threshold=0.2", "--set", "schedule=linear", "--set", "epsilon_start=0.5",
           "--set", "epsilon_end=0.01", "--set", "noise_std_start=0.2", "--set", "noise_std_end=0.001"]


def test_a_run_with_the_authors_items_records_them(tmp_path, capsys):
    run = tmp_path / "r"
    assert main([*TRAIN, *AUTHORS, "--steps", "32", "--out", str(run)]) == 0
    err = capsys.readouterr().err  # TINY_SET's num_candidates is unread under the gate; the gate's fields are read
    assert "never reads num_candidates" in err and not any(f in err for f in ("threshold", "epsilon", "noise_std"))
    agent = json.loads((run / "config.json").read_text())["agent"]
    assert (agent["exploration"], agent["test_option"], agent["gate_threshold"], agent["test_threshold"]) == \
        ("authors-gate", "least-uncertain", 0.05, 0.2)
    assert (agent["epsilon_start"], agent["epsilon_end"], agent["schedule"]) == (0.5, 0.01, "linear")
    with open(run / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    shares = [float(r["train/gate_uncertain_share"]) for r in rows if r.get("train/gate_uncertain_share")]
    assert shares and all(0.0 <= s <= 1.0 for s in shares)
    assert main(["evaluate", str(run), "--episodes", "1", "--num-envs", "1", "--device", "cpu"]) == 0


def test_a_threshold_whose_option_is_off_is_said(tmp_path, capsys):
    assert main([*TRAIN, "--set", "test_threshold=0.2", "--steps", "16", "--out", str(tmp_path / "r")]) == 0
    assert "test_threshold (read only with test_option='least-uncertain')" in capsys.readouterr().err
