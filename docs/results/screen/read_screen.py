"""Reads the factor screen by the rule docs/results.md fixed before its first run ("The factor
screen": the design, the rows and the decision rule), so that reading it is one command and no
choice is left to the reader. Written before any row was read.

    python docs/results/screen/read_screen.py results/screen100k [--out docs/results/screen/table.md]

- A method's numbers are printed only when every planned seed-0 run of it is in (the rule); until
  then the missing runs are listed and nothing of that method is shown.
- Per row and method: the last three validations of each seed (80k, 90k, 100k), averaged over
  those and over the seeds in: val NL (completed changes), NL crossings, AS, AR, CR per episode;
  and, over the last 10 % of training, the ``lane/*`` signals (per 1,000 decisions) and the
  pinned share of each option parameter.
- The decision (rules 1, 2 and 4) is made only when every planned run of HPA-MoEC, both seeds, is
  in; SAC-H's rows are reported beside (rule 3).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import pandas as pd

SEEDS = (0, 1)
PLANNED = {"hpa-moec": tuple(f"F{i}" for i in range(11)) + ("E1", "E2", "E3"),
           "sac-h": tuple(f"F{i}" for i in range(9))}
PAPER_ROWS = tuple(f"F{i}" for i in range(1, 11))  # paper and authors' items only (rule 2)
EXTENSION_ROWS = ("E1", "E2", "E3")
LAST_VALIDATIONS = 3
LATE_FRACTION = 0.1
NL_MIN, CR_MAX = 3.0, 20.0  # rule 1: completed changes per 200-s episode, % of episodes unsafe
TIE_AR, EXTENSION_MARGIN = 0.003, 0.005  # rules 2 and 4
VAL = ("NL", "NL_crossings", "AS", "AR", "CR_episode")
LANE = ("requests", "completed", "aborted", "offroad_requests")


def run_dir(root: Path, row: str, method: str, seed: int) -> Path:
    return root / row / method / f"seed{seed}"


def is_in(root: Path, row: str, method: str, seed: int) -> bool:
    return (run_dir(root, row, method, seed) / "trained").is_file()


def missing(root: Path, method: str, seeds: Sequence[int]) -> list[str]:
    return [f"{row} seed {s}" for s in seeds for row in PLANNED[method] if not is_in(root, row, method, s)]


def run_numbers(path: Path) -> dict[str, float]:
    """One run's numbers from its progress.csv (module doc)."""
    df = pd.read_csv(path / "progress.csv")
    val = df.dropna(subset=["val/AR"]).tail(LAST_VALIDATIONS)
    out = {f"val_{k}": float(val[f"val/{k}"].mean()) for k in VAL}
    late = df[df["step"] >= (1.0 - LATE_FRACTION) * df["step"].max()]
    out.update({f"lane_{k}": float(late[f"lane/{k}"].mean()) for k in LANE if f"lane/{k}" in late})
    out.update({c.replace("health/", ""): float(late[c].mean()) for c in df.columns
                if c.startswith("health/pinned_") and c.count("_") == 2})
    return out


def changes_from_defaults(root: Path, row: str, method: str, seed: int) -> int:
    """How many settings a row changes from today's defaults (rule 2's tie-break): the ``--set`` and
    ``--env-set`` items its config.json records under ``overrides``, nested env keys counted one by
    one. (Comparing whole configs with F0's counted keys that F0's older commit did not write yet.)"""
    def leaves(d: Any) -> int:
        return sum(leaves(v) for v in d.values()) if isinstance(d, Mapping) else 1

    over = json.loads((run_dir(root, row, method, seed) / "config.json").read_text())["overrides"]
    return leaves(over.get("set", {})) + leaves(over.get("env_set", {}))


def table(root: Path, method: str, seeds: Sequence[int]) -> pd.DataFrame:
    """A row per screen row of ``method``: its numbers, each the mean over the seeds that are in."""
    rows = []
    for row in PLANNED[method]:
        got = [run_numbers(run_dir(root, row, method, s)) for s in seeds if is_in(root, row, method, s)]
        if got:
            mean = pd.DataFrame(got).mean().to_dict()
            rows.append({"row": row, "seeds": len(got), **mean,
                         "changes": changes_from_defaults(root, row, method, seeds[0]),
                         "changes_lanes": mean["val_NL"] >= NL_MIN and mean["val_CR_episode"] <= CR_MAX})
    return pd.DataFrame(rows).set_index("row")


def decide(t: pd.DataFrame) -> dict[str, Any]:
    """Rules 1, 2 and 4 on HPA-MoEC's table (every planned run in). When no paper row changes lanes
    the decided paper setting is today's defaults, so rule 4 measures an extension against F0."""
    paper = t.loc[[r for r in PAPER_ROWS if r in t.index]]
    works = paper[paper["changes_lanes"]]
    if works.empty:
        safe = paper[paper["val_CR_episode"] <= CR_MAX]
        nearest = safe["val_NL"].idxmax() if len(safe) else None
        paper_row, reference = None, "F0"
        outcome = ("no setting of the paper's method makes HPA-MoEC change lanes; the sweep keeps today's "
                   f"defaults (nearest: {nearest})")
    else:
        best_ar = works["val_AR"].max()
        tied = works[works["val_AR"] >= best_ar - TIE_AR]
        paper_row = reference = tied.sort_values(["changes", "val_AR"], ascending=[True, False]).index[0]
        nearest, outcome = None, f"the paper's method: {paper_row}"
    ext = t.loc[[r for r in EXTENSION_ROWS if r in t.index]]
    ext = ext[ext["changes_lanes"] & (ext["val_AR"] >= t.loc[reference, "val_AR"] + EXTENSION_MARGIN)]
    ext_row = ext["val_AR"].idxmax() if len(ext) else None
    outcome += (f"; an extension's sweep: {ext_row}" if ext_row else
                f"; no extension changes lanes and beats {reference} by {EXTENSION_MARGIN} AR")
    return {"paper": paper_row, "nearest": nearest, "extension": ext_row, "outcome": outcome}


def markdown(t: pd.DataFrame) -> str:
    """The table as Markdown, numbers to 3 decimals."""
    cells = lambda v: f"{v:.3f}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| row | " + " | ".join(t.columns) + " |", "|" + "---|" * (len(t.columns) + 1)]
    lines += [f"| {row} | " + " | ".join(cells(v) for v in r) + " |" for row, r in zip(t.index, t.itertuples(index=False))]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("results", type=Path)
    p.add_argument("--out", type=Path, default=None, help="also write the tables and the outcome as Markdown")
    args = p.parse_args(argv)
    parts = []
    for method in PLANNED:
        gap = missing(args.results, method, (0,))
        if gap:
            parts.append(f"## {method}\n\nnot read: seed-0 runs still missing ({', '.join(gap)})\n")
            continue
        t = table(args.results, method, SEEDS)
        parts.append(f"## {method}\n\n{markdown(t)}\n")
        if method == "hpa-moec":
            gap = missing(args.results, method, SEEDS)
            parts.append(f"**Decision:** {decide(t)['outcome']}\n" if not gap else
                         f"**Decision:** not yet (runs still missing: {', '.join(gap)})\n")
    text = "\n".join(parts)
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
