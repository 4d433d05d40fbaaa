"""The sweep's silent cases (issue 27): an empty --methods and a --highd-dir without recordings are
refused at the start, in one line, with nothing written."""

from __future__ import annotations

import pytest

from _cli import TINY_SWEEP, one_line_error
from hpamoec.cli import main
from hpamoec.experiments.sweep import parse_methods


@pytest.mark.parametrize("text", ["", " ", ",", " , "])
def test_empty_methods_are_refused(text):
    with pytest.raises(ValueError, match=r"--methods .*: no method given; name some of hpa-moec, .* or 'all'"):
        parse_methods(text)
    assert parse_methods("all") == parse_methods(None) and len(parse_methods("all")) == 10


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
