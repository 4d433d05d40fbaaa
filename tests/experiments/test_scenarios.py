"""The test scenarios are declared once (experiments/scenarios.py) and every command reads them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import hpamoec
from hpamoec.experiments import compare, runs, scenarios
from hpamoec.experiments.evaluate import add_arguments, make_eval_env
from hpamoec.experiments.paper_results import PAPER_RESULTS, PAPER_TABLES
from hpamoec.experiments.report.tables import REPORT_SCENARIOS, SCENARIO_SHORT, SCENARIO_TITLES

SRC = Path(hpamoec.__file__).parent


def test_every_command_reads_the_registry():
    import argparse

    names = tuple(scenarios.SCENARIOS)
    p = argparse.ArgumentParser()
    add_arguments(p)
    choices = next(a.choices for a in p._actions if a.dest == "scenario")
    assert tuple(choices) == names == runs.SCENARIOS == compare.BASE_SCENARIOS == ("sim", "highd")
    assert REPORT_SCENARIOS == ("sim", "highd", "sim_best", "highd_best")
    assert set(SCENARIO_TITLES) == set(REPORT_SCENARIOS) and set(SCENARIO_SHORT) == set(names)
    assert all(SCENARIO_TITLES[n] and SCENARIO_TITLES[n + "_best"] != SCENARIO_TITLES[n] for n in names)
    assert set(PAPER_RESULTS) <= set(names) and {s for s, _ in PAPER_TABLES} <= set(names)


def test_no_module_lists_the_scenarios_again():
    """A second list of scenario names (a tuple or set of the quoted names) outside the registry
    is how a new scenario gets missed."""
    pattern = re.compile(r"""[(\[{]\s*["']sim["']\s*,\s*["']highd["']""")
    found = [str(p.relative_to(SRC)) for p in SRC.rglob("*.py")
             if p.name != "scenarios.py" and pattern.search(p.read_text())]
    assert found == []


def test_a_scenario_builds_its_env_and_an_unknown_one_is_named():
    env = make_eval_env("rule", {"duration": 5.0}, 2, "sim")
    assert env.num_envs == 2
    env.close()
    with pytest.raises(ValueError, match=r"unknown scenario 'mars'; expected one of 'sim', 'highd'"):
        make_eval_env("rule", None, 1, "mars")
    with pytest.raises(ValueError, match="only apply to --scenario highd"):
        make_eval_env("rule", None, 1, "sim", highd={"highd_dir": "x"})
    assert scenarios.base_scenario("highd_best").recorded and not scenarios.base_scenario("sim").recorded
