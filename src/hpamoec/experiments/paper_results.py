"""The paper's published test results (Tables "test comp", "highd comp", "test abla", "highd abla").

Every value is the paper's mean over 200 test episodes of one trained policy (the tables give no
spread). ``CR`` is the paper's collision rate in %; its "0.04 %" scale only makes sense per decision
step (decision, docs/mdp.md), so the report puts it beside our ``CR_step``. The paper gives no
per-episode collision rate.

``PAPER_RESULTS[scenario][method] = {"AR": ..., "AS": ..., "NL": ..., "VS": ..., "VA": ..., "CR": ...}``
with scenario ``"sim"`` (testing with rule-based SVs) or ``"highd"`` (testing in the HighD
dataset) and method names of :mod:`hpamoec.agents.methods`.
"""

from __future__ import annotations

from typing import Mapping

#: Which paper table each (scenario, group) comes from (LaTeX labels).
PAPER_TABLES: dict[tuple[str, str], str] = {
    ("sim", "comparison"): "table:test comp",
    ("highd", "comparison"): "table:highd comp",
    ("sim", "ablation"): "table:test abla",
    ("highd", "ablation"): "table:highd abla",
}

#: Columns of the paper's tables, in order: AR, AS [m/s], NL, VS [rad^2], VA [m^2/s^4], CR [%].
PAPER_COLUMNS = ("AR", "AS", "NL", "VS", "VA", "CR")


def _row(ar: float, as_: float, nl: float, vs: float, va: float, cr: float) -> dict[str, float]:
    return dict(zip(PAPER_COLUMNS, (ar, as_, nl, vs, va, cr)))


PAPER_RESULTS: dict[str, dict[str, dict[str, float]]] = {
    # Table "Test results with rule-based SVs" and "Ablative studies ... with Rule-Based SVs".
    "sim": {
        "dqn": _row(0.860, 8.18, 7.71, 0.0055, 0.381, 0.38),
        "sac-c": _row(0.868, 6.95, 2.04, 0.0063, 0.452, 0.01),
        "ppo-h": _row(0.902, 9.57, 5.76, 0.0027, 0.279, 0.13),
        "sac-h": _row(0.903, 9.62, 5.57, 0.0024, 0.256, 0.12),
        "hpa-moec": _row(0.932, 10.87, 7.14, 0.0019, 0.181, 0.04),
        "hpa-mo": _row(0.927, 10.63, 6.90, 0.0020, 0.160, 0.03),
        "hpa": _row(0.905, 10.36, 6.11, 0.0016, 0.175, 0.08),
        "da-mo": _row(0.898, 9.22, 6.43, 0.0025, 0.185, 0.06),
    },
    # Table "Test results in HighD dataset" and "Ablative studies ... in HighD dataset".
    "highd": {
        "dqn": _row(0.909, 12.74, 8.84, 0.0035, 0.316, 0.29),
        "sac-c": _row(0.913, 10.12, 1.25, 0.0054, 0.451, 0.00),
        "ppo-h": _row(0.938, 13.32, 5.67, 0.0028, 0.155, 0.04),
        "sac-h": _row(0.945, 13.58, 5.69, 0.0029, 0.160, 0.05),
        "hpa-moec": _row(0.976, 15.27, 7.03, 0.0021, 0.051, 0.01),
        "hpa-mo": _row(0.975, 14.71, 6.88, 0.0019, 0.057, 0.01),
        "hpa": _row(0.948, 13.49, 5.95, 0.0024, 0.073, 0.04),
        "da-mo": _row(0.947, 14.68, 6.53, 0.0036, 0.076, 0.04),
    },
}

#: The paper's column -> our metric key (hpamoec.envs.metrics).
PAPER_TO_METRIC: Mapping[str, str] = {"AR": "AR", "AS": "AS", "NL": "NL", "VS": "VS", "VA": "VA", "CR": "CR_step"}


def paper_row(scenario: str, method: str) -> dict[str, float] | None:
    """The paper's numbers for ``method`` on ``scenario`` keyed by our metric names, or None."""
    row = PAPER_RESULTS.get(scenario, {}).get(method)
    if row is None:
        return None
    return {PAPER_TO_METRIC[k]: v for k, v in row.items()}
