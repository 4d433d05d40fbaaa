"""Stopping a local sweep ends its workers (docs/experiments.md, "Resumability").

SIGTERM to the sweep's parent process (a scheduler's or a user's ``kill PID``) used to kill the
parent only: its workers (``python -m hpamoec.experiments.sweep --worker ...``) went on training as
orphans, holding their run folders' locks, so re-running the command to resume failed. Now the
parent terminates every live worker (SIGTERM, SIGKILL after a grace period), reaps them, prints
one line naming the interrupted runs and exits with 128 + the signal (143; 130 for SIGINT).

The helpers are tested with stand-in children (``sleep``, a Python child that ignores SIGTERM);
:func:`execute` in this process with a stand-in worker command; the command itself end to end on
a real (tiny) training run, stopped while its worker trains.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from _cli import TINY_SWEEP
from hpamoec.experiments import pool
from hpamoec.experiments.pool import (STOP_GRACE_S, SweepStopped, WorkerProcesses, WorkersStopped, execute,
                                      terminate_processes)
from hpamoec.experiments.runs import run_dir_of
from hpamoec.utils.runlog import claim_run_dir

SRC = str(Path(__file__).resolve().parents[2] / "src")
PROC = Path("/proc")
pytestmark = pytest.mark.skipif(not PROC.is_dir() or sys.platform != "linux", reason="scans /proc for processes")


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": "1"}


def _workers_under(folder: str | Path) -> list[int]:
    """Live processes with a ``--worker`` argument and an argument naming ``folder`` (a zombie's
    command line is empty, so reaped or not, a dead worker is not listed)."""
    found = []
    for d in PROC.iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            args = [a.decode(errors="replace") for a in (d / "cmdline").read_bytes().split(b"\0")]
        except OSError:
            continue
        if "--worker" in args and any(str(folder) in a for a in args):
            found.append(int(d.name))
    return found


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.1)


STUBBORN = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"


# ---------------------------------------------------------------------------------------------
# the helpers
# ---------------------------------------------------------------------------------------------
def test_terminate_processes_ends_children_and_kills_the_ones_ignoring_sigterm():
    sleepers = [subprocess.Popen(["sleep", "60"]) for _ in range(2)]
    stubborn = subprocess.Popen([sys.executable, "-c", STUBBORN], stdout=subprocess.PIPE, text=True)
    done = subprocess.Popen(["true"])
    done.wait()
    try:
        assert stubborn.stdout.readline().strip() == "ready"  # its SIGTERM handler is set
        t0 = time.monotonic()
        killed = terminate_processes([*sleepers, stubborn, done], grace=1.0)
        elapsed = time.monotonic() - t0
    finally:
        for p in (*sleepers, stubborn):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert killed == [stubborn]
    assert [p.returncode for p in sleepers] == [-signal.SIGTERM] * 2
    assert stubborn.returncode == -signal.SIGKILL
    assert done.returncode == 0
    assert 1.0 <= elapsed < 8.0  # the grace period, then SIGKILL at once


def test_worker_processes_tracks_live_workers_and_starts_none_once_stopped():
    procs = WorkerProcesses()
    a, b = procs.popen(["sleep", "60"]), procs.popen(["sleep", "60"])
    try:
        quick = procs.popen(["true"])
        quick.wait()
        assert sorted(p.pid for p in procs.live()) == sorted([a.pid, b.pid])
        procs.forget(quick)
        assert set(procs.stop(grace=5.0)) == {a, b}
    finally:
        for p in (a, b):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert a.returncode == b.returncode == -signal.SIGTERM
    assert procs.stopping and procs.live() == []
    with pytest.raises(WorkersStopped, match="sweep is stopping"):
        procs.popen(["sleep", "60"])


def test_sweep_stopped_line_and_exit_codes():
    stopped = SweepStopped(signal.SIGTERM, [("hpa-moec", 0), ("dqn", 3)], 2)
    assert stopped.exit_code == 143 and SweepStopped(signal.SIGINT).exit_code == 130
    assert str(stopped) == ("hpamoec sweep: stopped by SIGTERM; interrupted runs: hpa-moec/seed0, dqn/seed3 (2 more "
                            "not started); re-run the same command to resume them from their last checkpoints")
    assert isinstance(stopped, KeyboardInterrupt)  # generic `except Exception` does not swallow a stop


# ---------------------------------------------------------------------------------------------
# execute, in this process, with a stand-in worker
# ---------------------------------------------------------------------------------------------
def _stand_in(tmp_path: Path, seconds: float):
    """A worker command that prints 'started' and sleeps; its command line names tmp_path."""
    def command(runs_dir, method, seeds):
        seeds = [seeds] if isinstance(seeds, int) else list(seeds)
        return [sys.executable, "-c", f"print('started', flush=True); import time; time.sleep({seconds})",
                str(tmp_path), "--worker", method, ",".join(map(str, seeds))]
    return command


def test_execute_ends_its_workers_on_sigterm_and_restores_the_handler(tmp_path, monkeypatch):
    """Two workers live (a population task: the multi-log branch; a single run: the single-log
    branch), one task pending; SIGTERM to this process: both workers are terminated, the pending
    one never starts, SweepStopped names the three interrupted runs, the previous handler is back."""
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers can only be installed from the main thread")
    monkeypatch.setattr(pool, "worker_command", _stand_in(tmp_path, 60))
    runs = tmp_path / "s"
    todo = [("hpa-moec", 0), ("hpa-moec", 1), ("dqn", 0), ("dqn", 1)]
    logs = [run_dir_of(runs, m, s) / "train.log" for m, s in todo[:3]]

    def kill_when_started():
        _wait_for(lambda: all(p.exists() and b"started" in p.read_bytes() for p in logs), 60, "the workers' output")
        os.kill(os.getpid(), signal.SIGTERM)

    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    killer = threading.Thread(target=kill_when_started, daemon=True)
    killer.start()
    t0 = time.monotonic()
    with pytest.raises(SweepStopped) as info:
        execute(runs, todo, workers=2)
    elapsed = time.monotonic() - t0
    killer.join(5)
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
    stopped = info.value
    assert stopped.signum == signal.SIGTERM and stopped.exit_code == 143
    assert sorted(stopped.interrupted) == [("dqn", 0), ("hpa-moec", 0), ("hpa-moec", 1)]
    assert stopped.not_started == 1 and not (run_dir_of(runs, "dqn", 1) / "train.log").exists()
    assert _workers_under(tmp_path) == []
    assert elapsed < 60 - 5  # not waited out: the sleepers were ended (SIGTERM), well inside their 60 s
    for log in logs:
        assert log.read_text().rstrip().splitlines()[-1].endswith(
            f"stopped by the sweep (exit {-signal.SIGTERM}); re-running the sweep resumes from the last checkpoint")


def test_execute_off_the_main_thread_installs_nothing_and_runs_as_before(tmp_path, monkeypatch):
    monkeypatch.setattr(pool, "worker_command", _stand_in(tmp_path, 0))
    before = signal.getsignal(signal.SIGTERM)
    result: list = []
    t = threading.Thread(target=lambda: result.append(execute(tmp_path / "s", [("dqn", 0), ("dqn", 1)], workers=2)))
    t.start()
    t.join(60)
    assert not t.is_alive() and signal.getsignal(signal.SIGTERM) is before
    tracker = result[0]
    assert (tracker.done, tracker.failed, tracker.interrupted) == (2, [], [])


# ---------------------------------------------------------------------------------------------
# the command, end to end
# ---------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_sigterm_to_the_sweep_ends_its_worker_and_frees_the_run_folders(tmp_path):
    """`hpamoec sweep` training a 2-seed population (far more steps than it gets to): once the
    worker trains, SIGTERM to the parent only. The parent exits with 143 and one line naming both
    runs, no worker is left, and both run folders can be claimed at once."""
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "hpamoec.cli", "sweep", "--methods", "hpa-moec", "--seeds", "0,1",
           "--steps", "10000000", "--checkpoint-every", "64", "--out", str(out), *TINY_SWEEP]
    parent = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    runs = [run_dir_of(out, "hpa-moec", s) for s in (0, 1)]
    workers: list[int] = []
    try:
        def training() -> bool:  # the worker logs this line after claiming both folders
            if parent.poll() is not None:
                raise AssertionError(f"the sweep ended early: {parent.communicate()}")
            log = runs[0] / "train.log"
            return log.exists() and "as one population of 2" in log.read_text()

        _wait_for(training, 240, "the worker to start training")
        workers = _workers_under(out)
        assert len(workers) == 1, workers
        with pytest.raises(ValueError, match="in use by another hpamoec process"):
            with claim_run_dir(runs[0]):  # the worker holds it now
                pass
        parent.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        stdout, stderr = parent.communicate(timeout=STOP_GRACE_S + 50)
        elapsed = time.monotonic() - t0
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.communicate()
        for pid in workers + _workers_under(out):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert parent.returncode == 143, (stdout, stderr)
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == (
        "hpamoec sweep: stopped by SIGTERM; interrupted runs: hpa-moec/seed0, hpa-moec/seed1; re-run the same "
        "command to resume them from their last checkpoints")
    assert elapsed < STOP_GRACE_S + 20
    assert _workers_under(out) == []
    for run in runs:
        with claim_run_dir(run):  # free at once: no orphan holds its lock
            pass
        assert "stopped by the sweep" in (run / "train.log").read_text().rstrip().splitlines()[-1]
