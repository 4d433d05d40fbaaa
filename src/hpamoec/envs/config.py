"""Environment configuration in highway-env's style: a nested ``default_config()`` dict.

``gym.make("hpamoec/Highway-v0", config={...})`` deep-merges the user's dict over the defaults;
:func:`resolve_config` refuses unknown keys and values out of range with a ``ValueError`` that
names the key and what was expected.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Mapping

from hpamoec.sim.config import FREE_FLOW_TRAFFIC, SimConfig
from hpamoec.utils.config import in_range

ACTION_TYPES = ("hybrid", "discrete-acc", "meta", "continuous", "box-hybrid")
REWARD_MODES = ("vector", "scalar")
PATH_LENGTH_BOUNDS = ("max", "min")
TARGET_LANES = ("closest", "persistent")  # action.target_lane (envs/actions.py)
PATH_LENGTH_OFFSETS = ("lane", "remaining")  # action.path_length_offset (envs/actions.py)

#: The numeric env keys' valid ranges (interval notation as the agent configs' RANGES, utils/config.py;
#: a list key: each element) and units, checked by :func:`resolve_config`. Physical bounds a road
#: has: a lane up to 10 m wide (highways: 3.5-4 m), a speed limit and meta-action target speeds up
#: to 100 m/s (360 km/h, beyond any road vehicle; a target speed is not negative). Rules across keys
#: (policy_frequency divides simulation_frequency, reward.low_speed < speed_limit, increasing target
#: speeds) and integer keys (lanes_count, render.width/height) are checked beside them.
ENV_RANGES: dict[str, tuple[str, str]] = {
    "lane_width": ("(0, 10]", "m"), "vc_ratio": ("(0, 1.5]", ""), "speed_limit": ("(0, 100]", "m/s"),
    "simulation_frequency": ("(0, 1000]", "Hz"), "policy_frequency": ("(0, inf)", "Hz"),
    "duration": ("(0, 86400]", "s (a day)"),
    "action.acc_max": ("(0, inf)", "m/s^2"), "action.steering_max": ("(0, 1.5707963267948966]", "rad (pi/2)"),
    "action.brake_max": ("(0, inf)", "m/s^2"), "action.path_length_floor": ("(0, inf)", "m"),
    "action.turning_radius": ("(0, inf)", "m, or None"), "action.target_speeds": ("[0, 100]", "m/s (each)"),
    "action.box_threshold": ("(0, 1)", ""),
    "observation.front_range": ("(0, inf)", "m"), "observation.rear_range": ("(0, inf)", "m"),
    "reward.ttc_max": ("(0, inf)", "s"), "render.lateral_exaggeration": ("(0, inf)", ""),
}

# Traffic presets, the env config's key "preset" (docs/simulator.md, "Traffic presets"): env config
# fragments merged over the defaults before the user's own keys. "paper" is the default operating
# point (the defaults themselves); "free-flow" is the traffic of the first reading, kept for
# comparison. Not the agent's preset (`--preset cpu|paper`, hpamoec.agents.config.PRESETS: network
# sizes and budgets), which config.json stores at its top level, beside env_config.preset.
TRAFFIC_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "free-flow": {"sim": dict(FREE_FLOW_TRAFFIC)},
}


def default_config() -> dict[str, Any]:
    """The paper's scenario (docs/simulator.md, docs/mdp.md). Units in the comments."""
    return {
        # --- scenario (docs/simulator.md) ---
        "preset": "paper",  # one of TRAFFIC_PRESETS: "paper" (the paper's operating point) or "free-flow"
        "lanes_count": 3,  # [-] three-lane highway (1 to 8)
        "lane_width": 4.0,  # [m] w_r
        "vc_ratio": 0.5,  # [-] volume/capacity V/C (paper: 0.5, moderate congestion)
        "lane_capacity": 2000.0,  # [veh/h/lane] C (decision, docs/paper-notes.md S2)
        "speed_limit": 18.0,  # [m/s] road speed limit = v_ref = ego target speed v_t
        "road_length": None,  # [m] periodic road length; None = simulator default
        "simulation_frequency": 15,  # [Hz] physics ticks per second, at most 1000 (decision, docs/paper-notes.md S1)
        "policy_frequency": 1,  # [Hz] decisions per second (decision, docs/paper-notes.md S1)
        "duration": 200.0,  # [s] episode truncation, at most a day (paper: 200 s)
        "sim": {},  # extra hpamoec.sim.SimConfig fields (e.g. SV speed ranges), merged key by key
        # --- action (docs/mdp.md) ---
        "action": {
            "type": "hybrid",  # one of ACTION_TYPES
            "acc_max": 3.0,  # [m/s^2] |acc| bound of the acceleration parameter (paper: [-3, 3])
            "steering_max": math.pi / 4,  # [rad] steering bound (continuous mode, Stanley clip, R_comf)
            "turning_radius": None,  # [m] R0, minimum turning radius; None = bicycle at steering_max
            "brake_max": 5.0,  # [m/s^2] acc_max^- in l_min (IDM's comfortable braking, 5 m/s^2)
            "path_length_floor": 5.0,  # [m] lower floor of l (one vehicle length) so l > 0 at rest
            # l_min = "max" (authors' code, default) or "min" (the paper's print) of the geometric
            # bound sqrt(4 R0 w - w^2) and the braking bound v_x^2 / (2 acc_max^-) (docs/control.md)
            "path_length_bound": "max",
            # the lane-change manoeuvre (docs/mdp.md; docs/paper-notes.md, "The manoeuvre"): an option
            # moves one lane from the ego's "closest" lane at each decision (default) or from the last
            # decision's target ("persistent": LK continues a change, as the authors' highway-env code);
            "target_lane": "closest",
            # the lateral offset d in the path-length bounds: one lane width ("lane", default) or the
            # offset that remains to the target lane's centre ("remaining", the authors' planner)
            "path_length_offset": "lane",
            "stanley_gain": 2.0,  # [-] Stanley cross-track gain k
            "stanley_softening": 1.0,  # [m/s] Stanley speed softening k_soft
            "target_speeds": (0.0, 5.0, 10.0, 15.0, 20.0, 25.0),  # [m/s] meta-action speed list (DQN)
            "box_threshold": 1.0 / 3.0,  # [-] box-hybrid: b < -thr -> LLC, b > thr -> RLC, else LK
            # continuous mode only: decide every simulation tick (1 tick per step) instead of at
            # policy_frequency, as the authors' code runs its continuous baseline (docs/mdp.md)
            "decide_every_tick": False,
        },
        # --- observation (docs/mdp.md) ---
        "observation": {
            "front_range": 160.0,  # [m] SVs observed with dx <= front_range
            "rear_range": 80.0,  # [m] SVs observed with dx >= -rear_range
        },
        # --- reward (docs/mdp.md) ---
        "reward": {
            "weights": (0.4, 0.6),  # [-] omega for (R_safe, R_gen): R_base = w . r
            "ttc_max": 5.0,  # [s] t_max in R_safe (Decision)
            "low_speed": 5.0,  # [m/s] v_p, low-speed penalty threshold
            "normalize": True,  # map R_safe and R_gen each onto [0, 1] by their attainable ranges (False: raw)
            "on_road_factor": False,  # authors' code: multiply both normalised objectives by 1[on road]
        },
        "render": {
            "width": 600,  # [px] rgb_array frame width, an integer in [16, 8192]
            "height": 150,  # [px] rgb_array frame height, an integer in [16, 8192]
            "window": (-80.0, 160.0),  # [m] longitudinal view around the ego (default: the observation range)
            "lateral_exaggeration": 1.0,  # [-] lateral zoom factor (> 1 makes lanes wider on screen)
            "annotate": False,  # draw the clock, the target lane and a key (ego, SV, path, target lane)
            "caption": "",  # a title written on every frame (hpamoec render: the method's name)
        },
    }


