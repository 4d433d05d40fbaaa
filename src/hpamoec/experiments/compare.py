"""``hpamoec compare``: the paper's claims under several sweeps, side by side.

``hpamoec report`` decides each claim for one sweep (experiments/stats.py: paired by seed, a 95 %
Student-t CI per comparison; a claim is *reproduced* when every comparison supports it, *not
reproduced* when any contradicts it, *inconclusive* otherwise). This command puts those verdicts
next to each other, one column per report and checkpoint, e.g. the paper table's recipe beside the
authors' (docs/results.md)::

    hpamoec compare paper=docs/results/full200k authors=docs/results/authors200k --out docs/results/recipes

Columns are paired seed by seed, so their sweeps must have tested the same episodes: the reports'
``settings.json`` (written by ``hpamoec report``) must agree on ``sweep.PAIRED_KEYS`` (test
episodes, their seed, the scenario's env settings, the engine, the replay speed), else the command
is refused; the settings in which they differ (the recipe, the preset, ...) head ``verdicts.md``.
A report made before settings.json existed is compared with a note that this was not checked;
a report that left unfinished runs out (its settings.json ``unfinished``) is named with them.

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
  share their random numbers (experiments/stats.py);
- ``pairs.md`` and ``pairs.csv``: every seed's value under every column and its difference from
  the same seed's first column (every seed reported; a check on few seeds, such as docs/results.md's
  size check, is decided on these pairs).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from hpamoec.experiments.scenarios import SCENARIO_NAMES

#: the tested scenarios (their final checkpoint) and the suffix of their best-checkpoint rows
BASE_SCENARIOS = SCENARIO_NAMES  # the registered test scenarios (experiments/scenarios.py)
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
        twin = next((seen for seen, d in out if d.resolve() == Path(path.strip()).resolve()), None)
        if twin is not None:
            raise ValueError(f"report {path.strip()} is given twice ({twin!r} and {label.strip()!r}); a column "
                             f"compared with itself shows no difference")
        out.append((label.strip(), Path(path.strip())))
    return out


def read_claims(report_dir: Path):
    """A report's ``claims.csv``, checked for the columns this command reads."""
    from hpamoec.utils.io import read_csv_frame

    path = report_dir / "claims.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist; make it with `hpamoec report RUNS_DIR --out {report_dir}`")
    df = read_csv_frame(path)
    missing = [c for c in ("scenario", "claim", "verdict", "seeds") if c not in df.columns]
    if missing:
        raise ValueError(f"{path} has no column {missing[0]!r} (not a claims.csv written by `hpamoec report`)")
    bad = sorted(set(df["verdict"]) - set(MARKS))
    if bad:
        raise ValueError(f"{path}: verdict {bad[0]!r} is none of {', '.join(MARKS)}")
    return df


def read_settings(report_dir: Path) -> dict[str, Any] | None:
    """A report's ``settings.json``; None for a report made before it was written."""
    from hpamoec.experiments.report.command import SETTINGS_FILE
    from hpamoec.utils.io import read_json

    path = report_dir / SETTINGS_FILE
    if not path.is_file():
        return None
    data = read_json(path, None)
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not a JSON object of sweep settings (not written by `hpamoec report`)")
    return data


