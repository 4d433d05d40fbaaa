"""The paper's rewards (labels ``R_safe`` and ``R_gen``) as named terms, batched over roads.

Every term is kept separately (``info["rewards"]``); the vector reward ``[R_safe, R_gen]`` is
built from them; the scalarisation ``R_base = omega . [R_safe, R_gen]`` is a wrapper
(:mod:`hpamoec.envs.wrappers`).

Bounds (used for the [0, 1] normalisation, on by default, and for AR; docs/mdp.md): each term
declares its objective and its attainable range in :data:`TERMS`; the objective ranges are the sums
of their terms' ranges (:func:`objective_ranges`), never written down a second time.

==============  ===============  ==========================================================
term            range            formula
==============  ===============  ==========================================================
unsafe          {-10, 0}         -10 f_unsafe
ttc             [0, 0.5]         0.5 sat_[0,1](TTC / t_max)
speed           [0, 1]           sat_[0,1](1 - |v - v_t| / v_t)
low_speed       [-1, 0]          -sat_[0,1]((v_p - v) / v_p)
comfort_steer   [-0.5, 0]        -0.5 sat_[0,1](|delta| / delta_max)
comfort_acc     [-0.5, 0]        -0.5 sat_[0,1](|acc| / acc_max)
interaction     [-1.2, 0]        -0.1 sum_{n<=6} min(|acc_n^SV|, 6) / acc_max, crashed SVs left out
==============  ===============  ==========================================================

R_safe in [-10, 0.5]; R_gen = speed + low_speed + comfort_* + interaction in [-3.2, 1] (at acc_max = 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

SV_ACC_BOUND = 6.0  # [m/s^2] IDM's ACC_MAX: |acc| of an SV never exceeds it
OBJECTIVES = ("R_safe", "R_gen")  # the vector reward's entries, in order


@dataclass(frozen=True)
class RewardTerm:
    """A named reward term's declaration: the objective it adds to and its attainable range."""

    objective: str  # one of OBJECTIVES
    range: Callable[[float], tuple[float, float]]  # acc_max [m/s^2] -> (lo, hi); only R_int's depends on it


#: Every reward term, in the order the objectives sum them (docs/architecture.md, "How to add a
#: reward term"). The formulas are :func:`reward_terms`'; a term it returns that is missing here is
#: refused by :func:`vector_reward`.
TERMS: dict[str, RewardTerm] = {
    "unsafe": RewardTerm("R_safe", lambda acc_max: (-10.0, 0.0)),
    "ttc": RewardTerm("R_safe", lambda acc_max: (0.0, 0.5)),
    "speed": RewardTerm("R_gen", lambda acc_max: (0.0, 1.0)),
    "low_speed": RewardTerm("R_gen", lambda acc_max: (-1.0, 0.0)),
    "comfort_steer": RewardTerm("R_gen", lambda acc_max: (-0.5, 0.0)),
    "comfort_acc": RewardTerm("R_gen", lambda acc_max: (-0.5, 0.0)),
    "interaction": RewardTerm("R_gen", lambda acc_max: (-0.1 * 6 * SV_ACC_BOUND / acc_max, 0.0)),  # 6 SV slots
}
SAFE_TERMS = tuple(k for k, t in TERMS.items() if t.objective == "R_safe")
GEN_TERMS = tuple(k for k, t in TERMS.items() if t.objective == "R_gen")
TERM_NAMES = SAFE_TERMS + GEN_TERMS
_BY_OBJECTIVE = (SAFE_TERMS, GEN_TERMS)
if set(TERM_NAMES) != set(TERMS):
    raise ValueError(f"hpamoec.envs.rewards.TERMS: every term's objective must be one of {OBJECTIVES}")


def objective_ranges(acc_max: float) -> np.ndarray:
    """[[lo, hi] of R_safe], [lo, hi] of R_gen]] (2 x 2): the sums of the terms' ranges."""
    out = np.zeros((2, 2), dtype=np.float64)
    for i, names in enumerate(_BY_OBJECTIVE):
        ranges = [TERMS[k].range(acc_max) for k in names]
        out[i] = (sum(lo for lo, _ in ranges), sum(hi for _, hi in ranges))
    return out


