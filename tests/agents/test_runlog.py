"""Run-folder logger: growing CSV header, resume truncation, checkpoints."""

import csv

import torch

from hpamoec.utils.runlog import RunLogger


def read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_csv_header_grows_and_resume_drops_rows_after_the_checkpoint(tmp_path):
    log = RunLogger(tmp_path, tensorboard=False)
    log.log(100, {"train/a": 1.0})
    log.log(200, {"train/a": 2.0, "objective/r": 5.0})
    log.log(300, {"train/a": 3.0})
    rows = read(tmp_path / "progress.csv")
    assert list(rows[0]) == ["step", "train/a", "objective/r"]
    assert [r["objective/r"] for r in rows] == ["", "5.0", ""]
    log.save_checkpoint({"x": torch.tensor([1.0])}, 300, step_state={"x": 1})
    log.close()
    assert torch.load(tmp_path / "checkpoints" / "latest.pt")["x"].item() == 1.0
    assert (tmp_path / "checkpoints" / "step_00000300.pt").exists()
    RunLogger(tmp_path, resume_step=200, tensorboard=False).log(250, {"train/a": 9.0})
    assert [r["step"] for r in read(tmp_path / "progress.csv")] == ["100", "200", "250"]
