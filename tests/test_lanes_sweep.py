"""docs/results/lanes200k/run_sweep.sh builds the lane-change sweep of docs/results.md from a
screen row (docs/results/screen/rows.sh): the fixed flags, the row's items scoped as the rules say,
and a command that `hpamoec sweep` accepts for every method it names (each row's settings resolve
for all 9 learning methods and the rule drivers)."""

from __future__ import annotations

import os
import shlex
import subprocess
from pathlib import Path

import pytest

from hpamoec.cli import build_parser
from hpamoec.experiments.flags import validate_overrides
from hpamoec.experiments.sweep import SweepConfig

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "results" / "lanes200k" / "run_sweep.sh"
ROWS = [f"F{i}" for i in range(11)] + ["E1", "E2", "E3"]


def built(kind: str, row: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), kind, row, "runs/x", *extra], capture_output=True, text=True,
                          env={**os.environ, "HPAMOEC": "echo"}, cwd=ROOT)


def argv(kind: str, row: str) -> list[str]:
    done = built(kind, row)
    assert done.returncode == 0, done.stderr
    return shlex.split(done.stdout)


def test_the_row_items_are_scoped_as_the_rules_say():
    a = argv("paper", "F8")  # F5 + gamma: rates and the manoeuvre for every method, gamma for every learner
    assert a[:3] == ["sweep", "--methods", "all"] and a[a.index("--steps") + 1] == "200000"
    assert a[a.index("--out") + 1] == "runs/x" and "--recipe" in a and a[a.index("--recipe") + 1] == "authors"
    sets = [a[i + 1] for i, t in enumerate(a) if t == "--set"]
    envs = [a[i + 1] for i, t in enumerate(a) if t == "--env-set"]
    assert sets == ["gamma=0.95"]
    assert "simulation_frequency=5" in envs and "policy_frequency=0.5" in envs and "action.target_lane=persistent" in envs
    g = argv("paper", "F10")  # the authors' exploration items read HPA-MoEC's ensemble: hpa-moec only
    sets = [g[i + 1] for i, t in enumerate(g) if t == "--set"]
    assert sets and all(s.startswith("hpa-moec:") for s in sets)
    assert "hpa-moec:decay_fraction=0.2" in sets and "hpa-moec:test_option=least-uncertain" in sets  # 40,000 of 200,000
    e = argv("extension", "E2")
    assert e[e.index("--methods") + 1] == "hpa-moec,rule,rule-hybrid" and "hpa-moec:learning_starts=10000" in e
    assert argv("paper", "F0")[-2:] == ["--out", "runs/x"]  # today's defaults: no item


@pytest.mark.parametrize("kind,row,needle", [("paper", "F11", "unknown row 'F11'"), ("ablation", "F1", "kind 'ablation'")])
def test_a_wrong_row_or_kind_is_one_line(kind, row, needle):
    done = built(kind, row)
    assert done.returncode == 2 and needle in done.stderr and len(done.stderr.splitlines()) == 1


@pytest.mark.parametrize("row", ROWS)
def test_every_row_gives_a_sweep_every_method_accepts(row):
    kind = "extension" if row.startswith("E") else "paper"
    args = build_parser().parse_args(argv(kind, row))
    cfg = SweepConfig.from_args(args)
    assert "rule-hybrid" in cfg.methods and "rule" in cfg.methods and len(cfg.seeds) == 6
    validate_overrides(cfg.overrides, cfg.preset, cfg.env_overrides, cfg.recipe)  # raises on a bad key or value