def reward_ranges(acc_max: float, normalize: bool) -> np.ndarray:
    """[[lo, hi] of R_safe], [lo, hi] of R_gen]] of the rewards the env returns: [0, 1] each when
    normalised, else the raw attainable ranges (:func:`objective_ranges`)."""
    return np.array([[0.0, 1.0], [0.0, 1.0]]) if normalize else objective_ranges(acc_max)


def r_base_range(weights: tuple[float, float], acc_max: float, normalize: bool = False) -> tuple[float, float]:
    """Attainable range of R_base = w . [R_safe, R_gen] (for AR in [0, 1]); (0, 1) when normalised."""
    rng = reward_ranges(acc_max, normalize)
    w = np.asarray(weights, dtype=np.float64)
    return float(w @ rng[:, 0]), float(w @ rng[:, 1])


def time_to_collision(gap: np.ndarray, closing_speed: np.ndarray) -> np.ndarray:
    """TTC [s] from the bumper-to-bumper gap [m] and the closing speed [m/s].

    Infinite when not closing (closing_speed <= 0) or when there is no vehicle ahead
    (gap = +inf); zero when the boxes already touch (gap <= 0).
    """
    gap = np.asarray(gap, dtype=np.float64)
    closing = np.asarray(closing_speed, dtype=np.float64)
    ttc = np.full(np.broadcast(gap, closing).shape, np.inf)
    closing_mask = (closing > 0) & np.isfinite(gap)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing_mask, np.maximum(gap, 0.0) / np.where(closing_mask, closing, 1.0), ttc)
    return np.where(np.isfinite(gap) & (gap <= 0), 0.0, ttc)


def reward_terms(
    *,
    unsafe: np.ndarray,
    ttc: np.ndarray,
    speed: np.ndarray,
    steering: np.ndarray,
    acceleration: np.ndarray,
    sv_abs_acc_sum: np.ndarray,
    target_speed: float,
    low_speed: float,
    ttc_max: float,
    steering_max: float,
    acc_max: float,
) -> dict[str, np.ndarray]:
    """Every named reward term, arrays [B] (see the module table)."""
    sat = lambda v: np.clip(v, 0.0, 1.0)  # noqa: E731
    return {
        "unsafe": -10.0 * np.asarray(unsafe, dtype=np.float64),
        "ttc": 0.5 * sat(np.asarray(ttc, dtype=np.float64) / ttc_max),
        # decision, docs/paper-notes.md: the printed R_eff has the wrong sign; sat(1 - |v - v_t| / v_t) is meant.
        "speed": sat(1.0 - np.abs(speed - target_speed) / target_speed),
        # saturated at -1 like the authors' code (np.clip): a reversing ego (v < 0) keeps the bound
        "low_speed": -sat((low_speed - np.asarray(speed, dtype=np.float64)) / low_speed),
        "comfort_steer": -0.5 * sat(np.abs(steering) / steering_max),
        "comfort_acc": -0.5 * sat(np.abs(acceleration) / acc_max),
        "interaction": -0.1 * np.asarray(sv_abs_acc_sum, dtype=np.float64) / acc_max,
    }


def vector_reward(terms: Mapping[str, np.ndarray], normalize: bool = False, acc_max: float = 3.0,
                  on_road: np.ndarray | None = None) -> np.ndarray:
    """[R_safe, R_gen] as float32 [B, 2]; with ``normalize`` each mapped onto [0, 1] by its
    attainable range, (r - lo) / (hi - lo); ``on_road`` (bool [B], only with ``normalize``): the
    authors' on-road factor, both normalised objectives multiplied by it (0 off the road)."""
    undeclared = [k for k in terms if k not in TERMS]
    if undeclared:
        raise ValueError(f"vector_reward: reward term(s) {undeclared} have no declared objective and range "
                         "(hpamoec.envs.rewards.TERMS)")
    r_safe = sum(terms[k] for k in SAFE_TERMS)
    r_gen = sum(terms[k] for k in GEN_TERMS)
    r = np.stack([r_safe, r_gen], axis=-1)
    if normalize:
        rng = objective_ranges(acc_max)
        r = (r - rng[:, 0]) / (rng[:, 1] - rng[:, 0])
        if on_road is not None:
            r = r * np.asarray(on_road, dtype=np.float64)[..., None]
    elif on_road is not None:
        raise ValueError("vector_reward: the on-road factor applies to normalised rewards only")
    return r.astype(np.float32)
