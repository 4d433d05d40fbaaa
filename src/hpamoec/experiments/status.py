"""``hpamoec status RUNS_DIR``: where a sweep stands, run by run, without starting anything.

For every (method, seed) of the folder's sweep.json, one of:

- *finished*: trained to the budget and every test the sweep asks for written (what ``hpamoec
  sweep`` skips and ``hpamoec export`` copies);
- *testing*: trained; the tests still missing are named (``sim@M``: an --eval-at milestone,
  ``<scenario>``: the final checkpoint's, ``<scenario>_best``: the best validation checkpoint's);
- *training*: the transitions of the run's newest progress row, of the budget;
- *pending*: nothing written yet.

Each row also gives how long ago the run folder was last written: seconds or a few minutes for a
run being written now, longer for one whose sweep was stopped (re-running the sweep's command
resumes it from its last checkpoint; docs/experiments.md).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path
from typing import Any, Mapping


def last_step(progress_csv: Path) -> int | None:
    """The ``step`` of a progress.csv's newest row; None without one."""
    try:
        with open(progress_csv, newline="") as fh:
            rows = list(csv.DictReader(fh))
        return int(float(rows[-1]["step"])) if rows else None
    except (OSError, KeyError, ValueError):
        return None


def last_written(run_dir: Path) -> float | None:
    """The newest modification time of the files in ``run_dir`` (any depth) but its marker and
    lock (a sweep claims a folder before its run starts); None for no such file."""
    from hpamoec.utils.runlog import LOCK_FILE, RUN_MARKER

    files = [p for p in run_dir.rglob("*") if p.is_file() and p.name not in (RUN_MARKER, LOCK_FILE)] if run_dir.is_dir() else []
    return max(p.stat().st_mtime for p in files) if files else None


def run_status(runs_dir: Path, method: str, seed: int, settings: Mapping[str, Any]) -> dict[str, Any]:
    """One run's state (see the module doc) as a row."""
    from hpamoec.experiments.runs import run_dir_of

    return {"method": method, "seed": int(seed), **run_state(run_dir_of(runs_dir, method, seed), method, settings)}


def run_state(run: Path, method: str, settings: Mapping[str, Any]) -> dict[str, Any]:
    """``state`` (see the module doc), ``steps`` of ``budget``, the ``missing`` tests,
    ``last_written`` and the ``damaged`` files (runs.damaged_files: unreadable, not missing) of
    one run folder of a sweep with these settings."""
    from hpamoec.agents.methods import method_spec
    from hpamoec.experiments.runs import damaged_files, is_trained, missing_tests

    run, learns = Path(run), method_spec(method).learns
    row: dict[str, Any] = {"state": "pending", "steps": None,
                           "budget": int(settings["steps"]) if learns else None,
                           "missing": [], "last_written": last_written(run),
                           "damaged": damaged_files(run, method, settings)}
    if not learns or is_trained(run, settings["steps"]):
        missing = missing_tests(run, method, settings)
        row.update(state="testing" if missing else "finished", missing=missing, steps=row["budget"])
        if not learns and missing and row["last_written"] is None:
            row["state"] = "pending"
    elif row["last_written"] is not None:
        row.update(state="training", steps=last_step(run / "progress.csv") or 0)
    return row


def status_rows(runs_dir: str | Path) -> list[dict[str, Any]]:
    from hpamoec.experiments.runs import load_settings, runs_of

    settings = load_settings(runs_dir)
    return [run_status(Path(runs_dir), m, s, settings) for m, s in runs_of(settings)]


def _ago(t: float | None, now: float) -> str:
    if t is None:
        return "–"
    from hpamoec.utils.progress import fmt_time

    return f"{fmt_time(max(0.0, now - t))} ago"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs_dir", metavar="RUNS_DIR", help="a sweep folder (hpamoec sweep --out)")
    p.add_argument("--json", action="store_true", help="print one JSON object (the rows) instead of a table")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")


def run(args: argparse.Namespace) -> int:
    rows = status_rows(args.runs_dir)
    if args.json:
        print(json.dumps({"runs_dir": str(args.runs_dir), "runs": rows}))
        return 0
    now = time.time()
    print(f"| method | seed | state | transitions | last written | tests missing |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        steps = "" if r["budget"] is None else f"{r['steps'] or 0:,} / {r['budget']:,}"
        damaged = f"; damaged: {', '.join(r['damaged'])}" if r["damaged"] else ""
        print(f"| {r['method']} | {r['seed']} | {r['state']} | {steps} | {_ago(r['last_written'], now)} | "
              f"{', '.join(r['missing'])}{damaged} |")
    counts = {s: sum(r["state"] == s for r in rows) for s in ("finished", "testing", "training", "pending")}
    print(f"sweep {args.runs_dir}: {len(rows)} runs: " + ", ".join(f"{n} {s}" for s, n in counts.items()))
    return 0
