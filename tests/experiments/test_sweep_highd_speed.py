"""`hpamoec sweep --highd-speed-scale S`: the highd scenario replayed in slow motion (the paper's
protocol, docs/highd.md), an evaluation-only setting of the sweep folder (docs/experiments.md).

Tiny sweeps on one synthetic HighD-format recording (`hpamoec highd synth`, 20 s): the rule
driver (and, where a run's training must stay untouched, a 16-transition hpa-moec run) tested on
3 episodes of 5 s, at speed scale 0.5 and at real speed.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from _cli import TINY_SWEEP, copy_sweep, mtimes, one_line_error
from hpamoec.cli import main
from hpamoec.experiments import runs
from hpamoec.experiments.evaluate import DEFAULT_EVAL_SEED

EPISODES = ["--episodes", "3"]  # after TINY_SWEEP's 2: the later flag wins


@pytest.fixture(scope="module")
def highd_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("highd") / "synth"
    assert main(["highd", "synth", str(out), "--seconds", "20", "--warmup", "2", "--recordings", "1"]) == 0
    return out


def _sweep(out: Path, highd_dir: Path, *extra: str, methods: str = "rule", scenarios: str = "highd") -> int:
    return main(["sweep", "--methods", methods, "--seeds", "0", "--steps", "16", "--scenarios", scenarios,
                 "--highd-dir", str(highd_dir), "--out", str(out), *TINY_SWEEP, *EPISODES, *extra])


@pytest.fixture(scope="module")
def slow(tmp_path_factory, highd_dir) -> Path:
    """hpa-moec (16 transitions) and rule, tested on sim and on highd at speed scale 0.5."""
    out = tmp_path_factory.mktemp("slow") / "s"
    assert _sweep(out, highd_dir, "--highd-speed-scale", "0.5", methods="hpa-moec,rule", scenarios="sim,highd") == 0
    return out


@pytest.fixture(scope="module")
def real(tmp_path_factory, highd_dir) -> Path:
    """rule on highd, no flag: a new sweep replays at real speed."""
    out = tmp_path_factory.mktemp("real") / "s"
    assert _sweep(out, highd_dir) == 0
    return out


def _stamps(root: Path) -> dict[str, int]:
    """mtimes of every evaluation file, done.json and checkpoint, by path below ``root``."""
    found = mtimes(root, "*/seed*/eval/**/*.*", "*/seed*/done.json", "*/seed*/checkpoints/*.pt")
    return {str(p.relative_to(root)): t for p, t in found.items()}


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.mark.slow  # two tiny sweeps: ~20 s on 1 core
def test_the_speed_scale_is_recorded_and_slows_the_replayed_episodes(slow, real):
    assert _json(slow / "sweep.json")["highd_speed_scale"] == 0.5
    assert _json(real / "sweep.json")["highd_speed_scale"] == 1.0
    for method in ("hpa-moec", "rule"):
        info = _json(slow / method / "seed0" / "eval" / "highd.json")
        assert info["speed_scale"] == 0.5 and "speed_scale=0.5" in info["highd"]["replay"]
        assert "speed_scale" not in _json(slow / method / "seed0" / "eval" / "sim.json")
    assert _json(real / "rule" / "seed0" / "eval" / "highd.json")["speed_scale"] == 1.0
    at_half = pd.read_csv(slow / "rule" / "seed0" / "eval" / "highd.csv")
    at_one = pd.read_csv(real / "rule" / "seed0" / "eval" / "highd.csv")
    assert list(at_half["seed"]) == list(at_one["seed"]) == [DEFAULT_EVAL_SEED + k for k in range(3)]
    # the same recorded egos and SVs, every speed x 0.5: the rule driver among them drives slower
    assert at_half["AS"].mean() < at_one["AS"].mean()
    assert _json(slow / "rule" / "seed0" / "eval" / "highd.json")["summary"]["AS"] == pytest.approx(
        at_half["AS"].mean())


@pytest.mark.parametrize("bad", ["0", "1.5", "-1"])
def test_a_speed_scale_outside_0_1_is_refused_before_anything_runs(tmp_path, highd_dir, capsys, bad):
    out = tmp_path / "s"
    assert _sweep(out, highd_dir, "--highd-speed-scale", bad) == 2
    one_line_error(capsys, f"--highd-speed-scale {float(bad)}", "must be a number in (0, 1]")
    assert not out.exists()


def test_the_flag_without_the_highd_scenario_is_refused(tmp_path, highd_dir, capsys):
    out = tmp_path / "s"
    assert _sweep(out, highd_dir, "--highd-speed-scale", "0.5", scenarios="sim") == 2
    one_line_error(capsys, "--highd-speed-scale 0.5", "--scenarios is sim")
    assert not out.exists()


@pytest.mark.slow
def test_another_scale_evaluates_only_highd_again_and_never_retrains(slow, real, tmp_path, highd_dir, capsys):
    out = copy_sweep(slow, tmp_path)
    stamps = _stamps(out)
    # the flag omitted: the folder's 0.5 is kept and nothing runs
    assert _sweep(out, highd_dir, methods="hpa-moec,rule", scenarios="sim,highd") == 0
    assert "2 of 2 runs already finished" in capsys.readouterr().out
    assert _stamps(out) == stamps and runs.load_settings(out)["highd_speed_scale"] == 0.5
    # another value: only eval/highd.* of every run is evaluated again, at the new scale
    assert _sweep(out, highd_dir, "--highd-speed-scale", "1", methods="hpa-moec,rule", scenarios="sim,highd") == 0
    after = _stamps(out)
    changed = sorted(k for k in stamps if after[k] != stamps[k])
    assert changed == [f"{m}/seed0/eval/highd.{ext}" for m in ("hpa-moec", "rule") for ext in ("csv", "json")]
    assert runs.load_settings(out)["highd_speed_scale"] == 1.0
    for method in ("hpa-moec", "rule"):
        run = out / method / "seed0"
        assert _json(run / "eval" / "highd.json")["speed_scale"] == 1.0
        assert "eval/highd.csv was replayed at speed scale 0.5, evaluating it again at speed scale 1.0" in (
            run / "train.log").read_text()
        assert runs.is_finished(run, method, runs.load_settings(out))
    # the re-evaluated rule episodes are those of a sweep made at real speed
    pd.testing.assert_frame_equal(pd.read_csv(out / "rule" / "seed0" / "eval" / "highd.csv"),
                                  pd.read_csv(real / "rule" / "seed0" / "eval" / "highd.csv"), check_exact=True)


@pytest.mark.slow
def test_a_folder_from_before_the_setting_counts_as_real_speed(real, tmp_path, highd_dir, capsys):
    out = copy_sweep(real, tmp_path)
    for path, key in ((out / "sweep.json", "highd_speed_scale"),
                      (out / "rule" / "seed0" / "eval" / "highd.json", "speed_scale")):
        data = _json(path)
        del data[key]
        path.write_text(json.dumps(data))
    run, settings = out / "rule" / "seed0", runs.load_settings(out)
    assert runs.is_finished(run, "rule", settings)
    assert not runs.is_finished(run, "rule", {**settings, "highd_speed_scale": 0.5})
    stamps = _stamps(out)
    assert _sweep(out, highd_dir) == 0
    assert "1 of 1 runs already finished" in capsys.readouterr().out
    assert _stamps(out) == stamps and runs.load_settings(out)["highd_speed_scale"] == 1.0


@pytest.mark.slow
def test_report_and_export_read_a_folder_made_with_the_flag(slow, tmp_path):
    out = copy_sweep(slow, tmp_path)
    assert main(["report", str(out)]) == 0
    assert "HighD" in (out / "report" / "report.md").read_text()
    dest = tmp_path / "export"
    assert main(["export", str(out), str(dest)]) == 0
    assert _json(dest / "sweep.json")["highd_speed_scale"] == 0.5
    for method in ("hpa-moec", "rule"):
        assert _json(dest / method / "seed0" / "eval" / "highd.json")["speed_scale"] == 0.5
    assert main(["report", str(dest)]) == 0


def test_another_highd_dir_for_a_folder_is_refused(real, tmp_path, highd_dir, capsys):
    """Its runs were tested on the folder's recordings: new seeds on other data would mix two data
    sets in one table (a re-run took the new --highd-dir silently)."""
    out = copy_sweep(real, tmp_path)
    other = tmp_path / "other"
    shutil.copytree(highd_dir, other)
    stamps = _stamps(out)
    assert _sweep(out, other, "--seeds", "0-1") == 2
    one_line_error(capsys, f"--highd-dir {other}: ", "HighD evaluations replay", "repeat it, or use another --out")
    assert _stamps(out) == stamps and runs.load_settings(out)["highd_dir"] == str(highd_dir)
