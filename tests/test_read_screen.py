"""docs/results/screen/read_screen.py reads the factor screen by docs/results.md's rule: on
made-up runs whose numbers decide each clause of the rule."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "results" / "screen" / "read_screen.py"


@pytest.fixture(scope="module")
def rs():
    spec = importlib.util.spec_from_file_location("read_screen", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_run(root: Path, row: str, method: str, seed: int, nl: float, cr: float, ar: float, changes: int = 0):
    """A run whose last three validations average (nl, cr, ar); two earlier ones are far off, and
    its overrides set ``changes`` settings (half of them env keys)."""
    d = root / row / method / f"seed{seed}"
    d.mkdir(parents=True)
    rows = []
    for k, step in enumerate(range(10_000, 100_001, 10_000)):
        r = {"step": step, "lane/requests": 10.0, "lane/completed": 4.0, "lane/aborted": 1.0,
             "lane/offroad_requests": 2.0, "health/pinned_LK_acc": 0.5}
        if k >= 5:  # validations at 60k ... 100k; the last three are 80k, 90k, 100k
            late = k >= 7
            off = {True: (0.0, 0.0, 0.0), False: (-3.0, 50.0, -0.2)}[late]
            wiggle = (k - 8) * 0.001  # -1, 0, +1 thousandths: the mean is the value itself
            r.update({"val/NL": nl + off[0] + wiggle, "val/NL_crossings": nl + 1, "val/AS": 9.0,
                      "val/AR": ar + off[2] + wiggle, "val/CR_episode": cr + off[1]})
        rows.append(r)
    pd.DataFrame(rows).to_csv(d / "progress.csv", index=False)
    agent = {"seed": seed, "gamma": 0.9, **{f"k{i}": 1 for i in range(changes)}}
    env_set = {"action": {f"e{i}": 1 for i in range(changes // 2)}}  # the row's items: half --env-set, half --set
    sets = {f"k{i}": "1" for i in range(changes - changes // 2)}
    (d / "config.json").write_text(json.dumps({"agent": agent, "env_config": {"duration": 200.0},
                                               "overrides": {"env_set": env_set, "set": sets}}))
    (d / "trained").write_text("2026-12-22T00:00:00Z\n")


def screen(root: Path, values: dict, seeds=(0, 1), method="hpa-moec", skip=()):
    for row in [r for r in values if r not in skip]:
        for s in seeds:
            write_run(root, row, method, s, *values[row])


BASE = {f"F{i}": (1.0, 5.0, 0.910, i) for i in range(11)} | {e: (1.0, 5.0, 0.910, 6) for e in ("E1", "E2", "E3")}


def test_the_last_three_validations_and_the_late_signals(rs, tmp_path):
    write_run(tmp_path, "F3", "hpa-moec", 0, 4.0, 10.0, 0.93)
    got = rs.run_numbers(tmp_path / "F3" / "hpa-moec" / "seed0")
    assert got["val_NL"] == pytest.approx(4.0) and got["val_CR_episode"] == pytest.approx(10.0)
    assert got["val_AR"] == pytest.approx(0.93) and got["val_NL_crossings"] == pytest.approx(5.0)
    assert got["lane_completed"] == 4.0 and got["pinned_LK_acc"] == 0.5


def test_the_best_ar_that_changes_lanes_ties_to_fewer_changes_and_an_extension_needs_its_margin(rs, tmp_path):
    values = dict(BASE) | {"F3": (4.0, 10.0, 0.9300, 2), "F4": (5.0, 10.0, 0.9315, 4),  # tied within 0.003
                           "F7": (6.0, 30.0, 0.9500, 5),  # best AR, but 30 % of episodes unsafe
                           "E1": (4.0, 15.0, 0.9360, 6), "E2": (4.0, 15.0, 0.9340, 6)}  # +0.006 / +0.004 over F3
    screen(tmp_path, values)
    t = rs.table(tmp_path, "hpa-moec", rs.SEEDS)
    assert list(t.loc[["F3", "F4", "F7"], "changes"]) == [2, 4, 5]
    assert t.loc["F7", "changes_lanes"] == False and t.loc["F3", "changes_lanes"] == True  # noqa: E712
    got = rs.decide(t)
    assert (got["paper"], got["extension"]) == ("F3", "E1")


def test_no_row_that_changes_lanes_names_the_nearest(rs, tmp_path):
    screen(tmp_path, dict(BASE) | {"F5": (2.5, 10.0, 0.92, 6), "F7": (2.9, 25.0, 0.93, 5)})
    got = rs.decide(rs.table(tmp_path, "hpa-moec", rs.SEEDS))
    assert got["paper"] is None and got["nearest"] == "F5" and "no setting of the paper's method" in got["outcome"]
    assert got["extension"] is None and "beats F0 by 0.005 AR" in got["outcome"]


def test_with_no_paper_row_an_extension_is_measured_against_today_s_defaults(rs, tmp_path):
    # F0 validates at 0.910; E2 changes lanes at +0.006, E3 at +0.004 (under the margin), E1 too unsafe
    screen(tmp_path, dict(BASE) | {"E1": (5.0, 25.0, 0.95, 6), "E2": (4.0, 10.0, 0.916, 6),
                                   "E3": (4.0, 10.0, 0.914, 6)})
    got = rs.decide(rs.table(tmp_path, "hpa-moec", rs.SEEDS))
    assert (got["paper"], got["extension"]) == (None, "E2")
    assert got["outcome"].endswith("; an extension's sweep: E2")


def test_nothing_of_a_method_is_shown_before_its_seed0_runs_are_in(rs, tmp_path, capsys):
    screen(tmp_path, dict(BASE), seeds=(0,), skip=("E2",))
    assert rs.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "not read: seed-0 runs still missing (E2 seed 0)" in out and "0.910" not in out
    write_run(tmp_path, "E2", "hpa-moec", 0, *BASE["E2"])
    assert rs.main([str(tmp_path), "--out", str(tmp_path / "t.md")]) == 0
    text = (tmp_path / "t.md").read_text()
    assert "| F0 | 1 |" in text and "**Decision:** not yet (runs still missing: F0 seed 1" in text
