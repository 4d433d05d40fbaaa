"""The worker pool of a sweep: its runs execute as worker processes, on this machine or as Ray tasks.

A worker is ``python -m hpamoec.experiments.sweep --worker RUNS_DIR METHOD SEEDS``
(:func:`worker_command`; experiments/sweep.py runs it). By default the seeds of each
HPA-MoEC-family method are one worker that trains them as one population, every other run its
own (:func:`tasks_of`). Each worker's output goes to its runs' train.log (:func:`launch`), its
progress lines to the sweep's stdout too; :class:`Tracker` counts the runs and prints the
sweep's summary line. Stopping a local sweep (SIGTERM to its process, or Ctrl-C) ends its
workers too (:func:`execute`), so none is left holding its run folders.
"""

from __future__ import annotations

import concurrent.futures as futures
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

from hpamoec.agents.methods import method_spec
from hpamoec.experiments.runs import LOG_FILE, run_dir_of
from hpamoec.utils.extras import install_hint
from hpamoec.utils.progress import fmt_time, is_progress_line

LOG_PROGRESS_SECONDS = 30  # seconds between a worker's progress lines in its train.log and the sweep's output
WORKER_MODULE = "hpamoec.experiments.sweep"  # `python -m WORKER_MODULE --worker ...` runs a task's runs

Task = tuple[str, tuple[int, ...]]  # (method, seeds): one worker process


def tasks_of(todo: Sequence[tuple[str, int]], populations: bool = True) -> list[Task]:
    """The worker processes of ``todo``: with ``populations`` the seeds of each HPA-MoEC-family method
    form one task (one population), every other run is its own task."""
    from hpamoec.experiments.train import trains_as_population

    tasks: list[Task] = []
    grouped: dict[str, list[int]] = {}
    for m, s in todo:
        if populations and method_spec(m).learns and trains_as_population(m):
            if m not in grouped:
                grouped[m] = []
                tasks.append((m, ()))
            grouped[m].append(int(s))
        else:
            tasks.append((m, (int(s),)))
    return [(m, tuple(grouped[m]) if m in grouped else seeds) for m, seeds in tasks]


def worker_command(runs_dir: Path, method: str, seeds: int | Sequence[int]) -> list[str]:
    seeds = [seeds] if isinstance(seeds, int) else list(seeds)
    return [sys.executable, "-u", "-m", WORKER_MODULE, "--worker", str(runs_dir), method,
            ",".join(str(s) for s in seeds)]


STOP_GRACE_S = 10.0  # seconds a stopped sweep's workers get between SIGTERM and SIGKILL


class WorkersStopped(RuntimeError):
    """A worker was not started: the sweep is stopping."""


def terminate_processes(procs: Sequence[subprocess.Popen], grace: float = STOP_GRACE_S) -> list[subprocess.Popen]:
    """SIGTERM every process of ``procs`` still running, give them ``grace`` seconds (together) to
    exit, SIGKILL the ones left and reap them all; returns the ones that needed SIGKILL."""
    live = [p for p in procs if p.poll() is None]
    for p in live:
        p.terminate()  # a process that exited meanwhile is skipped by Popen
    deadline = time.monotonic() + float(grace)
    killed = []
    for p in live:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            killed.append(p)
    for p in killed:
        p.wait()
    return killed