def _merge(base: dict, update: Mapping, path: str) -> dict:
    out = dict(base)
    for key, value in update.items():
        if key not in base:
            raise ValueError(
                f"unknown config key {path + key!r}; allowed keys at this level: {sorted(base)}"
            )
        if isinstance(base[key], dict) and key == "sim" and isinstance(value, Mapping):
            out[key] = {**base[key], **copy.deepcopy(dict(value))}  # SimConfig checks the keys
        elif isinstance(base[key], dict) and key != "sim":
            if not isinstance(value, Mapping):
                raise ValueError(f"config key {path + key!r} must be a dict, got {type(value).__name__}")
            out[key] = _merge(base[key], value, path + key + ".")
        else:
            _check_type(base[key], value, path + key)
            out[key] = copy.deepcopy(value)
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_type(default: Any, value: Any, key: str) -> None:
    """A user's value must have its default's kind (a finite number, a bool, a string, a list of
    numbers; None defaults take None or a number), so the range checks compare like with like."""
    shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
    if isinstance(default, bool):
        ok, expected = isinstance(value, bool), "a bool (true/false)"
    elif isinstance(default, (int, float)):
        ok, expected = _is_number(value), "a finite number"
    elif isinstance(default, str):
        ok, expected = isinstance(value, str), "a string"
    elif isinstance(default, (tuple, list)):
        ok, expected = isinstance(value, (tuple, list)) and all(_is_number(v) for v in value), "a list of finite numbers"
    elif default is None:
        ok, expected = value is None or _is_number(value), "null or a finite number"
    else:
        ok, expected = True, ""
    if not ok:
        raise ValueError(f"config key {key!r} = {shown} is invalid: expected {expected}")


