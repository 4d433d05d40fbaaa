"""What every `hpamoec` command shares: help without heavy imports, one thread rule, progress
into a log file (utils/progress.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import hpamoec.bench
from hpamoec import cli
from hpamoec.utils.progress import ProgressLines, is_progress_line, progress_bar

SRC = str(Path(__file__).resolve().parents[2] / "src")
HEAVY = ("torch", "stable_baselines3", "highway_env", "numba", "matplotlib", "pandas")


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1",
            **extra}


def test_help_imports_no_model_library():
    """`hpamoec --help` and each command's `--help` (in this order, in one process) load none of the
    heavy libraries: the parser imports only the named command's module, whose add_arguments
    imports no torch. (bench's own benchmarks time torch, so `bench update --help` may.)"""
    code = f"""
import json, sys
from hpamoec.cli import COMMANDS, main
seen = {{}}
for argv in [["--help"]] + [[c, "--help"] for c in COMMANDS]:
    try:
        main(argv)
    except SystemExit:
        pass
    seen[" ".join(argv)] = [m for m in {HEAVY!r} if m in sys.modules]
print(json.dumps(seen), file=sys.stderr)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120)
    assert res.returncode == 0, res.stderr
    seen = json.loads(res.stderr.strip().splitlines()[-1])
    assert set(seen) == {"--help", *(f"{c} --help" for c in cli.COMMANDS)}
    assert all(mods == [] for mods in seen.values()), seen
    assert "Hybrid-action" in res.stdout and "benchmarks: sim, env, update, train" in res.stdout


def _help(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit):
        cli.main([*argv, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_one_preset_default_and_the_help_says_the_cost_and_the_rounding(capsys):
    """train, sweep and front default to the cpu preset (paper: hours per run on a CPU), and
    their --help says what the other preset costs and that --steps rounds up to whole vector steps."""
    required = {"train": [], "sweep": ["--steps", "8", "--out", "x"], "front": ["--out", "x"]}
    for cmd, rest in required.items():
        assert cli.build_parser([cmd]).parse_args([cmd, *rest]).preset == "cpu", cmd
        text = _help([cmd], capsys)
        assert "(default: cpu)" in text and "8 hours per 200,000-transition run" in text, cmd
        assert "rounded up to a multiple of --num-envs (3000 with 16 roads gives 3008)" in text, cmd


def test_help_text_without_stale_lines(capsys):
    top = _help([], capsys)
    assert "benchmarks: sim, env, update, train" in top and "validate them (info)" in top
    assert "issue" not in _help(["front"], capsys)
    train = _help(["train"], capsys)
    assert "print(field_docs" not in train and "docs/agent.md" in train and "docs/baselines.md" in train


# argv of each command up to its options: (argv, the module whose run() the command calls)
COMMANDS = {
    "train": (["train"], "hpamoec.experiments.train"),
    "evaluate": (["evaluate"], "hpamoec.experiments.evaluate"),
    "sweep": (["sweep", "--steps", "8", "--out", "x"], "hpamoec.experiments.sweep"),
    "front": (["front", "--out", "x"], "hpamoec.experiments.front"),
    "render": (["render"], "hpamoec.experiments.render"),
    "diagnose": (["diagnose", "runs", "--what", "options", "--out", "x.csv"], "hpamoec.experiments.diagnose"),
    "bench update": (["bench", "update"], "hpamoec.bench"),
    "bench train": (["bench", "train"], "hpamoec.bench"),
    "bench predict": (["bench", "predict"], "hpamoec.bench"),
}
WITHOUT_A_MODEL = {  # no --torch-threads: they run at the default
    "report": (["report", "runs"], "hpamoec.experiments.report"),
    "compare": (["compare", "a=rep", "--out", "x"], "hpamoec.experiments.compare"),
    "export": (["export", "runs", "dest"], "hpamoec.experiments.export"),
    "status": (["status", "runs"], "hpamoec.experiments.status"),
    "highd": (["highd"], "hpamoec.data.cli"),
}


@pytest.fixture
def threads_seen(monkeypatch):
    """Replace every command's run() by one that records torch's thread count; restore torch's."""
    import importlib

    before = torch.get_num_threads()
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(key, os.environ.get(key, "1"))  # restored after the test
    seen: list[int] = []
    for _, module in {**COMMANDS, **WITHOUT_A_MODEL}.values():
        monkeypatch.setattr(importlib.import_module(module), "run", lambda args: seen.append(torch.get_num_threads()))
    yield seen
    torch.set_num_threads(before)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_with_a_model_runs_at_torch_threads(name, threads_seen):
    argv, _ = COMMANDS[name]
    torch.set_num_threads(2)
    assert cli.main([*argv]) == 0  # the default: 1 thread
    assert cli.main([*argv, "--torch-threads", "3"]) == 0
    assert threads_seen == [1, 3] and os.environ["OMP_NUM_THREADS"] == "3"


@pytest.mark.parametrize("name", sorted(WITHOUT_A_MODEL))
def test_commands_without_a_model_run_at_the_default(name, threads_seen):
    torch.set_num_threads(2)
    assert cli.main(WITHOUT_A_MODEL[name][0]) == 0
    assert threads_seen == [1]


def test_bad_torch_threads_is_one_line_naming_the_flag(capsys):
    assert cli.main(["evaluate", "--algo", "rule", "--torch-threads", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--torch-threads -1" in err and "expected an integer in [0, 256]" in err


def test_bench_keeps_its_threads_alias():
    args = cli.build_parser(["bench", "update"]).parse_args(["bench", "update", "--threads", "2"])
    assert args.torch_threads == 2 and args._run is hpamoec.bench.run


# ---------------------------------------------------------------------------------------------
# progress
# ---------------------------------------------------------------------------------------------
def test_progress_lines_carry_steps_rate_eta_and_the_last_episode(capsys):
    bar = ProgressLines(100, initial=10, desc="hpa-moec", seconds=0)
    bar.set_postfix({"length": 20, "AR": 0.875})
    bar.update(40)
    quiet = ProgressLines(100, desc="quiet", seconds=3600)
    quiet.update(5)
    quiet.update(5)  # inside the interval: nothing yet
    assert capsys.readouterr().out.count("\n") == 1
    quiet.close()  # the last count is always printed
    bar.close()  # nothing new since the last line
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and "quiet: 10/100 step (10%)" in lines[0]
    line = bar.line()
    assert is_progress_line(line) and not is_progress_line("progress hpa-moec: 1/2")
    for needle in ("progress hpa-moec: 50/100 step (50%)", " step/s", "ETA ", "| length 20, AR 0.875"):
        assert needle in line, (needle, line)


def test_a_terminal_gets_a_bar_and_a_file_plain_lines(monkeypatch):
    """A bar only when stdout and stderr are both terminals: `train > log` (stdout a file) and
    `train > log 2>&1` get plain lines in the log."""
    for out, err in ((False, True), (False, False), (True, False)):
        monkeypatch.setattr(sys.stdout, "isatty", lambda out=out: out, raising=False)
        monkeypatch.setattr(sys.stderr, "isatty", lambda err=err: err, raising=False)
        assert isinstance(progress_bar(10), ProgressLines), (out, err)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True, raising=False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    bar = progress_bar(10)
    from tqdm.auto import tqdm

    assert isinstance(bar, tqdm)
    bar.update(12)  # a last vector step past the budget: the total grows to the count (utils/progress.py)
    assert (bar.n, bar.total) == (12, 12)
    bar.close()


def test_progress_interval_from_the_environment(monkeypatch):
    monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", "2.5")
    assert ProgressLines(1).seconds == 2.5
    monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", "0")
    assert ProgressLines(1).seconds == 0.0  # a line at every update: allowed, as documented
    for bad in ("soon", "-5", "nan", "inf"):  # -5 and nan became 0 and inf was taken, silently
        monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", bad)
        with pytest.raises(ValueError, match=f"HPAMOEC_PROGRESS_SECONDS='{bad}': expected a finite number"):
            ProgressLines(1)


def test_a_bad_progress_interval_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", "soon")
    assert cli.main(["train", "--algo", "rule", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "HPAMOEC_PROGRESS_SECONDS='soon'" in err and ">= 0" in err
    assert not (tmp_path / "run").exists()


def test_train_into_a_log_file_writes_progress_lines_while_it_runs(tmp_path):
    """`hpamoec train ... > log 2>&1`: stdout is a file, so plain lines come, each flushed when
    printed (several, at rising steps, before the final summary line); the validation at the end
    (default --eval-every 10,000: 1 of its 20 episodes for 96 transitions) prints its decisions
    the same way, after training's last line."""
    log = tmp_path / "log"
    with open(log, "w") as fh:
        rc = subprocess.call([sys.executable, "-m", "hpamoec.cli", "train", "--algo", "hpa-mo", "--steps", "96",
                              "--num-envs", "4", "--env-set", "duration=5", "--set", "learning_starts=16",
                              "--set", "batch_size=8", "--set", "hidden_sizes=8", "--out", str(tmp_path / "run")],
                             stdout=fh, stderr=subprocess.STDOUT, env=_env(HPAMOEC_PROGRESS_SECONDS="0"), timeout=300)
    text = log.read_text()
    assert rc == 0, text
    lines = text.splitlines()
    progress = [line for line in lines if is_progress_line(line) and " progress validate " not in line]
    steps = [int(line.split(": ")[1].split("/")[0].replace(",", "")) for line in progress]
    assert len(progress) >= 3 and steps == sorted(steps) and steps[-1] == 96, text
    assert "| length " in progress[-1] and "Traceback" not in text
    val = [line for line in lines if is_progress_line(line) and " progress validate hpa-mo at 96: " in line]
    counts = [int(line.split(": ")[1].split("/")[0]) for line in val]  # a collision ends the episode sooner
    assert counts[0] == 1 and counts == sorted(set(counts)) and val[-1].split(": ")[1].startswith("5/5 decision"), text
    assert "| episodes 1/1, AR " in val[-1]  # one episode of at most 5 decisions (duration 5 s at 1 Hz)
    end = next(i for i, line in enumerate(lines) if line.startswith("trained 96"))
    assert lines.index(progress[-1]) < lines.index(val[0]) and lines.index(val[-1]) < end


def test_evaluate_reports_progress_per_decision(tmp_path, capsys, monkeypatch):
    """3 episodes of 5 decisions on 2 roads: 2 decisions a step for the first 5 steps, then 1 (the
    second road's next episode is not counted), up to 15, with the finished episodes beside them."""
    monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", "0")
    assert cli.main(["evaluate", "--algo", "rule", "--episodes", "3", "--num-envs", "2", "--env-set", "duration=5",
                     "--out", str(tmp_path / "rule.csv")]) == 0
    progress = [line for line in capsys.readouterr().out.splitlines() if is_progress_line(line)]
    assert [line.split(": ")[1].split(" ")[0] for line in progress] == \
        ["2/15", "4/15", "6/15", "8/15", "10/15", "11/15", "12/15", "13/15", "14/15", "15/15"]
    assert "evaluate rule" in progress[0] and "| episodes 0/3" in progress[0]
    assert "| episodes 2/3, AR " in progress[4] and "| episodes 3/3, AR " in progress[-1]


def test_a_long_evaluation_prints_its_eta_after_its_first_step(capsys, monkeypatch):
    """Lines every hour: a short evaluation prints only its last line; one whose first step took
    1,000 s (a stand-in clock in evaluate) prints its line, with the ETA, right after that step."""
    import types

    from hpamoec.agents.registry import make_agent
    from hpamoec.experiments import evaluate as ev

    monkeypatch.setenv("HPAMOEC_PROGRESS_SECONDS", "3600")
    env = ev.make_eval_env("rule", {"duration": 5.0}, 2)

    def counts():
        ev.run_episodes(make_agent("rule", env), env, 3, seed=10, method="rule", progress=True, batch_invariant=False)
        return [line.split(": ")[1].split(" ")[0] for line in capsys.readouterr().out.splitlines()
                if is_progress_line(line)]

    assert counts() == ["15/15"]
    ticks = iter(range(0, 10**6, 1000))
    monkeypatch.setattr(ev, "time", types.SimpleNamespace(perf_counter=lambda: float(next(ticks))))
    assert counts() == ["2/15", "15/15"]  # 1,000 s for 2 of 15 decisions: about 2 h in all, so it says so at once


def test_the_sweep_shows_its_workers_progress_lines(tmp_path, capsys):
    """A worker's progress lines go to its train.log and, after the run's name, to the sweep's stdout."""
    from hpamoec.experiments.pool import launch

    code = "print('[12:00:00] progress hpa-mo: 8/16 step (50%)'); print('other output')"
    log = tmp_path / "train.log"
    assert launch([sys.executable, "-c", code], str(log), 1, echo="hpa-mo/seed0") == 0
    assert capsys.readouterr().out.splitlines() == ["hpa-mo/seed0: [12:00:00] progress hpa-mo: 8/16 step (50%)"]
    assert "progress hpa-mo: 8/16" in log.read_text() and "other output" in log.read_text()
