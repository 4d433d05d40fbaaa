"""A sweep with validation tests both checkpoints (final and best) and reports both; its validation
cadence is part of the folder's identity (docs/experiments.md, "Validation and the best checkpoint")."""

from __future__ import annotations

import json

from _cli import TINY_SWEEP, one_line_error
from hpamoec.cli import main


def test_sweep_tests_final_and_best_and_the_report_has_both(tmp_path, capsys):
    out = tmp_path / "sw"
    args = ["sweep", "--methods", "hpa-moec,rule", "--seeds", "0", "--steps", "48", "--preset", "cpu",
            "--recipe", "authors", "--eval-every", "24", "--val-episodes", "2", *TINY_SWEEP, "--out", str(out)]
    assert main(args) == 0, capsys.readouterr().err
    settings = json.loads((out / "sweep.json").read_text())
    assert (settings["recipe"], settings["eval_every"], settings["val_episodes"]) == ("authors", 24, 2)
    run = out / "hpa-moec" / "seed0"
    assert json.loads((run / "eval" / "sim_best.json").read_text())["checkpoint"] == "checkpoints/best.pt"
    assert json.loads((run / "eval" / "sim.json").read_text())["checkpoint"] == "checkpoints/latest.pt"
    assert not (out / "rule" / "seed0" / "eval" / "sim_best.csv").exists()  # nothing trained, nothing to select
    config = json.loads((run / "config.json").read_text())
    assert config["agent"]["recipe"] == "authors" and config["agent"]["critic_lr"] == 1e-4
    assert main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0
    assert "best validation checkpoint" in (tmp_path / "rep" / "table_sim_best_comparison.md").read_text()
    capsys.readouterr()
    # another cadence is another sweep: refused in one line, nothing changed
    assert main([*args[:-2], "--eval-every", "0", "--out", str(out)]) == 2
    one_line_error(capsys, "eval_every: 24 in the folder vs 0 now")


def test_bad_validation_flags_are_refused_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["train", "--algo", "hpa-moec", "--steps", "16", "--eval-every", "-1", "--out", str(out)]) == 2
    one_line_error(capsys, "--eval-every -1", "[0, 1000000000000]")
    assert main(["sweep", "--methods", "hpa-moec", "--seeds", "0", "--steps", "16", *TINY_SWEEP, "--val-episodes", "0",
                 "--out", str(out)]) == 2
    one_line_error(capsys, "--val-episodes 0", "[1, 10000]")
    assert not out.exists()
