"""Every engine's env snapshot passes the restricted unpickler that reads checkpoints
(hpamoec.agents.runloop.ENV_SNAPSHOT_GLOBALS; docs/experiments.md, "Loading never runs code"),
and the restored env steps on as the original: a class left off the allow-list would make every
checkpoint of that engine refused as unsafe."""

from __future__ import annotations

import numpy as np
import pytest

from hpamoec.agents.runloop import restore_env, snapshot_env


def _steps_on_identically(env) -> None:
    env.reset(seed=5)
    acts = [env.action_space.sample() for _ in range(12)]
    for a in acts[:4]:
        env.step(a)
    blob, why = snapshot_env(env)
    assert why is None
    copy, unreadable = restore_env(blob, "the snapshot")
    assert unreadable is None and copy is not None
    for a in acts[4:]:
        for x, y in zip(env.step(a)[:3], copy.step(a)[:3]):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("mode", ["hybrid", "box-hybrid", "continuous", "meta"])
def test_the_simulator_env_snapshot_is_allowed(mode):
    from hpamoec.envs.vector import HighwayVectorEnv

    env = HighwayVectorEnv(2, config={"action": {"type": mode}, "duration": 4.0}, seed=1)
    env.action_space.seed(0)
    _steps_on_identically(env)


def test_the_replay_env_snapshot_is_allowed(tmp_path):
    from hpamoec.data.replay import make_vector_env
    from hpamoec.data.synth import SynthConfig, simulate
    from hpamoec.data.writer import write_recording

    traffic = simulate(SynthConfig(seconds=30.0, warmup=10.0, recordings=1, seed=4))
    write_recording(tmp_path, 1, traffic.tracks[0], traffic.layout, speed_limit=traffic.speed_limit)
    env = make_vector_env(2, config={"action": {"type": "hybrid"}}, highd_dir=tmp_path, recordings="1", seed=0)
    env.action_space.seed(0)
    _steps_on_identically(env)


def test_the_highway_env_engine_snapshot_is_allowed():
    pytest.importorskip("highway_env")
    from hpamoec.envs.highway_engine import make_vector_env

    env = make_vector_env(2, {"action": {"type": "hybrid"}, "duration": 3.0}, seed=0)
    env.action_space.seed(0)
    _steps_on_identically(env)


def test_the_sb3_adapter_env_snapshot_is_allowed():
    pytest.importorskip("stable_baselines3")
    from hpamoec.envs.sb3 import SB3VecEnv
    from hpamoec.envs.vector import HighwayVectorEnv

    venv = SB3VecEnv(HighwayVectorEnv(2, config={"action": {"type": "box-hybrid"}, "duration": 4.0}, seed=1))
    venv.reset()
    blob, _ = snapshot_env(venv)
    copy, unreadable = restore_env(blob, "the snapshot")
    assert unreadable is None and isinstance(copy, SB3VecEnv)
