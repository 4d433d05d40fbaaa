"""The table of methods (paper §IV.C): one :class:`MethodSpec` per method, owning everything a
method is made of (docs/architecture.md, "How to add a method").

A spec says which agent class trains the method, which action mode of the env it drives and
whether it sees the vector reward ``[R_safe, R_gen]`` or the scalar ``R_base`` (the paper tables a
method appears in are the report's ``GROUPS``). The agent class (imported lazily:
Stable-Baselines3 is an optional extra) supplies the rest through five class-level members that
every agent class offers:

- ``PRESETS``: the preset names it accepts;
- ``RECIPES``: training recipe name -> the config fields it sets (docs/paper-notes.md, "Training
  recipes"); every class has ``paper`` (no change) and ``authors``;
- ``config_class(method)``: its frozen config dataclass (for ``--set`` help and validation);
- ``make_config(method, preset, overrides)``: the resolved config;
- ``load(path, env=None, device=None, run_dir=None)``: restore from a checkpoint;

and its constructor ``Agent(env, config, run_dir=...)``. ``MethodSpec.build`` and
``MethodSpec.load`` go through them, so no caller dispatches on the family. What the experiments
read from an agent once it exists is :class:`Agent`.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
from typing import Any, Mapping, Protocol, runtime_checkable


class MethodConfig(Protocol):
    """What every method's frozen config dataclass declares (HPAMoECConfig, the SB3 configs,
    RuleConfig): ``variant``, the method's name; ``seed``; ``unread_fields()``, the fields its agent
    never reads under the config's other settings, each with the setting that reads it;
    ``variant_fields()``, the fields whose values define the method (HPA-Mo: one critic, random
    exploration). train and sweep say so of a ``--set`` of either kind (:func:`override_note`)."""

    variant: str
    seed: int

    def unread_fields(self) -> dict[str, str]: ...

    def variant_fields(self) -> dict[str, Any]: ...


def override_note(method: str, config: MethodConfig, keys: Any) -> str | None:
    """One note for the ``keys`` given (--set) that ``config``'s agent never reads, or that turn the
    method into another one (a defining field set to another value); None when there are none."""
    unread, defining = config.unread_fields(), config.variant_fields()
    parts = []
    hit = [k for k in keys if k in unread]
    if hit:
        parts.append(f"{method} never reads {', '.join(f'{k} (read only with {unread[k]})' for k in hit)} under this "
                     f"config; config.json still records the value")
    changed = [k for k in keys if k in defining and getattr(config, k) != defining[k]]
    if changed:
        parts.append(f"{', '.join(f'{k}={getattr(config, k)!r}' for k in changed)} changes what defines {method} "
                     f"({', '.join(f'{k}={defining[k]!r}' for k in changed)}, agents/config.py VARIANTS): the run "
                     f"is not the paper's {method}")
    return f"note: {'; '.join(parts)}" if parts else None


@runtime_checkable
class Agent(Protocol):
    """The instance side of every method's agent, as train, evaluate, sweep, front and render read it.

    ``config``: its frozen config dataclass, whose ``variant`` is the method's name; ``env``: the
    (vector) env it acts on, None when loaded without one; ``num_timesteps``: the transitions it
    has trained on (0 for the rule driver); ``predict(obs, deterministic=True)``: the env's action
    for a batch of observations. HPAMoEC, SB3Agent and RuleBasedDriver implement it
    (tests/agents/test_methods.py checks each).
    """

    config: MethodConfig
    env: Any
    num_timesteps: int

    def predict(self, obs: Any, deterministic: bool = True) -> Any: ...


@dataclasses.dataclass(frozen=True)
class MethodSpec:
    name: str  # CLI name (also the ``variant`` field of its config)
    label: str  # the paper's name (tables)
    family: str  # "hpamoec" (our agent), "sb3" (Stable-Baselines3), "rule" (no learning): informational
    action_type: str  # env action mode
    vector_reward: bool  # the agent sees [R_safe, R_gen] (else R_base)
    agent: str  # "module:Class" of the agent class
    learns: bool = True  # False: nothing to train (one deterministic run per sweep)
    # Action settings the method brings under the user's env config (a user's key wins), e.g. SAC-C
    # decides at the simulation frequency as the authors' continuous baseline does (docs/paper-notes.md).
    action_defaults: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def agent_class(self) -> type:
        module, name = self.agent.split(":")
        return getattr(importlib.import_module(module), name)

    @property
    def presets(self) -> tuple[str, ...]:
        return tuple(self.agent_class.PRESETS)

    @property
    def recipes(self) -> tuple[str, ...]:
        return tuple(self.agent_class.RECIPES)

    def recipe_overrides(self, recipe: str = "paper") -> dict[str, Any]:
        """The config fields the training ``recipe`` sets for this method (a user's --set wins)."""
        if recipe not in self.agent_class.RECIPES:
            raise ValueError(f"unknown recipe {recipe!r}; expected one of {sorted(self.agent_class.RECIPES)}")
        return dict(self.agent_class.RECIPES[recipe])

    @property
    def config_class(self) -> type:
        return self.agent_class.config_class(self.name)

    def make_config(self, preset: str = "paper", overrides: Mapping[str, Any] | None = None) -> Any:
        """The resolved config under ``preset`` with ``overrides`` (strings are coerced to the field
        types; ValueError names an unknown key or preset)."""
        if preset not in self.presets:
            raise ValueError(f"unknown preset {preset!r} for method {self.name!r}; expected one of {list(self.presets)}")
        return self.agent_class.make_config(self.name, preset, dict(overrides or {}))

    def build(self, env: Any, cfg: Any = None, run_dir: Any = None) -> Any:
        """A new agent on ``env`` (a HighwayVectorEnv built with :meth:`env_config`)."""
        cfg = cfg if cfg is not None else self.make_config()
        if getattr(cfg, "variant", self.name) != self.name:
            raise ValueError(f"config is for {cfg.variant!r}, not {self.name!r}")
        return self.agent_class(env, cfg, run_dir=run_dir)

    def load(self, checkpoint: Any, env: Any = None, device: str | None = None, run_dir: Any = None) -> Any:
        """The agent stored in ``checkpoint`` (a file); see the agent class's ``load``."""
        return self.agent_class.load(checkpoint, env=env, device=device, run_dir=run_dir)

    def env_config(self, env_config: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The env config this method trains and is evaluated on: the user's with its action mode.

        Setting a different ``action.type`` than the method's is refused (it would not be the method).
        """
        cfg = copy.deepcopy(dict(env_config or {}))
        action = {**self.action_defaults, **dict(cfg.get("action", {}))}
        if "type" in action and action["type"] != self.action_type:
            raise ValueError(f"method {self.name!r} drives the {self.action_type!r} action mode; config sets "
                             f"action.type={action['type']!r}")
        action["type"] = self.action_type
        cfg["action"] = action
        return cfg

    def resolve(self, preset: str = "paper", overrides: Mapping[str, Any] | None = None,
                env_overrides: Mapping[str, Any] | None = None, recipe: str = "paper") -> tuple[Any, dict[str, Any]]:
        """The agent config and the resolved env config of one run, with one omega, under the
        training ``recipe`` (its fields first, then ``overrides``).

        The agent's ``omega`` and the env's ``reward.weights`` (its metrics' R_base and the SB3
        scalarisation) are one setting: giving one sets the other; giving both with different
        values is refused.
        """
        from hpamoec.agents.spaces import check_one_omega
        from hpamoec.envs.config import resolve_config

        over, env_over = {**self.recipe_overrides(recipe), **dict(overrides or {})}, copy.deepcopy(dict(env_overrides or {}))
        has_omega = "omega" in {f.name for f in dataclasses.fields(self.config_class)}
        reward = env_over.get("reward")
        weights = reward.get("weights") if isinstance(reward, dict) else None
        if has_omega and weights is not None:  # the env's rule checks them (envs/config.py)
            weights = resolve_config(self.env_config(env_over))["reward"]["weights"]
        if has_omega and "omega" in over:
            omega = self.make_config(preset, {"omega": over["omega"]}).omega
            if weights is not None:
                check_one_omega(omega, weights, f"--set omega={over['omega']} and --env-set "
                                                f"reward.weights={list(reward['weights'])} disagree")
            env_over.setdefault("reward", {})["weights"] = list(omega)
        elif has_omega and weights is not None:
            over["omega"] = weights
        agent_cfg = self.make_config(preset, over)
        env_cfg = resolve_config(self.env_config(env_over))
        if has_omega:
            check_one_omega(agent_cfg.omega, env_cfg["reward"]["weights"])
        return agent_cfg, env_cfg


_HPA = "hpamoec.agents.hpamoec:HPAMoEC"
_SB3 = "hpamoec.agents.baselines:SB3Agent"
_RULE = "hpamoec.agents.rule_based:RuleBasedDriver"

METHODS: dict[str, MethodSpec] = {
    m.name: m
    for m in (
        MethodSpec("hpa-moec", "HPA-MoEC", "hpamoec", "hybrid", True, _HPA),
        MethodSpec("hpa-mo", "HPA-Mo", "hpamoec", "hybrid", True, _HPA),
        MethodSpec("hpa", "HPA", "hpamoec", "hybrid", True, _HPA),  # the agent scalarises (N = 1)
        MethodSpec("da-mo", "DA-Mo", "hpamoec", "discrete-acc", True, _HPA),
        MethodSpec("hpa-moec-no-eu", "w/o EU-E", "hpamoec", "hybrid", True, _HPA),
        MethodSpec("dqn", "DQN", "sb3", "meta", False, _SB3),
        MethodSpec("sac-c", "SAC-C", "sb3", "continuous", False, _SB3,
                   action_defaults={"decide_every_tick": True}),
        MethodSpec("sac-h", "SAC-H", "sb3", "box-hybrid", False, _SB3),
        MethodSpec("ppo-h", "PPO-H", "sb3", "box-hybrid", False, _SB3),
        MethodSpec("rule", "Rule-based (IDM+MOBIL)", "rule", "hybrid", False, _RULE, learns=False),
        # the rule driver's rules on the 42-number state alone: the hybrid interface's ceiling (docs/baselines.md)
        MethodSpec("rule-hybrid", "Rule-based, from the state (hybrid)", "rule", "hybrid", False,
                   "hpamoec.agents.rule_hybrid:ObservedRuleDriver", learns=False),
    )
}


def method_spec(name: str) -> MethodSpec:
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; expected one of {sorted(METHODS)}") from None


def env_config_for(method: str, env_config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """:meth:`MethodSpec.env_config` of ``method``."""
    return method_spec(method).env_config(env_config)
