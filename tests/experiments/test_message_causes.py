"""Messages that name their cause (issue 38): a decoding error names the file (progress.csv,
episodes.csv, per_seed.csv, claims.csv), a sweep.json setting of the wrong type names the key and
value, and an argparse error is one line with a pointer to --help."""

from __future__ import annotations

import json

import pytest

from _cli import one_line_error
from hpamoec.cli import main
from hpamoec.experiments import report as rp

RANDOM = bytes([0xFF, 0xC3, 0x28, 0x80, 0x9F]) * 200  # random-looking bytes: not UTF-8 text


def test_a_report_file_that_is_not_text_is_named_by_compare(stats_sweep, tmp_path, capsys):
    rp.make_report(stats_sweep, tmp_path / "a", figures=False)
    rp.make_report(stats_sweep, tmp_path / "b", figures=False)
    (tmp_path / "b" / "per_seed.csv").write_bytes(RANDOM)
    capsys.readouterr()
    assert main(["compare", f"a={tmp_path / 'a'}", f"b={tmp_path / 'b'}", "--out", str(tmp_path / "cmp")]) == 2
    one_line_error(capsys, str(tmp_path / "b" / "per_seed.csv"), "not UTF-8 text")
    (tmp_path / "b" / "claims.csv").write_bytes(RANDOM)
    assert main(["compare", f"a={tmp_path / 'a'}", f"b={tmp_path / 'b'}", "--out", str(tmp_path / "cmp")]) == 2
    one_line_error(capsys, str(tmp_path / "b" / "claims.csv"), "not UTF-8 text")
    assert not (tmp_path / "cmp").exists()


@pytest.mark.parametrize("name", ["progress.csv", "episodes.csv"])
def test_a_run_log_that_is_not_text_is_named_by_resume_and_export(stats_sweep, tmp_path, capsys, name):
    from hpamoec.utils.runlog import last_logged_step

    run = stats_sweep / "hpa-moec" / "seed0"
    (run / name).write_bytes(RANDOM)
    with pytest.raises(ValueError, match=rf"{run / name} is damaged: not UTF-8 text"):
        last_logged_step(run)  # what `train --resume` reads first
    capsys.readouterr()
    assert main(["export", str(stats_sweep), str(tmp_path / "exp")]) == 2
    one_line_error(capsys, str(run / name))  # (the report's own check of every file it copies)


@pytest.mark.parametrize("key, value, rule", [("episodes", "many", "is not an integer"),
                                              ("steps", 1.5, "is not an integer"),
                                              ("seeds", [0, "1"], "is not a list of integers"),
                                              ("eval_seed", True, "is not an integer")])
def test_a_sweep_json_setting_of_the_wrong_type_is_one_line(stats_sweep, capsys, key, value, rule):
    path = stats_sweep / "sweep.json"
    settings = json.loads(path.read_text())
    settings[key] = value
    path.write_text(json.dumps(settings))
    capsys.readouterr()
    assert main(["status", str(stats_sweep)]) == 2
    one_line_error(capsys, str(path), f"{key} = {value!r} {rule}")
    assert main(["report", str(stats_sweep), "--out", str(stats_sweep.parent / "rep"), "--no-figures"]) == 2
    one_line_error(capsys, str(path), f"{key} = {value!r}")


@pytest.mark.parametrize("argv, needle", [(["train", "--steps", "many"], "argument --steps: invalid"),
                                          (["evaluate", "--scenario", "moon"], "argument --scenario: invalid choice"),
                                          (["train", "--no-such-flag"], "unrecognized arguments: --no-such-flag"),
                                          (["compare"], "the following arguments are required"),
                                          (["frobnicate"], "invalid choice")])
def test_an_argparse_error_is_one_line_with_a_pointer_to_help(capsys, argv, needle):
    with pytest.raises(SystemExit) as done:
        main(argv)
    assert done.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "usage:" not in err, err
    assert needle in err and err.endswith("--help`)"), err


def test_a_damaged_done_json_or_test_summary_is_called_damaged_not_missing(stats_sweep, tmp_path, capsys):
    run = stats_sweep / "hpa-moec" / "seed1"
    (run / "eval" / "sim.json").write_bytes(RANDOM)  # the test's summary: random bytes
    (stats_sweep / "sac-h" / "seed2" / "done.json").write_text('{"num_timesteps": ')  # cut mid-write
    rp.make_report(stats_sweep, tmp_path / "rep", figures=False)
    unfinished = json.loads((tmp_path / "rep" / "settings.json").read_text())["unfinished"]
    assert unfinished == ["hpa-moec seed 1 (damaged: eval/sim.json; re-run the sweep to redo them)",
                          "sac-h seed 2 (damaged: done.json; re-run the sweep to redo them)"]
    capsys.readouterr()
    assert main(["status", str(stats_sweep)]) == 0
    table = capsys.readouterr().out
    assert "| hpa-moec | 1 | testing | 100 / 100 |" in table and "| sim; damaged: eval/sim.json |" in table
    assert "| sac-h | 2 | training |" in table and "damaged: done.json |" in table
    (run / "eval" / "sim.json").unlink()  # missing, not damaged: as before
    rp.make_report(stats_sweep, tmp_path / "rep2", figures=False)
    assert json.loads((tmp_path / "rep2" / "settings.json").read_text())["unfinished"][0] == \
        "hpa-moec seed 1 (tests missing: sim)"
