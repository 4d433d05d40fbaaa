"""``hpamoec report``: :func:`make_report`, which checks every input of a sweep and then writes the
report folder part by part, and the command line."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.experiments.paper_results import PAPER_TABLES
from hpamoec.experiments.report.analyses import (LATE_FRACTION, budget_markdown, budget_table, claims_for,
                                                 claims_markdown, interval_markdown, interval_table,
                                                 late_window_per_seed, reference_markdown, reference_rows,
                                                 trend_markdown, trend_rows)
from hpamoec.experiments.report.figures import (figure_budget, figure_eu, figure_exploration, figure_test_boxes,
                                                figure_training)
from hpamoec.experiments.report.health import health_markdown, health_rows
from hpamoec.experiments.report.inputs import (check_training_logs, discover_sweeps, load_budget_episodes,
                                               load_test_episodes, training_returns, unfinished_runs)
from hpamoec.experiments.report.tables import (GROUPS, REPORT_SCENARIOS, SCENARIO_TITLES, latex_table,
                                               markdown_table, per_seed_metrics, summarize_seeds, table_rows)
from hpamoec.utils.io import atomic_write_json, atomic_write_text

SETTINGS_FILE = "settings.json"  # REPORT/settings.json: the settings of the sweep(s) reported on


def make_report(runs_dirs: str | Path | Sequence[str | Path], out: str | Path | None = None,
                figures: bool = True) -> dict[str, Any]:
    """Write every table and figure of one sweep folder, or of several that ran the same sweep
    (:func:`discover_sweeps`; then ``out`` is required); returns ``{"files": [...], "summary":
    DataFrame, ...}``. Every input is read and checked before the first file is written."""
    dirs = [Path(runs_dirs)] if isinstance(runs_dirs, (str, Path)) else [Path(d) for d in runs_dirs]
    # read and check every input, then the numbers of the tables
    out = _report_folder(dirs, out)
    runs, settings, unfinished = _finished_runs(dirs)
    episodes = load_test_episodes(runs, settings)
    progress = check_training_logs(runs)
    budget_episodes = load_budget_episodes(settings, runs) if len(episodes) else None
    per_seed = per_seed_metrics(episodes) if len(episodes) else None
    summary = summarize_seeds(per_seed) if per_seed is not None else None
    scenarios = [s for s in REPORT_SCENARIOS if summary is not None and (summary["scenario"] == s).any()]

    # write: settings.json, the tables and analyses, the figures, report.md; then remove an earlier report's rest
    out.mkdir(parents=True, exist_ok=True)
    page = _Page(out, _preamble(dirs, settings, unfinished))
    page.files.append(atomic_write_json(out / SETTINGS_FILE, {"sweeps": [str(d) for d in dirs], **settings,
                                                              "unfinished": unfinished}))
    btab = None
    if per_seed is not None:
        _write_tables(page, summary, per_seed, scenarios)
        train_ret = training_returns(runs)
        _write_claims(page, per_seed, train_ret, scenarios)
        _write_references(page, per_seed, scenarios)
        if len(budget_episodes):
            btab = budget_table(budget_episodes)
            per_point = int(btab["episodes"].max())  # test episodes per (method, seed, budget)
            _write_budget(page, btab, per_point)
            _write_trend(page, budget_episodes, per_point)
            _write_late_window(page, budget_episodes, int(settings["steps"]), train_ret, per_point)
    _write_health(page, health_rows(progress))
    if figures:
        _write_figures(page, runs, episodes, btab, scenarios)
    _write_page(page, runs)
    _remove_earlier_files(page)
    return {"files": page.files, "summary": summary, "per_seed": per_seed, "episodes": episodes, "out": out}


@dataclass
class _Page:
    """The report folder being written: ``files``, every file written so far in order, and ``md``,
    the lines of report.md (every table and figure on one page)."""
    out: Path
    md: list[str]
    files: list[Path] = field(default_factory=list)

    def write(self, name: str, text: str) -> None:
        self.files.append(atomic_write_text(self.out / name, text))

    def section(self, heading: str, *lines: str) -> None:
        self.md += [f"## {heading}", "", *lines]

    def table_section(self, stem: str, rows: Sequence[Mapping[str, Any]], text: str, heading: str) -> None:
        """``rows`` to ``<stem>.csv``, ``text`` to ``<stem>.md`` and under ``heading`` in report.md."""
        import pandas as pd

        self.write(f"{stem}.csv", pd.DataFrame(rows).to_csv(index=False))
        self.write(f"{stem}.md", text)
        self.section(heading, text)


def _report_folder(dirs: Sequence[Path], out: str | Path | None) -> Path:
    """``out``, or ``RUNS_DIR/report`` of one folder; refused for several folders without it, or a file."""
    if out is None and len(dirs) > 1:
        raise ValueError("a report of several sweep folders needs --out (the default, RUNS_DIR/report, "
                         "is one folder's)")
    out = Path(out) if out is not None else dirs[0] / "report"
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; the report writes a folder of tables and figures")
    return out


def _finished_runs(dirs: Sequence[Path]) -> tuple[dict[str, dict[int, Path]], dict[str, Any], list[str]]:
    """The finished runs of the sweep folder(s), their settings and a phrase naming each planned run
    left out (:func:`unfinished_runs`), said on stderr; refused when no run is finished."""
    from hpamoec.experiments.runs import runs_of

    runs, settings = discover_sweeps(dirs)
    if not runs:
        raise FileNotFoundError(f"{dirs[0] if len(dirs) == 1 else ' + '.join(map(str, dirs))} holds no <method>/seed<S> run folders "
                                f"(methods: {', '.join(METHODS)})")
    left_out = unfinished_runs(runs, settings)
    unfinished = [phrase for _, _, phrase in left_out]
    if not settings:
        print(f"hpamoec report: note: {dirs[0]} has no sweep.json: its runs are reported as they are, not checked "
              f"to be finished nor their tests to be the same episodes", file=sys.stderr)
    if left_out:
        drop = {(m, s) for m, s, _ in left_out}
        runs = {m: kept for m, seeds in runs.items() if (kept := {s: d for s, d in seeds.items() if (m, s) not in drop})}
        print(f"hpamoec report: note: {len(unfinished)} of the sweep's {len(runs_of(settings))} runs are not finished and "
              f"are left out of the tables and claims: {'; '.join(unfinished[:4])}{'; ...' if len(unfinished) > 4 else ''} "
              f"(all in report.md; `hpamoec status RUNS_DIR`)", file=sys.stderr)
        if not runs:
            raise ValueError(f"{' + '.join(map(str, dirs))} holds no finished run yet (`hpamoec status` shows where each stands); "
                             f"a report is made from finished runs")
    return runs, settings, unfinished


def _preamble(dirs: Sequence[Path], settings: Mapping[str, Any], unfinished: Sequence[str]) -> list[str]:
    """report.md's title, what a cell is, and the runs left out."""
    from hpamoec.experiments.runs import runs_of

    title = " + ".join(f"`{d}`" for d in dirs)
    md = [f"# Report of {title}", "",
          "Cells: mean ± sample std over seeds of each seed's value over its test episodes (CR per step "
          "pools the episodes); rows *↳ paper*: the paper's published values (one policy, 200 episodes). "
          "Generated by `hpamoec report`.", ""]
    if unfinished:
        md += [f"**Not finished, so left out of every table and claim below** ({len(unfinished)} of the sweep's "
               f"{len(runs_of(settings))} runs): " + "; ".join(unfinished) + ".", ""]
    return md


