"""Memory a run will need, estimated from its configs before anything is allocated.

``hpamoec train`` (and each sweep run through it) calls :func:`check_fits` after the configs are
resolved and before the run folder is touched, so a ``buffer_size`` of 1e11 or ``hidden_sizes``
of 100000,100000 is one line naming the estimate and the machine's memory, not a numpy or torch
error minutes later. The estimate is an upper bound of the large arrays only (float32 everywhere,
the widest action space of the env: 3 options x 2 parameters):

- replay buffer: capacity x (2 x obs + action + reward + flags) x 4 bytes (HPA-MoEC, DQN, SAC);
  PPO's rollout buffer likewise over ``rollout_steps``;
- networks: parameters x 5 (weights, target copy, gradient, Adam's two moments) x 4 bytes;
- roads: per road, its vehicles (``SimConfig.max_vehicles``) x 1 KiB (measured: ~170 bytes per
  vehicle with the default scene; the margin covers observations and a step's temporaries).

Counts that would hang rather than fail (``--num-envs 1000000`` builds roads for minutes) are
bounded by :data:`MAX_ROADS` and the configs' documented ranges.
"""

from __future__ import annotations

import os
from typing import Any, Mapping

MAX_ROADS = 4096  # --num-envs: more roads than this is a hang at env construction, not a faster run
MAX_STEPS = 10**12  # --steps: the configs' total_timesteps range; beyond it a run never ends (and int64 overflows)
_OBS = 42  # envs/observation.py OBS_DIM
_PARAMS, _OPTIONS, _REWARDS = 6, 3, 2  # the widest action (3 options x 2 parameters) and the reward vector
_FLOAT = 4
_BYTES_PER_VEHICLE = 1024


def available_memory() -> int | None:
    """Bytes the machine can give a new process now: MemAvailable of /proc/meminfo (Linux), else
    the free physical pages (os.sysconf); None where neither is known (then nothing is refused)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> int:
    sizes = (in_dim, *hidden, out_dim)
    return sum((a + 1) * b for a, b in zip(sizes, sizes[1:]))


def estimate_memory(cfg: Any, env_config: Mapping[str, Any] | None, num_envs: int) -> dict[str, int]:
    """Bytes of the buffer, the networks and the roads of one run (see the module doc)."""
    from hpamoec.envs.config import sim_config_from

    row = (2 * _OBS + _PARAMS + 1 + _REWARDS + 1) * _FLOAT  # obs, next obs, action, option, reward, flags
    hidden = tuple(getattr(cfg, "hidden_sizes", ()))
    out: dict[str, int] = {}
    capacity = getattr(cfg, "buffer_size", getattr(cfg, "rollout_steps", 0))
    out["buffer"] = int(capacity) * row
    if hidden:
        members = 2 * _REWARDS * int(getattr(cfg, "num_critics", 2)) + 2  # critics (+ targets) and actor (+ target)
        out["networks"] = members * _mlp(_OBS + _PARAMS, hidden, _OPTIONS * _PARAMS) * 5 * _FLOAT
    vehicles = sim_config_from(env_config).max_vehicles if env_config else 64
    out["roads"] = int(num_envs) * vehicles * _BYTES_PER_VEHICLE
    return out


def _gib(n: float) -> str:
    """Bytes in the largest binary unit that keeps the number >= 1 (``1.5 TiB``, ``512 MiB``)."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n / 2**10:.1f} KiB"


def check_fits(estimates: list[Mapping[str, int]], what: str = "this run", available: int | None = None) -> None:
    """Refuse, in one line with the estimate and the machine's memory, runs whose summed estimate
    exceeds the available memory (``available``: bytes, default :func:`available_memory`)."""
    available = available_memory() if available is None else available
    if available is None:
        return
    total = {k: sum(e.get(k, 0) for e in estimates) for k in ("buffer", "networks", "roads")}
    need = sum(total.values())
    if need > available:
        parts = ", ".join(f"{k} {_gib(v)}" for k, v in total.items() if v)
        raise ValueError(f"{what} needs about {_gib(need)} ({parts}) but this machine has {_gib(available)} "
                         f"available; lower buffer_size, hidden_sizes, num_critics or --num-envs")
