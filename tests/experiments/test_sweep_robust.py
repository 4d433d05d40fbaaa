"""Issue 13 items 5 and 7 for `hpamoec sweep` and `hpamoec report`: nonsense counts refused,
damaged evaluation files named (the report refuses them rather than averaging what is left), and
a failed run re-run in place with changed settings (`--retry-failed`) while finished runs keep
their settings check. Tiny settings (16 transitions, B = 2, 5 s episodes, 2 test episodes).
"""

from __future__ import annotations

import json

import pandas as pd
import pytest

from _cli import TINY_SWEEP as TINY
from _cli import diverging, one_line_error
from hpamoec.cli import main


@pytest.mark.parametrize("argv, needles", [
    (["--workers", "-2"], ["--workers must be >= 1", "-2"]),
    (["--eval-num-envs", "0"], ["--eval-num-envs must be >= 1", "got 0"]),
    (["--checkpoint-every", "-1"], ["--checkpoint-every must be >= 0"]),
    (["--torch-threads", "-1"], ["--torch-threads -1"]),
    (["--device", "nope"], ["--device 'nope'"]),
])
def test_sweep_refuses_nonsense_counts(tmp_path, capsys, argv, needles):
    assert main(["sweep", "--methods", "rule", "--steps", "1", "--out", str(tmp_path / "s"), *argv]) == 2
    one_line_error(capsys, *needles)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("methods", ["dqn", "rule"])
@pytest.mark.parametrize("env_set, needles", [
    ("sim.bogus=1", ["config key 'sim'", "unknown config key 'bogus' for SimConfig"]),
    ("sim.sv_initial_speed_range=[9,1]", ["config key 'sim'", "sv_initial_speed_range", "[9, 1]"]),
])
def test_sweep_refuses_a_bad_sim_key_before_writing_anything(tmp_path, capsys, methods, env_set, needles):
    """The simulator's own keys (env config ``sim``) are checked at the start, like every other
    key, not first in a worker after sweep.json has been written (which then needed --retry-failed)."""
    assert main(["sweep", "--methods", methods, "--steps", "1", "--out", str(tmp_path / "s"),
                 "--env-set", env_set]) == 2
    one_line_error(capsys, *needles)
    assert not (tmp_path / "s").exists()


