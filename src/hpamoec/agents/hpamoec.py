"""The HPA-MoEC agent (paper §III, Algorithm 1) with its ablations as configs (agents/config.py).

Reading guide -- Algorithm 1 line by line:

- line 1 (initialise networks, buffer, varsigma): ``HPAMoEC.__init__``/``_build``
- lines 3-6 (sigma^2_e and G, select a_o, select o): ``_act`` -> ``Lockstep._act_members``
  (agents/lockstep.py, shared with a population) -> ``core.explore_parameters``, ``core.choose_options``
- lines 7-10 (act in the env, store the transition): ``learn`` -> ``Lockstep._train_members`` -> ``_step_env``
- line 11 (sample a batch): ``_update``, at the cadence of ``Lockstep._maybe_update``; lines 12-21
  (critic loss and step, actor loss and step, soft updates): ``step.update_step`` (one function,
  eager or compiled; agents/step.py)
- line 22 (update varsigma): ``schedule_values`` (a function of the step count)
- lines 23-25 (reset at terminal states): the vector env's same-step autoreset
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
import torch

from hpamoec.agents import core, step as train_step
from hpamoec.agents.buffer import ReplayBuffer
from hpamoec.agents.config import PRESETS, RECIPES, HPAMoECConfig, config_from_dict, make_config
from hpamoec.agents.lockstep import Lockstep
from hpamoec.agents.networks import Actor, MultiPassCritic
from hpamoec.agents.runloop import RunAgent
from hpamoec.agents.spaces import (ParamSpace, check_one_omega, declared_reward_dim, declared_reward_weights,
                                   parse_action_space)
# a 1-road vector env around a single env; env snapshots saved before it moved to envs/ name it here
from hpamoec.envs.one_env import OneEnvVector
from hpamoec.utils.device import library_threads, resolve_device

CHECKPOINT_FORMAT = "hpamoec.agents.HPAMoEC/1"
# config.compile = "auto" compiles the step of runs with at least this many updates: the compile
# (about a minute on a CPU, once per process) then costs under 5 % of the run (docs/performance.md)
COMPILE_AUTO_UPDATES = 50_000


@dataclass(frozen=True)
class UpdateStats:
    """What one gradient update (Algorithm 1, lines 11-21) reports."""

    critic_loss: float  # the differentiated critic objective (see core.critic_losses)
    L_ij: float  # Eq. L_ij, mean over the N x M critics
    L_i: float  # Eq. L_i, mean over the N ensemble-critics
    L_all: float  # Eq. L_all
    L_conv: float  # Eq. L_conv, mean over critics
    actor_loss: float  # Eq. L_mu
    q_mean: tuple[float, ...]  # batch mean of Qbar_i(s_t, o_t, a_t) per objective i
    q_all_mean: float  # batch mean of Q_all(s_t, o_t, a_t)
    sigma2_mean: float  # batch mean of sigma^2_e(s_t, o_t, a_t)

    @classmethod
    def from_values(cls, diag: list[float], actor_loss: float) -> "UpdateStats":
        """From :func:`critic_objective`'s diagnostics (as a list) and the actor loss."""
        return cls(critic_loss=diag[0], L_ij=diag[1], L_i=diag[2], L_all=diag[3], L_conv=diag[4],
                   actor_loss=actor_loss, q_mean=tuple(diag[7:]), q_all_mean=diag[5], sigma2_mean=diag[6])

    def as_dict(self, prefix: str = "train/") -> dict[str, float]:
        d = {f"{prefix}{k}": v for k, v in dataclasses.asdict(self).items() if k != "q_mean"}
        d.update({f"{prefix}q_mean_{i}": v for i, v in enumerate(self.q_mean)})
        return d


def batch_tensors(b: Mapping[str, np.ndarray], device: torch.device) -> tuple[torch.Tensor, ...]:
    """A sampled batch (ReplayBuffer fields; any leading shape) as the tensors of
    :func:`critic_objective`: obs, option, params, reward, next_obs, not_terminal."""
    t = {k: torch.as_tensor(v, device=device) for k, v in b.items()}
    return t["obs"], t["option"], t["params"], t["reward"], t["next_obs"], 1.0 - t["terminated"]


