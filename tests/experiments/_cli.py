"""Helpers of the CLI error tests."""

from __future__ import annotations

import shutil
from pathlib import Path

# a sweep's tiny settings (B = 2, 5 s episodes, 2 test episodes, tiny networks and buffer, one worker):
# the tests check the plumbing, not learning
TINY_SWEEP = ["--num-envs", "2", "--episodes", "2", "--env-set", "duration=5", "--eval-num-envs", "2",
              "--set", "hidden_sizes=8", "--set", "batch_size=8", "--set", "buffer_size=64",
              "--set", "learning_starts=8", "--set", "num_critics=2", "--set", "num_candidates=2",
              "--device", "cpu", "--workers", "1"]


def diverging(tiny: list[str]) -> list[str]:
    """``tiny`` with a network that diverges at its first update under ``--set init_scale=10``, a
    failure only a sweep's worker sees (every setting is within its range): 16 ReLU layers of 64
    with weights U(-10, 10) give Q values near 1e24, whose squared error is inf in float32, so
    check_finite stops the run ("non-finite critic loss"). At the default init_scale (0.1) the
    same network trains."""
    out = list(tiny)
    out[out.index("hidden_sizes=8")] = "hidden_sizes=[" + ",".join(["64"] * 16) + "]"
    return [*out, "--set", "init=uniform", "--set", "activation=relu"]


def one_line_error(capsys, *needles: str) -> str:
    """The stderr of a failed command: one line, no traceback, holding every needle."""
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, (n, err)
    return err


def copy_sweep(src: Path, tmp_path: Path) -> Path:
    """A copy of a (module-scoped) sweep folder at ``tmp_path / "s"``, without run locks, to change freely."""
    dst = tmp_path / "s"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".hpamoec.lock"))
    return dst


def mtimes(root: Path, *patterns: str) -> dict[Path, int]:
    """``{path: mtime_ns}`` of every file below ``root`` matching one of the glob ``patterns``."""
    return {p: p.stat().st_mtime_ns for pattern in patterns for p in root.glob(pattern)}