def _write_tables(page: _Page, summary, per_seed, scenarios: Sequence[str]) -> None:
    """summary.csv, per_seed.csv, and the paper's tables of each scenario and group that has a learning method."""
    page.write("summary.csv", summary.to_csv(index=False))
    page.write("per_seed.csv", per_seed.to_csv(index=False))
    for scenario in scenarios:
        for group, (title, _) in GROUPS.items():
            rows = table_rows(summary, scenario, group)
            if not any(r["kind"] == "ours" and method_spec(r["method"]).learns for r in rows):
                continue
            caption = f"{title}: {SCENARIO_TITLES.get(scenario, scenario)}"
            mtab = markdown_table(rows)
            tex_label = PAPER_TABLES.get((scenario, group), f"table:{scenario} {group}")
            page.write(f"table_{scenario}_{group}.md", f"**{caption}**\n\n{mtab}\n")
            page.write(f"table_{scenario}_{group}.tex", latex_table(rows, caption, tex_label))
            page.section(caption, mtab, "")


def _write_claims(page: _Page, per_seed, train_ret: Mapping[str, Mapping[int, float]], scenarios: Sequence[str]) -> None:
    """intervals.csv, and per scenario its intervals over seeds and the paper's claims (claims_<scenario>.md,
    all comparisons in claims.csv)."""
    import pandas as pd

    intervals = interval_table(per_seed)
    page.write("intervals.csv", intervals.to_csv(index=False))
    comparisons = []
    for scenario in scenarios:
        comp, claims = claims_for(per_seed, train_ret, scenario)
        comparisons += [{"scenario": scenario, **r} for r in comp]
        text = (f"**Intervals: {SCENARIO_TITLES.get(scenario, scenario)}** (mean over seeds [95 % percentile-"
                f"bootstrap CI]; experiments/stats.py)\n\n{interval_markdown(intervals, scenario)}\n\n"
                f"**The paper's claims: {SCENARIO_TITLES.get(scenario, scenario)}** (paired by seed; ✓ the CI "
                f"lies on the claimed side of 0, ✗ on the other, ? it contains 0; train_return is the "
                f"training curve's mean, the same in every scenario)\n\n{claims_markdown(comp, claims)}\n")
        page.write(f"claims_{scenario}.md", text)
        page.section(f"Intervals and claims: {SCENARIO_TITLES.get(scenario, scenario)}", text)
    if scenarios:  # with its header even when no comparison could be made (a sweep of one method):
        # `hpamoec compare` then says no claim was tested and still pairs the metrics seed by seed
        from hpamoec.experiments.stats import COMPARISON_FIELDS

        claims_df = pd.DataFrame(comparisons) if comparisons else pd.DataFrame(columns=["scenario", *COMPARISON_FIELDS])
        page.write("claims.csv", claims_df.to_csv(index=False))