def critic_objective(critic: MultiPassCritic, critic_target: MultiPassCritic, actor_target: Actor,
                     obs: torch.Tensor, option: torch.Tensor, params: torch.Tensor, reward: torch.Tensor,
                     next_obs: torch.Tensor, not_term: torch.Tensor, omega: torch.Tensor, gamma: float,
                     loss_weights: tuple[float, ...]) -> tuple[torch.Tensor, torch.Tensor]:
    """Algorithm 1 line 12 for one agent: the differentiated critic objective and its diagnostics
    ``[total, L_ij, L_i, L_all, L_conv, mean Q_all, mean sigma^2_e, mean Qbar_i...]`` (a population
    ``vmap``s this over its members, agents/population.py)."""
    # targets y_ij, y_i, y_all under no_grad; the loss L(theta_ij) = lambda . L.
    targets = core.compute_targets(critic_target, actor_target, next_obs, reward, not_term, omega, gamma)
    q = critic.q_taken(obs, option, params)  # Q_ij(s_t, o_t, a_{o,t}): [N, M, B]
    total, terms = core.critic_losses(q, targets, omega, loss_weights)
    with torch.no_grad():
        diag = torch.stack([total, *terms.values(), core.q_all(q, omega).mean(),
                            core.epistemic_uncertainty(q, omega).mean(), *core.ensemble_mean(q).mean(-1)])
    return total, diag


def check_finite(diag: list[float], actor_loss: float | None, step: int, timesteps: int, who: str = "") -> None:
    """FloatingPointError naming the first non-finite loss (``actor_loss`` None: critic terms only)."""
    names = ("critic loss L_Q_ij", "L_ij", "L_i", "L_all", "L_conv")
    pairs = list(zip(names, diag[:5])) if actor_loss is None else [("actor loss L_mu", actor_loss)]
    for name, v in pairs:
        if not math.isfinite(v):
            raise FloatingPointError(f"non-finite {name} ({v}) at update step {step} (timestep {timesteps})"
                                     f"{who}; no checkpoint written")


def make_adam(params: Any, lr: float, impl: str) -> torch.optim.Adam:
    """Adam with the implementation ``impl`` (HPAMoECConfig.adam): 'foreach' (one multi-tensor
    kernel per step), 'fused' or 'single' (torch's per-tensor loop, its CPU default before)."""
    kwargs = {"foreach": {"foreach": True}, "fused": {"fused": True}, "single": {"foreach": False}}[impl]
    return torch.optim.Adam(params, lr=lr, **kwargs)


def _autoreset_is_same_step(env: gym.vector.VectorEnv) -> bool:
    mode = env.metadata.get("autoreset_mode", getattr(env, "autoreset_mode", None))
    return mode == gym.vector.AutoresetMode.SAME_STEP or str(getattr(mode, "value", mode)) == "SameStep"


def _episode_metrics(infos: dict, i: int) -> dict[str, float]:
    """Metrics of env ``i``'s finished episode: our vector env puts them in ``infos["metrics"]``;
    SyncVectorEnv keeps the single env's last info in ``infos["final_info"]``."""
    out: dict[str, float] = {}
    for src in (infos.get("final_info", {}), infos):
        metrics, mask = src.get("metrics"), src.get("_metrics")
        if not isinstance(metrics, dict) or mask is None or not mask[i]:
            continue
        for k, v in metrics.items():
            if k.startswith("_"):
                continue
            try:
                out[k] = float(np.asarray(v)[i])
            except (TypeError, ValueError):
                pass
    return out


