"""``hpamoec export``: the small, committable part of a sweep folder (docs/experiments.md).

A sweep folder holds checkpoints (megabytes per run) beside the files every table and figure is
made from. ``hpamoec export RUNS_DIR DEST`` copies only the latter, for every run that finished
training (``done.json``):

- ``sweep.json`` (the sweep's settings);
- per run ``config.json``, ``done.json``, every ``eval/**/*.csv`` and ``.json`` (final and
  ``--eval-at`` evaluations), ``progress.csv`` and ``episodes.csv``.

CSV floats are written with ``--digits`` significant digits (default 6: the tables print at most
4, the figures are unchanged); everything else is copied byte for byte. ``hpamoec report DEST``
then regenerates the sweep's tables and figures (tests/experiments/test_export.py compares them
with the report of the original folder). Runs that have not finished are listed and left out, so
an export never holds a half-trained run. Existing files in DEST are replaced (atomically).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

from hpamoec.agents.methods import METHODS

RUN_FILES = ("config.json", "done.json", "progress.csv", "episodes.csv")


def _copy_csv(src: Path, dst: Path, digits: int) -> None:
    import pandas as pd

    from hpamoec.utils.io import atomic_write_text

    df = pd.read_csv(src)
    atomic_write_text(dst, df.to_csv(index=False, float_format=f"%.{int(digits)}g"))


def _copy(src: Path, dst: Path, digits: int) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if src.suffix == ".csv":
        _copy_csv(src, dst, digits)
    else:
        tmp = dst.with_name(dst.name + ".tmp")
        shutil.copyfile(src, tmp)
        tmp.replace(dst)


def export(runs_dir: str | Path, dest: str | Path, digits: int = 6) -> dict[str, Any]:
    """Copy the finished runs' small files of ``runs_dir`` into ``dest``; returns
    ``{"runs": [...], "skipped": [...], "files": n}``."""
    runs_dir, dest = Path(runs_dir), Path(dest)
    if not (runs_dir / "sweep.json").is_file():
        raise FileNotFoundError(f"{runs_dir} is not a sweep folder (no sweep.json)")
    if not 1 <= int(digits) <= 17:
        raise ValueError(f"--digits must be in [1, 17] significant digits, got {digits}")
    if dest.resolve() == runs_dir.resolve():
        raise ValueError(f"DEST {dest} is the sweep folder itself; export into another folder")
    done, skipped, n = [], [], 0
    _copy(runs_dir / "sweep.json", dest / "sweep.json", digits)
    n += 1
    for method in METHODS:
        mdir = runs_dir / method
        for run in sorted(mdir.glob("seed*")) if mdir.is_dir() else []:
            rel = run.relative_to(runs_dir)
            if not (run / "done.json").is_file() and not (method == "rule" and (run / "eval").is_dir()):
                skipped.append(str(rel))
                continue
            files = [run / f for f in RUN_FILES if (run / f).is_file()]
            if (run / "eval").is_dir():
                files += sorted(p for p in (run / "eval").rglob("*") if p.suffix in (".csv", ".json"))
            for f in files:
                _copy(f, dest / f.relative_to(runs_dir), digits)
            n += len(files)
            done.append(str(rel))
    return {"runs": done, "skipped": skipped, "files": n}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs_dir", metavar="RUNS_DIR", help="a sweep folder (hpamoec sweep --out)")
    p.add_argument("dest", metavar="DEST", help="where the small files go, e.g. results/<sweep>")
    p.add_argument("--digits", type=int, default=6, help="significant digits of CSV floats (default: 6)")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")


def run(args: argparse.Namespace) -> int:
    res = export(args.runs_dir, args.dest, digits=args.digits)
    print(f"exported {len(res['runs'])} finished runs ({res['files']} files) to {args.dest}")
    if res["skipped"]:
        print(f"left out {len(res['skipped'])} unfinished runs: {', '.join(res['skipped'])}")
    return 0
