"""The ``hpamoec`` command line.

Each sub-command lives in the module that owns it and exposes ``add_arguments(parser)`` and
``run(args) -> int``; this file only wires them up. Only the module of the command being run is
imported (``hpamoec --help`` imports none, ``hpamoec train --help`` only train's, and no
``add_arguments`` imports torch), so help is instant. Every command runs torch at
``--torch-threads`` threads, 1 by default, set here once (:func:`hpamoec.utils.device.set_torch_threads`).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("hpamoec.experiments.train", "train one method (HPA-MoEC, an ablation or a baseline)"),
    "evaluate": ("hpamoec.experiments.evaluate", "evaluate a checkpoint (or the rule-based driver) on N seeded episodes"),
    "sweep": ("hpamoec.experiments.sweep", "train and evaluate methods x seeds, locally or on Ray"),
    "front": ("hpamoec.experiments.front", "the Pareto front over omega: HPA-MoEC vs scalarised baselines, "
                                           "hypervolume, expected utility"),
    "report": ("hpamoec.experiments.report", "tables and figures from a sweep's runs"),
    "compare": ("hpamoec.experiments.compare", "the paper's claims under several reports, side by side "
                                               "(e.g. two training recipes)"),
    "diagnose": ("hpamoec.experiments.diagnose", "post-hoc diagnostics of HPA-family checkpoints: options, saturation"),
    "status": ("hpamoec.experiments.status", "where a sweep stands: each run finished, testing, training or pending"),
    "export": ("hpamoec.experiments.export", "copy a sweep's finished runs' small files (no checkpoints) for commit"),
    "render": ("hpamoec.experiments.render", "write an episode to GIF/MP4"),
    "zoo": ("hpamoec.experiments.zoo", "the trained models shipped with the package (list; add for maintainers)"),
    "bench": ("hpamoec.bench", "benchmarks: sim, env, update, train, predict"),
    "highd": ("hpamoec.data.cli", "HighD-format tools: synthesise recordings from the simulator, validate them (info)"),
}


class OneLineParser(argparse.ArgumentParser):
    """argparse with its errors on one line and a pointer to ``--help``, instead of the usage block
    before the line that matters (every sub-command's parser is one too: argparse makes a
    sub-parser of its parent's class)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see `{self.prog} --help`)\n")


def _command_of(argv: list[str]) -> str | None:
    """The sub-command ``argv`` names (its first word that is one), or None."""
    return next((a for a in argv if a in COMMANDS), None)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv`` only the command it names gets its arguments (its module is
    imported), the others only their one-line help. ``argv=None``: every command's (all imported)."""
    parser = OneLineParser(
        prog="hpamoec",
        description="Hybrid-action multi-objective RL for highway driving (HPA-MoEC).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = None if argv is None else _command_of(argv)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if argv is not None and name != wanted:
            continue
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:  # an optional extra is missing
            p.set_defaults(_missing=f"{name}: cannot import {module}: {exc}")
            continue
        if "argv" in inspect.signature(mod.add_arguments).parameters:  # sub-commands of its own (bench): lazy too
            mod.add_arguments(p, argv)
        else:
            mod.add_arguments(p)
        try:  # every command shows tracebacks on request (most declare the flag with their shared ones)
            p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
        except argparse.ArgumentError:
            pass  # declared by the command itself
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if getattr(args, "_missing", None):
        print(args._missing, file=sys.stderr)
        return 2
    try:
        from hpamoec.utils.device import set_torch_threads
        from hpamoec.utils.progress import progress_seconds

        set_torch_threads(getattr(args, "torch_threads", None))  # commands without the flag: the default
        progress_seconds()  # a bad HPAMOEC_PROGRESS_SECONDS is refused before any work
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