def test_sweep_refuses_a_foreign_folder(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    assert main(["sweep", "--methods", "rule", "--steps", "1", "--out", str(mine)]) == 2
    one_line_error(capsys, str(mine), "not a sweep folder", "notes.txt")
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("damage, needle", [
    ("truncated", "holds 1 rows, expected 2 episodes"),
    ("empty", "is empty"),
    ("header only", "holds 0 rows, expected 2 episodes"),
    ("no metric", "lacks the column(s) ['AR']"),
    ("binary", "is damaged: not UTF-8 text"),
    ("empty cell", "line 3: column 'AS' is empty"),
])
def test_report_refuses_a_damaged_eval_csv_naming_it(rule_sweep, tmp_path, capsys, damage, needle):
    import shutil

    sweep = tmp_path / "s"
    shutil.copytree(rule_sweep, sweep)
    csv = sweep / "rule" / "seed0" / "eval" / "sim.csv"
    assert main(["report", str(sweep), "--no-figures"]) == 0  # intact: fine
    capsys.readouterr()
    lines = csv.read_text().splitlines()
    text = {"truncated": "\n".join(lines[:2]) + "\n", "empty": "", "header only": lines[0] + "\n",
            "no metric": pd.read_csv(csv).drop(columns=["AR"]).to_csv(index=False),
            "empty cell": pd.read_csv(csv).assign(AS=[1.0, None]).to_csv(index=False)}.get(damage)
    if damage == "binary":
        csv.write_bytes(b"\xff\xfe\x00\x81" * 64)
    else:
        csv.write_text(text)
    assert main(["report", str(sweep), "--no-figures"]) == 2
    one_line_error(capsys, str(csv), needle)


def test_retry_failed_reruns_a_failed_run_with_changed_settings(tmp_path, capsys):
    """A run that fails in its worker (training diverges at its first update, which only the
    update sees: check_finite stops it; _cli.diverging) is fixed by a corrected --set: refused as
    'other settings' without --retry-failed, re-run from scratch with it; once finished, its
    settings are checked again even with --retry-failed."""
    out = tmp_path / "s"
    base = ["sweep", "--methods", "hpa-moec", "--seeds", "0", "--steps", "16", "--out", str(out), *diverging(TINY)]
    assert main([*base, "--set", "init_scale=10"]) == 1  # the worker fails: non-finite critic loss
    err = capsys.readouterr().err
    assert "1 of 1 runs failed" in err and "--retry-failed" in err
    run = out / "hpa-moec" / "seed0"
    assert "non-finite critic loss" in (run / "train.log").read_text() and not (run / "done.json").exists()
    assert main([*base, "--set", "init_scale=0.1"]) == 2
    one_line_error(capsys, "holds a sweep with other settings", "init_scale", "--retry-failed")
    assert main([*base, "--set", "init_scale=0.1", "--retry-failed"]) == 0
    assert "hpa-moec/seed0 starts over with the new settings" in capsys.readouterr().out
    assert json.loads((run / "done.json").read_text())["how"] == "trained"
    assert json.loads((run / "config.json").read_text())["agent"]["init_scale"] == 0.1
    assert (run / "eval" / "sim.csv").exists()
    # finished: another change is refused, --retry-failed or not
    for extra in ([], ["--retry-failed"]):
        assert main([*base, "--set", "init_scale=0.2", *extra]) == 2
        one_line_error(capsys, "other settings" if not extra else "finished under its settings", "init_scale")
    assert main([*base, "--set", "init_scale=0.1"]) == 0  # the same settings: skipped
    assert "1 of 1 runs already finished" in capsys.readouterr().out


def test_retry_failed_with_a_changed_set_of_one_method_and_env(tmp_path, capsys):
    """Per-method --set and --env-set changed together: only that method's runs count; the run
    restarts with both (the new log interval from step 0, the new env key in its config)."""
    out = tmp_path / "s"
    base = ["sweep", "--methods", "hpa-moec", "--seeds", "0", "--steps", "16", "--out", str(out), *diverging(TINY)]
    assert main([*base, "--set", "log_interval=8", "--set", "init_scale=10"]) == 1
    capsys.readouterr()
    assert main([*base, "--set", "log_interval=4", "--env-set", "sim.lane_change_share=1"]) == 2
    one_line_error(capsys, "holds a sweep with other settings", "env_overrides", "--set for hpa-moec", "--retry-failed")
    assert main([*base, "--set", "log_interval=4", "--env-set", "sim.lane_change_share=1", "--retry-failed"]) == 0
    prog = pd.read_csv(out / "hpa-moec" / "seed0" / "progress.csv")
    assert list(prog["step"]) == [4, 8, 12, 16]  # the new log interval, from step 0
    assert json.loads((out / "sweep.json").read_text())["env_overrides"]["sim"]["lane_change_share"] == 1
    config = json.loads((out / "hpa-moec" / "seed0" / "config.json").read_text())
    assert config["env_config"]["sim"]["lane_change_share"] == 1 and config["agent"]["init_scale"] == 0.1


@pytest.mark.parametrize("argv, threads", [([], 1), (["--torch-threads", "3"], 3)])
def test_sweep_workers_get_one_thread_unless_told(tmp_path, monkeypatch, argv, threads):
    """One torch/OpenMP thread per worker by default, however many cores (cores // workers made
    two 2-thread sweeps on 2 cores train 7x slower, docs/performance.md)."""
    import hpamoec.experiments.pool as pool

    monkeypatch.setattr(pool.os, "cpu_count", lambda: 8)
    launched: list[str | None] = []
    real = pool.launch

    def spy(cmd, logs, n, *rest, **kw):
        launched.append(n)
        return real(cmd, logs, n, *rest, **kw)

    monkeypatch.setattr(pool, "launch", spy)
    out = tmp_path / "s"
    assert main(["sweep", "--methods", "rule", "--steps", "1", "--out", str(out), "--episodes", "2",
                 "--env-set", "duration=5", "--eval-num-envs", "2", "--workers", "1", *argv]) == 0
    assert json.loads((out / "sweep.json").read_text())["torch_threads"] == threads
    assert launched == [threads]


def test_worker_progress_bars_redraw_at_most_every_30_s(tmp_path, monkeypatch):
    """A worker's tqdm bars go to its train.log; at tqdm's default (0.1 s) they made 0.5-1 MB of
    redraws per 200,000-transition run. launch sets TQDM_MININTERVAL unless the user has."""
    import sys

    from hpamoec.experiments.pool import LOG_PROGRESS_SECONDS, launch

    code = "from tqdm.auto import tqdm; print('mininterval', tqdm(total=1, disable=False).mininterval)"
    log = tmp_path / "train.log"
    monkeypatch.delenv("TQDM_MININTERVAL", raising=False)
    assert launch([sys.executable, "-c", code], str(log), 1) == 0
    assert f"mininterval {float(LOG_PROGRESS_SECONDS)}" in log.read_text() and LOG_PROGRESS_SECONDS == 30
    monkeypatch.setenv("TQDM_MININTERVAL", "2")
    assert launch([sys.executable, "-c", code], str(log), 1) == 0
    assert "mininterval 2.0" in log.read_text()  # the user's own setting wins
