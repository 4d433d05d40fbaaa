"""The methods of the paper's comparison (§IV.C) and how each meets the environment.

One table says, for every method, which agent family trains it, which action mode of the env it
drives and whether it sees the vector reward ``[R_safe, R_gen]`` or the scalar ``R_base``.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, Mapping


@dataclasses.dataclass(frozen=True)
class MethodSpec:
    name: str  # CLI name
    label: str  # the paper's name (tables)
    family: str  # "hpamoec" (our agent), "sb3" (Stable-Baselines3), "rule" (no learning)
    action_type: str  # env action mode
    vector_reward: bool  # the agent sees [R_safe, R_gen] (else R_base)
    group: str  # "comparison", "ablation" or "reference" (which paper table)


METHODS: dict[str, MethodSpec] = {
    m.name: m
    for m in (
        MethodSpec("hpa-moec", "HPA-MoEC", "hpamoec", "hybrid", True, "comparison"),
        MethodSpec("hpa-mo", "HPA-Mo", "hpamoec", "hybrid", True, "ablation"),
        MethodSpec("hpa", "HPA", "hpamoec", "hybrid", True, "ablation"),  # the agent scalarises (N = 1)
        MethodSpec("da-mo", "DA-Mo", "hpamoec", "discrete-acc", True, "ablation"),
        MethodSpec("hpa-moec-no-eu", "w/o EU-E", "hpamoec", "hybrid", True, "ablation"),
        MethodSpec("dqn", "DQN", "sb3", "meta", False, "comparison"),
        MethodSpec("sac-c", "SAC-C", "sb3", "continuous", False, "comparison"),
        MethodSpec("sac-h", "SAC-H", "sb3", "box-hybrid", False, "comparison"),
        MethodSpec("ppo-h", "PPO-H", "sb3", "box-hybrid", False, "comparison"),
        MethodSpec("rule", "Rule-based (IDM+MOBIL)", "rule", "hybrid", False, "reference"),
    )
}


def method_spec(name: str) -> MethodSpec:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; expected one of {sorted(METHODS)}") from None


# Action settings a method brings under the user's config (a user's key wins): SAC-C decides at the
# simulation frequency, as the authors' code runs its continuous baseline (docs/paper-notes.md).
METHOD_ACTION_DEFAULTS: dict[str, dict[str, Any]] = {"sac-c": {"decide_every_tick": True}}


def env_config_for(method: str, env_config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The env config a method trains and is evaluated on: the user's config with its action mode
    (and the method's action defaults, :data:`METHOD_ACTION_DEFAULTS`, under the user's keys).

    Setting a different ``action.type`` than the method's is refused (it would not be the method).
    """
    spec = method_spec(method)
    cfg = copy.deepcopy(dict(env_config or {}))
    action = {**METHOD_ACTION_DEFAULTS.get(method, {}), **dict(cfg.get("action", {}))}
    if "type" in action and action["type"] != spec.action_type:
        raise ValueError(
            f"method {method!r} drives the {spec.action_type!r} action mode; config sets action.type={action['type']!r}"
        )
    action["type"] = spec.action_type
    cfg["action"] = action
    return cfg
