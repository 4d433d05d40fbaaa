"""`hpamoec bench sim|env|update|train|predict` run end to end on tiny settings and report ratios (no timing asserted)."""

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
    ref = res["reference"]["highway-env road"]
    assert set(res["ours"]) == {"1", "4"}  # --serial-only: the serial kernel at each --roads, nothing else
    for r in res["ours"].values():
        assert r["ratio"] == pytest.approx(r["vehicle_ticks_per_s"] / ref["vehicle_ticks_per_s"])
        assert r["ratio_cpu"] == pytest.approx(r["vehicle_ticks_per_cpu_s"] / ref["vehicle_ticks_per_cpu_s"])


@pytest.mark.slow
def test_bench_env_json(capsys):
    res = _json_out(capsys, ["bench", "env", "--json", "--batch", "2", "--modes", "hybrid", "meta",
                             "--seconds", "0.2", "--reference-seconds", "0.5"])
    assert res["highway_env_steps_per_s"] > 0
    assert [r["mode"] for r in res["ours"]] == ["hybrid", "meta"]
    assert all(r["steps_per_s"] > 0 and r["ratio"] == pytest.approx(r["steps_per_s"] / res["highway_env_steps_per_s"])
               for r in res["ours"])


@pytest.fixture
def traced_step(monkeypatch):
    """The compiled step traced by dynamo without inductor's code generation (seconds, not a minute)."""
    import torch

    from hpamoec.agents import step

    monkeypatch.setattr(step, "COMPILE_BACKEND", "eager")
    torch._dynamo.reset()
    yield
    torch._dynamo.reset()


def test_bench_update_json(capsys, traced_step):
    res = _json_out(capsys, ["bench", "update", "--json", "--hidden", "16", "16", "--batch", "8",
                             "--repeats", "1", "--warmup", "1", "--threads", "1"])
    assert res["speedup"] == pytest.approx(res["reference_ms"] / res["ours_ms"])
    assert res["compiled_speedup"] == pytest.approx(res["ours_ms"] / res["compiled_ms"]) and res["compile_s"] > 0


def test_bench_env_refuses_bad_batch(capsys):
    assert main(["bench", "env", "--batch", "0", "--no-reference"]) == 2
    assert "--batch" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_train_json_rows(capsys, traced_step):
    res = _json_out(capsys, ["bench", "train", "--json", "--presets", "cpu", "--populations", "1", "2",
                             "--num-envs", "2", "--seconds", "0.3", "--no-processes"])
    rows = res["rows"]
    assert [(r["method"], r["preset"], r["population"], r["processes"], r.get("step")) for r in rows] == [
        ("hpa-moec", "cpu", 1, 1, "eager"), ("hpa-moec", "cpu", 1, 1, "compiled"), ("hpa-moec", "cpu", 2, 1, "eager"),
        ("hpa-moec", "cpu", 2, 1, "compiled"), ("sb3-sac-h", "cpu", 1, 1, None)]
    for r in rows:
        members = r["population"] * r["processes"]
        assert r["transitions_per_s"] == pytest.approx(members * r["per_member_per_s"]) and r["seconds"] > 0
    for eager, compiled in (rows[0:2], rows[2:4]):  # the compiled row against the eager row of the same run
        assert compiled["vs_eager"] == pytest.approx(compiled["transitions_per_s"] / eager["transitions_per_s"])
        assert compiled["compile_s"] == pytest.approx(compiled["warmup_s"] - eager["warmup_s"])
    assert res["cpus"] >= 1 and len(res["load_average"]) == 3 and res["device"] == "cpu"


@pytest.mark.slow
def test_bench_train_table_compares_population_with_processes(capsys):
    assert main(["bench", "train", "--presets", "cpu", "--populations", "2", "--num-envs", "2", "--seconds", "0.3",
                 "--no-sb3", "--steps", "eager"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| hpa-moec")]
    pop, procs = ([c.strip() for c in ln.strip("|").split("|")] for ln in lines)
    assert pop[2:5] == ["2", "1", "eager"] and procs[2:5] == ["1", "2", "eager"]
    # the population against its peer of 2 processes; the table's rates are rounded to whole
    # transitions/s (and the ratio to 0.01), so the printed ratio lies in the rounding interval
    # of rate / rate, which is wide when a loaded machine gives small rates
    assert pop[8].endswith("x")
    ratio, p, q = float(pop[8][:-1]), float(pop[5]), float(procs[5])
    assert (p - 0.5) / (q + 0.5) - 0.005 <= ratio <= (p + 0.5) / max(q - 0.5, 1e-9) + 0.005, (ratio, p, q)
    assert procs[8] == ""  # a processes row is the reference, not compared with itself


def test_bench_train_refuses_bad_population(capsys):
    assert main(["bench", "train", "--populations", "0"]) == 2
    assert "--populations" in capsys.readouterr().err


def test_bench_predict_json(capsys):
    res = _json_out(capsys, ["bench", "predict", "--json", "--methods", "sac-c", "dqn", "--rows", "8",
                             "--seconds", "0.05", "--torch-threads", "1"])
    assert [r["method"] for r in res["rows"]] == ["sac-c", "dqn"]
    for r in res["rows"]:
        assert r["identical"] is True and r["rows"] == 8
        assert r["ratio"] == pytest.approx(r["reference_us_per_row"] / r["ours_us_per_row"])


def test_bench_predict_refuses_bad_rows(capsys):
    assert main(["bench", "predict", "--rows", "0"]) == 2
    assert "--rows" in capsys.readouterr().err