class HPAMoEC(Lockstep, RunAgent):
    """HPA-MoEC on any env with action space ``Tuple(Discrete(K), Tuple(Box_1..Box_K))``.

    ``env``: a ``gym.Env`` (wrapped into a 1-road same-step :class:`OneEnvVector`) or a
    ``gym.vector.VectorEnv`` with same-step autoreset. Reward: scalar (N = 1) or a vector whose env
    declares ``reward_dim`` = N; ``config.omega`` must have N entries, and equal the env's
    ``reward_weights`` where it declares them (one omega).
    ``run_dir``: where ``learn`` writes the run folder (None = no files).
    """

    # the method table's contract (hpamoec.agents.methods)
    PRESETS = tuple(PRESETS)
    RECIPES = RECIPES
    CHECKPOINT_FORMAT = CHECKPOINT_FORMAT
    LABEL = "HPA-MoEC"
    _env_weights: tuple[float, ...] | None = None  # the env's reward.weights, when it declares them

    @staticmethod
    def config_class(method: str) -> type:
        return HPAMoECConfig

    @staticmethod
    def make_config(method: str, preset: str = "paper", overrides: dict | None = None) -> HPAMoECConfig:
        return make_config(variant=method, preset=preset, overrides=overrides)

    def __init__(self, env: Any, config: HPAMoECConfig | None = None, run_dir: str | Path | None = None,
                 _spaces: dict | None = None):
        library_threads()  # one torch thread, as the CLI, unless the process chose its own (utils/device.py)
        self.config = config if config is not None else make_config()
        self.device = resolve_device(self.config.device)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.env: gym.vector.VectorEnv | None = None
        if env is not None:
            self._attach_env(env)
            if _spaces is not None and (tuple(_spaces["param_space"]["dims"]) != self.pspace.dims
                                        or tuple(_spaces["obs_shape"]) != self.obs_shape):
                raise ValueError(f"the env's spaces (params {self.pspace.dims}, obs {self.obs_shape}) differ from "
                                 f"the checkpoint's (params {tuple(_spaces['param_space']['dims'])}, "
                                 f"obs {tuple(_spaces['obs_shape'])})")
        elif _spaces is not None:  # prediction-only agent restored from a checkpoint
            self.pspace = ParamSpace.from_dict(_spaces["param_space"])
            self.obs_shape = tuple(_spaces["obs_shape"])
            self.env_reward_dim = _spaces["env_reward_dim"]
            self.num_envs = 0
        else:
            raise TypeError("HPAMoEC needs an env")
        self._check_omega()
        self._build()

    # ------------------------------------------------------------------ setup
    def _attach_env(self, env: Any) -> None:
        if isinstance(env, gym.vector.VectorEnv):
            if not _autoreset_is_same_step(env):
                raise ValueError(
                    "HPAMoEC needs a vector env with same-step autoreset "
                    "(metadata['autoreset_mode'] == gymnasium.vector.AutoresetMode.SAME_STEP)"
                )
            venv, act_space, obs_space = env, env.single_action_space, env.single_observation_space
            reward_dim = declared_reward_dim(env)
        elif isinstance(env, gym.Env):
            act_space, obs_space = env.action_space, env.observation_space
            parse_action_space(act_space)  # TypeError before wrapping
            reward_dim = declared_reward_dim(env)
            venv = OneEnvVector(env, reward_dim)
        else:
            raise TypeError(f"env must be a gymnasium.Env or gymnasium.vector.VectorEnv, got {type(env).__name__}")
        pspace = parse_action_space(act_space)
        if not isinstance(obs_space, gym.spaces.Box):
            raise TypeError(f"HPAMoEC needs a Box observation space, got {obs_space}")
        self.pspace, self.obs_shape = pspace, tuple(obs_space.shape)
        self.env_reward_dim = reward_dim
        self.env, self.num_envs = venv, venv.num_envs
        self._env_weights = declared_reward_weights(env)  # the env's own, not OneEnvVector's (it has none)

    def _check_omega(self) -> None:
        cfg = self.config
        if len(cfg.omega) != self.env_reward_dim:
            raise ValueError(
                f"config.omega has {len(cfg.omega)} weights but the env's reward has {self.env_reward_dim} "
                f"component(s); give one weight per reward component (e.g. omega=(1.0,) for a scalar reward)"
            )
        if self._env_weights is not None:
            check_one_omega(cfg.omega, self._env_weights)

    def _build(self) -> None:
        cfg = self.config
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.obs_dim = int(np.prod(self.obs_shape))
        omega = (1.0,) if cfg.scalarize else cfg.omega
        self.N = len(omega)  # objectives the critics learn (1 for the HPA ablation)
        self.omega = torch.tensor(omega, dtype=torch.float32, device=self.device)
        self.env_omega = np.asarray(cfg.omega, dtype=np.float64)
        D = self.pspace.param_dim
        init_scale = cfg.init_scale if cfg.init == "uniform" else 0.0
        self.critic = MultiPassCritic(self.obs_dim, self.pspace.dims, self.N, cfg.num_critics,
                                      cfg.hidden_sizes, cfg.activation, init_scale).to(self.device)
        self.actor = Actor(self.obs_dim, D, cfg.hidden_sizes, cfg.activation, init_scale).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_opt = make_adam(self.critic.parameters(), cfg.critic_lr, cfg.adam)  # alpha
        self.actor_opt = make_adam(self.actor.parameters(), cfg.actor_lr, cfg.adam)  # beta
        self.buffer = ReplayBuffer(cfg.buffer_size, self.obs_dim, D, self.N)
        self._step: Any = None  # update_step, eager or compiled: chosen at the first update (_step_fn)
        self._explore: Any = None  # explore_parameters, eager or compiled alike (_explore_fn)
        self._nets = {name: list(getattr(self, name).parameters())
                      for name in ("critic", "actor", "critic_target", "actor_target")}
        self.num_timesteps = 0  # transitions collected (road-steps)
        self.num_updates = 0
        self._update_credit = 0.0
        self._schedule_total = cfg.schedule_timesteps or 0
        self._obs: np.ndarray | None = None
        self._ep_return = np.zeros((self.num_envs, self.env_reward_dim))
        self._ep_length = np.zeros(self.num_envs, dtype=np.int64)
        self._env_reset_seed: int | None = cfg.seed
        self._init_loop()

    # ------------------------------------------------------------------ schedules
    def schedule_values(self) -> dict[str, float]:
        """varsigma, epsilon and noise std at the current step (Algorithm 1, line 22)."""
        cfg = self.config
        total = self._schedule_total or cfg.total_timesteps
        p = self.num_timesteps / max(1.0, cfg.decay_fraction * total)
        return {
            "varsigma": core.decay(cfg.varsigma_start, cfg.varsigma_end, p, cfg.schedule),
            "epsilon": core.decay(cfg.epsilon_start, cfg.epsilon_end, p, cfg.schedule),
            "noise_std": core.decay(cfg.noise_std_start, cfg.noise_std_end, p, cfg.schedule),
        }

    # ------------------------------------------------------------------ acting
    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float32).reshape(len(x), -1), device=self.device)

    @property
    def members(self) -> tuple["HPAMoEC"]:
        """The lockstep of one (agents/lockstep.py): this agent."""
        return (self,)

    def _act(self, obs: np.ndarray, explore: bool, warmup: bool = False
             ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Options [B], normalised parameters [B, D] and diagnostics for a batch of observations
        (:meth:`Lockstep._act_members` of this agent alone). ``warmup``: the warm-up policy."""
        options, params, infos = self._act_members(np.asarray(obs, dtype=np.float32).reshape(1, len(obs), -1),
                                                   explore, warmup)
        return options[0], params[0], infos[0]

    # the tensor calls of the lockstep (agents/lockstep.py), on this agent's modules
    def _actor_mu(self, s: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.actor(s[0])[None]

    def _explore_params(self, s: torch.Tensor, mu: torch.Tensor, varsigma: float) -> tuple[torch.Tensor, ...]:
        cfg = self.config
        pe = self._explore_fn()(self.critic, s[0], mu[0], self.omega, torch.tensor(varsigma, device=self.device),
                                cfg.num_candidates, cfg.normalize_gradient)
        return pe.params[None], pe.sigma2[None], pe.q_all[None], pe.sigma2_mu[None]

    def _options_at_mu(self, s: torch.Tensor, mu: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            q = self.critic.q_all_options(s[0], mu[0])
            sig = core.epistemic_uncertainty(q, self.omega).cpu().numpy()
            greedy = core.q_all(q, self.omega).argmax(dim=-1).cpu().numpy()
        return sig[None], greedy[None]

    def _update_members(self) -> list[UpdateStats]:
        return [self._update()]

    def _to_env_action(self, options: np.ndarray, params: np.ndarray):
        return np.asarray(options, dtype=np.int64), self.pspace.to_env(params)

    @functools.cached_property
    def scripted_driver(self) -> Any:
        """The scripted hybrid driver (method ``rule-hybrid``) on this agent's env, built at first
        use: the extensions' exploration guard and warm-up read it (docs/agent.md, "Extensions
        beyond the paper"). It needs the paper's highway env with the ``hybrid`` action."""
        from hpamoec.agents.rule_hybrid import ObservedRuleDriver

        return ObservedRuleDriver(self.env)

    def scripted_actions(self, obs: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The scripted hybrid driver's options [B] for observations ``obs`` [B, ...], and
        ``params`` [B, D] with each road's chosen option's (l, acc) replaced by the driver's (in
        the agent's normalised units); the other options' entries are kept."""
        option, l_param, acc_param = self.scripted_driver.decide_from(obs)
        want = np.stack([l_param, acc_param], axis=1)
        out = np.array(params, dtype=np.float64, copy=True)
        lo, hi = self.pspace.low, self.pspace.high
        for k, sl in enumerate(self.pspace.slices):
            if sl.stop - sl.start != 2:
                raise ValueError(f"warmup='rule-hybrid' needs (l, acc) per option; option {k} has "
                                 f"{sl.stop - sl.start} parameters")
            rows = option == k
            out[rows, sl] = 2.0 * (want[rows] - lo[sl]) / (hi[sl] - lo[sl]) - 1.0
        return option.astype(np.int64), np.clip(out, -1.0, 1.0)

    def predict(self, obs: Any, deterministic: bool = True):
        """Action(s) for ``obs`` in the env's format, SB3-style ``(action, None)``.

        A single observation gives ``(int, (array_1, ..., array_K))``; a batch ``[B, ...]`` gives
        ``(o [B], (array [B, dim_1], ..., array [B, dim_K]))``. ``deterministic``: greedy
        o = argmax_o Q_all(s, o, mu(s)_o) (or ``config.test_option``'s rule) and a = mu(s); otherwise
        the training exploration at the current schedule values (no warm-up).
        """
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.shape == self.obs_shape
        batch = obs.reshape(1, -1) if single else obs.reshape(obs.shape[0], -1)
        if batch.shape[1] != self.obs_dim:
            raise ValueError(f"observation of shape {obs.shape} does not match the agent's {self.obs_shape}")
        options, params, _ = self._act(batch, explore=not deterministic)
        o, boxes = self._to_env_action(options, params)
        if single:
            return (int(o[0]), tuple(b[0] for b in boxes)), None
        return (o, boxes), None

    # ------------------------------------------------------------------ update
    def _critic_loss(self, *batch: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Algorithm 1 line 12 on a batch: :func:`critic_objective` of this agent's networks."""
        return critic_objective(self.critic, self.critic_target, self.actor_target, *batch, self.omega,
                                self.config.gamma, self.config.loss_weights)

    def _actor_loss(self, obs: torch.Tensor) -> torch.Tensor:
        """Algorithm 1 line 15: Eq. L_mu at mu(s_t)."""
        return core.actor_loss(self.critic, self.actor, obs, self.omega)

    def uses_compiled_step(self) -> bool:
        """Whether updates run :func:`step.update_step` under ``torch.compile`` (``config.compile``:
        'on'; 'auto' from ``COMPILE_AUTO_UPDATES`` updates in the run; docs/performance.md)."""
        cfg = self.config
        total = (self._schedule_total or cfg.total_timesteps) * cfg.updates_per_step
        return cfg.compile == "on" or (cfg.compile == "auto" and total >= COMPILE_AUTO_UPDATES)

    def _step_fn(self) -> Any:
        if self._step is None:
            self._step = train_step.choose_step(self.uses_compiled_step())
        return self._step

    def _explore_fn(self) -> Any:
        """:func:`core.explore_parameters`, compiled with the step (the acting path's share of a
        compiled learn loop was 8 %; docs/performance.md)."""
        if self._explore is None:
            self._explore = (train_step.compile_step(core.explore_parameters) if self.uses_compiled_step()
                             else core.explore_parameters)
        return self._explore

    def learning_rates(self) -> dict[str, float]:
        """alpha and beta at the current update (``lr_schedule``; docs/agent.md, "Recipes")."""
        cfg = self.config
        factor = core.lr_factor(self.num_updates, self._lr_total_updates(), cfg.lr_schedule, cfg.lr_end_factor)
        return {"critic": cfg.critic_lr * factor, "actor": cfg.actor_lr * factor}

    def _lr_total_updates(self) -> float:
        cfg = self.config
        return max(1.0, ((self._schedule_total or cfg.total_timesteps) - cfg.learning_starts) * cfg.updates_per_step)

    def _update(self) -> UpdateStats:
        """One gradient update: Algorithm 1, lines 11-21."""
        cfg = self.config
        b = self.buffer.sample(cfg.batch_size, self.rng)  # line 11: sample transitions from D
        batch = batch_tensors(b, self.device)
        step = self.num_updates + 1
        # lines 12-21 (agents/step.py); self._nets: the parameter lists (load_state_dict copies into them)
        diag_t, a_loss = train_step.run_step(self._step_fn(), self._critic_loss, self._actor_loss, batch, self._nets,
                                             {"critic": self.critic_opt, "actor": self.actor_opt},
                                             self.learning_rates(), cfg.adam, cfg.tau, cfg.max_grad_norm, 1)
        diag, a_val = diag_t.tolist(), float(a_loss)
        if cfg.check_finite:
            check_finite(diag, None, step, self.num_timesteps)
            check_finite(diag, a_val, step, self.num_timesteps)
        self.num_updates = step
        return UpdateStats.from_values(diag, a_val)

    # ------------------------------------------------------------------ training (the loop: agents/runloop.py)
    def _config_view(self) -> dict[str, Any]:
        return {"env": {"num_envs": self.num_envs, "reward_dim": self.env_reward_dim,
                        "param_space": self.pspace.to_dict(), "obs_shape": list(self.obs_shape)}}

    def _train(self, total: int, callback: Any) -> None:
        self._train_members(total)  # agents/lockstep.py (the callback is the run loop's)

    def _start_roads(self, total: int) -> None:
        """Fix the schedule's length and reset the roads unless a snapshot continues them."""
        if not self._schedule_total:
            self._schedule_total = total
        if self._obs is None:
            self._obs, _ = self.env.reset(seed=self._env_reset_seed)
            self._ep_return[:] = 0.0
            self._ep_length[:] = 0

    def _step_env(self, options: np.ndarray, params: np.ndarray,
                  info: Mapping[str, np.ndarray]) -> list[tuple[int, dict[str, Any]]]:
        """Algorithm 1 lines 7-10 for chosen actions: step the roads, store, log, episode rows (a
        population calls this per member after choosing all members' actions at once)."""
        obs = self._obs
        next_obs, reward, terminated, truncated, infos = self.env.step(self._to_env_action(options, params))
        reward = np.asarray(reward, dtype=np.float64).reshape(self.num_envs, self.env_reward_dim)
        real_next = np.array(next_obs, dtype=np.float32, copy=True)
        done = np.logical_or(terminated, truncated)
        if "_final_obs" in infos:  # same-step autoreset: next_obs of a finished road is the new episode's
            for i in np.flatnonzero(infos["_final_obs"]):
                real_next[i] = infos["final_obs"][i]
        stored_r = reward @ self.env_omega[:, None] if self.config.scalarize else reward  # HPA: R_base
        # Bootstrap on truncation: only `terminated` zeroes the target's next-state value.
        self.buffer.add_batch(np.asarray(obs, np.float32).reshape(self.num_envs, -1), options, params, stored_r,
                              real_next.reshape(self.num_envs, -1), np.asarray(terminated, np.float32))
        self._ep_return += reward
        self._ep_length += 1
        self.num_timesteps += self.num_envs
        if "sigma2" in info:
            sig = info["sigma2"]
            self.loop.accumulate({"train/sigma2_e": float(sig.mean()),
                              **{f"train/sigma2_e_o{o}": float(sig[:, o].mean()) for o in range(sig.shape[1])}})
        if "explored" in info:
            self.loop.accumulate({"train/explore_share": float(np.mean(info["explored"]))})
        if "vetoed" in info:  # the exploration guard's vetoes (an extension; docs/agent.md)
            self.loop.accumulate({"train/guard_veto_share": float(np.mean(info["vetoed"]))})
        if self.config.exploration == "authors-gate" and "sigma2" in info:  # states where the gate is uncertain
            self.loop.accumulate({"train/gate_uncertain_share": float(np.mean(
                core.gate_uncertain(info["sigma2"], self.config.gate_threshold)))})
        if "option_entropy" in info and info["option_entropy"].size:  # rows in the uncertainty branch
            self.loop.accumulate({"train/option_entropy": float(info["option_entropy"].mean()),
                                  "train/picked_most_uncertain": float(info["picked_most_uncertain"].mean())})
        episodes = []
        for i in np.flatnonzero(done):
            ret = self._ep_return[i]
            episodes.append((int(i), {"length": int(self._ep_length[i]),
                                      **{f"return_{k}": float(ret[k]) for k in range(self.env_reward_dim)},
                                      "return_total": float(ret @ self.env_omega), "terminated": bool(terminated[i]),
                                      **_episode_metrics(infos, i)}))
            self._ep_return[i] = 0.0
            self._ep_length[i] = 0
        self._obs = next_obs
        return episodes

    def _log_values(self) -> dict[str, float]:
        lr = self.learning_rates()
        return {**{f"train/{k}": v for k, v in self.schedule_values().items()},
                "train/updates": float(self.num_updates), "train/critic_lr": lr["critic"],
                "train/actor_lr": lr["actor"], **{f"health/{k}": v for k, v in self.health().items()}}

    def health(self, rows: int = core.HEALTH_ROWS) -> dict[str, float]:
        """:func:`core.training_health` on the newest ``rows`` observations of the replay buffer (no
        random draw, so logging leaves the run's RNG streams alone); {} while the buffer is empty."""
        n = len(self.buffer)
        if n == 0:
            return {}
        idx = (self.buffer.pos - 1 - np.arange(min(rows, n))) % n
        return core.training_health(self.critic, self.actor, self._tensor(self.buffer.obs[idx]), self.omega)

    # ------------------------------------------------------------------ persistence (what a checkpoint holds)
    def _state(self, full: bool) -> dict[str, Any]:
        state: dict[str, Any] = {
            "spaces": {"param_space": self.pspace.to_dict(), "obs_shape": list(self.obs_shape),
                       "env_reward_dim": self.env_reward_dim},
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "counters": {"num_updates": self.num_updates},
        }
        if full:
            state.update({
                "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "buffer": self.buffer.state_dict(), "rng": self.rng.bit_generator.state,
                "collect": {"update_credit": self._update_credit, "schedule_total": self._schedule_total,
                            "obs": self._obs, "ep_return": self._ep_return, "ep_length": self._ep_length,
                            "num_envs": self.num_envs},
            })
        return state

    def _snapshot_target(self) -> Any:
        return self.env

    @classmethod
    def _config_from_dict(cls, d: Mapping[str, Any]) -> HPAMoECConfig:
        return config_from_dict(d)

    @classmethod
    def _restore(cls, ckpt: Mapping[str, Any], cfg: HPAMoECConfig, env: Any, restored_env: bool,
                 run_dir: Any) -> "HPAMoEC":
        agent = cls(env, cfg, run_dir=run_dir, _spaces=ckpt["spaces"])
        agent.actor.load_state_dict(ckpt["actor"])
        agent.critic.load_state_dict(ckpt["critic"])
        agent.num_timesteps = int(ckpt["counters"]["num_timesteps"])
        agent.num_updates = int(ckpt["counters"]["num_updates"])
        if "actor_target" not in ckpt:  # a networks-only step checkpoint: prediction / fine-tuning
            agent.actor_target.load_state_dict(ckpt["actor"])
            agent.critic_target.load_state_dict(ckpt["critic"])
            return agent
        agent.actor_target.load_state_dict(ckpt["actor_target"])
        agent.critic_target.load_state_dict(ckpt["critic_target"])
        agent.actor_opt.load_state_dict(ckpt["actor_opt"])
        agent.critic_opt.load_state_dict(ckpt["critic_opt"])
        agent.buffer.load_state_dict(ckpt["buffer"])
        agent.rng.bit_generator.state = ckpt["rng"]
        col = ckpt["collect"]
        agent._update_credit, agent._schedule_total = col["update_credit"], col["schedule_total"]
        if restored_env and col["num_envs"] == agent.num_envs:
            agent._obs, agent._ep_return, agent._ep_length = col["obs"], col["ep_return"], col["ep_length"]
        else:  # continue from a fresh reset of the given env (not bit-identical to an uninterrupted run)
            agent._obs = None
            agent._env_reset_seed = cfg.seed + agent.num_timesteps
        return agent
