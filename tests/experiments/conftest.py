"""Fixtures shared by the experiment tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from hpamoec.cli import main


@pytest.fixture(scope="module")
def rule_sweep(tmp_path_factory) -> Path:
    """The rule driver's one run, evaluated on 2 episodes through the CLI."""
    out = tmp_path_factory.mktemp("sweeps") / "s"
    assert main(["sweep", "--methods", "rule", "--steps", "1", "--out", str(out), "--episodes", "2",
                 "--env-set", "duration=5", "--eval-num-envs", "2", "--workers", "1"]) == 0
    return out


@pytest.fixture()
def stats_sweep(tmp_path: Path) -> Path:
    """The hand-made sweep of _sweeps.make_stats_sweep, in ``tmp_path / "runs"``."""
    from _sweeps import make_stats_sweep

    return make_stats_sweep(tmp_path / "runs")
