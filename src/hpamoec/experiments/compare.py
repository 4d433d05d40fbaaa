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
*final* one. Written to ``OUT``:

- ``verdicts.md`` (one table per test scenario) and ``verdicts.csv`` (label, checkpoint, scenario,
  claim, verdict, the comparisons' counts and the seeds they paired);
- ``metrics.md`` and ``metrics.csv``: each method's metrics under every column, from the reports'
  ``per_seed.csv``: the mean over seeds with its 95 % percentile-bootstrap CI (as the report's
  intervals), and each column's paired difference from the first column (the first report's final
  checkpoint) over the seeds both have, with its 95 % Student-t CI and p-value. Seed s trains on
  the same roads and is tested on the same episodes under every recipe or preset, so the pairs
  share their random numbers (experiments/stats.py).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Sequence

#: the tested scenarios (their final checkpoint) and the suffix of their best-checkpoint rows
BASE_SCENARIOS = ("sim", "highd")
BEST_SUFFIX = "_best"


def checkpoints_of(scenario: str) -> tuple[tuple[str, str], ...]:
    """``(checkpoint, the report's scenario name)`` of a tested scenario: its final checkpoint's
    rows and its best validation checkpoint's (``<scenario>_best``)."""
    return ("final", scenario), ("best", scenario + BEST_SUFFIX)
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
            for checkpoint, name in checkpoints_of(scenario):
                part = df[df["scenario"] == name]
                if part.empty:
                    continue
                for c in CLAIMS:
                    got = part[part["claim"] == c.key]
                    verdicts = list(got["verdict"])
                    rows.append({"label": label, "checkpoint": checkpoint, "scenario": scenario, "claim": c.key,
                                 "text": c.text, "metric": c.metric, "verdict": claim_verdict(verdicts, len(c.others)),
                                 **{v: verdicts.count(v) for v in MARKS}, "not_compared": len(c.others) - len(verdicts),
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
                marks = " ".join([f"{MARKS[v]}{r[v]}" for v in MARKS if r[v]]
                                 + ([f"({r['not_compared']} not compared)"] if r["not_compared"] else []))
                cells.append(f"**{r['verdict']}** {marks}")
            lines.append(f"| {c.text} | {c.metric} | " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    legend = ("Each cell: the claim's verdict, then how many of its paired comparisons support it (✓), "
              "contradict it (✗) or are inconclusive (?), and how many it names could not be made (a method "
              "missing, or fewer than 2 shared seeds); 95 % paired Student-t CIs over seeds "
              "(experiments/stats.py). Generated by `hpamoec compare` from each report's claims.csv.")
    return "\n\n".join([legend, *blocks]) + "\n"


def read_per_seed(report_dir: Path):
    """A report's ``per_seed.csv``, checked for the columns this command reads."""
    import pandas as pd

    from hpamoec.experiments.report import CI_METRICS

    path = report_dir / "per_seed.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist; make it with `hpamoec report RUNS_DIR --out {report_dir}`")
    df = pd.read_csv(path)
    missing = [c for c in ("scenario", "method", "run_seed", *CI_METRICS) if c not in df.columns]
    if missing:
        raise ValueError(f"{path} has no column {missing[0]!r} (not a per_seed.csv written by `hpamoec report`)")
    return df


def metric_rows(reports: Sequence[tuple[str, Path]]) -> list[dict[str, Any]]:
    """One row per (scenario, metric, method, label, checkpoint): mean [bootstrap CI] over seeds,
    and the paired difference from the first column (NaN in the first column itself)."""
    from hpamoec.agents.methods import METHODS
    from hpamoec.experiments.report import CI_METRICS
    from hpamoec.experiments.stats import mean_ci, paired_difference

    tables = [(label, read_per_seed(d)) for label, d in reports]
    rows = []
    for scenario in BASE_SCENARIOS:
        cols = [(label, ckpt, df[df["scenario"] == name]) for label, df in tables
                for ckpt, name in checkpoints_of(scenario)]
        cols = [c for c in cols if not c[2].empty]
        if not cols:
            continue
        methods = [m for m in METHODS if any((c[2]["method"] == m).any() for c in cols)]
        for metric in CI_METRICS:
            for method in methods:
                ref = None
                for label, ckpt, df in cols:
                    mine = df[df["method"] == method]
                    if mine.empty:
                        continue
                    by_seed = {int(s): float(v) for s, v in zip(mine["run_seed"], mine[metric])}
                    mean, lo, hi = mean_ci([by_seed[s] for s in sorted(by_seed)])
                    row = {"scenario": scenario, "metric": metric, "method": method, "label": label,
                           "checkpoint": ckpt, "mean": mean, "ci_lo": lo, "ci_hi": hi, "seeds": len(by_seed),
                           "vs": "", "delta": math.nan, "delta_lo": math.nan, "delta_hi": math.nan,
                           "p_paired_t": math.nan, "pairs": 0}
                    if ref is None:
                        ref = (f"{label}, {ckpt}", by_seed)
                    else:
                        d = paired_difference(by_seed, ref[1])
                        row.update(vs=ref[0], delta=d["delta"], delta_lo=d["lo"], delta_hi=d["hi"],
                                   p_paired_t=d["p"], pairs=len(d["seeds"]))
                    rows.append(row)
    return rows


def metrics_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """Per scenario and metric: a row per method, mean [CI] per column, then each column's
    paired difference from the first."""
    from hpamoec.experiments.report import CI_METRICS, SCENARIO_TITLES, TABLE_COLUMNS, fmt_metric, plain_label

    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    blocks = [("Cells: mean over seeds [95 % percentile-bootstrap CI]; Δ: the paired difference from the first "
               "column over the seeds both have, mean [95 % Student-t CI] (p, paired t). Generated by "
               "`hpamoec compare` from each report's per_seed.csv.")]
    for scenario in BASE_SCENARIOS:
        mine = [r for r in rows if r["scenario"] == scenario]
        if not mine:
            continue
        cols = list(dict.fromkeys((r["label"], r["checkpoint"]) for r in mine))
        blocks.append(f"### {SCENARIO_TITLES.get(scenario, scenario)}")
        for metric in CI_METRICS:
            cell = {(r["method"], r["label"], r["checkpoint"]): r for r in mine if r["metric"] == metric}
            methods = list(dict.fromkeys(r["method"] for r in mine if r["metric"] == metric))
            head = [f"{a}, {b}" for a, b in cols] + [f"Δ {a}, {b}" for a, b in cols[1:]]
            lines = [f"**{heads[metric]}**", "", "| method | " + " | ".join(head) + " |",
                     "|---|" + "---|" * len(head)]
            for method in methods:
                means, deltas = [], []
                for i, (label, ckpt) in enumerate(cols):
                    r = cell.get((method, label, ckpt))
                    if r is None:
                        means.append("–")
                        deltas += ["–"] if i else []
                        continue
                    ci = f" [{fmt_metric(r['ci_lo'], metric)}, {fmt_metric(r['ci_hi'], metric)}]" if math.isfinite(r["ci_lo"]) else ""
                    means.append(f"{fmt_metric(r['mean'], metric)}{ci} ({r['seeds']})")
                    if i:
                        p = f"p = {r['p_paired_t']:.2g}" if math.isfinite(r["p_paired_t"]) else "p –"
                        deltas.append(f"{fmt_metric(r['delta'], metric)} [{fmt_metric(r['delta_lo'], metric)}, "
                                      f"{fmt_metric(r['delta_hi'], metric)}] ({p}, {r['pairs']} pairs)")
                lines.append(f"| {plain_label(method)} | " + " | ".join(means + deltas) + " |")
            blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("reports", metavar="LABEL=REPORT_DIR", nargs="+",
                   help="a column label and a folder written by `hpamoec report` (its claims.csv), e.g. "
                        "paper=docs/results/full200k")
    p.add_argument("--out", required=True, help="folder for verdicts.md/.csv and metrics.md/.csv")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from hpamoec.utils.io import atomic_write_text

    reports = parse_labelled(args.reports)
    rows = verdict_rows(reports)  # every input read and checked before anything is written
    mrows = metric_rows(reports)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; compare writes a folder (verdicts.md/.csv, metrics.md/.csv)")
    out.mkdir(parents=True, exist_ok=True)
    cols = ["label", "checkpoint", "scenario", "claim", "metric", "verdict", *MARKS, "not_compared", "seeds"]
    mcols = ["scenario", "metric", "method", "label", "checkpoint", "mean", "ci_lo", "ci_hi", "seeds", "vs", "delta",
             "delta_lo", "delta_hi", "p_paired_t", "pairs"]
    for f in (atomic_write_text(out / "verdicts.md", verdicts_markdown(rows)),
              atomic_write_text(out / "verdicts.csv", pd.DataFrame(rows, columns=cols).to_csv(index=False)),
              atomic_write_text(out / "metrics.md", metrics_markdown(mrows)),
              atomic_write_text(out / "metrics.csv", pd.DataFrame(mrows, columns=mcols).to_csv(index=False))):
        print(f"wrote {f}")
    return 0
