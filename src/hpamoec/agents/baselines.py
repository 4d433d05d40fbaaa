"""The paper's comparison baselines (§IV.C.1) through Stable-Baselines3: DQN, SAC-C, SAC-H, PPO-H.

The algorithms are SB3's own (nothing re-implemented); this module chooses their settings
(frozen configs below, one documented reason per value), connects them to the batched env
through :class:`hpamoec.envs.SB3VecEnv` (B roads, R_base = omega . [R_safe, R_gen]) and gives them
the same interface and run folder as :class:`hpamoec.agents.HPAMoEC`:

- ``SB3Agent(env, config, run_dir)``, ``learn(total_timesteps, callback=None, progress_bar=False)``
  (trains until ``num_timesteps`` reaches ``total_timesteps``, so a loaded checkpoint resumes),
  ``predict(obs, deterministic=True)``, ``save(path)``, ``SB3Agent.load(path, env=None)``;
- run folder (``hpamoec.utils.runlog``): config.json, progress.csv (SB3's ``train/...`` values,
  ``objective/...`` episode means), episodes.csv (one row per finished training episode with the
  env's metrics), tb/, checkpoints/latest.pt (full: SB3 model zip, replay buffer, RNGs, env
  snapshot; atomic) and checkpoints/step_XXXXXXXX.pt (model only).

========  ===========  ===================  ====================================================
method    SB3 class    env action mode      exploration
========  ===========  ===================  ====================================================
dqn       DQN          meta (Discrete(5))   epsilon-greedy, linearly decayed
sac-c     SAC          continuous (Box(2))  maximum entropy + Gaussian action noise
sac-h     SAC          box-hybrid (Box(3))  maximum entropy
ppo-h     PPO          box-hybrid (Box(3))  Gaussian policy (on-policy)
========  ===========  ===================  ====================================================
"""

from __future__ import annotations

import dataclasses
import io
import math
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

from hpamoec.utils.config import doc, replace_checked

CHECKPOINT_FORMAT = "hpamoec.agents.SB3Agent/1"