def _write_references(page: _Page, per_seed, scenarios: Sequence[str]) -> None:
    """references.csv and references.md: each learning method against the reference drivers (the
    rule drivers), when the sweep has both."""
    rows = reference_rows(per_seed)
    if not rows:
        return
    parts = [f"**{SCENARIO_TITLES.get(sc, sc)}**\n\n{reference_markdown(rows, sc)}\n"
             for sc in scenarios if any(r["scenario"] == sc for r in rows)]
    text = ("**Against the reference drivers** (each seed's value minus the reference's, which does not learn "
            "and is the same for every seed; mean [95 % Student-t CI] over the seeds; better / worse, more / "
            "fewer: the CI lies on that side of 0; a best-checkpoint table is compared with the reference on the "
            "same test episodes)\n\n" + "\n".join(parts))
    page.table_section("references", rows, text, "Against the reference drivers")


def _write_budget(page: _Page, btab, episodes: int) -> None:
    """budget.csv and table_budget.md: the test metrics against the training budget."""
    page.write("budget.csv", btab.to_csv(index=False))
    text = (f"**Test with rule-based SVs against the training budget** ({episodes} "
            f"test episodes per point, mean over seeds [95 % bootstrap CI])\n\n{budget_markdown(btab)}\n")
    page.write("table_budget.md", text)
    page.section("Test metrics against the training budget", text)


def _write_trend(page: _Page, budget_episodes, episodes: int) -> None:
    """trend.csv and trend.md ("does training help?"), when a method has 2+ evaluated budgets."""
    trend = trend_rows(budget_episodes)
    if not trend:
        return
    text = (f"**Does training help?** (test with rule-based SVs, the {episodes} "
            f"test episodes of each point; per seed the final budget's value minus the first "
            f"milestone's, then the mean over seeds [95 % paired-t CI]; *improves* / *worsens*: the "
            f"CI lies on the metric's better / worse side of 0)\n\n{trend_markdown(trend)}\n")
    page.table_section("trend", trend, text, "Does training help? First milestone against the final budget")


def _write_late_window(page: _Page, budget_episodes, steps: int, train_ret: Mapping[str, Mapping[int, float]],
                       episodes: int) -> None:
    """The checkpoint sensitivity (late_per_seed.csv, claims_late.csv, claims_late_sim.md): the
    intervals and claims on each seed's checkpoints of the last 10 % of training, when there are 2+."""
    import pandas as pd

    late = late_window_per_seed(budget_episodes, steps)
    if not len(late):
        return
    comp, claims = claims_for(late, train_ret, "sim")
    page.write("late_per_seed.csv", late.to_csv(index=False))
    page.write("claims_late.csv", pd.DataFrame(comp).to_csv(index=False))
    n = sorted({int(c) for c in late.loc[late["method"].map(lambda m: method_spec(m).learns), "checkpoints"]})
    text = (f"**Checkpoint sensitivity: the last {100 * (1 - LATE_FRACTION):g} % of training** (test with "
            f"rule-based SVs; each seed's metrics averaged over its {'/'.join(map(str, n))} step "
            f"checkpoints at or after {LATE_FRACTION * 100:g} % of the budget, each on its own "
            f"{episodes} test episodes; then as the claims above: mean over seeds "
            f"[95 % bootstrap CI], and the paper's claims paired by seed)\n\n"
            f"{interval_markdown(interval_table(late), 'sim')}\n\n{claims_markdown(comp, claims)}\n")
    page.write("claims_late_sim.md", text)
    page.section(f"Checkpoint sensitivity: the last {100 * (1 - LATE_FRACTION):g} % of training", text)


