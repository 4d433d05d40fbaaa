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

from typing import Any

import numpy as np

from hpamoec.envs.actions import LK, HybridAction
from hpamoec.envs.observation import SV_SLOTS, V_LAT
from hpamoec.sim import idm_acceleration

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

    def decide_from(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per road: option [B], normalised path-length and acceleration parameters [B] from the
        observations ``obs`` [B, 42]."""
        cfg, rc = self.cfg, self.config
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, 42)
        lanes, w, v_ref = int(cfg["lanes_count"]), float(cfg["lane_width"]), float(cfg["speed_limit"])
        front, rear = cfg["observation"]["front_range"], cfg["observation"]["rear_range"]
        lane = np.rint((obs[:, 0] + 1.0) * 0.5 * (lanes - 1)).astype(np.int64) if lanes > 1 else np.zeros(len(obs), np.int64)
        y = obs[:, 2] * 0.5 * lanes * w + 0.5 * (lanes - 1) * w
        vx, vy = obs[:, 4] * 2.0 * v_ref, obs[:, 5] * V_LAT

        def slot(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            """(present, centre distance dx [m], speed along the road [m/s]) of one SV slot."""
            k = _SLOT[name]
            present = obs[:, k] > 0.5
            dx = np.where(obs[:, k + 1] >= 0, obs[:, k + 1] * front, obs[:, k + 1] * rear)
            return present, dx, vx + obs[:, k + 4] * v_ref

        def ego_acc(leader: str) -> np.ndarray:
            present, dx, v_lead = slot(leader)
            gap = np.where(present, dx, np.inf)
            return idm_acceleration(vx, v_ref, gap, np.where(present, vx - v_lead, 0.0), rc.delta, v_ref)

        def follower_acc(follower: str, leader_dx: np.ndarray | None, leader_v: np.ndarray | None) -> np.ndarray:
            """IDM acceleration of the SV in ``follower``'s slot behind a leader at ``leader_dx`` from
            the ego (None: the ego itself); 0 where the slot is empty."""
            present, dx, v = slot(follower)
            lead_dx = np.zeros_like(dx) if leader_dx is None else leader_dx
            lead_v = vx if leader_v is None else leader_v
            gap = np.where(np.isfinite(lead_dx), lead_dx - dx, np.inf)
            acc = idm_acceleration(v, v, gap, v - lead_v, rc.delta, v_ref)
            return np.where(present, acc, 0.0)

        a_self = ego_acc("ahead")
        offset = y - lane * w
        changing = (np.abs(offset) > CHANGING_OFFSET) & (np.sign(vy) == np.sign(offset)) & (np.abs(vy) > _MOVING)
        side_now = np.sign(offset).astype(np.int64)
        target = np.where(changing, np.clip(lane + side_now, 0, lanes - 1), lane)
        can = ~changing & (np.abs(vx) >= 1.0)
        ahead_p, ahead_dx, ahead_v = slot("ahead")
        old_fol_a = follower_acc("behind", None, None)
        old_fol_pred_a = follower_acc("behind", np.where(ahead_p, ahead_dx, np.inf), ahead_v)
        for side, lead, fol in ((-1, "left_ahead", "left_behind"), (1, "right_ahead", "right_behind")):
            ok = can & (lane + side >= 0) & (lane + side < lanes)
            if not ok.any():
                continue
            new_p, new_dx, new_v = slot(lead)
            new_fol_a = follower_acc(fol, np.where(new_p, new_dx, np.inf), new_v)
            new_fol_pred_a = follower_acc(fol, None, None)
            safe = new_fol_pred_a >= -rc.max_braking_imposed
            gain = ego_acc(lead) - a_self + rc.politeness * (new_fol_pred_a - new_fol_a + old_fol_pred_a - old_fol_a)
            target = np.where(ok & safe & (gain >= rc.min_acc_gain), lane + side, target)
        moving = target != lane
        held = changing & bool(self.cfg["action"]["target_lane"] == "persistent")
        option = np.where(held, LK, (np.clip(target - lane, -1, 1) + LK)).astype(np.int64)

        acc = a_self.copy()
        if moving.any():
            a_target = np.where(target < lane, ego_acc("left_ahead"), ego_acc("right_ahead"))
            acc = np.where(moving, np.minimum(acc, a_target), acc)
        acc_param = np.clip(acc / self.bounds.acc_max, -1.0, 1.0)

        l_min, l_max = self.bounds.path_length_bounds(vx, target * w - y)
        l_want = np.clip(np.abs(vx) * rc.lane_change_time, l_min, l_max)
        span = l_max - l_min
        l_param = np.where(span > 1e-9, 2.0 * (l_want - l_min) / np.maximum(span, 1e-9) - 1.0, 0.0)
        return option, np.clip(l_param, -1.0, 1.0), acc_param

    def _decide(self, obs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if obs is None:
            raise ValueError("the scripted hybrid driver decides from the observation; pass one to predict(obs)")
        if self.core is None:
            raise ValueError("the scripted hybrid driver has no env; pass one (ObservedRuleDriver(env))")
        return self.decide_from(obs)

