"""The library's thread rule (utils/device.py, docs/performance.md "Threads"): an agent built from
Python runs torch at the CLI's one thread unless the process chose a count itself."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hpamoec.agents import HPAMoEC, make_config
from hpamoec.envs import HighwayVectorEnv
from hpamoec.utils import device

SRC = str(Path(__file__).resolve().parents[2] / "src")
TINY = {"hidden_sizes": (8, 8), "batch_size": 8, "buffer_size": 100, "learning_starts": 8, "device": "cpu",
        "num_critics": 2}


@pytest.fixture
def fresh(monkeypatch):
    """A process that has not chosen threads: no OMP/MKL variables, the rule not yet applied, and
    torch at a pretend default of 3 threads (its inter-op pool's size); torch's count restored after."""
    before = torch.get_num_threads()
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setattr(device, "_threads_chosen", False)
    monkeypatch.setattr(torch, "get_num_interop_threads", lambda: 3)
    torch.set_num_threads(3)
    yield
    torch.set_num_threads(before)


def build():
    return HPAMoEC(HighwayVectorEnv(1, seed=0), make_config("hpa-moec", "cpu", TINY))


def test_an_agent_sets_one_thread_when_the_process_chose_none(fresh):
    assert device.user_set_threads() is None
    build()
    assert torch.get_num_threads() == 1


def test_the_rule_is_decided_once_a_later_choice_stands(fresh):
    build()
    torch.set_num_threads(2)  # the user's, after the first agent
    build()
    assert torch.get_num_threads() == 2


@pytest.mark.parametrize("key", ["OMP_NUM_THREADS", "MKL_NUM_THREADS"])
def test_an_environment_variable_is_the_users_choice(fresh, monkeypatch, key):
    monkeypatch.setenv(key, "3")
    assert device.user_set_threads() == f"{key}=3"
    build()
    assert torch.get_num_threads() == 3


def test_torch_set_num_threads_before_the_agent_is_the_users_choice(fresh):
    torch.set_num_threads(2)  # not torch's default (3 here)
    assert device.user_set_threads() == "torch.set_num_threads(2)"
    build()
    assert torch.get_num_threads() == 2


def test_set_torch_threads_zero_keeps_torchs_default(fresh):
    device.set_torch_threads(0)  # the CLI's --torch-threads 0
    build()
    assert torch.get_num_threads() == 3


def test_an_sb3_agent_applies_the_rule(fresh):
    pytest.importorskip("stable_baselines3")
    from hpamoec.agents import SB3Agent, make_sb3_config
    from hpamoec.agents.methods import env_config_for

    SB3Agent(HighwayVectorEnv(1, config=env_config_for("sac-c"), seed=0),
             make_sb3_config("sac-c", "cpu", {"device": "cpu", "learning_starts": 8, "buffer_size": 100}))
    assert torch.get_num_threads() == 1


def test_a_fresh_python_process_gets_one_thread_on_a_multicore_machine():
    """The real thing, without pretend defaults: torch's own default in a clean interpreter."""
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    code = ("import torch; d = torch.get_num_threads()\n"
            "from hpamoec.agents import HPAMoEC, make_config\nfrom hpamoec.envs import HighwayVectorEnv\n"
            f"HPAMoEC(HighwayVectorEnv(1, seed=0), make_config('hpa-moec', 'cpu', {TINY!r}))\n"
            "print(d, torch.get_num_threads())")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    default, after = map(int, out.stdout.split())
    if default < 2:
        pytest.skip("torch's default here is already one thread")
    assert after == 1
