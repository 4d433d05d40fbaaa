"""The training-health signals of a learning run (docs/agent.md, "Training health"): the
``health/*`` columns of progress.csv that the report reads, their ranges, and the health table
(each signal's mean over the last 10 % of training, health.csv / health.md)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from hpamoec.agents.health import PROGRESS_RANGES as PROGRESS_HEALTH_RANGES, TABLE as HEALTH_TABLE
from hpamoec.agents.methods import METHODS, method_spec
from hpamoec.experiments.report.analyses import LATE_FRACTION
from hpamoec.experiments.report.tables import plain_label

# (signal, header, shown as a % share or a mean |w|): health.md's columns, declared in agents/health.py
HEALTH_SIGNALS = tuple((sig.key, sig.label, sig.kind) for sig in HEALTH_TABLE)
# the ranges of progress.csv's health/* columns (report/inputs.py PROGRESS_RANGES checks them)
HEALTH_RANGES = dict(PROGRESS_HEALTH_RANGES)  # every training-health signal (agents/health.py)


def health_rows(progress: Mapping[str, Mapping[int, Any]], fraction: float = LATE_FRACTION) -> list[dict[str, Any]]:
    """The training-health signals (``health/*`` of progress.csv; docs/agent.md, "Training health")
    at the end of training: per learning method, seed and signal, the mean over the progress rows
    that logged it at steps >= ``fraction`` x the run's last logged step (one row moves with the
    newest 256 replay rows; the last 10 % is the window of the checkpoint-sensitivity table).
    ``progress``: the runs' progress.csv frames, as :func:`check_training_logs` returns them.
    A run whose progress.csv has no ``health/*`` column (trained before the signals were logged)
    and a signal a method does not have (NaN: DQN's actor, SAC-C's options) give no row."""
    rows = []
    for method in [m for m in METHODS if m in progress and method_spec(m).learns]:
        for seed, df in sorted(progress[method].items()):
            for key, _, _ in HEALTH_SIGNALS:
                col = f"health/{key}"
                if col not in df:
                    continue
                logged = df.dropna(subset=[col])
                if not len(logged):
                    continue
                last = float(logged["step"].max())
                late = logged[logged["step"] >= fraction * last]
                rows.append({"method": method, "run_seed": int(seed), "signal": key, "value": float(late[col].mean()),
                             "rows": len(late), "from_step": int(late["step"].min()), "to_step": int(last)})
    return rows


def health_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """One row per method: each signal's mean over seeds [min, max over seeds] (shares in %), and
    the seeds that logged them."""
    heads = " | ".join(h for _, h, _ in HEALTH_SIGNALS)
    lines = [f"| Method | {heads} | seeds |", "|---|" + ":---:|" * len(HEALTH_SIGNALS) + "---|"]
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        cells = []
        for key, _, kind in HEALTH_SIGNALS:
            v = np.array([r["value"] for r in mine if r["signal"] == key]) * (100.0 if kind == "share" else 1.0)
            fmt = "{:.1f}" if kind == "share" else "{:.3f}"
            cells.append("–" if not len(v) else fmt.format(v.mean()) + (
                f" [{fmt.format(v.min())}, {fmt.format(v.max())}]" if len(v) > 1 else ""))
        seeds = sorted({r["run_seed"] for r in mine})
        lines.append(f"| {plain_label(method)} | " + " | ".join(cells) + f" | {len(seeds)}: {','.join(map(str, seeds))} |")
    return "\n".join(lines)
