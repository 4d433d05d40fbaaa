"""The shared run loop (agents/runloop.py) driven without an agent: cadences, episode rows, one
loop per member run folder (how a population plugs in), the callback's stop."""

import csv

from hpamoec.agents.runloop import RunLoop
from hpamoec.utils.runlog import read_checkpoint_header


class Member:
    """The owner protocol of a RunLoop: num_timesteps, run_dir, _log_values, _save_run_checkpoint,
    lane_events (here member b's env asks for a change every 16 decisions and completes every 32nd)."""

    def __init__(self, run_dir, name):
        self.num_timesteps, self.run_dir, self.name, self.saved = 0, run_dir, name, []
        self.loop = RunLoop(self, log_interval=100, checkpoint_every=250, save_step_checkpoints=False, desc=name)

    def _log_values(self):
        return {"train/member_steps": float(self.num_timesteps)}

    def lane_events(self):
        if self.name != "b":
            return {}
        return {"requests": self.num_timesteps // 16, "completed": self.num_timesteps // 32}

    def _save_run_checkpoint(self):
        self.saved.append(self.num_timesteps)
        self.loop.save({"format": "test/1", "config": {"variant": self.name},
                        "counters": {"num_timesteps": self.num_timesteps}}, None)


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_two_members_keep_their_own_folders_and_cadences(tmp_path):
    members = [Member(tmp_path / "seed0", "a"), Member(tmp_path / "seed1", "b")]
    for m in members:
        m.loop.open({"method": m.name}, total=1024, progress_bar=False)
    for step in range(16):  # 64 transitions per vector step; member b finishes one episode per step
        for m in members:
            m.num_timesteps += 64
            m.loop.accumulate({"train/loss": float(step)})
            assert m.loop.after_step([(1, {"length": step + 1})] if m.name == "b" else [])
    for m in members:
        m.loop.close()
    a, b = (rows(tmp_path / f"seed{i}" / "progress.csv") for i in (0, 1))
    # a row at the first step past each multiple of 100, never two for one interval
    expected = [128, 256, 320, 448, 512, 640, 704, 832, 960, 1024]
    assert [int(r["step"]) for r in a] == [int(r["step"]) for r in b] == expected
    assert [float(r["train/loss"]) for r in a[:3]] == [0.5, 2.5, 4.0]  # means over each interval's steps
    assert float(a[1]["train/member_steps"]) == 256.0 and float(a[0]["objective/episodes"]) == 0.0
    assert float(b[0]["objective/episodes"]) == 2.0 and float(b[0]["objective/length"]) == 1.5
    assert not (tmp_path / "seed0" / "episodes.csv").exists()
    # lane-change events per 1,000 decisions between rows: 128/16 = 8 requests in the first 128 decisions
    assert "lane/requests" not in a[0]
    assert [float(r["lane/requests"]) for r in b[:2]] == [62.5, 62.5]
    assert [float(r["lane/completed"]) for r in b[:2]] == [31.25, 31.25]
    ep = rows(tmp_path / "seed1" / "episodes.csv")
    assert [(r["step"], r["env"], r["episode"], r["length"]) for r in ep[:2]] == [("64", "1", "0", "1"), ("128", "1", "1", "2")]
    assert members[0].saved == members[1].saved == [256, 512, 768, 1024]
    assert read_checkpoint_header(tmp_path / "seed1" / "checkpoints" / "latest.pt") == {
        "format": "test/1", "method": "b", "num_timesteps": 1024, "kind": "latest"}


def test_callback_stop_and_state_round_trip(tmp_path):
    m = Member(None, "a")  # no run folder: nothing written, no checkpoints
    m.loop.open({}, total=1000, progress_bar=False, callback=lambda owner: owner.num_timesteps < 300)
    go = []
    while not go or go[-1]:
        m.num_timesteps += 100
        m.loop.accumulate({"x": 1.0})
        go.append(m.loop.after_step())
    m.loop.close()
    assert go == [True, True, False] and m.loop.stopped and m.saved == []
    assert m.loop.last_log["train/member_steps"] == 300.0
    other = Member(None, "a")
    other.loop.load_state_dict(m.loop.state_dict())
    assert (other.loop.next_log, other.loop.next_ckpt) == (400, 250)
