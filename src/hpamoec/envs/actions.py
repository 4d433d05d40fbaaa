"""The five action modes of docs/mdp.md, batched over roads.

Each mode turns one decision per road into a per-tick ``(steering, acceleration)`` command for
the ego: :meth:`ActionMode.decide` runs once per decision step (at the decision's state) and
:meth:`ActionMode.command` at every simulation tick of that step.

Options are ordered spatially as highway-env's meta actions: ``0 = LLC`` (left, b = -w_r),
``1 = LK`` (b = 0), ``2 = RLC`` (right, b = +w_r). A lane change that would leave the road is
turned into lane keeping.

The manoeuvre (docs/mdp.md, "The lane-change manoeuvre"; docs/paper-notes.md compares it with the
paper and the authors' code) has two switches of ``action``: ``target_lane`` says what an option is
relative to, the ego's closest lane at each decision (``"closest"``, the default) or the previous
decision's target lane (``"persistent"``, highway-env's ``ControlledVehicle`` as the authors use it:
LK keeps a change going, an option moves the target by one); ``path_length_offset`` says which
lateral offset bounds the guiding path's length, one lane width (``"lane"``) or the offset that
remains to the target lane's centre (``"remaining"``, the authors' planner).

Every option mode counts its lane-change events (:data:`LANE_EVENTS`) per road, cumulatively: the
training loops log them per 1,000 decisions (docs/agent.md, "Lane-change signals").

==============  ==========================================  ======================================
mode            space                                       ego command
==============  ==========================================  ======================================
hybrid          Tuple(Discrete(3), Tuple(Box(2,) x 3))      quintic path (b, l) + Stanley; acc held
discrete-acc    Tuple(Discrete(3), Tuple(Box(1,) x 3))      PID lane following; acc held
meta            Discrete(5) LLC, LK, RLC, FASTER, SLOWER     PID lane + speed control (highway-env)
continuous      Box(2,) [steering, acc]                     applied directly, held
box-hybrid      Box(3,) [b, l, acc]                         b -> option at +-1/3, then as hybrid
==============  ==========================================  ======================================
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

from hpamoec.control import (
    StanleyConfig,
    lane_follow_steering,
    quintic_coefficients,
    path_points,
    speed_control,
    stanley_steering,
)

from .config import turning_radius

LLC, LK, RLC = 0, 1, 2
#: the lane-change events each mode counts: decisions that ask for a change (LLC or RLC), requests
#: that point off the road (turned into LK), changes whose target lane the ego reached (crossed
#: into), and pending targets given up before the ego reached them
LANE_EVENTS = ("requests", "offroad_requests", "completed", "aborted")


def box_option(b: np.ndarray, threshold: float) -> np.ndarray:
    """The option a box-hybrid action's first coordinate ``b`` [B] in [-1, 1] selects: LLC below
    ``-threshold``, RLC above ``+threshold``, else LK (``action.box_threshold``)."""
    b = np.asarray(b)
    return np.where(b < -threshold, LLC, np.where(b > threshold, RLC, LK)).astype(np.int64)


def periodic_length(sim) -> float | None:
    """The road's period for longitudinal wraps, or None on an open road."""
    length = sim.config.road_length  # declared by every traffic source (hpamoec.sim.source.TrafficSource)
    return float(length) if length is not None and np.isfinite(length) else None
META_FASTER, META_SLOWER = 3, 4
OPTION_NAMES = ("LLC", "LK", "RLC")
META_NAMES = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")


def _as_float_batch(value: Any, shape: tuple[int, ...], what: str, space: spaces.Space) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what}: cannot read {value!r} as numbers; expected an element of {space}") from exc
    if arr.shape != shape:
        if arr.size == int(np.prod(shape)):
            arr = arr.reshape(shape)
        else:
            raise ValueError(f"{what}: shape {arr.shape}, expected {shape} for the action space {space}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: non-finite value in {arr.tolist()}; expected an element of {space}")
    if np.any(arr < -1.0 - 1e-6) or np.any(arr > 1.0 + 1e-6):
        raise ValueError(f"{what}: {arr.tolist()} outside [-1, 1]; expected an element of {space}")
    return np.clip(arr, -1.0, 1.0)


def _as_int_batch(value: Any, B: int, n: int, what: str, space: spaces.Space) -> np.ndarray:
    arr = np.asarray(value)
    if arr.shape not in ((B,), ()) or (arr.shape == () and B != 1):
        if arr.size == B:
            arr = arr.reshape(B)
        else:
            raise ValueError(f"{what}: shape {arr.shape}, expected ({B},) for the action space {space}")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{what}: {arr.tolist()} is not an integer option; expected an element of {space}")
    elif arr.dtype.kind not in "iu":
        raise ValueError(f"{what}: {arr!r} is not an integer option; expected an element of {space}")
    arr = arr.astype(np.int64).reshape(B)
    if np.any(arr < 0) or np.any(arr >= n):
        raise ValueError(f"{what}: option {arr.tolist()} outside 0..{n - 1}; expected an element of {space}")
    return arr