# ---------------------------------------------------------------------------------------------
# configs
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SB3Config:
    """Settings every baseline shares (paper §IV.C.1: 'all methods use the same network
    architecture, learning rate, and other key hyperparameters')."""

    variant: str = doc("Method name (dqn, sac-c, sac-h, ppo-h); selects the SB3 algorithm.", "sac-h")
    gamma: float = doc("Discount factor (paper table: 0.9, shared by all methods).", 0.9)
    learning_rate: float = doc(
        "Adam step size of every network (SB3 uses one rate per algorithm; the paper's actor step "
        "size beta = 0.001; its critic alpha = 0.01 is not used: one rate must serve actor and critic).",
        1e-3,
    )
    hidden_sizes: tuple[int, ...] = doc("Hidden layers of every network, actor and critic (paper table: 3 x 256).",
                                        (256, 256, 256))
    activation: str = doc("Hidden activation, 'tanh' or 'relu' (paper table: Tanh).", "tanh")
    batch_size: int = doc("Minibatch size of a gradient step (paper table: 256).", 256)
    total_timesteps: int = doc("Training transitions for a full run, over all roads (paper table: T = 200,000).",
                               200_000)
    seed: int = doc("Seed of the networks, SB3's sampling and the env resets.", 0)
    device: str = doc("'auto' (CUDA when present), 'cpu' or 'cuda[:i]'.", "auto")
    log_interval: int = doc("Transitions between progress.csv / TensorBoard rows.", 1000)
    checkpoint_every: int = doc("Transitions between checkpoints (0 = only at the end of learn).", 10_000)
    save_step_checkpoints: bool = doc("Also keep checkpoints/step_XXXXXXXX.pt (model only, no replay buffer).", True)

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> None:
            raise ValueError(f"{type(self).__name__}.{name} = {getattr(self, name)!r}: expected {expected}")

        if self.variant not in SB3_ALGOS:
            bad("variant", f"one of {sorted(SB3_ALGOS)}")
        if not 0.0 <= self.gamma <= 1.0:
            bad("gamma", "a value in [0, 1]")
        if not self.learning_rate > 0:
            bad("learning_rate", "a positive step size")
        if not self.hidden_sizes or any(int(h) < 1 for h in self.hidden_sizes):
            bad("hidden_sizes", "one or more positive layer sizes")
        if self.activation not in ("tanh", "relu"):
            bad("activation", "'tanh' or 'relu'")
        for name in ("batch_size", "total_timesteps", "log_interval"):
            if getattr(self, name) < 1:
                bad(name, "an integer >= 1")
        if self.checkpoint_every < 0:
            bad("checkpoint_every", "an integer >= 0")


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

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.buffer_size < self.batch_size:
            raise ValueError(f"{type(self).__name__}.buffer_size = {self.buffer_size}: expected >= batch_size "
                             f"({self.batch_size})")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"{type(self).__name__}.tau = {self.tau!r}: expected a value in (0, 1]")
        if self.train_freq < 1 or self.gradient_steps < -1 or self.learning_starts < 0:
            raise ValueError(f"{type(self).__name__}: train_freq >= 1, gradient_steps >= -1 and learning_starts >= 0 "
                             f"expected, got {self.train_freq}, {self.gradient_steps}, {self.learning_starts}")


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

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (0 < self.exploration_fraction <= 1 and 0 <= self.exploration_final_eps <= self.exploration_initial_eps <= 1):
            raise ValueError("DQNConfig: expected 0 < exploration_fraction <= 1 and "
                             "0 <= exploration_final_eps <= exploration_initial_eps <= 1")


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

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.variant not in ("sac-c", "sac-h"):
            raise ValueError(f"SACConfig.variant = {self.variant!r}: expected 'sac-c' or 'sac-h'")
        if self.action_noise_std < 0:
            raise ValueError(f"SACConfig.action_noise_std = {self.action_noise_std!r}: expected >= 0")
        _parse_ent(self.ent_coef, "ent_coef")
        _parse_ent(self.target_entropy, "target_entropy")


def _parse_ent(value: str, name: str) -> str | float:
    v = str(value)
    if v == "auto" or v.startswith("auto_"):
        if v.startswith("auto_"):
            float(v[5:])
        return v
    try:
        return float(v)
    except ValueError:
        raise ValueError(f"SACConfig.{name} = {value!r}: expected 'auto', 'auto_<init>' or a number") from None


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

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.rollout_steps < 2 or self.n_epochs < 1:
            raise ValueError(f"PPOConfig: rollout_steps >= 2 and n_epochs >= 1 expected, got "
                             f"{self.rollout_steps}, {self.n_epochs}")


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
    cls = sb3_config_class(d.get("variant", ""))
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


# ---------------------------------------------------------------------------------------------
# run-folder logging through an SB3 callback
# ---------------------------------------------------------------------------------------------
def _sb3():
    import stable_baselines3 as sb3

    return sb3


class _CaptureWriter:
    """An SB3 ``KVWriter`` that keeps the latest numeric value of each key (no output)."""

    def __init__(self):
        self.values: dict[str, float] = {}

    def write(self, key_values, key_excluded, step: int = 0) -> None:
        for k, v in key_values.items():
            if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
                self.values[k] = float(v)

    def close(self) -> None:
        pass


def _make_logger(capture: _CaptureWriter):
    from stable_baselines3.common.logger import KVWriter, Logger

    class Writer(KVWriter):
        def write(self, key_values, key_excluded, step=0):
            capture.write(key_values, key_excluded, step)

        def close(self):
            pass

    return Logger(folder=None, output_formats=[Writer()])