def check_settings(reports: Sequence[tuple[str, Path]]) -> tuple[list[str], list[str], list[str]]:
    """Refuse reports whose seeds cannot be paired (they differ on ``sweep.PAIRED_KEYS``); return
    ``(the settings the columns differ in, one line each; the labels whose settings are unknown;
    one line per label whose report left unfinished runs out, from its settings.json)``."""
    from hpamoec.experiments.runs import COMPARABLE_KEYS, PAIRED_KEYS, comparable_diff, setting_of
    from hpamoec.utils.runlog import describe_diff

    got = [(label, d, read_settings(d)) for label, d in reports]
    known = [g for g in got if g[2] is not None]
    differ_keys: dict[str, None] = {}
    if known:
        _, first_dir, first = known[0]
        for label, d, st in known[1:]:
            diff = comparable_diff(first, st, PAIRED_KEYS)
            if diff:
                raise ValueError(f"{d} tested other episodes than {first_dir} ({describe_diff(diff, f'in {first_dir}', f'in {d}')}): "
                                 f"their seeds cannot be paired")
            differ_keys.update((k, None) for k, _, _ in comparable_diff(first, st))

    def shown(st: dict[str, Any], key: str) -> str:  # a method a sweep does not plan has no --set to show
        v = setting_of(st, key)
        return "\"not run\"" if v is None and key.startswith("overrides.") else json.dumps(v)

    keys = [k for k in COMPARABLE_KEYS if k in differ_keys] + [k for k in differ_keys if k.startswith("overrides.")]
    differ = [f"{key}: " + ", ".join(f"{shown(st, key)} ({label})" for label, _, st in known) for key in keys]
    unknown = [label for label, _, st in got if st is None]
    unfinished = [f"{label}: {len(st['unfinished'])} of its sweep's runs are not finished and not in its column "
                  f"({'; '.join(st['unfinished'][:3])}{'; ...' if len(st['unfinished']) > 3 else ''}; all in {d / 'report.md'})"
                  for label, d, st in known if st.get("unfinished")]
    return differ, unknown, unfinished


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


def verdicts_markdown(rows: Sequence[dict[str, Any]], differ: Sequence[str] = (), unknown: Sequence[str] = (),
                      unfinished: Sequence[str] = ()) -> str:
    """One table per scenario: a row per claim, a column per (label, checkpoint); headed by the
    settings the columns' sweeps differ in, the labels whose settings are unknown and the labels
    whose sweeps have unfinished runs."""
    from hpamoec.experiments.report.tables import SCENARIO_TITLES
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
    head = ["The columns' sweeps differ in: " + "; ".join(differ) + "." if differ else
            "The columns' sweeps differ in none of their settings (sweep.COMPARABLE_KEYS)."]
    if unknown:
        head.append(f"Settings not known for {', '.join(unknown)} (a report made before settings.json was written): "
                    f"not checked that its test episodes are the others'.")
    head += [f"Unfinished runs, {line}." for line in unfinished]
    if not blocks:  # e.g. reports of one method each (the size check): their metrics are paired in metrics.md, pairs.md
        blocks = ["No claim could be tested in these reports (each pairs two methods over 2+ shared seeds); the "
                  "columns' metrics are side by side in metrics.md, seed by seed in pairs.md."]
    return "\n\n".join([legend, " ".join(head), *blocks]) + "\n"


def read_per_seed(report_dir: Path):
    """A report's ``per_seed.csv``, checked for the columns this command reads and each value as
    the report checks an evaluation CSV's (:func:`hpamoec.experiments.report.inputs.read_table`): a
    number within its range, and measured, except ``NL``, which is empty (NaN) where the seed's
    evaluation CSV is from before NL_crossings (report/inputs.py legacy_nl)."""
    from hpamoec.experiments.report.inputs import EVAL_RANGES, legacy_nl, read_table
    from hpamoec.experiments.report.tables import CI_METRICS, TABLE_METRICS

    path = report_dir / "per_seed.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist; make it with `hpamoec report RUNS_DIR --out {report_dir}`")
    ranges = {"run_seed": (0, math.inf, "a seed"), "episodes": (1, math.inf, "a count"),
              **{k: EVAL_RANGES[k] for k in TABLE_METRICS}}
    df = read_table(path, columns=(), ranges=ranges, blank=("NL",),
                    redo=f"make it again with `hpamoec report RUNS_DIR --out {report_dir}`")
    legacy_nl(df)
    missing = [c for c in ("scenario", "method", "run_seed", *CI_METRICS) if c not in df.columns]
    if missing:
        raise ValueError(f"{path} has no column {missing[0]!r} (not a per_seed.csv written by `hpamoec report`)")
    return df


def seed_columns(tables, scenario: str) -> list[tuple[str, str, Any]]:
    """``(label, checkpoint, that column's per_seed rows)`` of ``scenario``, the columns that have any."""
    cols = [(label, ckpt, df[df["scenario"] == name]) for label, df in tables for ckpt, name in checkpoints_of(scenario)]
    return [c for c in cols if not c[2].empty]


