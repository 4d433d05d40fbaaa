"""`hpamoec status`: each run of a sweep folder finished, testing, training or pending, from its files."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from hpamoec.cli import main
from hpamoec.experiments.runs import is_finished, load_settings

from _sweeps import write_eval_csv


def _sweep(out: Path) -> Path:
    """hpa-moec seeds 0-2 and the rule driver, 100 transitions, a milestone at 20 of 10 episodes:
    seed 0 finished, seed 1 trained without its milestone, seed 2 at 64 transitions, rule untouched."""
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"methods": ["hpa-moec", "rule"], "seeds": [0, 1, 2], "steps": 100,
                                                "episodes": 20, "eval_at": [20], "eval_at_episodes": 10,
                                                "scenarios": ["sim"], "eval_every": 0}))
    ones = np.ones(20)
    for seed in (0, 1):
        run = out / "hpa-moec" / f"seed{seed}"
        write_eval_csv(run / "eval" / "sim.csv", "hpa-moec", 20, ones, 0 * ones)
        (run / "done.json").write_text(json.dumps({"num_timesteps": 100}))
    write_eval_csv(out / "hpa-moec" / "seed0" / "eval" / "steps" / "sim_00000020.csv", "hpa-moec", 10, ones[:10],
                   0 * ones[:10])
    training = out / "hpa-moec" / "seed2"
    training.mkdir(parents=True)
    (training / "progress.csv").write_text("step,objective/AR\n32,0.5\n64,0.6\n")
    old = time.time() - 3 * 3600  # seed 1 stopped three hours ago
    for p in (out / "hpa-moec" / "seed1").rglob("*"):
        os.utime(p, (old, old))
    (out / "rule" / "seed0").mkdir(parents=True)  # a claimed run folder (marker and lock only): nothing written yet
    (out / "rule" / "seed0" / ".hpamoec-run").write_text("{}")
    (out / "rule" / "seed0" / ".hpamoec.lock").write_text("")
    return out


def test_status_names_each_runs_state_and_missing_tests(tmp_path, capsys):
    out = _sweep(tmp_path / "s")
    assert main(["status", str(out), "--json"]) == 0
    rows = {(r["method"], r["seed"]): r for r in json.loads(capsys.readouterr().out)["runs"]}
    assert list(rows) == [("hpa-moec", 0), ("hpa-moec", 1), ("hpa-moec", 2), ("rule", 0)]
    got = {k: (r["state"], r["steps"], r["missing"]) for k, r in rows.items()}
    assert got == {("hpa-moec", 0): ("finished", 100, []), ("hpa-moec", 1): ("testing", 100, ["sim@20"]),
                   ("hpa-moec", 2): ("training", 64, []), ("rule", 0): ("pending", None, ["sim"])}
    assert time.time() - rows[("hpa-moec", 1)]["last_written"] > 2.9 * 3600 and rows[("rule", 0)]["last_written"] is None
    settings = load_settings(out)  # the same finished-ness as the sweep's own (what it skips, export copies)
    assert [k for k in rows if is_finished(out / k[0] / f"seed{k[1]}", k[0], settings)] == [("hpa-moec", 0)]
    assert main(["status", str(out)]) == 0
    table = capsys.readouterr().out
    stopped = next(line for line in table.splitlines() if line.startswith("| hpa-moec | 1 |"))
    assert stopped.startswith("| hpa-moec | 1 | testing | 100 / 100 | 3h00m") and stopped.endswith(" ago | sim@20 |")
    assert "| hpa-moec | 2 | training | 64 / 100 | " in table and "| rule | 0 | pending |  | – | sim |" in table
    assert table.strip().splitlines()[-1] == f"sweep {out}: 4 runs: 1 finished, 1 testing, 1 training, 1 pending"


def test_a_test_csv_without_its_json_summary_is_not_finished(tmp_path, capsys):
    # evaluate writes the CSV, then the JSON: a kill between the two must not count as tested
    out = _sweep(tmp_path / "s")
    (out / "hpa-moec" / "seed0" / "eval" / "sim.json").unlink()
    assert main(["status", str(out), "--json"]) == 0
    rows = {(r["method"], r["seed"]): r for r in json.loads(capsys.readouterr().out)["runs"]}
    assert (rows[("hpa-moec", 0)]["state"], rows[("hpa-moec", 0)]["missing"]) == ("testing", ["sim"])
    assert not is_finished(out / "hpa-moec" / "seed0", "hpa-moec", load_settings(out))


def test_status_of_a_folder_without_sweep_json_is_one_line(tmp_path, capsys):
    assert main(["status", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "has no sweep.json (not a sweep folder made by `hpamoec sweep`)" in err