class ActionMode:
    """Base class: the space, decoding and validation, and the per-tick ego command."""

    name = ""

    def __init__(self, cfg: Mapping[str, Any], num_roads: int):
        self.cfg = cfg
        self.B = num_roads
        a = cfg["action"]
        self.acc_max = float(a["acc_max"])
        self.steering_max = float(a["steering_max"])
        self.lanes = int(cfg["lanes_count"])
        self.w = float(cfg["lane_width"])
        self.acc = np.zeros(num_roads)  # [m/s^2] acceleration held over the decision step
        self.space = self.single_space()
        self.option = np.full(num_roads, LK, dtype=np.int64)  # last decided option (LK for meta/continuous)
        self.persistent = a["target_lane"] == "persistent"
        self.lane_goal = np.zeros(num_roads, dtype=np.int64)  # the last decision's target lane
        self.pending = np.full(num_roads, -1, dtype=np.int64)  # target lane of a change not reached yet (-1: none)
        self.events = {k: np.zeros(num_roads, dtype=np.int64) for k in LANE_EVENTS}  # cumulative, never reset

    # --- spaces ---------------------------------------------------------------------------
    def single_space(self) -> spaces.Space:
        raise NotImplementedError

    # --- decoding: returns a dict of arrays [B, ...] ----------------------------------------
    def parse(self, action: Any, batched: bool) -> dict[str, np.ndarray]:
        raise NotImplementedError

    # --- dynamics -------------------------------------------------------------------------
    def reset(self, roads: np.ndarray, sim) -> None:
        self.acc[roads] = 0.0
        self.option[roads] = LK
        self.lane_goal[roads] = sim.lane[roads, 0]
        self.pending[roads] = -1

    def decide(self, parsed: Mapping[str, np.ndarray], sim) -> None:
        raise NotImplementedError

    def command(self, sim) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def guiding_path(self, road: int, sim) -> np.ndarray | None:
        """Points [K, 2] of the current guiding path of one road (for rendering), or None."""
        return None

    def target_lane(self) -> np.ndarray:
        """Lane [B] the ego's controller heads for (-1: none), which SVs' MOBIL reads."""
        return np.full(self.B, -1, dtype=np.int64)

    def track(self, sim) -> None:
        """At the end of every decision step (envs/core.py, the highway-env engine): a pending
        change whose target lane the ego is now in is completed."""
        done = (self.pending >= 0) & (sim.lane[:, 0] == self.pending)
        if done.any():
            self.events["completed"] += done
            self.pending[done] = -1

    # --- shared helpers -------------------------------------------------------------------
    def _target_lane(self, option: np.ndarray, sim, persistent: bool | None = None) -> np.ndarray:
        """Lane asked for by ``option`` [B] (LLC, LK, RLC): one lane left or right of the ego's
        closest lane, or of the last target lane when ``persistent`` (default: ``action.target_lane``);
        a change that would leave the road keeps that lane (LK). Counts the decision's events."""
        lane = sim.lane[:, 0]
        base = self.lane_goal if (self.persistent if persistent is None else persistent) else lane
        wanted = base + (option - LK)
        offroad = (wanted < 0) | (wanted >= self.lanes)
        target = np.where(offroad, base, wanted)
        ev = self.events
        ev["requests"] += option != LK
        ev["offroad_requests"] += offroad
        given_up = (self.pending >= 0) & (target != self.pending)
        ev["aborted"] += given_up
        self.pending = np.where(target != lane, target, -1)
        self.lane_goal = target
        return target


class _OptionMode(ActionMode):
    """Shared parsing of ``Tuple(Discrete(3), Tuple(Box(p,) x 3))``."""

    n_params = 2

    def single_space(self) -> spaces.Space:
        box = spaces.Box(-1.0, 1.0, (self.n_params,), dtype=np.float32)
        return spaces.Tuple((spaces.Discrete(3), spaces.Tuple((box, box, box))))

    def parse(self, action: Any, batched: bool) -> dict[str, np.ndarray]:
        B = self.B if batched else 1
        what = "action"
        if not isinstance(action, (tuple, list)) or len(action) != 2:
            raise ValueError(f"{what}: expected a pair (option, (params_LLC, params_LK, params_RLC)) of {self.space}, got {action!r}")
        option, params = action
        if not isinstance(params, (tuple, list)) or len(params) != 3:
            raise ValueError(f"{what}: expected three parameter boxes (one per option) of {self.space}, got {params!r}")
        o = _as_int_batch(option, B, 3, f"{what}[0]", self.space)
        shape = (B, self.n_params) if batched else (self.n_params,)
        p = np.stack([_as_float_batch(params[k], shape, f"{what}[1][{k}]", self.space).reshape(B, self.n_params) for k in range(3)], axis=1)
        return {"option": o, "params": p[np.arange(B), o]}


