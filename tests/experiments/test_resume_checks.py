"""A kill and resume whose logs or config.json were damaged or edited in between
(docs/experiments.md, "The run folder is one truth"): the resume refuses in one line naming the
file and the numbers (or the key and both values), leaving the folder as it was, or, for rows
written after the checkpoint (a partial line among them), drops them and ends identical to an
uninterrupted run. The helpers are tests/experiments/test_resume_exact.py's."""

from __future__ import annotations

import json
import shutil
import signal

import pytest

from test_resume_exact import EVERY, OFF_POLICY, TINY, _assert_same_run, _cli


def _edit_config(run, block, key, value):
    cfg = json.loads((run / "config.json").read_text())
    cfg[block][key] = value
    (run / "config.json").write_text(json.dumps(cfg))


def _cut_last_line(path):
    text = path.read_text()
    path.write_text(text[:text.rstrip("\n").rfind("\n") + 6])  # 5 characters of the last row kept


def _drop_two_rows(path):
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:1] + lines[3:]))


DAMAGE = {  # name: (what is done to the copy of the killed run, what the one-line refusal holds)
    "progress.csv cut mid-line": (lambda r: _cut_last_line(r / "progress.csv"), ["progress.csv holds", "is cut"]),
    "episodes.csv cut mid-line": (lambda r: _cut_last_line(r / "episodes.csv"), ["episodes.csv holds", "is cut"]),
    "episodes.csv two rows deleted": (lambda r: _drop_two_rows(r / "episodes.csv"), ["episodes.csv holds"]),
    "progress.csv emptied": (lambda r: (r / "progress.csv").write_text(""), ["progress.csv is empty"]),
    "episodes.csv deleted": (lambda r: (r / "episodes.csv").unlink(), ["episodes.csv is missing"]),
    "agent.gamma edited": (lambda r: _edit_config(r, "agent", "gamma", 0.5),
                           ["agent.gamma: 0.5 in config.json vs 0.9 in the checkpoint"]),
    "train.seed edited": (lambda r: _edit_config(r, "train", "seed", 4),
                          ["train.seed: 4 in config.json vs 3 in the checkpoint"]),
}


@pytest.mark.slow
def test_a_resume_after_damaged_logs_or_an_edited_config_refuses_or_ends_identical(tmp_path):
    args = ["train", "--algo", "sac-h", *TINY, *OFF_POLICY]
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert _cli([*args, "--out", str(whole)]).returncode == 0
    assert _cli([*args, "--out", str(killed)], kill_at=EVERY).returncode == -signal.SIGKILL
    for name, (damage, needles) in DAMAGE.items():
        run = tmp_path / name.replace(" ", "_")
        shutil.copytree(killed, run, ignore=shutil.ignore_patterns(".hpamoec.lock"))
        damage(run)
        before = {p.name: p.read_bytes() for p in run.glob("*.csv")}
        done = _cli(["train", "--resume", "--out", str(run), "--no-progress"])
        err = done.stderr.strip()
        assert done.returncode == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, (name, err)
        assert all(n in err for n in needles) and "latest.pt" in err, (name, err)
        assert {p.name: p.read_bytes() for p in run.glob("*.csv")} == before, name  # nothing truncated
    # rows written after the checkpoint, the last one cut mid-line: dropped, and the run continues exactly
    for name, partial in (("progress.csv", "999,0.5,1"), ("episodes.csv", "999,1,7,3")):
        with open(killed / name, "a") as fh:
            fh.write(partial)
    resumed = _cli(["train", "--resume", "--out", str(killed), "--no-progress"])
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_run(whole, killed)
