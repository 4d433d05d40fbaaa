"""The test scenarios, declared once (docs/architecture.md, "How to add a test scenario").

A test scenario is where a trained policy is tested: its name is the ``--scenario`` of
``hpamoec evaluate``, a sweep's ``--scenarios`` entry and the stem of every run's
``eval/<name>.csv`` (``eval/<name>_best.csv`` for the best validation checkpoint). Evaluate,
sweep, report, compare and zoo read this registry; the paper's own numbers per scenario are in
:mod:`hpamoec.experiments.paper_results`.

- ``sim``: the simulated highway with rule-based SVs (the paper's "Test with rule-based SVs").
- ``highd``: HighD-format recordings replayed as the SVs (the paper's "Test in the HighD
  dataset"; docs/highd.md); it needs a folder of recordings (``recorded``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping


def _sim_env(num_envs: int, cfg: Mapping[str, Any], engine: str, highd: Mapping[str, Any] | None):
    if highd:
        raise ValueError("--highd-dir / --recordings only apply to --scenario highd")
    from hpamoec.envs import make_vector_env

    return make_vector_env(num_envs, config=dict(cfg), engine=engine)


def _highd_env(num_envs: int, cfg: Mapping[str, Any], engine: str, highd: Mapping[str, Any] | None):
    from hpamoec.data.replay import make_vector_env as make_replay_env

    return make_replay_env(num_envs, config=dict(cfg), **dict(highd or {}))


@dataclass(frozen=True)
class TestScenario:
    """One test scenario (module doc)."""

    name: str  # --scenario value and eval/<name>.csv stem
    title: str  # the report's section title (final checkpoint)
    best_title: str  # the report's section title for checkpoints/best.pt (eval/<name>_best.csv)
    short: str  # the figures' short title
    recorded: bool  # needs recordings (--highd-dir); its summary records the replay's speed_scale
    make_env: Callable[..., Any]  # (num_envs, env config, engine, highd kwargs or None) -> vector env

    __test__ = False  # not a pytest class, despite its name


SCENARIOS: dict[str, TestScenario] = {s.name: s for s in (
    TestScenario("sim", "Test with rule-based SVs (simulated highway)",
                 "Test with rule-based SVs, best validation checkpoint (checkpoints/best.pt)",
                 "Test with rule-based SVs", False, _sim_env),
    TestScenario("highd", "Test in the HighD dataset",
                 "Test in the HighD dataset, best validation checkpoint (checkpoints/best.pt)",
                 "Test in HighD", True, _highd_env),
)}
SCENARIO_NAMES = tuple(SCENARIOS)  # in the tables' order
BEST_SUFFIX = "_best"  # eval/<name>_best.csv: the best validation checkpoint's test


def scenario(name: str) -> TestScenario:
    """The registered scenario ``name``; ValueError naming the known ones."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; expected one of {', '.join(map(repr, SCENARIO_NAMES))}")
    return SCENARIOS[name]


def base_scenario(report_name: str) -> TestScenario:
    """The scenario of a report's table name (``sim`` or ``sim_best`` -> ``sim``)."""
    return scenario(report_name[: -len(BEST_SUFFIX)] if report_name.endswith(BEST_SUFFIX) else report_name)
