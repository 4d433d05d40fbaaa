"""`hpamoec export`: a sweep's small files, and the report they regenerate."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from hpamoec.cli import main
from hpamoec.experiments.export import export, portable_json
from hpamoec.experiments.report import make_report

TINY = ["--num-envs", "2", "--episodes", "3", "--env-set", "duration=10", "--eval-num-envs", "3", "--workers", "1"]


def test_export_holds_what_the_report_needs_and_no_checkpoints(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["sweep", "--out", str(runs), *TINY, "--methods", "hpa,rule", "--seeds", "0-1", "--steps", "32",
                 "--set", "learning_starts=16", "--checkpoint-every", "16"]) == 0
    (runs / "hpa" / "seed2").mkdir()  # an unfinished run: left out
    (runs / "hpa" / "seed2" / "config.json").write_text("{}")
    dest = tmp_path / "results" / "tiny"
    res = export(runs, dest, digits=6)
    assert sorted(res["runs"]) == ["hpa/seed0", "hpa/seed1", "rule/seed0"]
    assert res["skipped"] == ["hpa/seed2"]
    files = {p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()}
    assert "sweep.json" in files and "hpa/seed0/eval/sim.csv" in files and "hpa/seed0/episodes.csv" in files
    assert not any(f.endswith(".pt") or "/tb/" in f or f.endswith(".log") for f in files)
    assert json.loads((dest / "hpa/seed0/eval/sim.json").read_text())["checkpoint"] == "checkpoints/latest.pt"
    assert not [f for f in files if str(tmp_path) in (dest / f).read_text()]  # no machine path
    a = make_report(runs, tmp_path / "rep_a", figures=False)["summary"]
    b = make_report(dest, tmp_path / "rep_b", figures=False)["summary"]
    assert len(a) == len(b) > 0
    # 6 significant digits per value: means agree to ~1e-6, spreads over seeds (differences) to ~1e-4
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True), rtol=1e-4)
    capsys.readouterr()
    assert main(["export", str(runs), str(tmp_path / "again"), "--digits", "0"]) == 2
    assert "--digits must be in [1, 17]" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "nope"), str(tmp_path / "x")]) == 2
    assert "not a sweep folder" in capsys.readouterr().err


def test_export_rounds_csv_floats(tmp_path):
    runs = tmp_path / "runs"
    (runs / "hpa" / "seed0" / "eval").mkdir(parents=True)
    (runs / "sweep.json").write_text('{"methods": ["hpa"], "seeds": [0], "steps": 1, "scenarios": ["sim"]}')
    (runs / "hpa" / "seed0" / "eval" / "sim.csv").write_text("episode,AR\n0,0.5\n")  # finished: evaluated
    (runs / "hpa" / "seed0" / "eval" / "sim.json").write_text('{"episodes": 1}')  # (its summary, written last)
    (runs / "hpa" / "seed0" / "done.json").write_text('{"num_timesteps": 1}')
    (runs / "hpa" / "seed0" / "episodes.csv").write_text("step,return_base\n16,1.23456789012345\n")
    export(runs, tmp_path / "out", digits=4)
    assert (tmp_path / "out" / "hpa" / "seed0" / "episodes.csv").read_text() == "step,return_base\n16,1.235\n"
    assert (tmp_path / "out" / "hpa" / "seed0" / "done.json").read_text() == '{"num_timesteps": 1}'
    with pytest.raises(ValueError, match="sweep folder itself"):
        export(runs, runs)
    # a file cut mid-line would come out whole from the rewrite through pandas: refused, nothing written
    (runs / "hpa" / "seed0" / "episodes.csv").write_text("step,return_base\n16,1.23\n32,4.5")
    with pytest.raises(ValueError, match=r"episodes.csv ends mid-line \(truncated"):
        export(runs, tmp_path / "out2", digits=4)
    assert not (tmp_path / "out2").exists()


def test_export_rewrites_the_machine_paths_of_older_json_and_keeps_the_rest(tmp_path):
    """Files written before the eval JSON recorded its checkpoint relative to the run folder, and a
    sweep.json whose --highd-dir was absolute: export names the checkpoint from checkpoints/ on
    and the recordings by their folder's name; every other value and an already portable file
    stay as they were (byte for byte)."""
    old = {"checkpoint": "/work/runs/s/hpa/seed0/checkpoints/step_00020000.pt", "num_timesteps": 20000,
           "highd": {"highd_dir": "/work/runs/synth-highd", "replay": "ReplayConfig(speed_scale=1.0)"},
           "summary": {"AR": 0.5}}
    assert portable_json(old) == {**old, "checkpoint": "checkpoints/step_00020000.pt",
                                  "highd": {**old["highd"], "highd_dir": "synth-highd"}}
    assert portable_json({"highd_dir": "/data/highD", "steps": 8}) == {"highd_dir": "highD", "steps": 8}
    kept = {"highd_dir": "data/synth-highd", "checkpoint": "checkpoints/latest.pt", "note": "/work/x"}
    assert portable_json(kept) == kept  # relative paths, and free text, as they are
    runs = tmp_path / "runs"
    (runs / "hpa" / "seed0" / "eval").mkdir(parents=True)
    sweep_json = '{"methods": ["hpa"], "seeds": [0], "steps": 1, "scenarios": ["sim", "highd"],\n "highd_dir": "/work/h"}'
    (runs / "sweep.json").write_text(sweep_json)
    export(runs, tmp_path / "dest")
    assert json.loads((tmp_path / "dest" / "sweep.json").read_text()) == {**json.loads(sweep_json), "highd_dir": "h"}
    portable = _fake_sweep(tmp_path / "p")  # its eval JSON names no machine path: copied as it is
    (portable / "hpa" / "seed0" / "eval" / "sim.json").write_text('{"episodes": 1,   "checkpoint": "checkpoints/latest.pt"}')
    export(portable, tmp_path / "dest2")
    for f in ("sweep.json", "hpa/seed0/eval/sim.json", "hpa/seed0/done.json"):
        assert (tmp_path / "dest2" / f).read_bytes() == (portable / f).read_bytes(), f



def _fake_sweep(root: Path, **settings) -> Path:
    """A one-run sweep folder (hpa seed 0, finished) with ``settings`` in its sweep.json."""
    (root / "hpa" / "seed0" / "eval").mkdir(parents=True)
    (root / "sweep.json").write_text(json.dumps({"methods": ["hpa"], "seeds": [0], "steps": 1, "scenarios": ["sim"],
                                                 "preset": "cpu", **settings}))
    (root / "hpa" / "seed0" / "eval" / "sim.csv").write_text("episode,AR\n0,0.5\n")
    (root / "hpa" / "seed0" / "eval" / "sim.json").write_text('{"episodes": 1}')
    (root / "hpa" / "seed0" / "done.json").write_text('{"num_timesteps": 1}')
    return root


def test_export_into_an_earlier_export_needs_the_same_sweep_and_lists_what_it_kept(tmp_path, capsys):
    dest = tmp_path / "results"
    export(_fake_sweep(tmp_path / "a"), dest)
    (dest / "hpa" / "seed7").mkdir()  # a run of an earlier chunk that RUNS_DIR no longer has finished
    (dest / "hpa" / "seed7" / "done.json").write_text("{}")
    assert main(["export", str(tmp_path / "a"), str(dest)]) == 0
    assert "kept 1 runs in DEST from an earlier export, not finished in RUNS_DIR now" in capsys.readouterr().out
    other = _fake_sweep(tmp_path / "b", preset="paper")
    assert main(["export", str(other), str(dest)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds an export of a sweep with other settings" in err
    assert "preset: 'cpu' in DEST vs 'paper' in RUNS_DIR" in err
    assert json.loads((dest / "sweep.json").read_text())["preset"] == "cpu"  # nothing was written


def test_export_writes_only_into_a_new_empty_or_exported_folder(tmp_path, capsys):
    """A non-empty folder it did not write, a training run folder (or one inside it), a folder inside
    the sweep exported and a sweep folder are refused in one line, their files untouched; a new
    folder, an empty one and an earlier export (with a README added by hand) are written."""
    from hpamoec.utils.runlog import RUN_MARKER, mark_run_dir

    runs = _fake_sweep(tmp_path / "runs")
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    run = mark_run_dir(tmp_path / "train_run")  # a `hpamoec train --out` folder
    (run / "config.json").write_text("{}")
    other_sweep = _fake_sweep(tmp_path / "other")
    mark_run_dir(other_sweep / "hpa" / "seed1")  # a run of that sweep, started
    cases = [(foreign, "is not empty and holds no earlier export (no sweep.json; it has notes.txt)"),
             (run, f"is the training run folder {run.resolve()} (it holds {RUN_MARKER}); a run folder has one writer"),
             (run / "export", f"is inside the training run folder {run.resolve()}"),
             (runs / "hpa" / "seed0", f"is inside the sweep folder {runs} that is exported"),
             (runs / "exported", f"is inside the sweep folder {runs} that is exported"),
             (other_sweep, f"holds {Path('hpa/seed1') / RUN_MARKER}, which no export writes (a sweep or run folder?)")]
    for dest, needle in cases:
        before = sorted(p for p in tmp_path.rglob("*"))
        assert main(["export", str(runs), str(dest)]) == 2, dest
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"DEST {dest} " in err and needle in err, (needle, err)
        assert sorted(p for p in tmp_path.rglob("*")) == before  # nothing written
    assert (foreign / "notes.txt").read_text() == "keep me"
    (tmp_path / "empty").mkdir()
    for dest in (tmp_path / "new", tmp_path / "empty"):
        assert main(["export", str(runs), str(dest)]) == 0
        assert (dest / "hpa" / "seed0" / "eval" / "sim.csv").is_file()
    (tmp_path / "new" / "README.md").write_text("what this sweep is")
    assert main(["export", str(runs), str(tmp_path / "new")]) == 0  # an earlier export: re-exported
    assert (tmp_path / "new" / "README.md").read_text() == "what this sweep is"
