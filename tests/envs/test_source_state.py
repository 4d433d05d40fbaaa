"""Exact resume of the driving env: a pickled traffic source keeps views that follow its state.

``pickle`` copies every NumPy view into an array of its own; before hpamoec.sim.source.ViewState
an unpickled env's read-only views (x, time, crashed, ...) no longer followed its state arrays, so
its observations froze while rewards and termination moved on (docs/experiments.md,
"Resumability"). Here an env stepped k steps is pickled and unpickled; both copies then take the
same actions and must give identical observations, rewards, flags and infos, and every view of
the copy shares memory with the copy's own state.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from hpamoec.envs.vector import HighwayVectorEnv
from hpamoec.sim import TrafficSim
from hpamoec.sim.source import TrafficSource, missing_members


def _owned(sim) -> list[np.ndarray]:
    """The source's writable state arrays (attributes, or values of dict attributes)."""
    values = [v for a in vars(sim).values() for v in (a.values() if isinstance(a, dict) else [a])]
    return [v for v in values if isinstance(v, np.ndarray) and v.flags.writeable]


def _assert_views_follow_state(sim) -> None:
    owned = _owned(sim)
    assert sim._view_names
    for name in sim._view_names:
        view = getattr(sim, name)
        assert not view.flags.writeable, name
        assert any(np.shares_memory(view, a) for a in owned), f"{name} is detached from the state arrays"


def _assert_every_view_registered(sim) -> None:
    """A read-only array attribute outside ``_views()`` would be pickled as a detached copy."""
    stray = [k for k, v in vars(sim).items()
             if isinstance(v, np.ndarray) and not v.flags.writeable and k not in sim._view_names]
    assert not stray, f"read-only views not listed in _views(): {stray}"


def _actions(env, n: int, seed: int) -> list:
    env.action_space.seed(seed)
    return [env.action_space.sample() for _ in range(n)]


def _same(a, b, path="") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}/{k}")
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=path)


def _resume_equivalence(env, k: int, n: int, seed: int = 0) -> int:
    """Step ``env`` k steps, copy it through pickle, step both n more; returns the ego moves seen."""
    acts = _actions(env, k + n, seed)
    env.reset(seed=11)
    for a in acts[:k]:
        env.step(a)
    _assert_every_view_registered(env.core.sim)
    copy = pickle.loads(pickle.dumps(env))
    _assert_views_follow_state(copy.core.sim)
    moved = 0
    for a in acts[k:]:
        x_before = copy.core.sim.x[:, 0].copy()
        out_a, out_b = env.step(a), copy.step(a)
        for part_a, part_b in zip(out_a, out_b):
            _same(part_a, part_b)
        moved += int((copy.core.sim.x[:, 0] != x_before).sum())
    return moved


def test_simulator_env_resumes_exactly_after_pickling():
    env = HighwayVectorEnv(3, config={"action": {"type": "hybrid"}, "duration": 4.0}, seed=2)
    moved = _resume_equivalence(env, k=7, n=30)
    assert moved > 0  # the copy's views follow its state: its egos move
    # a copy of a copy is still live, and its views are its own
    a = pickle.loads(pickle.dumps(env.core.sim))
    b = pickle.loads(pickle.dumps(a))
    x0 = b.x.copy()
    b.step(np.zeros(3), np.ones(3))
    assert not np.array_equal(b.x, x0) and np.array_equal(a.x, env.core.sim.x)
    assert not np.shares_memory(a.x, b.x)


def test_unpickled_views_are_readonly_and_the_tick_is_rebuilt():
    sim = TrafficSim(num_roads=2, seed=0)
    copy = pickle.loads(pickle.dumps(sim))
    with pytest.raises(ValueError):
        copy.x[0, 0] = 1.0
    assert copy._tick is sim._tick  # the Numba dispatcher is rebuilt, not pickled
    assert b"tick_serial" not in pickle.dumps(sim) and b"tick_parallel" not in pickle.dumps(sim)
    assert isinstance(copy, TrafficSource) and missing_members(copy) == []


def test_replay_env_resumes_exactly_after_pickling(tmp_path):
    from hpamoec.data.replay import make_vector_env
    from hpamoec.data.synth import SynthConfig, simulate
    from hpamoec.data.writer import write_recording

    traffic = simulate(SynthConfig(seconds=30.0, warmup=10.0, recordings=1, seed=4))
    write_recording(tmp_path, 1, traffic.tracks[0], traffic.layout, speed_limit=traffic.speed_limit)
    env = make_vector_env(2, config={"action": {"type": "hybrid"}}, highd_dir=tmp_path, recordings="1", seed=0)
    moved = _resume_equivalence(env, k=5, n=40)
    assert moved > 0
    assert isinstance(env.core.sim, TrafficSource)


def test_highway_env_engine_resumes_exactly_after_pickling():
    pytest.importorskip("highway_env")
    from hpamoec.envs.highway_engine import make_vector_env

    env = make_vector_env(2, {"action": {"type": "hybrid"}, "duration": 3.0}, seed=0)
    moved = _resume_equivalence(env, k=3, n=8)
    assert moved > 0