def values_by_seed(df, method: str, metric: str) -> dict[int, float]:
    """The seeds' values; NaN (not measured: NL in a report from before NL_crossings) is left out."""
    mine = df[df["method"] == method]
    return {int(s): float(v) for s, v in zip(mine["run_seed"], mine[metric]) if math.isfinite(float(v))}


def pair_rows(tables: Sequence[tuple[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scenario, metric, method, seed, label, checkpoint): the seed's value and its
    difference from the same seed's first column (NaN in the first column, or where that seed
    has no first-column value). ``tables``: ``(label, its report's per_seed.csv)`` per column."""
    from hpamoec.agents.methods import METHODS
    from hpamoec.experiments.report.tables import CI_METRICS

    rows = []
    for scenario in BASE_SCENARIOS:
        cols = seed_columns(tables, scenario)
        methods = [m for m in METHODS if any((c[2]["method"] == m).any() for c in cols)]
        for metric in CI_METRICS:
            for method in methods:
                values = [(label, ckpt, values_by_seed(df, method, metric)) for label, ckpt, df in cols]
                ref = next((v for v in values if v[2]), None)
                for seed in sorted(set().union(*(v[2] for v in values))):
                    for label, ckpt, by_seed in values:
                        if seed not in by_seed:
                            continue
                        first = (label, ckpt) == ref[:2]
                        delta = by_seed[seed] - ref[2][seed] if not first and seed in ref[2] else math.nan
                        rows.append({"scenario": scenario, "metric": metric, "method": method, "run_seed": seed,
                                     "label": label, "checkpoint": ckpt, "value": by_seed[seed],
                                     "vs": "" if first else f"{ref[0]}, {ref[1]}", "delta": delta})
    return rows


def _tables(rows: Sequence[dict[str, Any]], intro: str, keys: tuple[str, ...], render: Any) -> str:
    """Per scenario and metric, a table: a row per key (the row fields ``keys``, a method first), a
    column per (label, checkpoint), then a Δ column per later one. ``render(metric, got)`` gives a
    row's cells from its row per column (None where that column has none)."""
    from hpamoec.experiments.report.tables import CI_METRICS, SCENARIO_TITLES, TABLE_COLUMNS, plain_label

    heads = {k: h for k, h, _, _ in TABLE_COLUMNS}
    key_heads = {"method": "method", "run_seed": "seed"}
    blocks = [intro]
    for scenario in BASE_SCENARIOS:
        mine = [r for r in rows if r["scenario"] == scenario]
        if not mine:
            continue
        cols = list(dict.fromkeys((r["label"], r["checkpoint"]) for r in mine))
        blocks.append(f"### {SCENARIO_TITLES.get(scenario, scenario)}")
        for metric in CI_METRICS:
            of_metric = [r for r in mine if r["metric"] == metric]
            cell = {(*(r[k] for k in keys), r["label"], r["checkpoint"]): r for r in of_metric}
            names = list(dict.fromkeys(tuple(r[k] for k in keys) for r in of_metric))
            if not names:  # e.g. NL (completed changes) of runs logged before it existed
                blocks.append(f"**{heads[metric]}**: no values in any column.")
                continue
            head = [key_heads[k] for k in keys] + [f"{a}, {b}" for a, b in cols] + [f"Δ {a}, {b}" for a, b in cols[1:]]
            lines = [f"**{heads[metric]}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for name in names:
                got = [cell.get((*name, label, ckpt)) for label, ckpt in cols]
                lines.append("| " + " | ".join([plain_label(name[0]), *map(str, name[1:]), *render(metric, got)]) + " |")
            blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def pairs_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """Per scenario and metric: a row per method and seed, the value per column, then each
    column's difference from the first."""
    from hpamoec.experiments.report.tables import fmt_metric

    def cells(metric: str, got: list[Any]) -> list[str]:
        values = ["–" if r is None else fmt_metric(r["value"], metric) for r in got]
        return values + ["–" if r is None or not math.isfinite(r["delta"]) else fmt_metric(r["delta"], metric)
                         for r in got[1:]]

    return _tables(rows, "Cells: each seed's value; Δ: its difference from the same seed's first column. Generated "
                         "by `hpamoec compare` from each report's per_seed.csv.", ("method", "run_seed"), cells)


def metric_rows(tables: Sequence[tuple[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scenario, metric, method, label, checkpoint): mean [bootstrap CI] over seeds,
    and the paired difference from the first column (NaN in the first column itself); ``tables``
    as :func:`pair_rows`'s."""
    from hpamoec.agents.methods import METHODS
    from hpamoec.experiments.report.tables import CI_METRICS
    from hpamoec.experiments.stats import mean_ci, paired_difference

    rows = []
    for scenario in BASE_SCENARIOS:
        cols = seed_columns(tables, scenario)
        if not cols:
            continue
        methods = [m for m in METHODS if any((c[2]["method"] == m).any() for c in cols)]
        for metric in CI_METRICS:
            for method in methods:
                ref = None
                for label, ckpt, df in cols:
                    by_seed = values_by_seed(df, method, metric)
                    if not by_seed:
                        continue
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
    from hpamoec.experiments.report.tables import fmt_metric

    def cells(metric: str, got: list[Any]) -> list[str]:
        means, deltas = [], []
        for i, r in enumerate(got):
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
        return means + deltas

    return _tables(rows, "Cells: mean over seeds [95 % percentile-bootstrap CI]; Δ: the paired difference from the "
                         "first column over the seeds both have, mean [95 % Student-t CI] (p, paired t). Generated by "
                         "`hpamoec compare` from each report's per_seed.csv.", ("method",), cells)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("reports", metavar="LABEL=REPORT_DIR", nargs="+",
                   help="a column label and a folder written by `hpamoec report` (its claims.csv), e.g. "
                        "paper=docs/results/full200k")
    p.add_argument("--out", required=True, help="folder for verdicts.md/.csv, metrics.md/.csv and pairs.md/.csv")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from hpamoec.utils.io import atomic_write_text

    reports = parse_labelled(args.reports)
    differ, unknown, unfinished = check_settings(reports)  # every input read and checked before anything is written
    rows = verdict_rows(reports)
    tables = [(label, read_per_seed(d)) for label, d in reports]
    mrows, prows = metric_rows(tables), pair_rows(tables)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; compare writes a folder (verdicts.md/.csv, metrics.md/.csv, pairs.md/.csv)")
    out.mkdir(parents=True, exist_ok=True)
    cols = ["label", "checkpoint", "scenario", "claim", "metric", "verdict", *MARKS, "not_compared", "seeds"]
    mcols = ["scenario", "metric", "method", "label", "checkpoint", "mean", "ci_lo", "ci_hi", "seeds", "vs", "delta",
             "delta_lo", "delta_hi", "p_paired_t", "pairs"]
    pcols = ["scenario", "metric", "method", "run_seed", "label", "checkpoint", "value", "vs", "delta"]
    for label in unknown:
        print(f"hpamoec compare: note: {label}'s report has no settings.json (made before it was written): not checked "
              f"that it tested the same episodes as the others", file=sys.stderr)
    for line in unfinished:
        print(f"hpamoec compare: note: {line}", file=sys.stderr)
    for f in (atomic_write_text(out / "verdicts.md", verdicts_markdown(rows, differ, unknown, unfinished)),
              atomic_write_text(out / "verdicts.csv", pd.DataFrame(rows, columns=cols).to_csv(index=False)),
              atomic_write_text(out / "metrics.md", metrics_markdown(mrows)),
              atomic_write_text(out / "metrics.csv", pd.DataFrame(mrows, columns=mcols).to_csv(index=False)),
              atomic_write_text(out / "pairs.md", pairs_markdown(prows)),
              atomic_write_text(out / "pairs.csv", pd.DataFrame(prows, columns=pcols).to_csv(index=False))):
        print(f"wrote {f}")
    return 0
