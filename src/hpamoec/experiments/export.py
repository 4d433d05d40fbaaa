"""``hpamoec export``: the small, committable part of a sweep folder (docs/experiments.md).

A sweep folder holds checkpoints (megabytes per run) beside the files every table and figure is
made from. ``hpamoec export RUNS_DIR DEST`` copies only the latter, for every finished run (the
sweep's own :func:`~hpamoec.experiments.runs.is_finished`: trained to the sweep's budget and
every evaluation written, ``highd`` at the sweep's ``highd_speed_scale``; the rule driver evaluated):

- ``sweep.json`` (the sweep's settings);
- per run ``config.json``, ``done.json``, every ``eval/**/*.csv`` and ``.json`` (final and
  ``--eval-at`` evaluations), ``progress.csv`` and ``episodes.csv``.

CSV floats are written with ``--digits`` significant digits (default 6: the tables print at most
4, the figures are unchanged). A JSON file that names an absolute path of this machine is
rewritten (:func:`portable_json`): an eval JSON's ``checkpoint`` relative to its run folder
(``checkpoints/latest.pt``), a ``highd_dir`` (sweep.json, an eval JSON's ``highd``) to the
folder's name, so a committed export names no machine path. Everything else is copied byte for byte. ``hpamoec report DEST``
then regenerates the sweep's tables and figures (tests/experiments/test_export.py compares them
with the report of the original folder). Runs that have not finished are listed and left out, so
an export never holds a half-trained or half-evaluated run. Existing files in DEST are replaced
(atomically). DEST is new, empty or an earlier export (:func:`check_dest`): never a folder
someone else wrote, a training run folder or a folder inside the sweep exported.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

RUN_FILES = ("config.json", "done.json", "progress.csv", "episodes.csv")


def _portable_path(value: Any, key: str) -> Any:
    """``checkpoint``: from the run folder's ``checkpoints/`` on; ``highd_dir``: the folder's name;
    a relative path (or anything else) as it is."""
    if not isinstance(value, str) or not Path(value).is_absolute():
        return value
    parts = Path(value).parts
    if key == "checkpoint" and "checkpoints" in parts:
        at = len(parts) - 1 - parts[::-1].index("checkpoints")
        return Path(*parts[at:]).as_posix()
    return Path(value).name if key == "highd_dir" else value


def portable_json(data: Any) -> Any:
    """A sweep.json or eval JSON with its machine paths made portable (see the module doc)."""
    if not isinstance(data, dict):
        return data
    out = {k: _portable_path(v, k) for k, v in data.items()}
    if isinstance(out.get("highd"), dict):
        out["highd"] = {k: _portable_path(v, k) for k, v in out["highd"].items()}
    return out


def _copy(src: Path, dst: Path, digits: int) -> None:
    """``src`` to ``dst`` atomically; a CSV rewritten with ``digits`` significant digits, a JSON with
    machine paths through :func:`portable_json`."""
    from hpamoec.utils.io import atomic_write, atomic_write_json, atomic_write_text, read_csv_frame

    if src.suffix == ".csv":
        atomic_write_text(dst, read_csv_frame(src).to_csv(index=False, float_format=f"%.{int(digits)}g"))
        return
    data = src.read_bytes()
    if src.suffix == ".json":
        import json

        try:
            obj = json.loads(data)
        except ValueError:
            obj = None
        if obj is not None and portable_json(obj) != obj:
            atomic_write_json(dst, portable_json(obj))
            return
    atomic_write(dst, lambda fh: fh.write(data))


def check_dest(runs_dir: Path, dest: Path) -> None:
    """Refuse, in one line, a DEST that export did not write: the sweep folder or a folder inside
    it (its runs would be mixed with their copies), a training run folder or a folder inside one
    (a run folder has one writer, docs/experiments.md "Run folders are owned"), a file, a non-empty
    folder without ``sweep.json``, and one with a ``sweep.json`` that holds what an export never
    writes (a run marker, a checkpoint: a sweep or run folder). Files added to an earlier export by
    hand (a README, a report/) are allowed."""
    from hpamoec.experiments.runs import SWEEP_FILE
    from hpamoec.utils.runlog import RUN_MARKER

    runs, out = runs_dir.resolve(), dest.resolve()
    if out == runs:
        raise ValueError(f"DEST {dest} is the sweep folder itself; export into another folder")
    if runs in out.parents:
        raise ValueError(f"DEST {dest} is inside the sweep folder {runs_dir} that is exported; export into a folder "
                         f"outside it")
    owner = next((d for d in (out, *out.parents) if (d / RUN_MARKER).is_file()), None)
    if owner is not None:
        where = "is" if owner == out else "is inside"
        raise ValueError(f"DEST {dest} {where} the training run folder {owner} (it holds {RUN_MARKER}); a run folder "
                         f"has one writer: export into another folder")
    if out.exists() and not out.is_dir():
        raise ValueError(f"DEST {dest} is a file; export into a folder")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not (out / SWEEP_FILE).is_file():
        names = sorted(p.name for p in out.iterdir())
        raise ValueError(f"DEST {dest} is not empty and holds no earlier export (no {SWEEP_FILE}; it has "
                         f"{', '.join(names[:5])}{', ...' if len(names) > 5 else ''}); export into a new or empty folder")
    foreign = next((p for p in sorted(out.rglob("*")) if p.name in (RUN_MARKER, "checkpoints") or p.suffix == ".pt"),
                   None)
    if foreign is not None:
        raise ValueError(f"DEST {dest} holds {foreign.relative_to(out)}, which no export writes (a sweep or run "
                         f"folder?); export into a new or empty folder, or an earlier export")


def export(runs_dir: str | Path, dest: str | Path, digits: int = 6) -> dict[str, Any]:
    """Copy the finished runs' small files of ``runs_dir`` into ``dest``; returns
    ``{"runs": [...], "skipped": [...], "files": n, "kept": [...]}``. A DEST holding an earlier
    export must be of the same sweep (``runs.COMPARABLE_KEYS``); its runs this export does not
    write are kept and listed (``kept``), never silently mixed in."""
    from hpamoec.experiments.report.inputs import discover_runs, read_table
    from hpamoec.experiments.runs import SWEEP_FILE, comparable_diff, is_finished, load_settings
    from hpamoec.utils.runlog import describe_diff

    runs_dir, dest = Path(runs_dir), Path(dest)
    if not 1 <= int(digits) <= 17:
        raise ValueError(f"--digits must be in [1, 17] significant digits, got {digits}")
    settings = load_settings(runs_dir)
    check_dest(runs_dir, dest)
    before: set[str] = set()
    if (dest / SWEEP_FILE).is_file():  # an earlier export (chunks of one sweep): the same sweep only
        diff = comparable_diff(load_settings(dest), settings)
        if diff:
            raise ValueError(f"DEST {dest} holds an export of a sweep with other settings "
                             f"({describe_diff(diff, 'in DEST', 'in RUNS_DIR')}); export into another folder")
        before = {str(r.relative_to(dest)) for seeds in discover_runs(dest).values() for r in seeds.values()}
    done, skipped, todo = [], [], []
    for method, seeds in discover_runs(runs_dir).items():
        for run in seeds.values():
            rel = run.relative_to(runs_dir)
            if not is_finished(run, method, settings):
                skipped.append(str(rel))
                continue
            files = [run / f for f in RUN_FILES if (run / f).is_file()]
            files += sorted(p for p in (run / "eval").rglob("*") if p.suffix in (".csv", ".json"))
            for csv in [f for f in files if f.suffix == ".csv"]:  # the rewrite through pandas would hide a
                read_table(csv, columns=())                      # cut file: refused as the report refuses it
            todo += files
            done.append(str(rel))
    _copy(runs_dir / SWEEP_FILE, dest / SWEEP_FILE, digits)  # every file checked before the first is written
    for f in todo:
        _copy(f, dest / f.relative_to(runs_dir), digits)
    return {"runs": done, "skipped": skipped, "files": 1 + len(todo), "kept": sorted(before - set(done))}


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
    if res["kept"]:
        print(f"kept {len(res['kept'])} runs in DEST from an earlier export, not finished in RUNS_DIR now (reset "
              f"or removed there?): {', '.join(res['kept'])}")
    return 0
