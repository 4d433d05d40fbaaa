"""HPA-MoEC configuration: one frozen dataclass, named variants (the paper's ablations) and presets.

Every field cites the paper where the paper gives a value (Table ``Hyperparameters``, §III, §IV.C.2);
fields the paper is silent on say so ("paper: silent") and docs/agent.md explains the choice.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Mapping

from hpamoec.utils.config import check_ranges, check_types, config_from_mapping, doc, replace_checked

Exploration = Literal["uncertainty", "random", "authors-gate"]
TestOption = Literal["greedy", "least-uncertain"]
Guard = Literal["none", "mobil"]
Warmup = Literal["random", "rule-hybrid"]
Schedule = Literal["exponential", "linear"]
AdamImpl = Literal["foreach", "fused", "single"]
LRSchedule = Literal["constant", "linear"]
Compile = Literal["auto", "on", "off"]
Activation = Literal["tanh", "relu", "leaky_relu"]
Init = Literal["torch", "uniform"]


@dataclass(frozen=True)
class HPAMoECConfig:
    """All settings of the HPA-MoEC agent and its ablations (defaults = the paper's table)."""

    # --- method structure (§III.A, §IV.C.2) ---
    variant: str = doc("Variant name (hpa-moec, hpa-mo, hpa, da-mo, hpa-moec-no-eu); informational.", "hpa-moec")
    recipe: str = doc("Training recipe the run started from ('paper' table or the 'authors' code, RECIPES; "
                      "docs/paper-notes.md 'Training recipes'); informational.", "paper")
    num_critics: int = doc("M, critics per ensemble-critic (paper table: 6).", 6)
    omega: tuple[float, ...] = doc(
        "Attribute weights omega_i, one per reward component, sum 1 (paper table: 0.4 R_safe, 0.6 R_gen).", (0.4, 0.6)
    )
    scalarize: bool = doc(
        "Scalarise the env's reward with omega and learn one objective, N = 1 (the HPA ablation).", False
    )
    exploration: Exploration = doc(
        "'uncertainty' (Eqs. A^-, a_o_select, o_select), 'random' (epsilon-greedy + Gaussian, the ablations) or "
        "'authors-gate' (the authors' code, docs/paper-notes.md 'Training recipes' R7: with probability epsilon "
        "the most uncertain option if gate_threshold is reached, else a random one; otherwise greedy; Gaussian "
        "parameter noise; the epsilon_* and noise_std_* schedules; not the paper's rule).",
        "uncertainty",
    )
    test_option: TestOption = doc(
        "Option of the deterministic policy (validation, evaluation): 'greedy' argmax_o Q_all (paper) or "
        "'least-uncertain' (the authors' test rule, docs/paper-notes.md 'Training recipes' R8: "
        "argmin_o sigma^2_e(s, o, mu(s)_o) where mean_o sigma^2_e, no tanh, exceeds test_threshold, else greedy).",
        "greedy",
    )
    # --- extensions beyond the paper (docs/agent.md, "Extensions beyond the paper"; off by default) ---
    exploration_guard: Guard = doc(
        "'mobil': a lane-change option drawn by exploration (warm-up, epsilon or the uncertainty branch) that MOBIL's "
        "safety criterion refuses on the 42-number state (the new follower would brake harder than 2 m/s^2, or the "
        "lane is off the road) becomes LK; greedy options and every evaluation are untouched. 'none': the paper.",
        "none",
    )
    warmup: Warmup = doc(
        "Who acts for the first learning_starts transitions: 'random' (uniform options and parameters, the paper) or "
        "'rule-hybrid' (the scripted hybrid driver from the state, docs/baselines.md; the options it does not "
        "choose keep uniform random parameters), which seeds the replay buffer with the rule driver's transitions.",
        "random",
    )
    # --- learning (Table Hyperparameters, Algorithm 1) ---
    gamma: float = doc("Discount factor gamma (paper table: 0.9).", 0.9)
    critic_lr: float = doc("alpha, Adam step size of the critics (paper table: 0.01).", 0.01)
    actor_lr: float = doc("beta, Adam step size of the actor (paper table: 0.001).", 0.001)
    lr_schedule: LRSchedule = doc(
        "Step-size schedule of alpha and beta: 'constant' (paper: silent) or 'linear' (torch's LinearLR from 1 to "
        "lr_end_factor over the run's updates, stepped every update; the authors' code, docs/paper-notes.md).",
        "constant",
    )
    lr_end_factor: float = doc("Final multiplier of the 'linear' step-size schedule, in (0, 1] (authors' code: 0.25).", 0.25)
    loss_weights: tuple[float, ...] = doc(
        "lambda for [L_ij, L_i, L_all, L_conv] (paper table: [0.5, 0.2, 0.2, 0.1]).", (0.5, 0.2, 0.2, 0.1)
    )
    tau: float = doc("Soft-update parameter tau of all target networks (paper table: 0.005).", 0.005)
    hidden_sizes: tuple[int, ...] = doc("Hidden layer sizes of critics and actor (paper table: 3 x 256).", (256, 256, 256))
    activation: Activation = doc(
        "Hidden activation of critics and actor: 'tanh', 'relu' or 'leaky_relu' (slope 0.01) (paper table: Tanh; "
        "authors' code: leaky_relu).", "tanh")
    init: Init = doc(
        "Weight initialisation: 'torch' (nn.Linear's U(+-1/sqrt(fan_in)), paper: silent) or 'uniform' (weights "
        "U(-init_scale, init_scale), biases 0; the authors' code).", "torch")
    init_scale: float = doc("Bound of the 'uniform' initialisation, > 0 (authors' code: 0.1).", 0.1)
    buffer_size: int = doc("Replay buffer capacity D in transitions (paper table: 40,000).", 40_000)
    batch_size: int = doc("Sampled batch size (paper table: 256).", 256)
    learning_starts: int = doc(
        "Transitions gathered with uniform random actions before the first update "
        "(paper: 'once the minimum sample size required for training is gathered'; here one batch).",
        256,
    )
    updates_per_step: float = doc(
        "Gradient updates per collected transition (per road-step; a vector step over B roads does B times this; "
        "paper: 1 with B = 1).",
        1.0,
    )
    max_grad_norm: float = doc("Clip the gradient norm of each update (0 = off; paper: silent, off).", 0.0)
    # --- uncertainty-oriented exploration (§III.C) ---
    num_candidates: int = doc("K, candidate parameters per option in A^- (paper table: 10).", 10)
    varsigma_start: float = doc("Exploration weight varsigma at the start (paper table: 1).", 1.0)
    varsigma_end: float = doc("Exploration weight varsigma at the end of the decay (paper table: 0.001).", 0.001)
    schedule: Schedule = doc(
        "Shape of every decay (varsigma, epsilon, noise): 'exponential' (geometric) or 'linear' (paper: silent).",
        "exponential",
    )
    decay_fraction: float = doc("Share of the training steps over which the decays run, then constant (paper: silent).", 1.0)
    schedule_timesteps: int = doc(
        "Steps the decays refer to; 0 = the total_timesteps given to learn() (paper table: T = 200,000).", 0
    )
    sigma_threshold: float = doc(
        "sigma^2_e,th of Eq. o_select: uncertainty branch while varsigma * sigma^2_e(s) exceeds it, in squared "
        "units of the normalised value scale (paper: silent; authors' code 0.1; chosen 0.01 from one seed's "
        "training-time logs, docs/agent.md 'Exploration scale').",
        0.01,
    )
    normalize_gradient: bool = doc(
        "Normalise G per option to unit length before building A^- (decision, docs/paper-notes.md; False = the literal Eq. A^-).", True
    )
    softmax_temperature: float = doc(
        "Temperature T of the softmax of Eq. epsilon over sigma^2_e(s, o, a_o), same units as sigma^2_th (paper: "
        "'similar to the Softmax function', i.e. T = 1; authors' code: argmax; chosen 0.05, docs/agent.md "
        "'Exploration scale').",
        0.05,
    )
    # --- random exploration of the ablations (HPA-Mo, HPA, DA-Mo, w/o EU-E) ---
    epsilon_start: float = doc("Epsilon-greedy option probability at the start (paper: silent).", 1.0)
    epsilon_end: float = doc("Epsilon at the end of the decay (paper: silent).", 0.05)
    noise_std_start: float = doc("Gaussian parameter-noise std in normalised [-1, 1] units at the start (paper: silent).", 0.5)
    noise_std_end: float = doc("Gaussian parameter-noise std at the end of the decay (paper: silent).", 0.05)
    # --- the authors' exploration items (docs/paper-notes.md 'Training recipes' R7, R8; not the paper's) ---
    gate_threshold: float = doc(
        "exploration='authors-gate': inside the epsilon draw, the most uncertain option when mean_o "
        "tanh(sigma^2_e(s, o, mu(s)_o)) >= it, else a random option (authors' code 0.1).", 0.1
    )
    test_threshold: float = doc(
        "test_option='least-uncertain': the least uncertain option when mean_o sigma^2_e(s, o, mu(s)_o) "
        "exceeds it, in squared units of the normalised value scale (authors' code 0.1).", 0.1
    )
    # --- run ---
    total_timesteps: int = doc("T, training transitions for a full run (paper table: 200,000).", 200_000)
    seed: int = doc("Seed of networks, replay sampling, exploration and env resets.", 0)
    device: str = doc("'auto' (CUDA when present), 'cpu' or 'cuda[:i]'.", "auto")
    log_interval: int = doc("Transitions between progress.csv / TensorBoard rows.", 1000)
    checkpoint_every: int = doc("Transitions between checkpoints (0 = only at the end of learn).", 10_000)
    save_step_checkpoints: bool = doc("Also keep checkpoints/step_XXXXXXXX.pt (networks only, no buffer).", True)
    adam: AdamImpl = doc(
        "Adam implementation: 'foreach' (multi-tensor), 'fused' or 'single' (per tensor); same maths, "
        "speed only (docs/performance.md).", "fused"
    )
    compile: Compile = doc(
        "torch.compile the whole training step (agents/step.py) of the agent or population: 'on', 'off', or "
        "'auto' = on for runs of >= 50,000 updates (the first update compiles, about a minute on a CPU, once per "
        "process; docs/performance.md). Same maths to float32 rounding.", "auto"
    )
    check_finite: bool = doc("Raise FloatingPointError on a non-finite loss (costs one device sync per update).", True)

    # documented valid ranges (utils/config.py check_ranges; stated by field_docs and the shared flags' help);
    # an Adam step size moves each weight by about lr per update: above 1 it overshoots any weight of
    # these networks (initialised within +-1) at the first update (the paper: 0.01 and 0.001)
    RANGES: ClassVar[dict[str, str]] = {
        "num_critics": "[1, 100]", "omega": "[0, 1]", "gamma": "[0, 1]", "critic_lr": "(0, 1]", "actor_lr": "(0, 1]",
        "loss_weights": "[0, 1000]", "tau": "(0, 1]", "hidden_sizes": "[1, 8192]", "buffer_size": "[1, 1e12]",
        "batch_size": "[1, 1048576]", "learning_starts": "[0, 1e12]", "updates_per_step": "(0, 64]",
        "max_grad_norm": "[0, inf)", "num_candidates": "[1, 1000]", "varsigma_start": "[0, inf)",
        "varsigma_end": "[0, inf)", "decay_fraction": "(0, 1]", "schedule_timesteps": "[0, 1e12]",
        "sigma_threshold": "[0, inf)", "softmax_temperature": "(0, inf)", "epsilon_start": "[0, 1]",
        "epsilon_end": "[0, 1]", "noise_std_start": "[0, inf)", "noise_std_end": "[0, inf)",
        "total_timesteps": "[1, 1e12]", "seed": "[0, 4294967295]", "log_interval": "[1, 1e12]",
        "checkpoint_every": "[0, 1e12]", "lr_end_factor": "(0, 1]", "init_scale": "(0, 10]",
        "gate_threshold": "[0, 1]", "test_threshold": "[0, inf)",
    }

    def variant_fields(self) -> dict[str, Any]:
        """The fields whose values define this config's method (VARIANTS): HPA-Mo is the method with
        one critic and random exploration, so a --set of another value makes it another method."""
        return dict(VARIANTS.get(self.variant, {}))

    def unread_fields(self) -> dict[str, str]:
        """The fields the agent never reads under this config, each with the setting that reads it
        (a ``--set`` of one changes nothing; train and sweep say so)."""
        out: dict[str, str] = {}
        if self.exploration == "uncertainty":
            out |= dict.fromkeys(("epsilon_start", "epsilon_end", "noise_std_start", "noise_std_end"),
                                 "exploration='random' or 'authors-gate'")
        else:
            out |= dict.fromkeys(("num_candidates", "varsigma_start", "varsigma_end", "sigma_threshold",
                                  "softmax_temperature", "normalize_gradient"), "exploration='uncertainty'")
        if self.exploration != "authors-gate":
            out["gate_threshold"] = "exploration='authors-gate'"
        if self.test_option != "least-uncertain":
            out["test_threshold"] = "test_option='least-uncertain'"
        if self.init != "uniform":
            out["init_scale"] = "init='uniform'"
        if self.lr_schedule != "linear":
            out["lr_end_factor"] = "lr_schedule='linear'"
        return out

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> None:
            raise ValueError(f"HPAMoECConfig.{name} = {getattr(self, name)!r}: expected {expected}")

        if isinstance(self.compile, (bool, str)):  # configs saved before 'auto' stored a bool
            legacy = {True: "on", False: "off", "true": "on", "false": "off"}
            object.__setattr__(self, "compile", legacy.get(self.compile, self.compile))
        check_types(self)  # also refuses a Literal field's other values (exploration, test_option, ...)
        check_ranges(self)
        if abs(sum(self.omega) - 1.0) > 1e-6:
            bad("omega", "weights that sum to 1 (paper: sum_i omega_i = 1)")
        if len(self.loss_weights) != 4 or not sum(self.loss_weights) > 0:
            bad("loss_weights", "four weights >= 0 for [L_ij, L_i, L_all, L_conv], not all 0")
        if self.recipe not in RECIPES:
            bad("recipe", f"one of {sorted(RECIPES)}")
        if self.buffer_size < self.batch_size:
            bad("buffer_size", f"a capacity >= batch_size ({self.batch_size}); a smaller buffer never fills a batch")
        if self.schedule == "exponential":
            for a, b in (("varsigma_start", "varsigma_end"), ("epsilon_start", "epsilon_end"),
                         ("noise_std_start", "noise_std_end")):
                if getattr(self, a) <= 0 or getattr(self, b) <= 0:
                    bad(a if getattr(self, a) <= 0 else b, "a positive value (exponential schedule)")
        if not self.hidden_sizes or len(self.hidden_sizes) > 16:
            bad("hidden_sizes", "1 to 16 layer sizes")


# Named variants (§IV.C.2): only the fields that differ from HPA-MoEC.
VARIANTS: dict[str, dict[str, Any]] = {
    # The full method: N ensemble-critics of M critics, uncertainty-oriented exploration.
    "hpa-moec": {},
    # No uncertainty exploration, one critic per objective (M = 1), epsilon-greedy + Gaussian noise.
    "hpa-mo": {"num_critics": 1, "exploration": "random"},
    # HPA-Mo with one objective: the vector reward scalarised with omega (R_base), N = 1.
    "hpa": {"num_critics": 1, "exploration": "random", "scalarize": True},
    # HPA-Mo for the discrete-acc action mode (the mode is an env setting; same agent code).
    "da-mo": {"num_critics": 1, "exploration": "random"},
    # "w/o EU-E" (§V.D): full ensembles, uncertainty computed and logged, random exploration.
    "hpa-moec-no-eu": {"exploration": "random"},
}

# Presets: "paper" is the paper's table exactly; "cpu" is small (2 x 64 networks, batch 64) for quick
# runs and tests, with the paper's step sizes (Adam at 0.01 was stable on the test task; docs/agent.md).
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "cpu": {
        "hidden_sizes": (64, 64),
        "batch_size": 64,
        "buffer_size": 20_000,
        "total_timesteps": 20_000,
        "learning_starts": 256,
        "log_interval": 500,
        "checkpoint_every": 5_000,
    },
}


