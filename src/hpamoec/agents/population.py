"""P independent HPA-MoEC agents trained in lockstep in one process (docs/performance.md,
"Populations"), after PureJaxRL/Stoix: the members' networks are one batched set of tensors
with a leading member axis, and every tensor step of Algorithm 1 runs once for all members.

- **What a member is.** A :class:`PopulationMember` is an ordinary :class:`HPAMoEC` (its own
  seed, omega, env of B roads, replay buffer, NumPy RNG stream, :class:`RunLoop` and run folder).
  Its checkpoints are HPA-MoEC checkpoints, so a member's run folder looks exactly like a single
  run's: ``HPAMoEC.load`` restores it, ``hpamoec evaluate`` and ``report`` read it unchanged.
- **What is batched.** The population holds each network tensor once, stacked ``[P, ...]``
  (critics ``P x (N*M)`` ensemble members, actors ``P``), the replay arrays ``[P, capacity, ...]``
  (each member's buffer is a view of its row) and one Adam per network over the stacked tensors
  (element-wise, so each member's moments are its own). Targets, losses, gradients, Adam, soft
  updates, the uncertainty exploration and the greedy/random branches run through
  ``torch.func.vmap`` of the single agent's own functions (agents/core.py,
  :func:`critic_objective`), so there is one formula and no Python loop over members in them.
- **What is shared with the single agent.** Both are a :class:`~hpamoec.agents.lockstep.Lockstep`
  (P = 1 for the agent alone): the acting branches, the RNG draws, the update cadence and the
  training loop are written once there; this class supplies only its vmapped tensor calls.
- **What stays per member.** The RNG draws (each member consumes its own NumPy stream in the same
  order as it would alone: that is what makes a member learn what it learns alone), the env steps
  (P vector envs stepped one after the other, each B roads) and the bookkeeping of episode rows.
- **Members may differ** in ``seed`` and ``omega`` (the env's ``reward.weights`` follow omega).
  Every other setting must be equal (one-line error naming the field): they share the tensor
  shapes, the schedules and the update cadence.
- **Exactness.** A member's weights after n updates equal the same agent's alone to float32
  tolerance, not bit for bit: the vmapped matmuls and reductions of a ``[P, ...]`` batch may
  accumulate in a different order than the unbatched ones (tests/agents/test_population.py).
  Resuming a population from its members' checkpoints is exact.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import nn
from torch.func import functional_call, vmap

from hpamoec.agents import core, step as train_step
from hpamoec.agents.buffer import ReplayBuffer
from hpamoec.agents.config import HPAMoECConfig
from hpamoec.agents.hpamoec import HPAMoEC, UpdateStats, batch_tensors, check_finite, critic_objective, make_adam
from hpamoec.agents.lockstep import Lockstep

NETS = ("critic", "actor", "critic_target", "actor_target")
MAY_DIFFER = ("seed", "omega")  # settings members may differ in (docs/performance.md, "Populations")


class PopulationMember(HPAMoEC):
    """One member: an HPA-MoEC agent whose tensors live in its population between checkpoints.

    Writing its state (``save``, the run loop's checkpoints) or predicting first copies its slice
    of the population's tensors into its own modules, so it behaves as the agent it is alone.
    """

    population: "HPAMoECPopulation | None" = None
    index: int = 0

    def _sync(self) -> None:
        if self.population is not None:
            self.population._sync_member(self.index)

    def _state(self, full: bool) -> dict[str, Any]:
        self._sync()
        return super()._state(full)

    def predict(self, obs: Any, deterministic: bool = True):
        self._sync()
        return super().predict(obs, deterministic)

    def _log_values(self) -> dict[str, float]:
        self._sync()  # the health signals read the member's own modules
        return super()._log_values()


class _Nets(nn.Module):
    """One member's four networks: the template ``functional_call`` fills with a member's slice."""

    def __init__(self, critic: nn.Module, actor: nn.Module, critic_target: nn.Module, actor_target: nn.Module):
        super().__init__()
        self.critic, self.actor, self.critic_target, self.actor_target = critic, actor, critic_target, actor_target

    def forward(self, fn: Callable[..., Any], *args: Any) -> Any:
        return fn(self, *args)


def _check_compatible(members: Sequence[HPAMoEC]) -> None:
    first = members[0]
    c0 = dataclasses.asdict(first.config)
    for p, m in enumerate(members[1:], start=1):
        for name, v in dataclasses.asdict(m.config).items():
            if name not in MAY_DIFFER and v != c0[name]:
                raise ValueError(f"population member {p}: config.{name} = {v!r} differs from member 0's "
                                 f"{c0[name]!r}; members may differ only in {', '.join(MAY_DIFFER)}")
        if (m.num_envs, m.obs_shape, m.pspace.dims, m.N) != (first.num_envs, first.obs_shape, first.pspace.dims, first.N):
            raise ValueError(f"population member {p}: env (roads {m.num_envs}, obs {m.obs_shape}, params "
                             f"{m.pspace.dims}) differs from member 0's (roads {first.num_envs}, obs "
                             f"{first.obs_shape}, params {first.pspace.dims})")
        if (m.num_timesteps, m.num_updates, len(m.buffer), m.buffer.pos) != (
                first.num_timesteps, first.num_updates, len(first.buffer), first.buffer.pos):
            raise ValueError(f"population member {p} is at step {m.num_timesteps} / update {m.num_updates}, "
                             f"member 0 at {first.num_timesteps} / {first.num_updates}; members train in lockstep")


class HPAMoECPopulation(Lockstep):
    """P HPA-MoEC agents (``members``, built with :meth:`build` or restored with :meth:`load`)."""

    def __init__(self, members: Sequence[PopulationMember]):
        if not members:
            raise ValueError("a population needs at least one member")
        _check_compatible(members)
        self.members = list(members)
        self.P = len(members)
        m0 = self.members[0]
        self.config: HPAMoECConfig = m0.config
        self.device = m0.device
        # the stacked tensors: "critic.net.weights.0" -> [P, ...]; learnable ones are leaves with grad
        self.tensors: dict[str, torch.Tensor] = {}
        self._keys: dict[str, list[str]] = {}
        for net in NETS:
            mods = [getattr(m, net) for m in self.members]
            state = [mod.state_dict() for mod in mods]
            self._keys[net] = list(state[0])
            learn = {k for k, _ in mods[0].named_parameters()} if net in ("critic", "actor") else set()
            for k in self._keys[net]:
                t = torch.stack([s[k].detach() for s in state]).to(self.device).contiguous()
                self.tensors[f"{net}.{k}"] = t.requires_grad_(k in learn)
        self._template = _Nets(*[copy.deepcopy(getattr(m0, net)) for net in NETS]).to("meta")
        self._params = {net: [self.tensors[f"{net}.{k}"] for k, _ in getattr(m0, net).named_parameters()]
                        for net in NETS}
        cfg = self.config
        self._step: Any = None  # step.update_step, eager or compiled (chosen at the first update)
        self.critic_opt = make_adam(self._params["critic"], cfg.critic_lr, cfg.adam)
        self.actor_opt = make_adam(self._params["actor"], cfg.actor_lr, cfg.adam)
        for net, opt in (("critic", self.critic_opt), ("actor", self.actor_opt)):
            self._load_opt_state(opt, [getattr(m, f"{net}_opt") for m in self.members], self._params[net])
        self.omega = torch.stack([m.omega for m in self.members])  # [P, N]
        # replay: [P, capacity, ...]; each member's buffer becomes a view of its row
        self.replay = {f: np.stack([getattr(m.buffer, f) for m in self.members]) for f in ReplayBuffer.FIELDS}
        for p, m in enumerate(self.members):
            m.population, m.index = self, p
            for f in ReplayBuffer.FIELDS:
                setattr(m.buffer, f, self.replay[f][p])

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(cls, envs: Sequence[Any], configs: Sequence[HPAMoECConfig],
              run_dirs: Sequence[str | Path | None] | None = None) -> "HPAMoECPopulation":
        """New members, member p on ``envs[p]`` with ``configs[p]`` writing to ``run_dirs[p]``; each
        is initialised exactly as ``HPAMoEC(envs[p], configs[p])`` would be."""
        if len(envs) != len(configs) or (run_dirs is not None and len(run_dirs) != len(configs)):
            raise ValueError(f"a population needs one env, config (and run folder) per member; got {len(envs)} "
                             f"envs, {len(configs)} configs" + ("" if run_dirs is None else f", {len(run_dirs)} run folders"))
        dirs = list(run_dirs) if run_dirs is not None else [None] * len(configs)
        return cls([PopulationMember(e, c, run_dir=d) for e, c, d in zip(envs, configs, dirs)])

    @classmethod
    def load(cls, checkpoints: Sequence[str | Path], envs: Sequence[Any] | None = None,
             device: str | None = None) -> "HPAMoECPopulation":
        """The population of the members' checkpoints (each ``RUN_DIR/checkpoints/latest.pt``; the
        run folders are theirs). ``envs=None``: each member's env snapshot (exact resume)."""
        envs = list(envs) if envs is not None else [None] * len(checkpoints)
        return cls([PopulationMember.load(c, env=e, device=device) for c, e in zip(checkpoints, envs)])

    def member(self, p: int) -> PopulationMember:
        """Member ``p`` with its modules up to date (``predict``, ``save``, ``num_updates``...)."""
        self._sync_member(p)
        return self.members[p]

    # ------------------------------------------------------------------ state in and out
    @staticmethod
    def _load_opt_state(opt: torch.optim.Optimizer, member_opts: Sequence[torch.optim.Optimizer],
                        params: list[torch.Tensor]) -> None:
        states = [o.state_dict()["state"] for o in member_opts]
        if not states[0]:
            return
        for i, param in enumerate(params):
            st = [s[i] for s in states]
            opt.state[param] = {"step": st[0]["step"].clone(),
                                **{k: torch.stack([s[k] for s in st]).to(param.device) for k in ("exp_avg", "exp_avg_sq")}}

    def _sync_member(self, p: int) -> None:
        """Copy member ``p``'s slice of the stacked tensors and Adam moments into its own modules."""
        m = self.members[p]
        with torch.no_grad():
            for net in NETS:
                getattr(m, net).load_state_dict({k: self.tensors[f"{net}.{k}"][p] for k in self._keys[net]})
        for net, opt in (("critic", self.critic_opt), ("actor", self.actor_opt)):
            mine = getattr(m, f"{net}_opt")
            state = {}
            for i, param in enumerate(self._params[net]):
                st = opt.state.get(param)
                if st:
                    state[i] = {"step": st["step"].clone(), "exp_avg": st["exp_avg"][p].clone(),
                                "exp_avg_sq": st["exp_avg_sq"][p].clone()}
            mine.load_state_dict({"state": state, "param_groups": mine.state_dict()["param_groups"]})

    # ------------------------------------------------------------------ batched calls
    def _vmap(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(nets, *member_args)`` for every member at once (args with a leading member axis)."""
        def call(state: dict[str, torch.Tensor], *a: Any) -> Any:
            return functional_call(self._template, state, (fn, *a))

        return vmap(call)(self.tensors, *args)

    def _act(self, obs: np.ndarray, explore: bool, warmup: bool = False
             ) -> tuple[np.ndarray, np.ndarray, list[dict[str, np.ndarray]]]:
        """Every member's :meth:`HPAMoEC._act` at once (:meth:`Lockstep._act_members`): options
        [P, B], parameters [P, B, D], infos."""
        return self._act_members(obs, explore, warmup)

    # the tensor calls of the lockstep (agents/lockstep.py), vmapped over the members
    def _actor_mu(self, s: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self._vmap(lambda n, x: n.actor(x), s)

    def _explore_params(self, s: torch.Tensor, mu: torch.Tensor, varsigma: float) -> tuple[torch.Tensor, ...]:
        cfg = self.config

        def explore_fn(n, x, a, om):
            pe = core.explore_parameters(n.critic, x, a, om, varsigma, cfg.num_candidates, cfg.normalize_gradient)
            return pe.params, pe.sigma2, pe.q_all, pe.sigma2_mu

        with torch.no_grad():
            return self._vmap(explore_fn, s, mu, self.omega)

    def _options_at_mu(self, s: torch.Tensor, mu: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            q = self._vmap(lambda n, x, a: n.critic.q_all_options(x, a), s, mu)  # [P, N, M, B, K]
            sig = vmap(core.epistemic_uncertainty)(q, self.omega).cpu().numpy()
            greedy = vmap(core.q_all)(q, self.omega).argmax(dim=-1).cpu().numpy()
        return sig, greedy

    def _update_members(self) -> list[UpdateStats]:
        return self._update()

    def _critic_loss(self, *batch: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Every member's :func:`critic_objective` at once: losses [P], diagnostics [P, ...]."""
        cfg = self.config

        def critic_fn(n, *b):
            return critic_objective(n.critic, n.critic_target, n.actor_target, *b, cfg.gamma, cfg.loss_weights)

        return self._vmap(critic_fn, *batch, self.omega)

    def _actor_loss(self, obs: torch.Tensor) -> torch.Tensor:
        """Every member's Eq. L_mu at once: [P]."""
        return self._vmap(lambda n, x, om: core.actor_loss(n.critic, n.actor, x, om), obs, self.omega)

    def _update(self) -> list[UpdateStats]:
        """One gradient update of every member (Algorithm 1, lines 11-21), batched."""
        cfg, m0, P = self.config, self.members[0], self.P
        # line 11: each member samples its own batch from its own stream (ReplayBuffer.sample's draw)
        idx = np.stack([m.rng.integers(0, len(m0.buffer), size=cfg.batch_size) for m in self.members])
        rows = np.arange(P)[:, None]
        batch = batch_tensors({f: self.replay[f][rows, idx] for f in ReplayBuffer.FIELDS}, self.device)
        step = m0.num_updates + 1
        if self._step is None:
            self._step = train_step.choose_step(m0.uses_compiled_step())
        # lines 12-21 (agents/step.py), each member's gradient its own
        diag_t, a_loss = train_step.run_step(self._step, self._critic_loss, self._actor_loss, batch, self._params,
                                             {"critic": self.critic_opt, "actor": self.actor_opt},
                                             m0.learning_rates(), cfg.adam, cfg.tau, cfg.max_grad_norm, P)
        diag, a_vals = diag_t.tolist(), a_loss.tolist()
        if cfg.check_finite:
            for p in range(P):
                check_finite(diag[p], None, step, m0.num_timesteps, f" in population member {p}")
                check_finite(diag[p], a_vals[p], step, m0.num_timesteps, f" in population member {p}")
        for m in self.members:
            m.num_updates = step
        return [UpdateStats.from_values(diag[p], a_vals[p]) for p in range(P)]

    # ------------------------------------------------------------------ training
    @property
    def num_timesteps(self) -> int:
        """Transitions collected by each member (all members are at the same step)."""
        return self.members[0].num_timesteps

    def learn(self, total_timesteps: int | None = None, callback: Callable[[Any], Any] | None = None,
              progress_bar: bool = False) -> "HPAMoECPopulation":
        """Train every member to ``total_timesteps`` transitions (each), as ``HPAMoEC.learn`` does
        for one: each member's loop writes its own run folder. ``callback(member)`` runs after every
        vector step for each member; one returning False stops all members after that step."""
        opened: list[PopulationMember] = []
        try:
            totals = []
            for p, m in enumerate(self.members):
                totals.append(m._begin_learn(total_timesteps, callback, progress_bar and p == 0))
                opened.append(m)
            self._train_members(totals[0])  # agents/lockstep.py, as the agent alone
            for m in self.members:
                m._end_learn()
        finally:
            for m in opened:
                m.loop.close()
        return self
