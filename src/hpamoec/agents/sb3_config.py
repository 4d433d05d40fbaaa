"""The Stable-Baselines3 baselines' settings (paper §IV.C.1): one frozen config per algorithm
(every value with its documented reason), the method defaults, presets and training recipes.
The agent that trains them is agents/baselines.py's ``SB3Agent``; this module loads neither torch
nor SB3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from hpamoec.utils.config import check_ranges, check_types, config_from_mapping, doc, replace_checked


@dataclass(frozen=True)
class SB3Config:
    """Settings every baseline shares (paper §IV.C.1: 'all methods use the same network
    architecture, learning rate, and other key hyperparameters')."""

    variant: str = doc("Method name (dqn, sac-c, sac-h, ppo-h); selects the SB3 algorithm.", "sac-h")
    recipe: str = doc("Training recipe the run started from ('paper' or 'authors', SB3_RECIPES; docs/baselines.md); "
                      "informational.", "paper")
    gamma: float = doc("Discount factor (paper table: 0.9, shared by all methods).", 0.9)
    learning_rate: float = doc(
        "Adam step size of every network (SB3 uses one rate per algorithm; the paper's actor step "
        "size beta = 0.001; its critic alpha = 0.01 is not used: one rate must serve actor and critic).",
        1e-3,
    )
    lr_schedule: str = doc(
        "'constant', or 'linear': the step size falls linearly to lr_end_factor of it over the run (SB3 schedule "
        "of progress; the authors' recipe, as HPAMoECConfig.lr_schedule).", "constant")
    lr_end_factor: float = doc("Final multiplier of the 'linear' schedule, in (0, 1] (authors' code: 0.25).", 0.25)
    hidden_sizes: tuple[int, ...] = doc("Hidden layers of every network, actor and critic (paper table: 3 x 256).",
                                        (256, 256, 256))
    activation: str = doc("Hidden activation, 'tanh', 'relu' or 'leaky_relu' (paper table: Tanh; authors' code: "
                          "leaky_relu).", "tanh")
    batch_size: int = doc("Minibatch size of a gradient step (paper table: 256).", 256)
    total_timesteps: int = doc("Training transitions for a full run, over all roads (paper table: T = 200,000).",
                               200_000)
    seed: int = doc("Seed of the networks, SB3's sampling and the env resets.", 0)
    device: str = doc("'auto' (CUDA when present), 'cpu' or 'cuda[:i]'.", "auto")
    log_interval: int = doc("Transitions between progress.csv / TensorBoard rows.", 1000)
    checkpoint_every: int = doc("Transitions between checkpoints (0 = only at the end of learn).", 10_000)
    save_step_checkpoints: bool = doc("Also keep checkpoints/step_XXXXXXXX.pt (model only, no replay buffer).", True)

    # documented valid ranges (utils/config.py check_ranges; stated by field_docs and the shared flags' help)
    RANGES: ClassVar[dict[str, str]] = {
        "gamma": "[0, 1]", "learning_rate": "(0, 1]", "hidden_sizes": "[1, 8192]", "batch_size": "[1, 1048576]",
        "total_timesteps": "[1, 1e12]", "seed": "[0, 4294967295]", "log_interval": "[1, 1e12]",
        "checkpoint_every": "[0, 1e12]", "lr_end_factor": "(0, 1]",
    }

    def variant_fields(self) -> dict[str, Any]:
        """No field defines the method: the algorithm and action mode are the variant itself."""
        return {}

    def unread_fields(self) -> dict[str, str]:
        """The fields the agent never reads under this config, each with the setting that reads it."""
        return {"lr_end_factor": "lr_schedule='linear'"} if self.lr_schedule != "linear" else {}

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> None:
            raise ValueError(f"{type(self).__name__}.{name} = {getattr(self, name)!r}: expected {expected}")

        check_types(self)
        check_ranges(self)
        if self.variant not in SB3_ALGOS:
            bad("variant", f"one of {sorted(SB3_ALGOS)}")
        if not self.hidden_sizes or len(self.hidden_sizes) > 16:
            bad("hidden_sizes", "1 to 16 layer sizes")
        if self.activation not in ("tanh", "relu", "leaky_relu"):
            bad("activation", "'tanh', 'relu' or 'leaky_relu'")
        if self.lr_schedule not in ("constant", "linear"):
            bad("lr_schedule", "'constant' or 'linear'")
        if self.recipe not in SB3_RECIPES:
            bad("recipe", f"one of {sorted(SB3_RECIPES)}")


@dataclass(frozen=True)
class OffPolicyConfig(SB3Config):
    """Replay settings shared by DQN and SAC (paper table values where it gives one)."""

    buffer_size: int = doc("Replay buffer capacity in transitions (paper table: 40,000).", 40_000)
    learning_starts: int = doc(
        "Transitions collected with uniform random actions before the first update (as HPA-MoEC: one batch).", 256
    )
    tau: float = doc("Soft-update parameter of the target networks (paper table: 0.005).", 0.005)
    train_freq: int = doc("Vector steps between training phases (1: train after every step, as HPA-MoEC).", 1)
    gradient_steps: int = doc(
        "Gradient steps per training phase; -1 = one per collected transition (B per vector step over B "
        "roads: the same update-to-data ratio as one road, and as HPA-MoEC's updates_per_step = 1).",
        -1,
    )

    RANGES: ClassVar[dict[str, str]] = {
        "buffer_size": "[1, 1e12]", "learning_starts": "[0, 1e12]", "tau": "(0, 1]", "train_freq": "[1, 1e6]",
        "gradient_steps": "[-1, 1e6]",
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.buffer_size < self.batch_size:
            raise ValueError(f"{type(self).__name__}.buffer_size = {self.buffer_size}: expected >= batch_size "
                             f"({self.batch_size})")
        if self.gradient_steps == 0:
            raise ValueError(f"{type(self).__name__}.gradient_steps = 0: expected -1 (one per transition) or >= 1")


@dataclass(frozen=True)
class DQNConfig(OffPolicyConfig):
    """DQN on meta actions with epsilon-greedy exploration (paper §IV.C.1)."""

    variant: str = doc("Method name.", "dqn")
    target_update_interval: int = doc(
        "Transitions between target updates; 1 with tau = 0.005 gives the paper's soft update every step "
        "(SB3's default hard copy every 10,000 steps would be a different key hyper-parameter).",
        1,
    )
    exploration_fraction: float = doc(
        "Share of the run over which epsilon decays linearly (method-specific; 0.2: greedy enough by the "
        "paper's convergence at ~1,400 of ~2,000 episodes, yet ~40k random-ish transitions first).",
        0.2,
    )
    exploration_initial_eps: float = doc("Epsilon at the start (uniform random actions).", 1.0)
    exploration_final_eps: float = doc("Epsilon after the decay (SB3's default 0.05).", 0.05)
    max_grad_norm: float = doc("Gradient-norm clip of the Q-network update (SB3's default 10).", 10.0)

    RANGES: ClassVar[dict[str, str]] = {
        "target_update_interval": "[1, 1e12]", "exploration_fraction": "(0, 1]", "exploration_initial_eps": "[0, 1]",
        "exploration_final_eps": "[0, 1]", "max_grad_norm": "(0, inf)",
    }

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.exploration_final_eps > self.exploration_initial_eps:
            raise ValueError(f"DQNConfig.exploration_final_eps = {self.exploration_final_eps!r}: expected <= "
                             f"exploration_initial_eps ({self.exploration_initial_eps!r})")


@dataclass(frozen=True)
class SACConfig(OffPolicyConfig):
    """SAC on continuous (SAC-C) or box-hybrid (SAC-H) actions (paper §IV.C.1)."""

    variant: str = doc("Method name (sac-c or sac-h).", "sac-h")
    ent_coef: str = doc(
        "Entropy coefficient: 'auto' (learned toward target_entropy, SB3's 'auto_0.1' style allowed) or a number.",
        "auto",
    )
    target_entropy: str = doc("Target entropy of the automatic coefficient: 'auto' = -dim(A) (SAC paper).", "auto")
    action_noise_std: float = doc(
        "Std of the Gaussian noise added to every exploratory action in normalised [-1, 1] units "
        "(paper: SAC-C 'addition of Gaussian noise to the actions': 0.1; SAC-H: 0, the paper names none).",
        0.0,
    )

    RANGES: ClassVar[dict[str, str]] = {"action_noise_std": "[0, 10]"}

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.variant not in ("sac-c", "sac-h"):
            raise ValueError(f"SACConfig.variant = {self.variant!r}: expected 'sac-c' or 'sac-h'")
        parse_ent_coef(self.ent_coef, "ent_coef")
        parse_ent_coef(self.target_entropy, "target_entropy")


def parse_ent_coef(value: str, name: str) -> str | float:
    """'auto', 'auto_<init>' (init > 0) or a finite number; ValueError naming the field otherwise."""
    v = str(value)
    try:
        number = float(v[5:] if v.startswith("auto_") else v) if v != "auto" else 1.0
    except ValueError:
        number = math.nan
    if not math.isfinite(number) or (v.startswith("auto_") and number <= 0):
        raise ValueError(f"SACConfig.{name} = {value!r}: expected 'auto', 'auto_<init>' (init > 0) or a finite number")
    return v if v.startswith("auto") else number


@dataclass(frozen=True)
class PPOConfig(SB3Config):
    """PPO on box-hybrid actions (PPO-H, paper §IV.C.1); SB3's defaults except as noted."""

    variant: str = doc("Method name.", "ppo-h")
    rollout_steps: int = doc(
        "Transitions per rollout over all roads (n_steps = this / B per road; SB3's default 2048).", 2048
    )
    n_epochs: int = doc("Passes over each rollout (SB3's default 10).", 10)
    gae_lambda: float = doc("GAE lambda (SB3's default 0.95).", 0.95)
    clip_range: float = doc("PPO ratio clip (SB3's default 0.2).", 0.2)
    ent_coef: float = doc("Entropy bonus weight (SB3's default 0; the Gaussian policy explores by itself).", 0.0)
    vf_coef: float = doc("Value-loss weight (SB3's default 0.5).", 0.5)
    max_grad_norm: float = doc("Gradient-norm clip (SB3's default 0.5).", 0.5)

    RANGES: ClassVar[dict[str, str]] = {
        "rollout_steps": "[2, 1e9]", "n_epochs": "[1, 1000]", "gae_lambda": "[0, 1]", "clip_range": "(0, inf)",
        "ent_coef": "[0, inf)", "vf_coef": "[0, inf)", "max_grad_norm": "(0, inf)",
    }


SB3_ALGOS: dict[str, str] = {"dqn": "DQN", "sac-c": "SAC", "sac-h": "SAC", "ppo-h": "PPO"}
_CONFIG_CLASSES: dict[str, type] = {"dqn": DQNConfig, "sac-c": SACConfig, "sac-h": SACConfig, "ppo-h": PPOConfig}

# Method-specific values over each config's defaults.
METHOD_DEFAULTS: dict[str, dict[str, Any]] = {
    "dqn": {},
    "sac-c": {"variant": "sac-c", "action_noise_std": 0.1},
    "sac-h": {"variant": "sac-h"},
    "ppo-h": {},
}

# Presets: "paper" = the shared settings above; "cpu" = small networks for quick runs and tests.
# The training recipes (docs/baselines.md, "Recipes"): the paper says every method shares the
# networks and the step size, so the authors' recipe brings its step size, schedule and activation
# to the baselines too (their initialisation stays SB3's: each algorithm's own).
SB3_RECIPES: dict[str, dict[str, Any]] = {
    "paper": {},
    "authors": {"recipe": "authors", "learning_rate": 1e-4, "lr_schedule": "linear", "lr_end_factor": 0.25,
                "activation": "leaky_relu"},
}


SB3_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "cpu": {
        "hidden_sizes": (64, 64),
        "batch_size": 64,
        "total_timesteps": 20_000,
        "log_interval": 500,
        "checkpoint_every": 5_000,
    },
}
_PRESET_EXTRA: dict[str, dict[str, dict[str, Any]]] = {  # preset values that only some configs have
    "cpu": {"off": {"buffer_size": 20_000, "learning_starts": 64}, "ppo": {"rollout_steps": 512}},
}


def sb3_config_class(method: str) -> type:
    try:
        return _CONFIG_CLASSES[method]
    except KeyError:
        raise ValueError(f"unknown SB3 baseline {method!r}; expected one of {sorted(_CONFIG_CLASSES)}") from None


def make_sb3_config(method: str, preset: str = "paper", overrides: dict[str, Any] | None = None) -> SB3Config:
    """The config of a baseline under a preset, then ``overrides`` (ValueError on unknown keys)."""
    cls = sb3_config_class(method)
    if preset not in SB3_PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(SB3_PRESETS)}")
    values = dict(SB3_PRESETS[preset])
    kind = "ppo" if cls is PPOConfig else "off"
    values.update(_PRESET_EXTRA.get(preset, {}).get(kind, {}))
    values.update(METHOD_DEFAULTS[method])
    values["variant"] = method
    cfg = replace_checked(cls(), values)
    return replace_checked(cfg, dict(overrides or {}))


def sb3_config_from_dict(d: dict[str, Any]) -> SB3Config:
    if not isinstance(d, Mapping):
        raise ValueError(f"an SB3 config must be a dict, got {type(d).__name__}")
    variant = d.get("variant", "")
    if not isinstance(variant, str):
        raise ValueError(f"SB3Config.variant = {variant!r}: expected one of {sorted(SB3_ALGOS)}")
    return config_from_mapping(sb3_config_class(variant), d)