def _make_callback(agent: "SB3Agent", extra=None):
    from stable_baselines3.common.callbacks import BaseCallback

    class RunCallback(BaseCallback):
        """Feeds the run logger from SB3's loop: episodes every step, progress rows every
        ``log_interval`` transitions, checkpoints at rollout starts (a consistent state: the
        last transition stored, the last training phase done)."""

        def _on_rollout_start(self) -> None:
            agent.num_timesteps = int(self.model.num_timesteps)
            if agent._ckpt_due:
                agent._save_run_checkpoint()

        def _on_step(self) -> bool:
            return agent._on_step(self.locals)

    cb = RunCallback()
    if extra is None:
        return cb
    from stable_baselines3.common.callbacks import CallbackList

    return CallbackList([cb, extra])


# ---------------------------------------------------------------------------------------------
# the agent
# ---------------------------------------------------------------------------------------------
class SB3Agent:
    """A Stable-Baselines3 baseline with HPA-MoEC's interface and run folder.

    ``env``: an :class:`hpamoec.envs.HighwayVectorEnv` (wrapped into :class:`SB3VecEnv`, which
    scalarises the reward with the env's ``reward.weights`` = omega), an ``SB3VecEnv`` or any SB3
    ``VecEnv``, a single ``HighwayEnv`` (wrapped into a one-env ``DummyVecEnv`` of R_base), or
    None (prediction only, from :meth:`load`). ``run_dir``: where ``learn`` writes the run folder.
    """

    def __init__(self, env: Any, config: SB3Config | None = None, run_dir: str | Path | None = None,
                 _model: Any = None):
        self.config = config if config is not None else make_sb3_config("sac-h")
        if self.config.variant not in SB3_ALGOS:
            raise ValueError(f"unknown SB3 baseline {self.config.variant!r}; expected one of {sorted(SB3_ALGOS)}")
        self.algo_name = SB3_ALGOS[self.config.variant]
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.env = self._wrap_env(env) if env is not None else None
        self._own_env = None  # the HighwayVectorEnv under an SB3VecEnv built here (snapshotted)
        if self.env is not None and hasattr(self.env, "env") and hasattr(getattr(self.env, "env"), "core"):
            self._own_env = self.env.env
        self._capture = _CaptureWriter()
        self.model = _model if _model is not None else self._build()
        self.model.set_logger(_make_logger(self._capture))
        self.num_timesteps = int(self.model.num_timesteps)
        self.num_episodes = 0
        self._next_log = self.config.log_interval
        self._next_ckpt = self.config.checkpoint_every or 0
        self._acc: dict[str, list[float]] = {}
        self._ckpt_due = False
        self._logger = None
        self._last_ckpt_step = -1
        self._bar = None
        self._user_callback = None
        self._t_interval = (time.perf_counter(), self.num_timesteps)
        self._last_log_step = self.num_timesteps
        self.last_log: dict[str, float] = {}

    # ------------------------------------------------------------------ setup
    def _wrap_env(self, env: Any):
        from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

        from hpamoec.envs.sb3 import SB3VecEnv
        from hpamoec.envs.vector import HighwayVectorEnv
        from hpamoec.envs.wrappers import ScalarizeReward

        if isinstance(env, VecEnv):
            venv = env
        elif isinstance(env, HighwayVectorEnv):
            venv = SB3VecEnv(env)
        elif isinstance(env, gym.vector.VectorEnv):
            raise TypeError(
                f"SB3Agent needs the unwrapped HighwayVectorEnv (its SB3VecEnv adapter scalarises the vector "
                f"reward itself), got {type(env).__name__}"
            )
        elif isinstance(env, gym.Env):
            # R_base: scalarise a vector-reward env (unless it already is scalarised).
            vector = hasattr(env.unwrapped, "reward_dim") and not _has_wrapper(env, ScalarizeReward)
            single = ScalarizeReward(env) if vector else env
            venv = DummyVecEnv([lambda: single])
        else:
            raise TypeError(f"env must be a HighwayVectorEnv, an SB3 VecEnv or a gymnasium.Env, got {type(env).__name__}")
        action_type = _action_type_of(venv)
        from hpamoec.experiments.methods import method_spec

        want = method_spec(self.config.variant).action_type
        if action_type is not None and action_type != want:
            raise ValueError(f"method {self.config.variant!r} drives the {want!r} action mode; the env has "
                             f"action.type={action_type!r}")
        return venv

    def _policy_kwargs(self) -> dict[str, Any]:
        cfg = self.config
        act = torch.nn.Tanh if cfg.activation == "tanh" else torch.nn.ReLU
        layers = [int(h) for h in cfg.hidden_sizes]
        if self.algo_name == "SAC":
            arch: Any = dict(pi=layers, qf=layers)  # actor and both critics: 3 x 256
        elif self.algo_name == "PPO":
            arch = dict(pi=layers, vf=layers)  # separate actor and value networks of the same shape
        else:
            arch = layers
        return dict(net_arch=arch, activation_fn=act)

    def _build(self):
        if self.env is None:
            raise TypeError("SB3Agent needs an env to build a new model (use SB3Agent.load for prediction only)")
        sb3 = _sb3()
        cfg = self.config
        common = dict(policy="MlpPolicy", env=self.env, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
                      batch_size=cfg.batch_size, policy_kwargs=self._policy_kwargs(), seed=cfg.seed,
                      device=cfg.device, verbose=0)
        if self.algo_name == "DQN":
            # SB3's DQN soft-updates its target once per vector step (every target_update_interval // B
            # steps), not once per gradient step as SAC does. With B roads an interval below B would
            # update once per B transitions; use tau' = 1 - (1 - tau)^k for the k transitions each
            # update stands for, so the target tracks the online net at the configured per-transition rate.
            n_envs = self.env.num_envs
            interval = max(cfg.target_update_interval, n_envs)
            k = interval // cfg.target_update_interval if cfg.target_update_interval < n_envs else 1
            tau = 1.0 - (1.0 - cfg.tau) ** k
            return sb3.DQN(**common, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts, tau=tau,
                           train_freq=cfg.train_freq, gradient_steps=cfg.gradient_steps,
                           target_update_interval=interval,
                           exploration_fraction=cfg.exploration_fraction,
                           exploration_initial_eps=cfg.exploration_initial_eps,
                           exploration_final_eps=cfg.exploration_final_eps, max_grad_norm=cfg.max_grad_norm)
        if self.algo_name == "SAC":
            noise = None
            if cfg.action_noise_std > 0:
                from stable_baselines3.common.noise import NormalActionNoise

                dim = int(np.prod(self.env.action_space.shape))
                # SB3 vectorises it over the B roads (VectorizedActionNoise) in learn().
                noise = NormalActionNoise(np.zeros(dim), cfg.action_noise_std * np.ones(dim))
            return sb3.SAC(**common, buffer_size=cfg.buffer_size, learning_starts=cfg.learning_starts, tau=cfg.tau,
                           train_freq=cfg.train_freq, gradient_steps=cfg.gradient_steps, action_noise=noise,
                           ent_coef=_parse_ent(cfg.ent_coef, "ent_coef"),
                           target_entropy=_parse_ent(cfg.target_entropy, "target_entropy"))
        n_envs = self.env.num_envs
        n_steps = max(2 if n_envs == 1 else 1, cfg.rollout_steps // n_envs)
        return sb3.PPO(**common, n_steps=n_steps, n_epochs=cfg.n_epochs, gae_lambda=cfg.gae_lambda,
                       clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
                       max_grad_norm=cfg.max_grad_norm)

    @property
    def num_envs(self) -> int:
        return self.env.num_envs if self.env is not None else 0

    # ------------------------------------------------------------------ acting
    def predict(self, obs: Any, deterministic: bool = True):
        """SB3's ``model.predict``: a batch ``[B, 42]`` gives actions ``[B, ...]``, one observation one
        action; ``(action, None)`` as SB3."""
        action, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=deterministic)
        return action, None

    # ------------------------------------------------------------------ training
    def learn(self, total_timesteps: int | None = None, callback: Callable[["SB3Agent"], Any] | Any = None,
              progress_bar: bool = False) -> "SB3Agent":
        """Train until ``num_timesteps`` (transitions over all roads) reaches ``total_timesteps``.

        Continues from the current state (a loaded checkpoint resumes). ``callback(agent)`` runs after
        every vector step; returning ``False`` stops (an SB3 ``BaseCallback`` is also accepted). PPO
        collects whole rollouts, so it may end past ``total_timesteps`` by up to one rollout.
        """
        if self.env is None:
            raise ValueError("this agent has no env; load it with SB3Agent.load(path, env=...)")
        cfg = self.config
        total = int(total_timesteps if total_timesteps is not None else cfg.total_timesteps)
        self.num_timesteps = int(self.model.num_timesteps)
        remaining = total - self.num_timesteps
        if self.run_dir is not None and self._logger is None:
            from hpamoec.utils.runlog import RunLogger

            self._logger = RunLogger(self.run_dir, resume_step=self.num_timesteps or None)
            self._write_config()
        self._user_callback = callback if callable(callback) and not _is_sb3_callback(callback) else None
        sb3_cb = _make_callback(self, callback if _is_sb3_callback(callback) else None)
        if progress_bar:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, initial=self.num_timesteps, unit="step", desc=cfg.variant)
        self._t_interval = (time.perf_counter(), self.num_timesteps)
        self._stopped = False
        try:
            if remaining > 0:
                # reset_num_timesteps=False: SB3 keeps its counters and schedules (progress is measured
                # against num_timesteps + remaining = total) and its last observation.
                self.model.learn(total_timesteps=remaining, callback=sb3_cb, reset_num_timesteps=False,
                                 log_interval=1, progress_bar=False)
            self.num_timesteps = int(self.model.num_timesteps)
            if self.num_timesteps > self._last_log_step:  # a last progress row at the final step
                self._log()
            if self.run_dir is not None and self._last_ckpt_step != self.num_timesteps:
                self._save_run_checkpoint(consistent=not self._stopped)
        finally:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
            if self._logger is not None:
                self._logger.close()
                self._logger = None
        return self

    def _write_config(self) -> None:
        """Merge this agent's view into config.json (keeps what the train command wrote)."""
        from hpamoec.utils.io import read_json

        data = read_json(self.run_dir / "config.json", {})
        self._logger.write_config({"method": self.config.variant, "agent": dataclasses.asdict(self.config),
                     "env": {**data.get("env", {}), "num_envs": self.num_envs,
                             "obs_shape": list(self.env.observation_space.shape),
                             "action_space": str(self.env.action_space)},
                     "sb3": {"algorithm": self.algo_name, "version": _sb3().__version__}})

    def _accumulate(self, d: dict[str, float]) -> None:
        for k, v in d.items():
            self._acc.setdefault(k, []).append(float(v))

    def _on_step(self, loc: dict[str, Any]) -> bool:
        """After every vector step (SB3 ``on_step``): episodes, progress rows, user callback."""
        n = int(self.model.num_timesteps)
        self.num_timesteps = n
        infos, dones = loc.get("infos", []), np.asarray(loc.get("dones", []))
        for i in np.flatnonzero(dones):
            info = infos[i]
            m = {k: float(v) for k, v in info.get("metrics", {}).items()}
            ep = info.get("episode", {})
            row = {"env": int(i), "episode": self.num_episodes, "length": int(ep.get("l", m.get("steps", 0)))}
            if "return_safe" in m:
                row.update({"return_0": m["return_safe"], "return_1": m["return_gen"]})
            row["return_total"] = float(ep.get("r", m.get("return_base", float("nan"))))
            row["terminated"] = not bool(info.get("TimeLimit.truncated", False))
            row.update(m)
            self.num_episodes += 1
            if self._logger is not None:
                self._logger.log_episode(n, row)
            self._accumulate({f"objective/{k}": float(v) for k, v in row.items() if k not in ("env", "episode")})
        if self._bar is not None:
            self._bar.update(n - self._bar.n)
        if n >= self._next_log:
            self._log()
            self._next_log += self.config.log_interval * max(1, math.ceil((n - self._next_log + 1)
                                                                          / self.config.log_interval))
        if self.config.checkpoint_every and n >= self._next_ckpt and self.run_dir is not None:
            self._next_ckpt += self.config.checkpoint_every * max(1, math.ceil((n - self._next_ckpt + 1)
                                                                               / self.config.checkpoint_every))
            self._ckpt_due = True  # written at the next rollout start (a consistent state)
        if self._user_callback is not None and self._user_callback(self) is False:
            self._stopped = True
            return False
        return True

    def _log(self) -> None:
        now = time.perf_counter()
        t0, n0 = self._t_interval
        row = {k: float(np.mean(v)) for k, v in sorted(self._acc.items())}
        row["objective/episodes"] = float(len(self._acc.get("objective/length", [])))
        sb3_vals = {**self._capture.values, **{k: v for k, v in self.model.logger.name_to_value.items()
                                               if isinstance(v, (int, float, np.number))}}
        for k, v in sb3_vals.items():
            if k.startswith(("train/", "rollout/exploration")):
                row[k if k.startswith("train/") else "train/" + k.split("/", 1)[1]] = float(v)
        row["train/episodes_total"] = float(self.num_episodes)
        row["train/steps_per_second"] = (self.num_timesteps - n0) / max(now - t0, 1e-9)
        self._t_interval = (now, self.num_timesteps)
        self._acc = {}
        self._last_log_step = self.num_timesteps
        self.last_log = row
        if self._logger is not None:
            self._logger.log(self.num_timesteps, row)

    # ------------------------------------------------------------------ persistence
    def _model_bytes(self) -> bytes:
        buf = io.BytesIO()
        self.model.save(buf)
        return buf.getvalue()

    def _state(self, full: bool = True, consistent: bool = True) -> dict[str, Any]:
        state: dict[str, Any] = {
            "format": CHECKPOINT_FORMAT,
            "config": dataclasses.asdict(self.config),
            "algorithm": self.algo_name,
            "model_zip": self._model_bytes(),
            "counters": {"num_timesteps": int(self.model.num_timesteps), "num_episodes": self.num_episodes},
        }
        if not full:
            return state
        replay = getattr(self.model, "replay_buffer", None)
        env_blob = None
        if self._own_env is not None and consistent:
            try:
                env_blob = pickle.dumps(self.env)
            except Exception:  # an env that cannot be pickled resumes from a fresh, seeded reset
                env_blob = None
        state.update({
            "replay_buffer": pickle.dumps(replay, protocol=pickle.HIGHEST_PROTOCOL) if replay is not None else None,
            "torch_rng": torch.get_rng_state(), "numpy_rng": np.random.get_state(),
            # SB3's load re-seeds the action space with the run's seed; its random actions (DQN's
            # epsilon-greedy, the warm-up of SAC) must continue where they were instead
            "action_space_rng": self.model.action_space.np_random.bit_generator.state,
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "loop": {"next_log": self._next_log, "next_ckpt": self._next_ckpt, "acc": self._acc,
                     "num_envs": self.num_envs,
                     # SB3 values not yet in a progress row (e.g. PPO's train/ values recorded after
                     # the rollout's dump): the first row after a resume shows them as the run would
                     "sb3_log": {"captured": dict(self._capture.values),
                                 "pending": {k: float(v) for k, v in self.model.logger.name_to_value.items()
                                             if isinstance(v, (int, float, np.number)) and not isinstance(v, bool)}}},
            "env_pickle": env_blob,
        })
        return state

    def _save_run_checkpoint(self, consistent: bool = True) -> None:
        assert self._logger is not None
        self._ckpt_due = False
        step = int(self.model.num_timesteps)
        step_state = self._state(full=False) if self.config.save_step_checkpoints else None
        self._logger.save_checkpoint(self._state(consistent=consistent), step, step_state)
        self._last_ckpt_step = step

    def save(self, path: str | Path) -> Path:
        """Write a full checkpoint (SB3 model zip, replay buffer, RNGs, env snapshot) atomically."""
        from hpamoec.utils.io import atomic_torch_save

        return atomic_torch_save(self._state(), path)

    @classmethod
    def load(cls, path: str | Path, env: Any = None, device: str | None = None,
             run_dir: str | Path | None = None) -> "SB3Agent":
        """Restore a baseline. ``env=None``: use the env snapshot in the checkpoint when there is one
        (exact resume) or build a prediction-only agent. A given env continues from a fresh reset
        seeded with ``seed + num_timesteps``. ``run_dir`` defaults to the run folder holding ``path``."""
        path = Path(path)
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
            fmt = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
            raise ValueError(f"{path} is not an SB3 baseline checkpoint (format {fmt!r})")
        cfg = sb3_config_from_dict(ckpt["config"])
        if device is not None:
            cfg = dataclasses.replace(cfg, device=device)
        restored = False
        if env is None and ckpt.get("env_pickle") is not None:
            env, restored = pickle.loads(ckpt["env_pickle"]), True
        if run_dir is None and path.parent.name == "checkpoints":
            run_dir = path.parent.parent
        sb3 = _sb3()
        algo = getattr(sb3, ckpt["algorithm"])
        wrapped = None
        if env is not None:
            holder = cls.__new__(cls)
            holder.config = cfg
            wrapped = env if restored else holder._wrap_env(env)
            if not restored:
                wrapped.seed(cfg.seed + int(ckpt["counters"]["num_timesteps"]))
        model = algo.load(io.BytesIO(ckpt["model_zip"]), env=wrapped, device=cfg.device, force_reset=not restored)
        agent = cls(wrapped, cfg, run_dir=run_dir, _model=model)
        if restored:
            agent._own_env = wrapped.env if hasattr(wrapped, "env") else None
        agent.num_episodes = int(ckpt["counters"]["num_episodes"])
        if "loop" in ckpt:
            if ckpt.get("replay_buffer") is not None and hasattr(model, "replay_buffer"):
                model.replay_buffer = pickle.loads(ckpt["replay_buffer"])
                model.replay_buffer.device = model.device
            torch.set_rng_state(ckpt["torch_rng"])
            np.random.set_state(ckpt["numpy_rng"])
            if ckpt.get("action_space_rng") is not None:
                model.action_space.np_random.bit_generator.state = ckpt["action_space_rng"]
            if ckpt.get("cuda_rng") is not None and torch.cuda.is_available():
                torch.cuda.set_rng_state_all(ckpt["cuda_rng"])
            loop = ckpt["loop"]
            agent._next_log, agent._next_ckpt, agent._acc = loop["next_log"], loop["next_ckpt"], loop["acc"]
            sb3_log = loop.get("sb3_log", {})
            agent._capture.values.update(sb3_log.get("captured", {}))
            agent.model.logger.name_to_value.update(sb3_log.get("pending", {}))
        agent._last_ckpt_step = agent.num_timesteps
        return agent


def _has_wrapper(env: Any, cls: type) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, cls):
            return True
        env = env.env
    return False


def _is_sb3_callback(cb: Any) -> bool:
    if cb is None:
        return False
    from stable_baselines3.common.callbacks import BaseCallback

    return isinstance(cb, BaseCallback)


def _action_type_of(venv: Any) -> str | None:
    inner = getattr(venv, "env", None)
    cfg = getattr(inner, "config", None)
    if isinstance(cfg, dict) and "action" in cfg:
        return cfg["action"].get("type")
    envs = getattr(venv, "envs", None)
    if envs:
        cfg = getattr(envs[0].unwrapped, "config", None)
        if isinstance(cfg, dict) and "action" in cfg:
            return cfg["action"].get("type")
    return None
