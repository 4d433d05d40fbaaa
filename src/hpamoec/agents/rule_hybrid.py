"""The scripted hybrid driver (method ``rule-hybrid``): the rule driver's decisions from the
42-number observation alone, driven through the ``hybrid`` action as a learner drives it.

It is the hybrid interface's ceiling (docs/baselines.md, "The scripted hybrid driver"): what a
policy that sees only the paper's state (docs/mdp.md) can get out of the manoeuvre with the rule
driver's rules, so a learner's shortfall can be told apart from the interface's. It reads nothing
of the simulator: the observation gives the ego's lane, lateral position, speed and the six SV
slots (gap and speed of the vehicles ahead and behind in the ego's and the adjacent lanes); the env
config gives the constants that undo the observation's scaling and the manoeuvre's settings.

- option: MOBIL (:class:`~hpamoec.agents.rule_based.RuleConfig`'s politeness, incentive and
  safety thresholds) on the observed slots, with IDM accelerations whose desired speed is the
  speed limit for the ego and each SV's own observed speed for the SVs (their desired speeds are
  not observed: an SV at its desired speed has no free-road term, the cautious reading). A change
  under way (the ego more than :data:`CHANGING_OFFSET` m from its closest lane's centre and moving
  away from it) is held: the option is asked again where an option is relative to the closest lane
  (``action.target_lane = "closest"``), LK where the target persists.
- path length and acceleration: as the rule driver (``l = v_x * lane_change_time`` within the
  mode's bounds; IDM acceleration, the minimum with the target lane's leader while changing).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from hpamoec.envs.actions import LK, HybridAction
from hpamoec.envs.observation import SV_SLOTS, V_LAT
from hpamoec.sim import idm_acceleration, mobil_criterion

from .rule_based import RuleBasedDriver

CHANGING_OFFSET = 0.3  # [m] a lateral offset from the closest lane's centre beyond which a change is under way
_MOVING = 0.1  # [m/s] lateral speed that counts as moving away from the lane's centre
_SLOT = {name: 6 + 6 * k for k, name in enumerate(SV_SLOTS)}  # first index of each SV slot in the state


class ObservedRuleDriver(RuleBasedDriver):
    """The rule driver's rules on the observation alone (module doc); method ``rule-hybrid``."""

    def set_env(self, env: Any) -> None:
        super().set_env(env)
        cfg = self.core.cfg
        self.cfg = cfg
        self.bounds = HybridAction(cfg, 1)  # the mode's path-length bounds: a function of v_x and the offset

    def _scene(self, obs: np.ndarray) -> "_Observed":
        return _Observed(np.asarray(obs, dtype=np.float64).reshape(-1, 42), self.cfg, self.config)

    def decide_from(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per road: option [B], normalised path-length and acceleration parameters [B] from the
        observations ``obs`` [B, 42]."""
        sc, rc, lanes, w = self._scene(obs), self.config, int(self.cfg["lanes_count"]), float(self.cfg["lane_width"])
        lane, vx = sc.lane, sc.vx
        a_self = sc.a_self
        offset = sc.y - lane * w
        changing = (np.abs(offset) > CHANGING_OFFSET) & (np.sign(sc.vy) == np.sign(offset)) & (np.abs(sc.vy) > _MOVING)
        side_now = np.sign(offset).astype(np.int64)
        target = np.where(changing, np.clip(lane + side_now, 0, lanes - 1), lane)
        can = ~changing & (np.abs(vx) >= 1.0)
        for side, (ok, safe, gain) in zip((-1, 1), sc.mobil()):
            target = np.where(can & ok & safe & (gain >= rc.min_acc_gain), lane + side, target)
        moving = target != lane
        held = changing & bool(self.cfg["action"]["target_lane"] == "persistent")
        option = np.where(held, LK, (np.clip(target - lane, -1, 1) + LK)).astype(np.int64)

        acc = a_self.copy()
        if moving.any():
            a_target = np.where(target < lane, sc.ego_acc("left_ahead"), sc.ego_acc("right_ahead"))
            acc = np.where(moving, np.minimum(acc, a_target), acc)
        acc_param = np.clip(acc / self.bounds.acc_max, -1.0, 1.0)

        l_min, l_max = self.bounds.path_length_bounds(vx, target * w - sc.y)
        l_want = np.clip(np.abs(vx) * rc.lane_change_time, l_min, l_max)
        span = l_max - l_min
        l_param = np.where(span > 1e-9, 2.0 * (l_want - l_min) / np.maximum(span, 1e-9) - 1.0, 0.0)
        return option, np.clip(l_param, -1.0, 1.0), acc_param

    def safe_options(self, obs: np.ndarray) -> np.ndarray:
        """Per road, which options [B, 3] (LLC, LK, RLC) MOBIL's safety criterion allows on the
        observation alone: LK always; a change when its lane is on the road and the new follower
        would brake at most ``max_braking_imposed`` behind the ego (the incentive is not asked).
        The exploration guard of docs/agent.md ("Extensions beyond the paper") reads it."""
        sc = self._scene(obs)
        (ok_l, safe_l, _), (ok_r, safe_r, _) = sc.mobil()
        return np.stack([ok_l & safe_l, np.ones(len(sc.lane), bool), ok_r & safe_r], axis=1)

    def _decide(self, obs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if obs is None:
            raise ValueError("the scripted hybrid driver decides from the observation; pass one to predict(obs)")
        if self.core is None:
            raise ValueError("the scripted hybrid driver has no env; pass one (ObservedRuleDriver(env))")
        return self.decide_from(obs)



class _Observed:
    """The 42-number observations [B, 42] decoded into the ego's lane, position and speed and its
    six SV slots, with the IDM and MOBIL quantities the scripted driver asks of them."""

    def __init__(self, obs: np.ndarray, cfg: Any, rc: Any) -> None:
        self.obs, self.rc = obs, rc
        self.lanes, w, self.v_ref = int(cfg["lanes_count"]), float(cfg["lane_width"]), float(cfg["speed_limit"])
        self.front, self.rear = cfg["observation"]["front_range"], cfg["observation"]["rear_range"]
        lanes = self.lanes
        self.lane = (np.rint((obs[:, 0] + 1.0) * 0.5 * (lanes - 1)).astype(np.int64) if lanes > 1
                     else np.zeros(len(obs), np.int64))
        self.y = obs[:, 2] * 0.5 * lanes * w + 0.5 * (lanes - 1) * w
        self.vx, self.vy = obs[:, 4] * 2.0 * self.v_ref, obs[:, 5] * V_LAT

    def slot(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(present, centre distance dx [m], speed along the road [m/s]) of one SV slot."""
        k, obs = _SLOT[name], self.obs
        present = obs[:, k] > 0.5
        dx = np.where(obs[:, k + 1] >= 0, obs[:, k + 1] * self.front, obs[:, k + 1] * self.rear)
        return present, dx, self.vx + obs[:, k + 4] * self.v_ref

    def ego_acc(self, leader: str) -> np.ndarray:
        present, dx, v_lead = self.slot(leader)
        gap = np.where(present, dx, np.inf)
        return idm_acceleration(self.vx, self.v_ref, gap, np.where(present, self.vx - v_lead, 0.0), self.rc.delta,
                                self.v_ref)

    def follower_acc(self, follower: str, leader_dx: np.ndarray | None, leader_v: np.ndarray | None) -> np.ndarray:
        """IDM acceleration of the SV in ``follower``'s slot behind a leader at ``leader_dx`` from
        the ego (None: the ego itself); 0 where the slot is empty."""
        present, dx, v = self.slot(follower)
        lead_dx = np.zeros_like(dx) if leader_dx is None else leader_dx
        lead_v = self.vx if leader_v is None else leader_v
        gap = np.where(np.isfinite(lead_dx), lead_dx - dx, np.inf)
        acc = idm_acceleration(v, v, gap, v - lead_v, self.rc.delta, self.v_ref)
        return np.where(present, acc, 0.0)

    @functools.cached_property
    def a_self(self) -> np.ndarray:
        """The ego's IDM acceleration behind its own lane's leader (MOBIL's and the option's)."""
        return self.ego_acc("ahead")

    def mobil(self) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
        """Per side (left, right): (the lane exists, MOBIL's safety criterion holds, MOBIL's
        incentive gain [m/s^2])."""
        rc, lane = self.rc, self.lane
        a_self = self.a_self
        ahead_p, ahead_dx, ahead_v = self.slot("ahead")
        old_fol_a = self.follower_acc("behind", None, None)
        old_fol_pred_a = self.follower_acc("behind", np.where(ahead_p, ahead_dx, np.inf), ahead_v)
        out = []
        for side, lead, fol in ((-1, "left_ahead", "left_behind"), (1, "right_ahead", "right_behind")):
            ok = (lane + side >= 0) & (lane + side < self.lanes)
            new_p, new_dx, new_v = self.slot(lead)
            safe, gain = mobil_criterion(self.ego_acc(lead), a_self, self.follower_acc(fol, None, None),
                                         self.follower_acc(fol, np.where(new_p, new_dx, np.inf), new_v),
                                         old_fol_pred_a, old_fol_a, rc.politeness, rc.max_braking_imposed)
            out.append((ok, safe, gain))
        return tuple(out)
