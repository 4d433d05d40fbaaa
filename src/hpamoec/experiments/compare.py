"""``hpamoec compare``: the paper's claims under several sweeps, side by side.

``hpamoec report`` decides each claim for one sweep (experiments/stats.py: paired by seed, a 95 %
Student-t CI per comparison; a claim is *reproduced* when every comparison supports it, *not
reproduced* when any contradicts it, *inconclusive* otherwise). This command puts those verdicts
next to each other, one column per report and checkpoint, e.g. the paper table's recipe beside the
authors' (docs/results.md)::

    hpamoec compare paper=docs/results/full200k authors=docs/results/authors200k --out docs/results/recipes

It reads each report's ``claims.csv`` (one row per comparison) and recomputes nothing but the
per-claim verdict from those rows, so its cells are the reports' own. A report whose sweep tested
the best validation checkpoint too (``sim_best``, ``highd_best``) gets a *best* column beside its
*final* one. Written to ``OUT``: ``verdicts.md`` (one table per test scenario) and ``verdicts.csv``
(label, checkpoint, scenario, claim, verdict, the comparisons' counts and the seeds they paired).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Sequence

#: the tested scenarios (their final checkpoint) and the suffix of their best-checkpoint rows
BASE_SCENARIOS = ("sim", "highd")
BEST_SUFFIX = "_best"
MARKS = {"supports": "✓", "contradicts": "✗", "inconclusive": "?"}


def parse_labelled(items: Sequence[str]) -> list[tuple[str, Path]]:
    """``["paper=DIR", ...]`` -> ``[("paper", Path(DIR)), ...]``; a one-line error for a bad item
    or a label given twice."""
    out: list[tuple[str, Path]] = []
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label.strip() or not path.strip():
            raise ValueError(f"report {item!r}: expected LABEL=REPORT_DIR (e.g. paper=docs/results/full200k)")
        if any(label == seen for seen, _ in out):
            raise ValueError(f"report label {label!r} is given twice; each column needs its own label")
        out.append((label.strip(), Path(path.strip())))
    return out


def read_claims(report_dir: Path):
    """A report's ``claims.csv``, checked for the columns this command reads."""
    import pandas as pd

    path = report_dir / "claims.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist; make it with `hpamoec report RUNS_DIR --out {report_dir}`")
    df = pd.read_csv(path)
    missing = [c for c in ("scenario", "claim", "verdict", "seeds") if c not in df.columns]
    if missing:
        raise ValueError(f"{path} has no column {missing[0]!r} (not a claims.csv written by `hpamoec report`)")
    bad = sorted(set(df["verdict"]) - set(MARKS))
    if bad:
        raise ValueError(f"{path}: verdict {bad[0]!r} is none of {', '.join(MARKS)}")
    return df


def verdict_rows(reports: Sequence[tuple[str, Path]]) -> list[dict[str, Any]]:
    """One row per (report, checkpoint, scenario, claim) the reports tested."""
    from hpamoec.experiments.stats import CLAIMS, claim_verdict

    rows = []
    for label, report_dir in reports:
        df = read_claims(report_dir)
        for scenario in BASE_SCENARIOS:
            for checkpoint, name in (("final", scenario), ("best", scenario + BEST_SUFFIX)):
                part = df[df["scenario"] == name]
                if part.empty:
                    continue
                for c in CLAIMS:
                    got = part[part["claim"] == c.key]
                    verdicts = list(got["verdict"])
                    rows.append({"label": label, "checkpoint": checkpoint, "scenario": scenario, "claim": c.key,
                                 "text": c.text, "metric": c.metric, "verdict": claim_verdict(verdicts),
                                 **{v: verdicts.count(v) for v in MARKS},
                                 "seeds": int(got["seeds"].min()) if len(got) else 0})
    return rows


def verdicts_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """One table per scenario: a row per claim, a column per (label, checkpoint)."""
    from hpamoec.experiments.report import SCENARIO_TITLES
    from hpamoec.experiments.stats import CLAIMS

    blocks = []
    for scenario in BASE_SCENARIOS:
        mine = [r for r in rows if r["scenario"] == scenario]
        if not mine:
            continue
        cols = list(dict.fromkeys((r["label"], r["checkpoint"]) for r in mine))
        cell = {(r["label"], r["checkpoint"], r["claim"]): r for r in mine}
        seeds = {col: sorted({r["seeds"] for r in mine if (r["label"], r["checkpoint"]) == col and r["seeds"]})
                 for col in cols}
        head = [f"{label}, {ckpt} ({'/'.join(map(str, seeds[(label, ckpt)])) or '–'} seeds)" for label, ckpt in cols]
        lines = [f"**{SCENARIO_TITLES.get(scenario, scenario)}**", "",
                 "| claim | metric | " + " | ".join(head) + " |", "|---|---|" + "---|" * len(cols)]
        for c in CLAIMS:
            cells = []
            for label, ckpt in cols:
                r = cell.get((label, ckpt, c.key))
                if r is None or r["verdict"] == "not tested":
                    cells.append("not tested")
                    continue
                marks = " ".join(f"{MARKS[v]}{r[v]}" for v in MARKS if r[v])
                cells.append(f"**{r['verdict']}** {marks}")
            lines.append(f"| {c.text} | {c.metric} | " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    legend = ("Each cell: the claim's verdict, then how many of its paired comparisons support it (✓), "
              "contradict it (✗) or are inconclusive (?); 95 % paired Student-t CIs over seeds "
              "(experiments/stats.py). Generated by `hpamoec compare` from each report's claims.csv.")
    return "\n\n".join([legend, *blocks]) + "\n"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("reports", metavar="LABEL=REPORT_DIR", nargs="+",
                   help="a column label and a folder written by `hpamoec report` (its claims.csv), e.g. "
                        "paper=docs/results/full200k")
    p.add_argument("--out", required=True, help="folder for verdicts.md and verdicts.csv")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from hpamoec.utils.io import atomic_write_text

    reports = parse_labelled(args.reports)
    rows = verdict_rows(reports)  # every input read and checked before anything is written
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; compare writes a folder (verdicts.md, verdicts.csv)")
    out.mkdir(parents=True, exist_ok=True)
    cols = ["label", "checkpoint", "scenario", "claim", "metric", "verdict", *MARKS, "seeds"]
    for f in (atomic_write_text(out / "verdicts.md", verdicts_markdown(rows)),
              atomic_write_text(out / "verdicts.csv", pd.DataFrame(rows, columns=cols).to_csv(index=False))):
        print(f"wrote {f}")
    return 0
