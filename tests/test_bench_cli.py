"""`hpamoec bench sim|env|update|train` run end to end on tiny settings and report ratios (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from hpamoec.cli import main


def _json_out(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.slow
def test_bench_sim_json(capsys):
    res = _json_out(capsys, ["bench", "sim", "--json", "--roads", "1,4", "--seconds", "0.2", "--serial-only"])
    text = json.dumps(res)
    assert "ratio" in text and "highway" in text


@pytest.mark.slow
def test_bench_env_json(capsys):
    res = _json_out(capsys, ["bench", "env", "--json", "--batch", "2", "--modes", "hybrid", "meta",
                             "--seconds", "0.2", "--reference-seconds", "0.5"])
    assert res["highway_env_steps_per_s"] > 0
    assert [r["mode"] for r in res["ours"]] == ["hybrid", "meta"]
    assert all(r["steps_per_s"] > 0 and r["ratio"] == pytest.approx(r["steps_per_s"] / res["highway_env_steps_per_s"])
               for r in res["ours"])


def test_bench_update_json(capsys):
    res = _json_out(capsys, ["bench", "update", "--json", "--hidden", "16", "16", "--batch", "8",
                             "--repeats", "1", "--warmup", "1", "--threads", "1"])
    assert "speedup" in json.dumps(res)


def test_bench_env_refuses_bad_batch(capsys):
    assert main(["bench", "env", "--batch", "0", "--no-reference"]) == 2
    assert "--batch" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_train_json_rows(capsys):
    res = _json_out(capsys, ["bench", "train", "--json", "--presets", "cpu", "--populations", "1", "2",
                             "--num-envs", "2", "--seconds", "0.3"])
    rows = res["rows"]
    assert [(r["method"], r["preset"], r["population"], r["processes"]) for r in rows] == [
        ("hpa-moec", "cpu", 1, 1), ("hpa-moec", "cpu", 2, 1), ("hpa-moec", "cpu", 1, 2), ("sb3-sac-h", "cpu", 1, 1)]
    for r in rows:
        members = r["population"] * r["processes"]
        assert r["transitions_per_s"] == pytest.approx(members * r["per_member_per_s"]) and r["seconds"] > 0
    assert res["cpus"] >= 1 and len(res["load_average"]) == 3 and res["device"] == "cpu"


@pytest.mark.slow
def test_bench_train_table_compares_population_with_processes(capsys):
    assert main(["bench", "train", "--presets", "cpu", "--populations", "2", "--num-envs", "2", "--seconds", "0.3",
                 "--no-sb3"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| hpa-moec")]
    pop, procs = ([c.strip() for c in ln.strip("|").split("|")] for ln in lines)
    assert pop[2:4] == ["2", "1"] and procs[2:4] == ["1", "2"]
    # the population against its peer of 2 processes (the table's rates are rounded to whole transitions/s)
    assert pop[7].endswith("x") and float(pop[7][:-1]) == pytest.approx(float(pop[4]) / float(procs[4]), rel=0.05)
    assert procs[7] == ""  # a processes row is the reference, not compared with itself


def test_bench_train_refuses_bad_population(capsys):
    assert main(["bench", "train", "--populations", "0"]) == 2
    assert "--populations" in capsys.readouterr().err