class HybridAction(_OptionMode):
    """The paper's hybrid parameterized action (b, l, acc): quintic guiding path + Stanley."""

    name = "hybrid"
    n_params = 2

    def __init__(self, cfg: Mapping[str, Any], num_roads: int):
        super().__init__(cfg, num_roads)
        a = cfg["action"]
        self.r0 = turning_radius(cfg)
        self.brake_max = float(a["brake_max"])
        self.l_floor = float(a["path_length_floor"])
        self.l_bound = np.maximum if a["path_length_bound"] == "max" else np.minimum
        self.remaining_offset = a["path_length_offset"] == "remaining"
        self.stanley = StanleyConfig(gain=a["stanley_gain"], softening=a["stanley_softening"], max_steering=self.steering_max)
        self.x0 = np.zeros(num_roads)
        self.length = np.full(num_roads, 10.0)
        self.y_end = np.zeros(num_roads)
        self.coeffs = np.zeros((num_roads, 6))

    def path_length_bounds(self, vx: np.ndarray, offset: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """[l_min, l_max] of label ``con_action``: l_min = max (authors' code; the paper prints min,
        ``action.path_length_bound``) of sqrt(4 R0 d - d^2) and v_x^2 / (2 acc_max^-), floored;
        decision, docs/paper-notes.md: l_max = max(l_min, d |v_x|). The lateral offset d is one lane
        width w_r (``action.path_length_offset = "lane"``) or ``offset`` [B], the |offset| that
        remains to the target lane's centre (``"remaining"``, the authors' planner; the caller gives
        it). docs/control.md compares the two bounds."""
        d = self.w if offset is None or not self.remaining_offset else np.abs(np.asarray(offset, dtype=np.float64))
        geometric = np.sqrt(np.maximum(4.0 * self.r0 * d - d**2, 0.0))
        l_min = np.maximum(self.l_bound(geometric, vx**2 / (2.0 * self.brake_max)), self.l_floor)
        return l_min, np.maximum(l_min, d * np.abs(vx))

    def reset(self, roads: np.ndarray, sim) -> None:
        super().reset(roads, sim)
        # Until the first decision: keep the lane the ego starts in.
        self.x0[roads] = sim.x[roads, 0]
        self.y_end[roads] = sim.lane[roads, 0] * self.w
        self.length[roads] = self.l_floor
        self.coeffs[roads] = quintic_coefficients(sim.y[roads, 0], sim.heading[roads, 0], self.l_floor, self.y_end[roads])

    def decide(self, parsed: Mapping[str, np.ndarray], sim) -> None:
        o, p = parsed["option"], parsed["params"]
        self.option[:] = o
        target = self._target_lane(o, sim)
        vx = sim.speed[:, 0] * np.cos(sim.heading[:, 0])
        l_min, l_max = self.path_length_bounds(vx, target * self.w - sim.y[:, 0])
        self.length = l_min + 0.5 * (p[:, 0] + 1.0) * (l_max - l_min)
        self.acc = p[:, -1] * self.acc_max
        self.x0 = sim.x[:, 0].copy()
        self.y_end = target * self.w
        self.coeffs = quintic_coefficients(sim.y[:, 0], sim.heading[:, 0], self.length, self.y_end)

    def command(self, sim) -> tuple[np.ndarray, np.ndarray]:
        steer = stanley_steering(
            sim.x[:, 0], sim.y[:, 0], sim.heading[:, 0], sim.speed[:, 0],
            self.x0, self.coeffs, self.length, self.y_end, config=self.stanley,
            road_length=periodic_length(sim),
        )
        return steer, self.acc

    def target_lane(self) -> np.ndarray:
        return np.rint(self.y_end / self.w).astype(np.int64)

    def guiding_path(self, road: int, sim) -> np.ndarray | None:
        xs, ys = path_points(self.x0[road], self.coeffs[road], self.length[road], self.y_end[road])
        return np.stack([xs, ys], axis=-1)


class BoxHybridAction(HybridAction):
    """SAC-H / PPO-H: Box(3,) = [b, l, acc]; b discretised at -thr / +thr, then as hybrid."""

    name = "box-hybrid"

    def single_space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)

    def parse(self, action: Any, batched: bool) -> dict[str, np.ndarray]:
        B = self.B if batched else 1
        a = _as_float_batch(action, (B, 3) if batched else (3,), "action", self.space).reshape(B, 3)
        return {"option": box_option(a[:, 0], self.cfg["action"]["box_threshold"]), "params": a[:, 1:]}


