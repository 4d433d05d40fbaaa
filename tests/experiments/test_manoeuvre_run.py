"""End to end: a training run with the authors' manoeuvre records every manoeuvre field in its
config.json and logs the lane-change signals in progress.csv (docs/agent.md, docs/paper-notes.md)."""

from __future__ import annotations

import json

import pandas as pd

from hpamoec.cli import main

AUTHORS = ["--env-set", "action.target_lane=persistent", "--env-set", "action.path_length_offset=remaining",
           "--env-set", "action.brake_max=3.7", "--env-set", "action.stanley_gain=0.5",
           "--env-set", "simulation_frequency=5", "--env-set", "policy_frequency=0.5"]


def test_a_run_with_the_authors_manoeuvre_records_it_and_logs_lane_signals(tmp_path):
    out = tmp_path / "run"
    rc = main(["train", "--algo", "hpa-moec", "--preset", "cpu", "--recipe", "authors", "--steps", "256",
               "--num-envs", "4", "--eval-every", "0", "--set", "log_interval=64", "--set", "learning_starts=32",
               "--env-set", "duration=40", *AUTHORS, "--out", str(out), "--no-progress"])
    assert rc == 0
    cfg = json.loads((out / "config.json").read_text())
    action = cfg["env_config"]["action"]
    assert (action["target_lane"], action["path_length_offset"], action["brake_max"], action["stanley_gain"]) == (
        "persistent", "remaining", 3.7, 0.5)
    assert (cfg["env_config"]["simulation_frequency"], cfg["env_config"]["policy_frequency"]) == (5, 0.5)
    progress = pd.read_csv(out / "progress.csv")
    lane = progress[["lane/requests", "lane/offroad_requests", "lane/completed", "lane/aborted"]]
    assert len(lane) >= 3 and lane.notna().all().all()
    assert (lane >= 0).all().all() and (lane <= 1000).all().all()
    # random exploration early in training asks for lane changes (two options of three change lanes)
    assert lane["lane/requests"].iloc[0] > 100
    episodes = pd.read_csv(out / "episodes.csv")
    assert {"NL", "NL_crossings"} <= set(episodes.columns)
    assert (episodes["NL"] <= episodes["NL_crossings"]).all()  # every completed lane needs a crossing