class WorkerProcesses:
    """The live worker processes of a local sweep, so that a stopped sweep can end them
    (:meth:`stop`); once stopping, no new worker starts (:meth:`popen` raises WorkersStopped)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._live: set[subprocess.Popen] = set()
        self.stopping = False

    def popen(self, cmd: list[str], **kwargs: Any) -> subprocess.Popen:
        with self._lock:  # a stop either sees this process or prevents it
            if self.stopping:
                raise WorkersStopped(f"not started (the sweep is stopping): {' '.join(cmd)}")
            proc = subprocess.Popen(cmd, **kwargs)
            self._live.add(proc)
        return proc

    def forget(self, proc: subprocess.Popen) -> None:
        with self._lock:
            self._live.discard(proc)

    def live(self) -> list[subprocess.Popen]:
        with self._lock:
            return [p for p in self._live if p.poll() is None]

    def stop(self, grace: float = STOP_GRACE_S) -> list[subprocess.Popen]:
        """Start no more workers; terminate the live ones (:func:`terminate_processes`); returns them."""
        with self._lock:
            self.stopping = True
            live = list(self._live)
        terminate_processes(live, grace)
        return live


def launch(cmd: list[str], log_paths: str | Sequence[str], threads: int, procs: WorkerProcesses | None = None,
            echo: str | None = None) -> int:
    """Run one worker with its output appended to its log(s) (a population task writes every
    member's train.log); returns the exit code. The process is tracked in ``procs`` while it runs,
    so a stopped sweep can terminate it; a worker ended that way gets a last line in its log(s).
    ``echo``: print the worker's progress lines (utils/progress.py) on the sweep's stdout too,
    after ``echo`` (e.g. ``hpa-moec/seed0,seed1``), so the sweep shows each worker's progress."""
    procs = procs if procs is not None else WorkerProcesses()
    env = dict(os.environ)
    if threads:
        for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            env[k] = str(threads)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("TQDM_MININTERVAL", str(LOG_PROGRESS_SECONDS))  # tqdm reads its defaults from TQDM_*
    env.setdefault("HPAMOEC_PROGRESS_SECONDS", str(LOG_PROGRESS_SECONDS))  # the plain progress lines' interval
    paths = [log_paths] if isinstance(log_paths, str) else list(log_paths)
    logs = []
    try:
        for path in paths:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            logs.append(open(path, "ab"))
            logs[-1].write(f"\n===== {time.strftime('%Y-%m-%dT%H:%M:%S')} {' '.join(cmd)}\n".encode())
            logs[-1].flush()
        proc = procs.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
        try:
            assert proc.stdout is not None
            with proc.stdout:
                for line in proc.stdout:  # whole lines (a tqdm redraw without a newline waits for the next)
                    for log in logs:
                        log.write(line)
                        log.flush()
                    if echo is not None and is_progress_line(text := line.decode(errors="replace")):
                        print(f"{echo}: {text.rstrip()}", flush=True)
            rc = proc.wait()
        except BaseException:  # as subprocess.call does: never leave the worker behind
            proc.kill()
            proc.wait()
            raise
        finally:
            procs.forget(proc)
        if procs.stopping and rc != 0:
            for log in logs:
                log.write(f"\n===== {time.strftime('%Y-%m-%dT%H:%M:%S')} stopped by the sweep (exit {rc}); "
                          f"re-running the sweep resumes from the last checkpoint\n".encode())
        return rc
    finally:
        for log in logs:
            log.close()


def _ray_task(cmd: list[str], log_paths: list[str], threads: int) -> int:
    return launch(cmd, log_paths, threads)


@dataclass
class Tracker:
    """Counts runs and prints the sweep-level summary line as runs finish."""

    total: int
    workers: int
    done: int = 0
    failed: list[tuple[str, int, Path]] = field(default_factory=list)
    interrupted: list[tuple[str, int]] = field(default_factory=list)  # runs whose worker a stop ended
    running: int = 0
    durations: list[float] = field(default_factory=list)
    t0: float = field(default_factory=time.perf_counter)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def finish(self, method: str, seeds: Sequence[int], rc: int, seconds: float, logs: Sequence[Path]) -> None:
        """A task (one process: one run, or a population of runs) ended with exit code ``rc``."""
        with self.lock:
            self.running -= len(seeds)
            self.durations.extend([seconds] * len(seeds))
            for seed, log in zip(seeds, logs):
                if rc == 0:
                    self.done += 1
                    status = "done"
                else:
                    self.failed.append((method, seed, log))
                    status = f"FAILED (exit {rc}; log {log})"
                print(f"{method}/seed{seed}: {status} in {fmt_time(seconds)} | {self.line()}", flush=True)

    def start(self, runs: int = 1) -> None:
        with self.lock:
            self.running += runs

    def interrupt(self, method: str, seeds: Sequence[int]) -> None:
        """A task's worker was ended by a stop of the sweep (its runs resume on a re-run)."""
        with self.lock:
            self.running -= len(seeds)
            self.interrupted.extend((method, int(s)) for s in seeds)

    def line(self) -> str:
        finished = self.done + len(self.failed)
        pending = self.total - finished - self.running
        eta = "?"
        if self.durations:
            mean = sum(self.durations) / len(self.durations)
            eta = fmt_time(mean * (pending + 0.5 * self.running) / max(1, self.workers))
        return (f"{finished}/{self.total} finished: done {self.done}, failed {len(self.failed)}, "
                f"running {self.running}, pending {pending}, elapsed {fmt_time(time.perf_counter() - self.t0)}, "
                f"ETA {eta}")


class SweepStopped(KeyboardInterrupt):
    """The sweep was stopped by signal ``signum`` (SIGINT or SIGTERM) and ended its workers;
    ``interrupted``: the runs whose workers were ended, ``not_started``: the number never started.
    ``exit_code``: 128 + signum (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, signum: int, interrupted: Sequence[tuple[str, int]] = (), not_started: int = 0):
        super().__init__(signum)
        self.signum, self.interrupted, self.not_started = int(signum), list(interrupted), int(not_started)
        self.exit_code = 128 + self.signum

    def __str__(self) -> str:
        name = signal.Signals(self.signum).name
        runs = ", ".join(f"{m}/seed{s}" for m, s in self.interrupted) or "none"
        later = f" ({self.not_started} more not started)" if self.not_started else ""
        return (f"hpamoec sweep: stopped by {name}; interrupted runs: {runs}{later}; re-run the same command to "
                f"resume them from their last checkpoints")


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """While inside: SIGINT and SIGTERM raise :class:`SweepStopped` in the main thread, once (later
    ones are ignored while the sweep stops its workers); the previous handlers come back on exit.
    Outside the main thread (where signal.signal raises) nothing is installed; a signal whose
    handler is SIG_IGN stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired: list[int] = []

    def handler(signum: int, frame: Any) -> None:
        if not fired:
            fired.append(signum)
            raise SweepStopped(signum)

    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        old = signal.getsignal(signum)
        if old is not signal.SIG_IGN:
            previous[signum] = old
            signal.signal(signum, handler)
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old if old is not None else signal.SIG_DFL)