class DiscreteAccAction(_OptionMode):
    """DA-Mo: the three options with only acc as parameter; PID lane following to the target lane."""

    name = "discrete-acc"
    n_params = 1

    def decide(self, parsed: Mapping[str, np.ndarray], sim) -> None:
        self.option[:] = parsed["option"]
        self._target_lane(parsed["option"], sim)
        self.acc = parsed["params"][:, 0] * self.acc_max

    def target_lane(self) -> np.ndarray:
        return self.lane_goal

    def command(self, sim) -> tuple[np.ndarray, np.ndarray]:
        steer = lane_follow_steering(sim.y[:, 0], sim.heading[:, 0], sim.speed[:, 0], self.lane_goal * self.w)
        return np.clip(steer, -self.steering_max, self.steering_max), self.acc


class MetaAction(ActionMode):
    """DQN: highway-env's DiscreteMetaAction semantics with a documented target-speed list."""

    name = "meta"

    def __init__(self, cfg: Mapping[str, Any], num_roads: int):
        super().__init__(cfg, num_roads)
        self.speeds = np.asarray(cfg["action"]["target_speeds"], dtype=np.float64)
        self.speed_index = np.zeros(num_roads, dtype=np.int64)

    def single_space(self) -> spaces.Space:
        return spaces.Discrete(5)

    def parse(self, action: Any, batched: bool) -> dict[str, np.ndarray]:
        return {"option": _as_int_batch(action, self.B if batched else 1, 5, "action", self.space)}

    def speed_to_index(self, speed: np.ndarray) -> np.ndarray:
        """highway-env's MDPVehicle.speed_to_index (uniform list assumed, as there)."""
        x = (speed - self.speeds[0]) / (self.speeds[-1] - self.speeds[0])
        return np.clip(np.round(x * (self.speeds.size - 1)), 0, self.speeds.size - 1).astype(np.int64)

    def reset(self, roads: np.ndarray, sim) -> None:
        super().reset(roads, sim)
        self.speed_index[roads] = self.speed_to_index(sim.speed[roads, 0])

    def decide(self, parsed: Mapping[str, np.ndarray], sim) -> None:
        a = parsed["option"]
        # highway-env: lane actions move the *target* lane index by one (clipped to the road).
        step = np.where(a == LLC, -1, np.where(a == RLC, 1, 0))
        self._target_lane(step + LK, sim, persistent=True)
        current = self.speed_to_index(sim.speed[:, 0])
        idx = np.where(a == META_FASTER, current + 1, np.where(a == META_SLOWER, current - 1, self.speed_index))
        self.speed_index = np.clip(idx, 0, self.speeds.size - 1)
        self.option[:] = np.where(step < 0, LLC, np.where(step > 0, RLC, LK))

    def target_lane(self) -> np.ndarray:
        return self.lane_goal

    def command(self, sim) -> tuple[np.ndarray, np.ndarray]:
        steer = lane_follow_steering(sim.y[:, 0], sim.heading[:, 0], sim.speed[:, 0], self.lane_goal * self.w)
        acc = speed_control(sim.speed[:, 0], self.speeds[self.speed_index])
        # Decision: the ego's commands are bounded like every other mode's (|acc| <= acc_max,
        # |steering| <= steering_max) so that VS/VA and R_comf compare across methods.
        return (np.clip(steer, -self.steering_max, self.steering_max), np.clip(acc, -self.acc_max, self.acc_max))


class ContinuousAction(ActionMode):
    """SAC-C: Box(2,) = [steering, acc] scaled to [-steering_max, steering_max] x [-acc_max, acc_max]."""

    name = "continuous"

    def __init__(self, cfg: Mapping[str, Any], num_roads: int):
        super().__init__(cfg, num_roads)
        self.steer = np.zeros(num_roads)

    def single_space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    def parse(self, action: Any, batched: bool) -> dict[str, np.ndarray]:
        B = self.B if batched else 1
        return {"params": _as_float_batch(action, (B, 2) if batched else (2,), "action", self.space).reshape(B, 2)}

    def reset(self, roads: np.ndarray, sim) -> None:
        super().reset(roads, sim)
        self.steer[roads] = 0.0

    def decide(self, parsed: Mapping[str, np.ndarray], sim) -> None:
        self.steer = parsed["params"][:, 0] * self.steering_max
        self.acc = parsed["params"][:, 1] * self.acc_max

    def command(self, sim) -> tuple[np.ndarray, np.ndarray]:
        return self.steer, self.acc


ACTION_MODES = {
    cls.name: cls for cls in (HybridAction, DiscreteAccAction, MetaAction, ContinuousAction, BoxHybridAction)
}


def make_action_mode(cfg: Mapping[str, Any], num_roads: int) -> ActionMode:
    return ACTION_MODES[cfg["action"]["type"]](cfg, num_roads)
