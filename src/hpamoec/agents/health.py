"""The training-health signals (docs/agent.md, "Training health"), declared once.

Each signal is a progress.csv column ``health/<key>`` with a label, a kind and so a range: ``abs``
(a mean |w|, in [0, inf)) or ``share`` (in [0, 1], shown in %). :data:`TABLE` are the columns of
the report's health.md; the per-parameter pinned shares are range-checked only. HPA-MoEC measures
them in ``core.training_health``, the SB3 baselines in ``baselines.sb3_training_health`` (NaN where
a method has none), and the report reads :data:`TABLE` and :data:`PROGRESS_RANGES` from here;
tests/agents/test_health.py fails for a measured signal that is not declared here. Plain Python:
the report imports it without torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

#: the hybrid action's options (the order of the action space) and an option's parameters by its
#: size (hybrid: l and acc; DA-Mo: acc), the names of ``pinned_<option>_<parameter>``
OPTION_NAMES = ("LLC", "LK", "RLC")
OPTION_PARAMETERS = {2: ("l", "acc"), 1: ("acc",)}
#: the SB3 baselines' parameter columns of ``pinned_<parameter>``: SAC-C's continuous action, else
#: the box-hybrid action's parameters after ``b``
SB3_PARAMETERS = {"box-hybrid": ("l", "acc"), "sac-c": ("steering", "acc")}


@dataclass(frozen=True)
class HealthSignal:
    key: str  # progress.csv column health/<key>
    label: str  # the header of its health.md column
    kind: Literal["abs", "share"]  # a mean |w| (>= 0) or a share (in [0, 1], shown in %)

    @property
    def range(self) -> tuple[float, float, str]:
        """(low, high, what it is), as the report range-checks progress.csv."""
        return (0, math.inf, "a mean |w|") if self.kind == "abs" else (0, 1, "a share")


#: health.md's columns, in its order
TABLE = (
    HealthSignal("critic_w1_abs", "critic w₁, mean abs", "abs"),
    HealthSignal("actor_w1_abs", "actor w₁, mean abs", "abs"),
    HealthSignal("critic_saturated", "critic inputs beyond ±3 [%]", "share"),
    HealthSignal("critic_dead_units", "critic dead units [%]", "share"),
    HealthSignal("top_option_share", "top greedy option [%]", "share"),
    HealthSignal("pinned_params", "parameters beyond ±0.99 [%]", "share"),
)
#: the share of one parameter column beyond ±0.99 (``core.pinned_by_parameter``): HPA-MoEC's per
#: option, the SB3 baselines' per action entry
PINNED_BY_PARAMETER = tuple(
    HealthSignal(f"pinned_{name}", f"{name} beyond ±0.99 [%]", "share")
    for name in [f"{o}_{p}" for o in OPTION_NAMES for p in OPTION_PARAMETERS[2]]
    + list(dict.fromkeys(p for names in SB3_PARAMETERS.values() for p in names)))
SIGNALS = {s.key: s for s in TABLE + PINNED_BY_PARAMETER}
#: the report's range of every ``health/<key>`` column of progress.csv
PROGRESS_RANGES = {f"health/{k}": s.range for k, s in SIGNALS.items()}