# Training recipes (docs/paper-notes.md, "Training recipes"): 'paper' is the paper's table; 'authors'
# is the core of the authors' public code (items 1-4 there: Adam 1e-4 for critics and actor, both
# decayed linearly to 0.25 of it over the run, leaky_relu hidden layers, U(-0.1, 0.1) weights and
# zero biases). The paper's stated gamma, M, omega and batch stay; the code's are --set options.
RECIPES: dict[str, dict[str, Any]] = {
    "paper": {},
    "authors": {"recipe": "authors", "critic_lr": 1e-4, "actor_lr": 1e-4, "lr_schedule": "linear",
                "lr_end_factor": 0.25, "activation": "leaky_relu", "init": "uniform", "init_scale": 0.1},
}


def make_config(
    variant: str = "hpa-moec", preset: str = "paper", overrides: Mapping[str, Any] | None = None
) -> HPAMoECConfig:
    """The config of a named variant under a named preset, then ``overrides`` (ValueError on unknown keys)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {sorted(VARIANTS)}")
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
    cfg = HPAMoECConfig()
    cfg = replace_checked(cfg, {**PRESETS[preset], **VARIANTS[variant], "variant": variant})
    return replace_checked(cfg, dict(overrides or {}))


def config_from_dict(d: Mapping[str, Any]) -> HPAMoECConfig:
    """Rebuild a config from ``dataclasses.asdict`` output (lists become tuples); ValueError for a
    non-dict, unknown keys or bad values."""
    return config_from_mapping(HPAMoECConfig, d)
