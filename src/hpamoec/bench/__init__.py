"""``hpamoec bench {sim,env,update,train,predict}``: benchmarks that time ours against a reference in the same run.

Each benchmark module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and prints a
table (or one JSON object with ``--json``) including the ratio to its reference.
"""

from __future__ import annotations

import argparse
import importlib
import time

from hpamoec.experiments.cli_args import ARGUMENTS

BENCHES = {
    "sim": ("hpamoec.bench.sim", "vehicle-ticks/s of our simulator vs highway-env"),
    "env": ("hpamoec.bench.env", "env steps/s of our env (each action mode) vs highway-env"),
    "update": ("hpamoec.bench.update", "HPA-MoEC update: batched ensemble vs per-critic loop, GFLOP/s"),
    "train": ("hpamoec.bench.train", "transitions/s of whole learn loops: HPA-MoEC alone, populations, SB3 SAC-H"),
    "predict": ("hpamoec.bench.predict", "evaluation's road-by-road prediction: predict_rows vs predict per row"),
}


def add_arguments(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> None:
    """The benchmarks' parsers; with ``argv`` only the benchmark it names is imported (as in
    ``hpamoec.cli``: the others, which import torch, give only their one-line help)."""
    sub = parser.add_subparsers(dest="bench", metavar="BENCH", required=True)
    wanted = None if argv is None else next((a for a in argv if a in BENCHES), None)
    for name, (module, help_text) in BENCHES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if argv is not None and name != wanted:
            continue
        p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,  # keeps `bench --debug sim`'s
                       help="show tracebacks instead of one-line errors")
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            p.set_defaults(_bench_missing=f"bench {name}: cannot import {module}: {exc}")
            continue
        mod.add_arguments(p)
        p.set_defaults(_bench_run=mod.run)


def time_loop(step, seconds: float, min_calls: int = 3) -> tuple[int, float]:
    """Call ``step`` until ``seconds`` have passed and at least ``min_calls`` calls: ``(calls, seconds taken)``."""
    calls, t0 = 0, time.perf_counter()
    while True:
        step()
        calls += 1
        dt = time.perf_counter() - t0
        if dt >= seconds and calls >= min_calls:
            return calls, dt


def add_torch_threads(parser: argparse.ArgumentParser) -> None:
    """The shared ``--torch-threads`` (``--threads`` still accepted) of the benchmarks that run a model."""
    parser.add_argument("--torch-threads", "--threads", dest="torch_threads", **ARGUMENTS["--torch-threads"])


def run(args: argparse.Namespace) -> int:
    if getattr(args, "_bench_missing", None):
        raise ImportError(args._bench_missing)
    return int(args._bench_run(args) or 0)