def _check(cond: bool, key: str, expected: str, value: Any) -> None:
    if not cond:
        raise ValueError(f"config key {key!r} = {value!r} is invalid: expected {expected}")


def resolve_config(config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Defaults, then the traffic preset named by ``config["preset"]``, then ``config``, deep-merged; validated."""
    config = config or {}
    if not isinstance(config, Mapping):
        raise ValueError(f"the env config must be a dict of keys (JSON object), got {type(config).__name__}")
    preset = config.get("preset", "paper")
    _check(isinstance(preset, str) and preset in TRAFFIC_PRESETS, "preset", f"one of {sorted(TRAFFIC_PRESETS)}", preset)
    cfg = _merge(_merge(default_config(), TRAFFIC_PRESETS[preset], ""), config, "")
    _check(isinstance(cfg["lanes_count"], int) and 1 <= cfg["lanes_count"] <= 8, "lanes_count", "an int in [1, 8]",
           cfg["lanes_count"])
    for key, (rule, unit) in ENV_RANGES.items():
        section, _, name = key.rpartition(".")
        value = (cfg[section] if section else cfg)[name]
        values = value if isinstance(value, (tuple, list)) else () if value is None else (value,)
        _check(all(in_range(v, rule) for v in values), key, f"in {rule} {unit}".rstrip(), value)
    _check(
        cfg["policy_frequency"] <= cfg["simulation_frequency"],
        "policy_frequency",
        f"<= simulation_frequency ({cfg['simulation_frequency']} Hz)",
        cfg["policy_frequency"],
    )
    ratio = cfg["simulation_frequency"] / cfg["policy_frequency"]
    _check(
        abs(ratio - round(ratio)) < 1e-9,
        "policy_frequency",
        f"a divisor of simulation_frequency ({cfg['simulation_frequency']} Hz)",
        cfg["policy_frequency"],
    )
    act = cfg["action"]
    _check(act["type"] in ACTION_TYPES, "action.type", f"one of {ACTION_TYPES}", act["type"])
    _check(act["path_length_bound"] in PATH_LENGTH_BOUNDS, "action.path_length_bound", f"one of {PATH_LENGTH_BOUNDS}",
           act["path_length_bound"])
    _check(act["target_lane"] in TARGET_LANES, "action.target_lane", f"one of {TARGET_LANES}", act["target_lane"])
    _check(act["path_length_offset"] in PATH_LENGTH_OFFSETS, "action.path_length_offset", f"one of {PATH_LENGTH_OFFSETS}",
           act["path_length_offset"])
    speeds = tuple(float(v) for v in act["target_speeds"])
    _check(
        len(speeds) >= 2 and all(b > a for a, b in zip(speeds, speeds[1:])),
        "action.target_speeds",
        "at least two increasing speeds",
        act["target_speeds"],
    )
    act["target_speeds"] = speeds
    _check(isinstance(act["decide_every_tick"], bool) and (not act["decide_every_tick"] or act["type"] == "continuous"),
           "action.decide_every_tick", "a bool, True only with action.type 'continuous'", act["decide_every_tick"])
    rew = cfg["reward"]
    w = tuple(float(v) for v in rew["weights"])
    _check(len(w) == 2 and all(v >= 0 for v in w) and abs(sum(w) - 1) < 1e-6, "reward.weights", "two non-negative weights summing to 1", rew["weights"])
    rew["weights"] = w
    _check(0 < rew["low_speed"] < cfg["speed_limit"], "reward.low_speed", f"in (0, speed_limit={cfg['speed_limit']})", rew["low_speed"])
    _check(isinstance(rew["normalize"], bool), "reward.normalize", "a bool", rew["normalize"])
    _check(isinstance(rew["on_road_factor"], bool), "reward.on_road_factor", "a bool", rew["on_road_factor"])
    _check(rew["normalize"] or not rew["on_road_factor"], "reward.on_road_factor",
           "False with reward.normalize = False (the factor scales normalised rewards)", rew["on_road_factor"])
    _check(isinstance(cfg["sim"], Mapping), "sim", "a dict of SimConfig fields", cfg["sim"])
    for key in cfg["sim"]:  # one key, one place: the MDP reads the top-level ones, sim_config_from passes them on
        if key in SHARED_SIM_KEYS:
            raise ValueError(f"config key 'sim.{key}': set '{key}' instead; the env and the simulator share it, and "
                             f"a value under 'sim' would reach only the simulator")
    ren = cfg["render"]
    for side in ("width", "height"):  # what render_frame draws (at least 16 px; 8192 px bounds the image's memory)
        _check(isinstance(ren[side], int) and 16 <= ren[side] <= 8192, f"render.{side}", "an integer in [16, 8192] px",
               ren[side])
    win = tuple(float(v) for v in ren["window"])
    _check(len(win) == 2 and win[0] < 0 < win[1], "render.window", "(rear < 0, front > 0) metres", ren["window"])
    ren["window"] = win
    _check(isinstance(ren["annotate"], bool), "render.annotate", "a bool", ren["annotate"])
    _check(isinstance(ren["caption"], str) and len(ren["caption"]) <= 80, "render.caption", "a string of at most 80 "
           "characters", ren["caption"])
    try:  # the simulator's own checks of the ``sim`` keys, now rather than when the first env is built
        sim_config_from(cfg)
    except ValueError as exc:
        raise ValueError(f"config key 'sim': {exc}") from None
    return cfg


#: env keys that :func:`sim_config_from` passes to the simulator (the MDP reads most of them too:
#: observation scaling, rewards, the tick length), so they are refused under ``sim``
SHARED_SIM_KEYS = ("lanes_count", "lane_width", "vc_ratio", "lane_capacity", "speed_limit", "simulation_frequency",
                   "road_length")


def sim_config_from(cfg: Mapping[str, Any]) -> SimConfig:
    """The simulator configuration implied by a resolved env config (its road and traffic keys,
    then the ``sim`` dict of extra :class:`~hpamoec.sim.SimConfig` fields)."""
    fields = {k: cfg[k] for k in SHARED_SIM_KEYS if cfg[k] is not None}  # road_length None: the simulator's own
    fields["simulation_frequency"] = float(fields["simulation_frequency"])
    fields.update(cfg["sim"])
    return SimConfig.from_dict(fields)


def ticks_per_decision(cfg: Mapping[str, Any]) -> int:
    """Simulation ticks per decision step: :func:`decision_ticks` of the config's frequencies, or 1
    when the continuous mode decides every tick (``action.decide_every_tick``)."""
    if cfg["action"].get("decide_every_tick", False):
        return 1
    return decision_ticks(cfg["simulation_frequency"], cfg["policy_frequency"])


def decision_ticks(simulation_frequency: float, policy_frequency: float) -> int:
    """Simulation ticks between two decisions, rounded: 15 Hz / 0.2 Hz = 75 (``15 // 0.2`` would
    give 74, since 0.2 is not exact in binary). Both engines step by :func:`ticks_per_decision`,
    which rounds with it (HighwayMDP, and the highway-env engine's ``PaperHighwayEnv``)."""
    return int(round(simulation_frequency / policy_frequency))


def decisions_per_episode(cfg: Mapping[str, Any]) -> int:
    """The decision steps of an episode that runs to its ``duration`` (truncation at sim time >=
    duration; a collision or the end of recorded data ends one sooner)."""
    return max(1, math.ceil((cfg["duration"] - 1e-9) * cfg["simulation_frequency"] / ticks_per_decision(cfg)))


def turning_radius(cfg: Mapping[str, Any], wheelbase: float = 5.0) -> float:
    """R0: the highway-env bicycle's minimum turning radius at ``steering_max``.

    The bicycle turns with psi' = v sin(beta) / (L/2), beta = atan(tan(delta)/2), so
    R = (L/2) / sin(beta).
    """
    if cfg["action"]["turning_radius"] is not None:
        return float(cfg["action"]["turning_radius"])
    beta = math.atan(0.5 * math.tan(cfg["action"]["steering_max"]))
    return (wheelbase / 2.0) / math.sin(beta)
