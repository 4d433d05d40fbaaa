"""Resource bounds before allocation: a run that cannot fit, or a count that would
hang, is one line naming the key and the rule (or the estimate and the machine's memory), and
nothing is written."""

from __future__ import annotations

import pytest

from hpamoec.agents.config import HPAMoECConfig
from hpamoec.agents.resources import available_memory, check_fits, estimate_memory
from hpamoec.cli import main
from _cli import one_line_error


@pytest.mark.parametrize("argv, needles", [
    (["--set", "buffer_size=100000000000"], ["needs about", "buffer 34.2 TiB", "GiB available"]),
    (["--set", "hidden_sizes=8192,8192,8192", "--set", "num_critics=100"], ["needs about", "networks", "available"]),
    (["--set", "hidden_sizes=100000,100000"], ["HPAMoECConfig.hidden_sizes", "[1, 8192]"]),
    (["--set", "num_critics=100000"], ["HPAMoECConfig.num_critics", "[1, 100]"]),
    (["--num-envs", "1000000"], ["--num-envs must be <= 4096"]),
    (["--steps", str(2**70)], ["--steps must be <= 1000000000000"]),
    (["--set", "epsilon_start=2"], ["HPAMoECConfig.epsilon_start = 2", "[0, 1]"]),
    (["--env-set", "render.width=0"], ["'render.width'", "[16, 8192]"]),
])
def test_train_refuses_before_writing(tmp_path, capsys, argv, needles):
    out = tmp_path / "run"
    assert main(["train", "--algo", "hpa-moec", "--out", str(out), "--device", "cpu", *argv]) == 2
    one_line_error(capsys, *needles)
    assert not out.exists()


def test_dqn_target_update_interval_zero(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--algo", "dqn", "--out", str(out), "--set", "target_update_interval=0"]) == 2
    one_line_error(capsys, "DQNConfig.target_update_interval = 0", "[1, 1e12]")
    assert not out.exists()


def test_estimate_counts_the_buffer_rows():
    est = estimate_memory(HPAMoECConfig(buffer_size=1000), None, 1)
    assert est["buffer"] == 1000 * (2 * 42 + 6 + 1 + 2 + 1) * 4
    assert est["networks"] > 0 and est["roads"] > 0


def test_check_fits_names_estimate_and_machine():
    with pytest.raises(ValueError, match=r"^this run needs about 1\.0 GiB \(buffer 1\.0 GiB\) but this machine has "
                                         r"512.0 MiB available"):
        check_fits([{"buffer": 2**30}], available=2**29)
    check_fits([{"buffer": 2**30}], available=2**31)


def test_available_memory_is_known_on_linux():
    import os

    if not os.path.exists("/proc/meminfo"):
        pytest.skip("no /proc/meminfo (not Linux)")
    kib = [int(line.split()[1]) for line in open("/proc/meminfo") if line.startswith("MemAvailable:")]
    mem = available_memory()
    assert mem is not None and mem > 2**20
    assert abs(mem - kib[0] * 1024) < 2**28  # the same reading, give or take what changed in between
