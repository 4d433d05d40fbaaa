"""The report's tables: the groups and columns of the paper's tables, the method labels, the
tested scenarios' titles, each seed's metrics over its test episodes and their mean ± std over
seeds, and the Markdown and LaTeX writers. ``hpamoec compare`` lays out its tables with the same
columns, formats and labels."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.agents.methods import method_spec
from hpamoec.experiments.paper_results import paper_row
from hpamoec.experiments.scenarios import BEST_SUFFIX, SCENARIOS

#: Table groups: (name, title, methods in the paper's row order). The rule driver closes each.
GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "comparison": ("Comparison with the baselines", ("dqn", "sac-c", "ppo-h", "sac-h", "hpa-moec", "rule", "rule-hybrid")),
    "ablation": ("Ablation study", ("hpa-moec", "hpa-mo", "hpa", "da-mo", "hpa-moec-no-eu", "rule", "rule-hybrid")),
}
SCENARIO_SHORT = {name: s.short for name, s in SCENARIOS.items()}
SCENARIO_TITLES = {**{name: s.title for name, s in SCENARIOS.items()},
                   **{name + BEST_SUFFIX: s.best_title for name, s in SCENARIOS.items()}}
# the "scenarios" of the tables: an eval/<name>.csv per run; *_best test checkpoints/best.pt
# (sweeps with validation; docs/experiments.md), the others the final checkpoint
REPORT_SCENARIOS = (*SCENARIOS, *(name + BEST_SUFFIX for name in SCENARIOS))

# (metric key, Markdown header, LaTeX header, format)
TABLE_COLUMNS = (
    ("AR", "AR", r"\textbf{AR}", "{:.3f}"),
    ("AS", "AS [m/s]", r"\textbf{AS} [m/s]", "{:.2f}"),
    ("NL", "NL", r"\textbf{NL}", "{:.2f}"),
    ("NL_crossings", "NL crossings", r"\textbf{NL} crossings", "{:.2f}"),
    ("VS", "VS [rad²]", r"\textbf{VS} [rad$^2$]", "{:.4f}"),
    ("VA", "VA [m²/s⁴]", r"\textbf{VA} [m$^2$/s$^4$]", "{:.3f}"),
    ("CR_step", "CR per step [%]", r"\textbf{CR} step [\%]", "{:.3f}"),
    ("CR_episode", "CR per episode [%]", r"\textbf{CR} episode [\%]", "{:.2f}"),
)
TABLE_METRICS = tuple(c[0] for c in TABLE_COLUMNS)
# the metrics of the interval tables (report/analyses.py, hpamoec compare)
CI_METRICS = ("AR", "AS", "NL", "NL_crossings", "VS", "VA", "CR_episode")
PAPER_LABEL = "paper"


def label(method: str) -> str:
    """Display name; the paper's 'w/o EU-E' is typeset with its script E."""
    return "w/o EU-$\\mathcal{E}$" if method == "hpa-moec-no-eu" else method_spec(method).label


def short_label(method: str) -> str:
    return {"rule": "Rule-based", "rule-hybrid": "Rule-based (hybrid, state)"}.get(method) or label(method)


def plain_label(method: str) -> str:
    """:func:`short_label` without TeX (for Markdown)."""
    return short_label(method).replace("$\\mathcal{E}$", "E")


def fmt_metric(x: float, metric: str) -> str:
    """``x`` in ``metric``'s table format ("{:.3f}" for others, e.g. train_return); NaN as "–"."""
    fmt = {k: f for k, _, _, f in TABLE_COLUMNS}.get(metric, "{:.3f}")
    return fmt.format(x) if math.isfinite(x) else "–"


def per_seed_metrics(episodes, keys: Sequence[str] = ("scenario", "method", "run_seed")) -> Any:
    """One row per ``keys`` group (default: scenario, method, run_seed): each table metric over
    that group's episodes."""
    import pandas as pd

    rows = []
    for group, g in episodes.groupby(list(keys), sort=False):
        row: dict[str, Any] = {**dict(zip(keys, group)), "episodes": len(g)}
        row["run_seed"] = int(row["run_seed"])
        for key in TABLE_METRICS:
            if key == "CR_step":  # pooled: unsafe episodes per decision step (metrics.aggregate)
                unsafe = np.maximum(g["collision"].to_numpy(float), g["offroad"].to_numpy(float))
                row[key] = 100.0 * unsafe.sum() / max(g["steps"].to_numpy(float).sum(), 1.0)
            else:
                row[key] = float(g[key].mean())
        rows.append(row)
    return pd.DataFrame(rows)