def _write_health(page: _Page, rows: Sequence[Mapping[str, Any]]) -> None:
    """health.csv and health.md, when a learning run logged the training-health signals."""
    if not rows:
        return
    text = (f"**Training health at the end of training** (progress.csv `health/*` on the newest 256 replay rows, "
            f"docs/agent.md \"Training health\"; per seed the mean over its rows in the last "
            f"{100 * (1 - LATE_FRACTION):g} % of training, then the mean over seeds [min, max over seeds]; – : not "
            f"logged for that method; runs trained before the signals existed are not in it)\n\n"
            f"{health_markdown(rows)}\n")
    page.table_section("health", rows, text, "Training health")


def _write_figures(page: _Page, runs: Mapping[str, Mapping[int, Path]], episodes, btab,
                   scenarios: Sequence[str]) -> None:
    """Every figure that has data, each under its title in report.md."""
    out = page.out
    figs: list[tuple[str, Path | None]] = []
    if btab is not None:
        for group in GROUPS:
            figs.append((f"Budget, {group}", figure_budget(btab, group, out / f"fig_budget_{group}.png")))
    for group in GROUPS:
        figs.append((f"Training, {group}", figure_training(runs, group, out / f"fig_train_{group}.png")))
    for scenario in scenarios:
        for group in GROUPS:
            figs.append((f"Test metrics, {scenario}, {group}",
                         figure_test_boxes(episodes, scenario, group, out / f"fig_test_{scenario}_{group}.png")))
    figs.append(("Epistemic uncertainty", figure_eu(runs, out / "fig_eu.png")))
    if "hpa-moec" in runs:
        figs.append(("HPA-MoEC's uncertainty branch", figure_exploration(runs["hpa-moec"], out / "fig_exploration.png")))
    page.section("Figures")
    for title, p in figs:
        if p is not None:
            page.files.append(p)
            page.md += [f"### {title}", "", f"![{title}]({p.name})", ""]


def _write_page(page: _Page, runs: Mapping[str, Any]) -> None:
    """report.md, closed by the methods the sweep has no runs of."""
    missing = [m for m in METHODS if m not in runs]
    if missing:
        page.md += [f"Methods not in this sweep: {', '.join(missing)}.", ""]
    page.write("report.md", "\n".join(page.md))


def _remove_earlier_files(page: _Page) -> None:
    """Remove an earlier report's files that this one did not write (:func:`report_file_names`)."""
    out = page.out
    stale = sorted(n for n in report_file_names() - {Path(f).name for f in page.files} if (out / n).is_file())
    for name in stale:  # an earlier report's file this one did not write: its numbers are not these
        (out / name).unlink()
    if stale:
        print(f"hpamoec report: note: removed {len(stale)} file(s) of an earlier report in {out} that this one does "
              f"not write ({', '.join(stale[:4])}{', ...' if len(stale) > 4 else ''})", file=sys.stderr)


def report_file_names() -> set[str]:
    """Every file name :func:`make_report` can write. A re-run into the same folder removes those of
    them it did not write this time (say ``--no-figures``, or a scenario gone from the sweep), so the
    folder never mixes two reports; files of other names (notes of one's own) are left alone."""
    names = {SETTINGS_FILE, "summary.csv", "per_seed.csv", "intervals.csv", "claims.csv", "budget.csv",
             "table_budget.md", "trend.csv", "trend.md", "late_per_seed.csv", "claims_late.csv",
             "claims_late_sim.md", "health.csv", "health.md", "references.csv", "references.md", "report.md",
             "fig_eu.png", "fig_exploration.png"}
    for group in GROUPS:
        names |= {f"fig_budget_{group}.png", f"fig_train_{group}.png"}
        for scenario in REPORT_SCENARIOS:
            names |= {f"table_{scenario}_{group}.md", f"table_{scenario}_{group}.tex", f"fig_test_{scenario}_{group}.png"}
    return names | {f"claims_{scenario}.md" for scenario in REPORT_SCENARIOS}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs_dirs", metavar="RUNS_DIR", nargs="+",
                   help="a sweep folder (hpamoec sweep --out), or several that ran the same sweep with other "
                        "seeds or methods (their settings are checked), reported as one")
    p.add_argument("--out", default=None, help="report folder (default: RUNS_DIR/report; required with several)")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")


def run(args: argparse.Namespace) -> int:
    res = make_report(args.runs_dirs, args.out, figures=not args.no_figures)
    for f in res["files"]:
        print(f"wrote {f}")
    if res["summary"] is None:
        print("no evaluation CSVs found (<method>/seed<S>/eval/<scenario>.csv): tables are empty", file=sys.stderr)
    return 0
