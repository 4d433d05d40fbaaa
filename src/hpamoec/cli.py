"""The ``hpamoec`` command line.

Each sub-command lives in the module that owns it and exposes ``add_arguments(parser)`` and
``run(args) -> int``; this file only wires them up (imports are lazy so ``--help`` is fast).
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("hpamoec.experiments.train", "train one method (HPA-MoEC, an ablation or a baseline)"),
    "evaluate": ("hpamoec.experiments.evaluate", "evaluate a checkpoint (or the rule-based driver) on N seeded episodes"),
    "sweep": ("hpamoec.experiments.sweep", "train and evaluate methods x seeds, locally or on Ray"),
    "front": ("hpamoec.experiments.front", "the Pareto front over omega: HPA-MoEC vs scalarised baselines, "
                                           "hypervolume, expected utility"),
    "report": ("hpamoec.experiments.report", "tables and figures from a sweep's runs"),
    "export": ("hpamoec.experiments.export", "copy a sweep's finished runs' small files (no checkpoints) for commit"),
    "render": ("hpamoec.experiments.render", "write an episode to GIF/MP4"),
    "bench": ("hpamoec.bench", "benchmarks: sim, env, update"),
    "highd": ("hpamoec.data.cli", "HighD-format tools (synthesise recordings from the simulator)"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hpamoec",
        description="Hybrid-action multi-objective RL for highway driving (HPA-MoEC).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:  # an optional extra is missing
            p.set_defaults(_missing=f"{name}: cannot import {module}: {exc}")
            continue
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if getattr(args, "_missing", None):
        print(args._missing, file=sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except (ValueError, TypeError, KeyError, OSError) as exc:  # OSError: missing files, permissions, full disks
        if getattr(args, "debug", False):
            raise
        text = " ".join(str(exc).split()) or type(exc).__name__
        print(f"hpamoec {args.command}: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if getattr(args, "debug", False):
            raise
        print(f"hpamoec {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
