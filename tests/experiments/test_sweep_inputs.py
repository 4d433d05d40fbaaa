"""The sweep's silent cases: an empty --methods and a --highd-dir without recordings are
refused at the start, in one line, with nothing written."""

from __future__ import annotations

import pytest

from _cli import TINY_SWEEP, one_line_error
from hpamoec.cli import main
from hpamoec.experiments.flags import parse_methods


@pytest.mark.parametrize("text", ["", " ", ",", " , "])
def test_empty_methods_are_refused(text):
    with pytest.raises(ValueError, match=r"--methods .*: no method given; name some of hpa-moec, .* or 'all'"):
        parse_methods(text)
    assert parse_methods("all") == parse_methods(None) and len(parse_methods("all")) == 11  # the 9 learners, rule and rule-hybrid


def test_sweep_with_empty_methods_writes_nothing(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "--methods", "", "--seeds", "0", "--steps", "16", *TINY_SWEEP, "--out", str(out)]) == 2
    one_line_error(capsys, "--methods", "no method given")
    assert not out.exists()


def test_highd_dir_without_recordings_is_refused_at_the_start(tmp_path, capsys):
    empty = tmp_path / "highd"
    empty.mkdir()
    (empty / "01_tracks.csv").write_text("frame,id\n")  # one file of three is not a recording
    out = tmp_path / "sw"
    assert main(["sweep", "--methods", "rule", "--seeds", "0", "--steps", "16", *TINY_SWEEP, "--scenarios",
                 "sim,highd", "--highd-dir", str(empty), "--out", str(out)]) == 2
    one_line_error(capsys, f"--highd-dir {empty}: no HighD recordings in it", "XX_tracksMeta.csv")
    assert not out.exists()


@pytest.mark.parametrize("argv, needle", [(["--num-envs", "1000000"], "--num-envs must be <= 4096"),
                                          (["--steps", str(2**70)], "--steps must be <= 1000000000000")])
def test_sweep_bounds_counts_that_would_hang(tmp_path, capsys, argv, needle):
    out = tmp_path / "sw"
    assert main(["sweep", "--methods", "rule", "--seeds", "0", "--steps", "16", *TINY_SWEEP, *argv,
                 "--out", str(out)]) == 2
    one_line_error(capsys, needle)
    assert not out.exists()


def test_test_episodes_that_overlap_the_validation_episodes_are_refused(tmp_path, capsys):
    """Validation (seeds 2,000,000 + k) chooses best.pt; test episodes on those seeds would score the
    best checkpoint on the episodes that picked it. Without validation the same seeds are fine."""
    from hpamoec.experiments.evaluate import VAL_SEED, check_test_apart_from_validation

    out = tmp_path / "sw"
    assert main(["sweep", "--methods", "hpa-moec", "--seeds", "0", "--steps", "16", *TINY_SWEEP, "--eval-every", "8",
                 "--val-episodes", "5", "--eval-seed", str(VAL_SEED - 1), "--out", str(out)]) == 2
    one_line_error(capsys, f"--eval-seed {VAL_SEED - 1}: test episodes", f"overlap the validation episodes {VAL_SEED}..{VAL_SEED + 4}")
    assert not out.exists()
    check_test_apart_from_validation(VAL_SEED + 5, 10, 8, 5)  # just after the validation episodes
    check_test_apart_from_validation(VAL_SEED - 10, 10, 8, 5)  # just before them
    check_test_apart_from_validation(VAL_SEED, 10, 0, 5)  # no validation: nothing to overlap
    with pytest.raises(ValueError, match="overlap"):
        check_test_apart_from_validation(VAL_SEED + 4, 10, 8, 5)


def test_front_bounds_its_counts_before_writing_its_folder(tmp_path, capsys):
    out = tmp_path / "fr"
    assert main(["front", "--out", str(out), "--steps", "10", "--num-envs", "100000"]) == 2
    one_line_error(capsys, "--num-envs must be <= 4096")
    assert not out.exists()  # nothing written: a corrected re-run is not refused as "other settings"
    assert main(["front", "--out", str(out), "--steps", "10", "--eval-every", "5", "--val-episodes", "3",
                 "--eval-seed", "2000002"]) == 2
    one_line_error(capsys, "--eval-seed 2000002", "overlap the validation episodes")
    assert not out.exists()


@pytest.mark.parametrize("argv, needle, hint", [
    (["--eval-at-episodes", "2"], "--eval-at-episodes 2 sets the test episodes of the --eval-at milestones, but the "
     "sweep has none", "add --eval-at STEPS or drop --eval-at-episodes"),
    (["--highd-dir", "runs/synth-highd"], "--highd-dir runs/synth-highd only applies to the highd scenario, but "
     "--scenarios is sim", "add highd to --scenarios or drop --highd-dir"),
    (["--ray-address", "auto"], "--ray-address auto names a Ray cluster, but --backend is local",
     "add --backend ray or drop --ray-address")])
def test_a_flag_that_would_have_no_effect_is_refused(tmp_path, capsys, argv, needle, hint):
    out = tmp_path / "sw"
    assert main(["sweep", "--methods", "rule", "--seeds", "0", "--steps", "16", *TINY_SWEEP, "--scenarios", "sim",
                 *argv, "--out", str(out)]) == 2
    one_line_error(capsys, needle, hint)
    assert not out.exists()


def test_set_in_a_sweep_without_learning_methods_is_said(tmp_path, capsys):
    """A shared flag set (TINY_SWEEP has --set) given to a rule-only sweep is not silently dropped."""
    assert main(["sweep", "--methods", "rule", "--seeds", "0", "--steps", "16", *TINY_SWEEP,
                 "--out", str(tmp_path / "sw")]) == 0
    err = capsys.readouterr().err
    assert ("note: --set was not used: it changes the learning methods' configs and this sweep has none "
            "(rule; the rule driver runs at its defaults)") in err


def test_validate_overrides_names_the_keys_a_method_never_reads():
    from hpamoec.experiments.flags import validate_overrides

    notes = validate_overrides({"hpa-moec": {"num_candidates": "2"}, "hpa-mo": {"num_candidates": "2"}}, "cpu")
    assert notes == ["note: hpa-mo never reads num_candidates (read only with exploration='uncertainty') under this "
                     "config; config.json still records the value"]
    assert validate_overrides({"hpa-moec": {"lr_end_factor": "0.5"}}, "cpu", recipe="authors") == []
    assert validate_overrides({"hpa": {"num_critics": "1"}, "hpa-moec-no-eu": {"num_critics": "2"}}, "cpu") == []
    assert validate_overrides({"hpa": {"scalarize": "false", "exploration": "random"}}, "cpu") == [
        "note: scalarize=False changes what defines hpa (scalarize=True, agents/config.py VARIANTS): the run is not "
        "the paper's hpa"]