def summarize_seeds(per_seed) -> Any:
    """Long table ``scenario, method, metric, mean, std, seeds`` (std: sample std over seeds, NaN for one)."""
    import pandas as pd

    rows = []
    for (scenario, method), g in per_seed.groupby(["scenario", "method"], sort=False):
        for key in TABLE_METRICS:
            v = g[key].to_numpy(float)
            rows.append({"scenario": scenario, "method": method, "metric": key, "mean": float(v.mean()),
                         "std": float(v.std(ddof=1)) if len(v) > 1 else math.nan, "seeds": len(v)})
    return pd.DataFrame(rows, columns=["scenario", "method", "metric", "mean", "std", "seeds"])


def _cell(mean: float, std: float, fmt: str, tex: bool) -> str:
    if not math.isfinite(mean):
        return "–"
    s = fmt.format(mean)
    if math.isfinite(std):
        s += (r" $\pm$ " if tex else " ± ") + fmt.format(std)
    return s


def table_rows(summary, scenario: str, group: str) -> list[dict[str, Any]]:
    """Rows of one table: ours for every method present (and the paper's under it where it has one)."""
    _, members = GROUPS[group]
    rows = []
    for method in members:
        sel = summary[(summary["scenario"] == scenario) & (summary["method"] == method)]
        if sel.empty:
            continue
        stats = {r["metric"]: (r["mean"], r["std"]) for _, r in sel.iterrows()}
        rows.append({"method": method, "kind": "ours", "stats": stats, "seeds": int(sel["seeds"].iloc[0])})
        paper = paper_row(scenario, method)
        if paper is not None:
            rows.append({"method": method, "kind": PAPER_LABEL, "stats": {k: (v, math.nan) for k, v in paper.items()},
                         "seeds": None})
    return rows


def _fmt_of(row: Mapping[str, Any], key: str, fmt: str) -> str:
    return "{:.2f}" if row["kind"] == PAPER_LABEL and key == "CR_step" else fmt  # the paper's precision


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    head = ["Method", *[c[1] for c in TABLE_COLUMNS], "seeds"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + [":---:"] * (len(head) - 1)) + "|"]
    for r in rows:
        name = plain_label(r["method"])
        if r["kind"] == PAPER_LABEL:
            name = f"*↳ {name} ({PAPER_LABEL})*"
        cells = [_cell(*r["stats"].get(k, (math.nan, math.nan)), _fmt_of(r, k, fmt), tex=False)
                 for k, _, _, fmt in TABLE_COLUMNS]
        if r["kind"] == PAPER_LABEL:
            cells = [f"*{c}*" if c != "–" else c for c in cells]
        lines.append("| " + " | ".join([name, *cells, str(r["seeds"]) if r["seeds"] else ""]) + " |")
    return "\n".join(lines)


def _seed_text(rows: Sequence[Mapping[str, Any]]) -> str:
    learned = sorted({r["seeds"] for r in rows if r["kind"] == "ours" and method_spec(r["method"]).learns})
    text = (f"{learned[0]} seeds" if len(learned) == 1 else f"{'/'.join(map(str, learned))} seeds") if learned else "seeds"
    if any(not method_spec(r["method"]).learns for r in rows):
        text += " (rule-based: one deterministic run)"
    return text


def latex_table(rows: Sequence[Mapping[str, Any]], caption: str, tex_label: str) -> str:
    cols = "l|" + "c" * len(TABLE_COLUMNS)
    out = [r"\begin{table*}[!tb]", rf"\caption{{{caption}}}", r"\centering", r"\begin{threeparttable}",
           rf"\begin{{tabular}}{{{cols}}}", r"\toprule",
           r"\textbf{Method} & " + " & ".join(c[2] for c in TABLE_COLUMNS) + r" \\", r"\midrule"]
    for i, r in enumerate(rows):
        if r["method"] == "rule" and r["kind"] == "ours" and i > 0:  # the rule-based rows close the table
            out.append(r"\midrule")
        cells = [_cell(*r["stats"].get(k, (math.nan, math.nan)), _fmt_of(r, k, fmt), tex=True)
                 for k, _, _, fmt in TABLE_COLUMNS]
        if r["kind"] == PAPER_LABEL:
            name = rf"\quad\textit{{{PAPER_LABEL}}}"
            cells = [rf"\textit{{{c}}}" if c != "–" else "--" for c in cells]
        else:
            name = short_label(r["method"])
        out.append(f"{name} & " + " & ".join(cells) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", r"\begin{tablenotes}", r"\footnotesize",
            rf"\item[*] Mean $\pm$ sample std over {_seed_text(rows)} of each seed's mean over its test episodes "
            rf"(CR per step pools the episodes). \textit{{{PAPER_LABEL}}}: the published values.",
            r"\end{tablenotes}", r"\end{threeparttable}", rf"\label{{{tex_label}}}", r"\end{table*}"]
    return "\n".join(out) + "\n"