def execute(runs_dir: Path, todo: list[tuple[str, int]], backend: str = "local", workers: int | None = None,
            ray_address: str | None = None, threads: int = 0, populations: bool = True) -> Tracker:
    """Run ``todo`` (method, seed) pairs, the seeds of each HPA-MoEC-family method as one
    population task unless ``populations`` is False; returns the tracker (failed runs listed).
    ``workers`` bounds the processes running at once (a population task is one).

    Local backend: SIGTERM or SIGINT (Ctrl-C) to this process, called from the main thread, stops
    the sweep: no worker starts any more, the live ones are terminated (SIGTERM, SIGKILL after
    STOP_GRACE_S) and reaped, then :class:`SweepStopped` names the interrupted runs (a re-run
    resumes them from their last checkpoints; docs/experiments.md, "Resumability")."""
    workers = max(1, int(workers or os.cpu_count() or 1))
    tracker = Tracker(total=len(todo), workers=workers)
    if not todo:
        return tracker
    tasks = tasks_of(todo, populations)
    print(f"sweep {runs_dir}: {len(todo)} runs on {backend} in {len(tasks)} processes ({workers} workers) | "
          f"{tracker.line()}", flush=True)
    from hpamoec.utils.runlog import mark_run_dir

    for m, s in todo:  # the run folders are ours before their train.log is opened (utils/runlog.py)
        mark_run_dir(run_dir_of(runs_dir, m, s))

    def logs_of(method: str, seeds: Sequence[int]) -> list[Path]:
        return [run_dir_of(runs_dir, method, s) / LOG_FILE for s in seeds]

    if backend == "local":
        procs = WorkerProcesses()

        def job(method: str, seeds: tuple[int, ...]) -> None:
            if procs.stopping:
                return
            logs = logs_of(method, seeds)
            tracker.start(len(seeds))
            t0 = time.perf_counter()
            try:
                rc = launch(worker_command(runs_dir, method, seeds), [str(p) for p in logs], threads, procs,
                             echo=f"{method}/{','.join(f'seed{s}' for s in seeds)}")
            except WorkersStopped:
                tracker.start(-len(seeds))
                return
            if procs.stopping and rc != 0:
                tracker.interrupt(method, seeds)
            else:
                tracker.finish(method, seeds, rc, time.perf_counter() - t0, logs)

        with _stop_on_signals():
            pool = futures.ThreadPoolExecutor(max_workers=workers)
            try:
                fs = [pool.submit(job, m, s) for m, s in tasks]
                futures.wait(fs)  # every task runs, even after one raised
                pool.shutdown(wait=True)
                for f in fs:
                    f.result()  # a job's own error (not a worker's failure: that is in the tracker)
            except KeyboardInterrupt as exc:
                procs.stop(STOP_GRACE_S)
                pool.shutdown(wait=True, cancel_futures=True)
                signum = exc.signum if isinstance(exc, SweepStopped) else int(signal.SIGINT)
                with tracker.lock:
                    left = tracker.total - tracker.done - len(tracker.failed) - len(tracker.interrupted)
                raise SweepStopped(signum, tracker.interrupted, left) from None
        return tracker
    if backend == "ray":
        ray = import_ray()
        started_here = not ray.is_initialized()
        if started_here:
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if ray_address:
                kw["address"] = ray_address
            else:
                kw["num_cpus"] = workers
            ray.init(**kw)
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
            refs = {}
            for m, seeds in tasks:
                logs = logs_of(m, seeds)
                refs[task.remote(worker_command(runs_dir, m, seeds), [str(p) for p in logs], threads)] = (
                    m, seeds, logs, time.perf_counter())
                tracker.start(len(seeds))
            pending = list(refs)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                m, seeds, logs, t0 = refs[ready[0]]
                try:
                    rc = int(ray.get(ready[0]))
                except Exception as exc:  # the task itself died (node lost, ...)
                    for log in logs:
                        with open(log, "a") as fh:
                            fh.write(f"\nRay task failed: {exc}\n")
                    rc = -1
                tracker.finish(m, seeds, rc, time.perf_counter() - t0, logs)
        finally:
            if started_here:
                ray.shutdown()
        return tracker
    raise ValueError(f"unknown backend {backend!r}; expected 'local' or 'ray'")


def import_ray():
    try:
        import ray
    except ImportError:
        raise ValueError(f"--backend ray needs Ray: {install_hint('ray')} (or pip install ray)") from None
    return ray
