"""The rule-based reference driver (method ``rule``): IDM + MOBIL for the ego, as the SVs drive.

The ego is driven through the ``hybrid`` action mode, like HPA-MoEC, so that its behaviour is
measured by exactly the same controllers, rewards and metrics:

- option b: MOBIL (highway-env ``IDMVehicle.change_lane_policy`` / ``mobil``) with highway-env's
  constants, evaluated once per decision step (the policy frequency, 1 Hz by default = MOBIL's
  ``LANE_CHANGE_DELAY``). A lane change in progress is kept until the ego's closest lane is the
  target (highway-env does not reconsider lanes mid-change), unless another vehicle merging into
  the same target lane is ahead within the IDM desired gap (highway-env's abort rule).
- path length l: ``v_x * lane_change_time`` clipped into the mode's ``[l_min, l_max]`` and mapped
  to the normalised parameter (see :class:`RuleConfig`).
- acceleration: the ego's IDM acceleration toward its desired speed (highway-env
  ``IDMVehicle.acceleration`` with the leader in its lane; during a lane change the minimum with
  the leader in the target lane, as ``IDMVehicle.act``), clipped to the mode's ``[-acc_max,
  acc_max]`` and held for the decision step (the hybrid mode's semantics).

The driver reads privileged simulator state (every vehicle's position, speed, target speed and
target lane) from the env it is attached to; the observation passed to :meth:`predict` only
fixes the batch shape. No learning: ``learn`` is a no-op and ``save``/``load`` write a config.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np

from hpamoec.sim import (
    COMFORT_ACC_MAX,
    COMFORT_ACC_MIN,
    DISTANCE_WANTED,
    LANE_CHANGE_MAX_BRAKING_IMPOSED,
    LANE_CHANGE_MIN_ACC_GAIN,
    POLITENESS,
    TIME_WANTED,
    idm_acceleration,
    mobil_criterion,
    wrap_gap_array,
)
from hpamoec.envs.actions import LK
from hpamoec.envs.core import mdp_core
from hpamoec.utils.config import check_ranges, check_types, config_from_mapping, doc, replace_checked
from hpamoec.utils.io import atomic_write_json

CONFIG_FORMAT = "hpamoec.agents.RuleBasedDriver/1"
_SQRT_AB = float(np.sqrt(-COMFORT_ACC_MAX * COMFORT_ACC_MIN))


@dataclass(frozen=True)
class RuleConfig:
    """Settings of the IDM + MOBIL reference driver (defaults = highway-env's IDMVehicle)."""

    variant: str = doc("Method name (informational).", "rule")
    lane_change_time: float = doc(
        "Guiding-path length as time at the current speed: l = v_x * this [s], then clipped into "
        "[l_min, l_max] (Interpretation: 2.5 s, about the time highway-env's lateral controller "
        "with TAU_LATERAL 0.6 s needs to settle a 4 m lane change).",
        2.5,
    )
    politeness: float = doc("MOBIL politeness p (highway-env IDMVehicle.POLITENESS: 0).", POLITENESS)
    min_acc_gain: float = doc(
        "MOBIL incentive threshold [m/s^2] (highway-env LANE_CHANGE_MIN_ACC_GAIN: 0.2).", LANE_CHANGE_MIN_ACC_GAIN
    )
    max_braking_imposed: float = doc(
        "MOBIL safety criterion: the new follower may brake at most this [m/s^2] "
        "(highway-env LANE_CHANGE_MAX_BRAKING_IMPOSED: 2).",
        LANE_CHANGE_MAX_BRAKING_IMPOSED,
    )
    delta: float = doc("IDM exponent of the ego (highway-env IDMVehicle.DELTA: 4).", 4.0)
    target_speed: float = doc(
        "Ego IDM desired speed [m/s]; 0 = the simulator's ego target speed (the speed limit v_t = 18 m/s).", 0.0
    )
    seed: int = doc("Unused (the driver is deterministic); kept so every method config has a seed.", 0)

    # documented valid ranges (utils/config.py check_ranges; stated by field_docs and the shared flags' help)
    RANGES: ClassVar[dict[str, str]] = {
        "lane_change_time": "(0, 60]", "politeness": "[0, 1]", "min_acc_gain": "[0, 10]", "max_braking_imposed": "[0, 20]",
        "delta": "(0, 100]", "target_speed": "[0, 100]", "seed": "[0, 4294967295]",
    }

    def __post_init__(self) -> None:
        check_types(self)
        check_ranges(self)

    def unread_fields(self) -> dict[str, str]:
        """Every field is read (the contract of every method config: agents/methods.py)."""
        return {}

    def variant_fields(self) -> dict[str, Any]:
        """No field defines the method."""
        return {}


def make_rule_config(overrides: dict | None = None) -> RuleConfig:
    return replace_checked(RuleConfig(), dict(overrides or {}))


def _projected_dv(v, psi, vf, psif):
    """``np.dot(ego.velocity - front.velocity, ego.direction)`` (highway-env IDM desired gap)."""
    c, s = np.cos(psi), np.sin(psi)
    return (v * c - vf * np.cos(psif)) * c + (v * s - vf * np.sin(psif)) * s


class RuleBasedDriver:
    """IDM + MOBIL ego driver acting through the ``hybrid`` action mode of an hpamoec env."""

    # the method table's contract (hpamoec.agents.methods): nothing to size, every preset is the same driver
    PRESETS = ("paper", "cpu")
    RECIPES: dict = {"paper": {}, "authors": {}}  # nothing is trained: a recipe changes nothing

    @staticmethod
    def config_class(method: str) -> type:
        return RuleConfig

    @staticmethod
    def make_config(method: str, preset: str = "paper", overrides: dict | None = None) -> RuleConfig:
        return make_rule_config({"variant": method, **dict(overrides or {})})

    def __init__(self, env: Any = None, config: RuleConfig | None = None, run_dir: str | Path | None = None):
        self.config = config if config is not None else RuleConfig()
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.num_timesteps = 0
        self.env = None
        self.core = None
        if env is not None:
            self.set_env(env)

    def set_env(self, env: Any) -> None:
        core = mdp_core(env, "the rule-based driver")
        if core.action_mode.name != "hybrid":
            raise ValueError(
                f"the rule-based driver acts through the 'hybrid' action mode; the env has action.type="
                f"{core.action_mode.name!r}"
            )
        self.env, self.core = env, core

    # ------------------------------------------------------------------ the rules
    @staticmethod
    def _length(sim) -> float:
        return float(sim.config.road_length)

    def _idm(self, sim, rows, j, k, delta, ego: bool = False):
        """IDM acceleration of vehicle j [B] behind leader k [B] (-1 = none); 0 where j is none,
        as highway-env returns 0 for a missing ego_vehicle. ``ego``: j is the ego (its desired
        speed may be overridden by ``config.target_speed``)."""
        has_j, has_k = j >= 0, k >= 0
        jj, kk = np.where(has_j, j, 0), np.where(has_k, k, 0)
        v, psi = sim.speed[rows, jj], sim.heading[rows, jj]
        gap = np.where(has_k, wrap_gap_array(sim.x[rows, kk] - sim.x[rows, jj], self._length(sim)), np.inf)
        dv = np.where(has_k, _projected_dv(v, psi, sim.speed[rows, kk], sim.heading[rows, kk]), 0.0)
        target = sim.target_speed[rows, jj]
        if ego and self.config.target_speed > 0:
            target = np.full_like(target, self.config.target_speed)
        acc = idm_acceleration(v, target, gap, dv, delta, float(sim.config.lane_speed_limit))
        return np.where(has_j, acc, 0.0)

    def decide(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per road: option [B] (0 LLC, 1 LK, 2 RLC), normalised path-length and acceleration
        parameters [B] in [-1, 1], from the current simulator state."""
        if self.core is None:
            raise ValueError("the rule-based driver has no env; pass one (RuleBasedDriver(env) or load(path, env=...))")
        core, cfg = self.core, self.config
        sim, mode = core.sim, core.action_mode
        B = sim.num_roads
        rows = np.arange(B)
        ego = np.zeros(B, dtype=np.int64)
        lanes = mode.lanes
        # the whole road on each side (periodic simulator road: half its length; open replay road: all)
        length = float(sim.config.road_length)
        reach = 0.5 * length - 1e-3 if np.isfinite(length) else 1e9
        nb = sim.neighbours(front=reach, rear=reach)  # [B, 6]: ahead/behind in same, left, right lane
        lane = sim.lane[:, 0].astype(np.int64)
        delta = cfg.delta
        a_self = self._idm(sim, rows, ego, nb[:, 0], delta, ego=True)  # IDM with the leader in the current lane

        # --- lane change in progress (highway-env: lane != target lane -> keep it, or abort)
        target_prev = np.clip(mode.target_lane(), 0, lanes - 1)
        was_changing = target_prev != lane
        changing = was_changing & ~self._abort(sim, rows, target_prev, was_changing) if was_changing.any() \
            else was_changing
        # --- MOBIL for roads that were not changing lanes (an aborted change waits for the next
        # decision, as highway-env returns after the abort); left first, then right: the later wins
        target = np.where(changing, target_prev, lane)
        can = (~was_changing) & (np.abs(sim.speed[:, 0]) >= 1.0)
        for side, (pre_slot, fol_slot) in ((-1, (2, 3)), (1, (4, 5))):
            cand = lane + side
            ok = can & (cand >= 0) & (cand < lanes)
            if not ok.any():
                continue
            new_pre, new_fol = nb[:, pre_slot], nb[:, fol_slot]
            old_pre, old_fol = nb[:, 0], nb[:, 1]
            safe, gain = mobil_criterion(
                self._idm(sim, rows, ego, new_pre, delta, ego=True), a_self,
                self._idm(sim, rows, new_fol, ego, delta), self._idm(sim, rows, new_fol, new_pre, delta),
                self._idm(sim, rows, old_fol, old_pre, delta), self._idm(sim, rows, old_fol, ego, delta),
                cfg.politeness, cfg.max_braking_imposed)
            take = ok & safe & (gain >= cfg.min_acc_gain)
            target = np.where(take, cand, target)
        # an option is relative to the closest lane, or to the last target where it persists (action.target_lane)
        base = np.clip(mode.target_lane(), 0, lanes - 1) if mode.persistent else lane
        option = (np.clip(target - base, -1, 1) + LK).astype(np.int64)

        # --- acceleration: IDM; while changing lanes the minimum with the target lane's leader
        acc = a_self.copy()
        moving = target != lane
        if moving.any():
            left, right = target < lane, target > lane
            pre_target = np.where(left, nb[:, 2], np.where(right, nb[:, 4], nb[:, 0]))
            a_target = self._idm(sim, rows, ego, pre_target, delta, ego=True)
            acc = np.where(moving, np.minimum(acc, a_target), acc)
        acc_param = np.clip(acc / mode.acc_max, -1.0, 1.0)

        # --- path length: l = v_x * lane_change_time within [l_min, l_max]
        vx = sim.speed[:, 0] * np.cos(sim.heading[:, 0])
        l_min, l_max = mode.path_length_bounds(vx, target * mode.w - sim.y[:, 0])
        l_want = np.clip(np.abs(vx) * cfg.lane_change_time, l_min, l_max)
        span = l_max - l_min
        l_param = np.where(span > 1e-9, 2.0 * (l_want - l_min) / np.maximum(span, 1e-9) - 1.0, 0.0)
        return option, np.clip(l_param, -1.0, 1.0), acc_param

    def _abort(self, sim, rows, target, changing):
        """highway-env's abort test: a vehicle j heading for the same target lane from another lane
        is ahead of the ego within the IDM desired gap d*."""
        x, v, psi = sim.x, sim.speed, sim.heading
        other = sim.active.copy()
        other[:, 0] = False
        t = target[:, None]
        merging = other & (sim.lane != t) & (sim.target_lane == t)
        d = wrap_gap_array(x - x[:, :1], self._length(sim))
        dv = _projected_dv(v[:, :1], psi[:, :1], v, psi)
        d_star = DISTANCE_WANTED + v[:, :1] * TIME_WANTED + v[:, :1] * dv / (2 * _SQRT_AB)
        return changing & np.any(merging & (d > 0) & (d < d_star), axis=1)

    # ------------------------------------------------------------------ agent interface
    def _decide(self, obs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`decide` for :meth:`predict` (the observation only fixes the batch shape here)."""
        decided = self.decide()
        B = len(decided[0])
        if obs is not None:
            shape = np.shape(obs)
            n = 1 if len(shape) == 1 else shape[0]
            if n != B:
                raise ValueError(f"observation batch of {n} but the attached env has {B} road(s)")
        return decided

    def predict(self, obs: Any = None, deterministic: bool = True):
        """Hybrid actions ``(o [B], (params [B, 2] x 3))`` for the attached env's roads (SB3-style
        ``(action, None)``); one road and a single observation give ``(int, (array(2) x 3))``.
        The parameters of the chosen option are (l, acc); the other options' boxes repeat them."""
        option, l_param, acc_param = self._decide(obs)
        params = np.stack([l_param, acc_param], axis=1).astype(np.float32)
        boxes = (params, params.copy(), params.copy())
        if obs is not None and np.ndim(obs) == 1:
            return (int(option[0]), tuple(b[0] for b in boxes)), None
        return (option, boxes), None

    def learn(self, total_timesteps: int | None = None, callback: Callable | None = None, progress_bar: bool = False):
        """No learning; writes the run folder's config.json and a checkpoint when ``run_dir`` is set."""
        if self.run_dir is not None:
            from hpamoec.utils.runlog import RunLogger

            logger = RunLogger(self.run_dir, tensorboard=False, fresh_check=False)
            logger.write_config({"method": self.config.variant, "agent": dataclasses.asdict(self.config)})
            logger.close()
            self.save(self.run_dir / "checkpoints" / "latest.pt")
        return self

    def save(self, path: str | Path) -> Path:
        """The driver's config as JSON (any file name, e.g. ``checkpoints/latest.pt``)."""
        return atomic_write_json(path, {"format": CONFIG_FORMAT, "config": dataclasses.asdict(self.config)})

    @classmethod
    def load(cls, path: str | Path, env: Any = None, device: str | None = None, run_dir=None) -> "RuleBasedDriver":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path} is not a rule-based driver file: {exc}") from None
        fmt = data.get("format") if isinstance(data, dict) else type(data).__name__
        if fmt != CONFIG_FORMAT:
            raise ValueError(f"{path} is not a rule-based driver file (format {fmt!r})")
        return cls(env, config_from_mapping(RuleConfig, data.get("config"), str(path)), run_dir=run_dir)



