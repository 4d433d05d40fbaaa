"""What a checkpoint records of its run folder, and the resume checks that read it
(docs/experiments.md, "The run folder is one truth"): the data rows of progress.csv and
episodes.csv, and config.json's agent and train settings."""

import csv
import json

import pytest
import torch

from hpamoec.utils.runlog import CsvTable, RunLogger, check_log_rows, check_run_settings


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _run(tmp_path):
    """A run folder with 3 progress rows and 2 episode rows, checkpointed at step 300."""
    log = RunLogger(tmp_path, tensorboard=False)
    log.write_config({"train": {"steps": 900, "seed": 3}})
    for step in (100, 200, 300):
        log.log(step, {"train/a": step / 100})
    log.log_episode(150, {"length": 5})
    log.log_episode(300, {"length": 7, "AR": 0.5})  # a new key: the file is rewritten, the count kept
    log.save_checkpoint({"x": torch.tensor([1.0])}, 300)
    log.log(400, {"train/a": 4.0})  # after the checkpoint: a resume drops it
    log.close()
    return torch.load(tmp_path / "checkpoints" / "latest.pt")["run_record"]


def test_the_checkpoint_records_the_rows_and_train_settings_it_was_written_with(tmp_path):
    record = _run(tmp_path)
    assert record == {"log_rows": {"progress.csv": 3, "episodes.csv": 2}, "train": {"steps": 900, "seed": 3}}
    check_log_rows(tmp_path, 300, record["log_rows"], "ckpt")  # the row past 300 does not count


@pytest.mark.parametrize("damage, needles", [
    ("cut", ["progress.csv holds 2 rows up to step 300", "held 3", "its last line is cut"]),
    ("two rows deleted", ["progress.csv holds 1 rows up to step 300", "held 3"]),
    ("emptied", ["progress.csv is empty", "held 3 rows"]),
    ("deleted", ["progress.csv is missing", "held 3 rows"]),
])
def test_a_log_that_lost_rows_is_refused_and_left_as_it_is(tmp_path, damage, needles):
    record = _run(tmp_path)
    path = tmp_path / "progress.csv"
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    if damage == "cut":  # cut inside the row of step 300 (the row of 400 gone with it)
        path.write_text("".join(lines[:3]) + lines[3][:3])
    elif damage == "two rows deleted":
        path.write_text(lines[0] + lines[1] + lines[4])
    elif damage == "emptied":
        path.write_text("")
    else:
        path.unlink()
    before = path.read_bytes() if path.exists() else None
    with pytest.raises(ValueError) as err:
        RunLogger(tmp_path, resume_step=300, tensorboard=False, log_rows=record["log_rows"])
    message = str(err.value)
    assert len(message.splitlines()) == 1 and "latest.pt" in message
    for n in needles:
        assert n in message, (n, message)
    assert (path.read_bytes() if path.exists() else None) == before  # nothing truncated or rewritten
    assert _rows(tmp_path / "episodes.csv")  # the other log untouched


def test_a_partial_line_after_the_checkpoint_is_dropped_never_appended_to(tmp_path):
    record = _run(tmp_path)
    path = tmp_path / "episodes.csv"
    with open(path, "a") as fh:
        fh.write("450,9")  # a writer killed mid-row after the checkpoint
    log = RunLogger(tmp_path, resume_step=300, tensorboard=False, log_rows=record["log_rows"])
    log.log_episode(320, {"length": 4, "AR": 1.0})
    log.close()
    assert [(r["step"], r["length"]) for r in _rows(path)] == [("150", "5"), ("300", "7"), ("320", "4")]
    assert path.read_text().count("\n") == 4 and all(len(r) == 3 for r in _rows(path))
    assert [r["step"] for r in _rows(tmp_path / "progress.csv")] == ["100", "200", "300"]


def test_a_partial_last_line_is_dropped_on_open_even_when_its_step_looks_early(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("step,a\n100,1\n1")  # "1" is what is left of a cut "150,2"
    table = CsvTable(path, truncate_after_step=200)
    assert table.rows == 1 and path.read_bytes() == b"step,a\r\n100,1\r\n"


def test_a_log_that_is_not_text_is_named(tmp_path):
    record = _run(tmp_path)
    (tmp_path / "episodes.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match=r"episodes.csv is damaged: not UTF-8 text"):
        check_log_rows(tmp_path, 300, record["log_rows"], "ckpt")


def test_edited_agent_or_train_settings_are_refused_with_the_key_and_both_values(tmp_path):
    agent = {"gamma": 0.9, "hidden_sizes": (8, 8), "device": "cpu"}
    record = {"train": {"steps": 100, "seed": 3, "num_envs": 4}}
    ok = {"agent": {"gamma": 0.9, "hidden_sizes": [8, 8], "device": "cuda"},  # --device may change it
          "train": {"steps": 500, "seed": 3, "num_envs": 4}}  # --steps may raise the budget
    check_run_settings(tmp_path, ok, agent, record, "ckpt")
    check_run_settings(tmp_path, ok, agent, None, "ckpt")  # an older checkpoint records no train settings
    for block, key, value, said in (("agent", "gamma", 0.5, "agent.gamma: 0.5 in config.json vs 0.9 in the checkpoint"),
                                    ("train", "seed", 4, "train.seed: 4 in config.json vs 3 in the checkpoint")):
        edited = json.loads(json.dumps(ok))
        edited[block][key] = value
        with pytest.raises(ValueError) as err:
            check_run_settings(tmp_path, edited, agent, record, "ckpt")
        assert said in str(err.value) and f"disagree on the {block} settings" in str(err.value)
        assert str(tmp_path / "config.json") in str(err.value)


def test_an_agent_loaded_from_its_own_run_folder_checks_its_logs_and_one_sent_elsewhere_does_not(tmp_path):
    from hpamoec.agents import HPAMoEC
    from hpamoec.agents.methods import method_spec
    from hpamoec.envs import HighwayVectorEnv

    small = {"hidden_sizes": (8,), "batch_size": 8, "buffer_size": 200, "learning_starts": 16, "device": "cpu",
             "num_critics": 2, "log_interval": 8, "checkpoint_every": 16}
    env = HighwayVectorEnv(2, config={"action": {"type": "hybrid"}}, seed=0)
    HPAMoEC(env, method_spec("hpa-mo").make_config("cpu", small), run_dir=tmp_path / "a").learn(16)
    latest = tmp_path / "a" / "checkpoints" / "latest.pt"
    (tmp_path / "a" / "progress.csv").unlink()
    with pytest.raises(ValueError, match=r"a/progress.csv is missing, but .*latest.pt was written when it held 2 rows"):
        HPAMoEC.load(latest).learn(32)
    other = HPAMoEC.load(latest, run_dir=tmp_path / "b")  # continued in a new folder: its logs start there
    other.learn(32)
    assert [r["step"] for r in _rows(tmp_path / "b" / "progress.csv")] == ["24", "32"]
