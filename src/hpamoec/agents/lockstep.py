"""Algorithm 1's acting, update cadence and training loop, written once for P HPA-MoEC learners in
lockstep (PureJaxRL's shape: every array has a leading member axis P).

The single agent is a lockstep of one (:class:`~hpamoec.agents.hpamoec.HPAMoEC`, P = 1, its own
modules); a population is a lockstep of its P members (:class:`~hpamoec.agents.population.
HPAMoECPopulation`, the members' stacked tensors under ``torch.func.vmap``). Both inherit
:class:`Lockstep`, which owns every branch, RNG draw and count; they supply only the tensor calls:

- ``_actor_mu(s)``: mu(s) ``[P, B, D]`` for observations ``s`` ``[P, B, obs_dim]``;
- ``_explore_params(s, mu, varsigma)``: :func:`core.explore_parameters`'s selected a_o, sigma^2_e
  and Q_all at it, and sigma^2_e at mu(s), each ``[P, B, ...]``;
- ``_options_at_mu(s, mu)``: sigma^2_e(s, o, mu(s)_o) ``[P, B, K]`` and the greedy option ``[P, B]``
  (NumPy);
- ``_update_members()``: one gradient update of every member, its :class:`UpdateStats` per member.

Each member draws from its own NumPy stream in the order it would alone (that is what makes a
population member learn what the agent learns alone, tests/agents/test_population.py).

Where a change to acting goes (one place for the agent and the population):

- **warm-up policy** (the actions before ``learning_starts`` transitions): :meth:`Lockstep._warmup_actions`;
- **an exploration rule** (``HPAMoECConfig.exploration``): a method beside
  :meth:`Lockstep._uncertainty_actions` / :meth:`Lockstep._epsilon_actions`, chosen in
  :meth:`Lockstep._explore_actions`;
- **a check of what exploration drew** (every rule's options and parameters): :meth:`Lockstep._guarded`,
  which the warm-up and every rule return through (the MOBIL guard, ``exploration_guard``).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch

from hpamoec.agents import core
from hpamoec.envs.actions import LK

Actions = tuple[np.ndarray, np.ndarray, list[dict[str, np.ndarray]]]  # options [P, B], params [P, B, D], infos


def uncertainty_info(sig: np.ndarray, sig_mu: np.ndarray, options: np.ndarray, explored: np.ndarray,
                     temperature: float) -> dict[str, np.ndarray]:
    """The uncertainty branch's diagnostics of one agent's rows (docs/agent.md, "Exploration scale")."""
    probs = core.softmax_probs(sig, temperature)
    return {"sigma2": sig_mu, "explored": explored, "option_entropy": core.entropy(probs[explored]),
            "picked_most_uncertain": options[explored] == sig[explored].argmax(axis=-1)}


class Lockstep:
    """Acting, update cadence and the training loop of ``members`` (HPA-MoEC agents) in lockstep.

    A subclass provides ``members``, ``config``, ``device`` and the four tensor calls of the module
    doc. The members share the config (but seed and omega), the number of roads and the step count.
    """

    members: Sequence[Any]  # HPAMoEC agents: rng, pspace, buffer, loop, schedule_values(), _step_env()
    config: Any
    device: torch.device

    # ------------------------------------------------------------------ the tensor calls a subclass supplies
    def _actor_mu(self, s: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def _explore_params(self, s: torch.Tensor, mu: torch.Tensor, varsigma: float) -> tuple[torch.Tensor, ...]:
        raise NotImplementedError

    def _options_at_mu(self, s: torch.Tensor, mu: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _update_members(self) -> list[Any]:
        raise NotImplementedError

    # ------------------------------------------------------------------ acting (Algorithm 1, lines 3-6)
    def _act_members(self, obs: np.ndarray, explore: bool, warmup: bool = False) -> Actions:
        """Every member's options [P, B], normalised parameters [P, B, D] and diagnostics for the
        observations ``obs`` [P, B, ...]: warm-up (``explore`` and ``warmup``), exploration
        (``explore``) or the deterministic policy."""
        if explore and warmup:
            return self._guarded(obs, self._warmup_actions(obs))
        P, B = obs.shape[:2]
        s = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(P, B, -1), device=self.device)
        mu = self._actor_mu(s)
        if explore:
            return self._guarded(obs, self._explore_actions(s, mu))
        cfg = self.config
        sig, greedy = self._options_at_mu(s, mu)
        # greedy, or the authors' least-uncertain option (test_option)
        options = core.deterministic_options(cfg.test_option, greedy, sig, cfg.test_threshold)
        return options, mu.cpu().numpy().astype(np.float64), [{"sigma2": sig[p]} for p in range(len(sig))]

    def _warmup_actions(self, obs: np.ndarray) -> Actions:
        """The warm-up policy (training, before ``learning_starts`` transitions): uniform random
        options and parameters, each member from its own stream. ``obs`` [P, B, ...]; a warm-up
        that acts otherwise (e.g. a scripted driver on each member's ``env``) replaces this body."""
        m0 = self.members[0]
        B, K, D = obs.shape[1], m0.pspace.num_options, m0.pspace.param_dim
        draws = [(m.rng.integers(0, K, size=B), m.rng.uniform(-1.0, 1.0, size=(B, D))) for m in self.members]
        options, params = np.stack([o for o, _ in draws]), np.stack([a for _, a in draws])
        if self.config.warmup == "rule-hybrid":  # an extension (docs/agent.md, "Extensions beyond the paper")
            for p, m in enumerate(self.members):
                options[p], params[p] = m.scripted_actions(obs[p], params[p])
        return options, params, [{"warmup": np.ones(B, bool)} for _ in self.members]

    def _guarded(self, obs: np.ndarray, acts: Actions) -> Actions:
        """The exploration guard (``config.exploration_guard``, an extension; docs/agent.md,
        "Extensions beyond the paper"): a drawn option (a warm-up row, or a row the rule marks
        ``explored``) whose lane change MOBIL's safety criterion refuses on the state becomes LK;
        ``vetoed`` [B] records which. No RNG draw, so ``'none'`` acts exactly as before."""
        if self.config.exploration_guard == "none":
            return acts
        options, params, infos = acts
        for p, m in enumerate(self.members):
            drawn = infos[p]["warmup"] if "warmup" in infos[p] else infos[p]["explored"]  # every rule marks its rows
            safe = m.scripted_driver.safe_options(obs[p])
            veto = drawn & ~safe[np.arange(len(safe)), options[p]]
            options[p] = np.where(veto, LK, options[p])
            infos[p]["vetoed"] = veto
        return options, params, infos

    def _explore_actions(self, s: torch.Tensor, mu: torch.Tensor) -> Actions:
        """The exploring actions at the current schedule values (Algorithm 1, line 22): the rule of
        ``config.exploration``. Every rule returns through here to :meth:`_guarded`, the check of what
        exploration drew (options [P, B], parameters [P, B, D])."""
        rule = self._uncertainty_actions if self.config.exploration == "uncertainty" else self._epsilon_actions
        return rule(s, mu, self.members[0].schedule_values())

    def _uncertainty_actions(self, s: torch.Tensor, mu: torch.Tensor, sched: dict[str, float]) -> Actions:
        """Algorithm 1 lines 4-6: sigma^2_e and G (Eqs. sigma_e,i, sigma_e, gradient), a_o (Eqs. A^-,
        a_o_select), then o (Eqs. sigma_e_s, o_select, epsilon), one uniform draw per road and member."""
        cfg, B = self.config, s.shape[1]
        params, sig2, qa, sig_mu = self._explore_params(s, mu, sched["varsigma"])
        sig = sig2.cpu().numpy().astype(np.float64)
        u = np.stack([m.rng.random(B) for m in self.members])
        options, explored = core.choose_options(sig, qa.cpu().numpy(), sched["varsigma"], cfg.sigma_threshold, u,
                                                cfg.softmax_temperature)
        sig_mu = sig_mu.cpu().numpy()
        return options, params.cpu().numpy().astype(np.float64), [
            uncertainty_info(sig[p], sig_mu[p], options[p], explored[p], cfg.softmax_temperature)
            for p in range(len(self.members))]

    def _epsilon_actions(self, s: torch.Tensor, mu: torch.Tensor, sched: dict[str, float]) -> Actions:
        """The ablations' random exploration or the authors' gate (:func:`core.epsilon_options`):
        epsilon-gated options and Gaussian parameter noise, each member's draws in its own order
        (the epsilon draw, the random option, the noise)."""
        cfg, m0, B = self.config, self.members[0], s.shape[1]
        K, D = m0.pspace.num_options, m0.pspace.param_dim
        sig, greedy = self._options_at_mu(s, mu)
        draws = [(m.rng.random(B), m.rng.integers(0, K, size=B), m.rng.normal(0.0, sched["noise_std"], size=(B, D)))
                 for m in self.members]
        options, random_opt = core.epsilon_options(cfg.exploration, np.stack([u for u, _, _ in draws]),
                                                   np.stack([o for _, o, _ in draws]), greedy, sig, sched["epsilon"],
                                                   cfg.gate_threshold)
        params = np.clip(mu.cpu().numpy().astype(np.float64) + np.stack([z for _, _, z in draws]), -1.0, 1.0)
        return options, params, [{"sigma2": sig[p], "explored": random_opt[p]} for p in range(len(self.members))]

    # ------------------------------------------------------------------ cadence and training (lines 7-25)
    def _maybe_update(self) -> None:
        """``updates_per_step`` gradient updates per collected transition once the buffer holds
        ``max(learning_starts, batch_size)``; the fraction carries over (``_update_credit``)."""
        cfg, m0 = self.config, self.members[0]
        if len(m0.buffer) < max(cfg.learning_starts, cfg.batch_size):
            return
        credit = m0._update_credit + m0.num_envs * cfg.updates_per_step
        n = int(credit)
        for m in self.members:
            m._update_credit = credit - n
        for _ in range(n):
            for m, stats in zip(self.members, self._update_members()):
                m.loop.accumulate(stats.as_dict())

    def _train_members(self, total: int) -> None:
        """Train every member to ``total`` transitions: act for all (lines 3-6), step each member's
        roads and store (lines 7-10), update (lines 11-22), then each member's run loop; stops after
        a step where any member's callback asked to."""
        cfg, m0 = self.config, self.members[0]
        for m in self.members:
            m._start_roads(total)
        while m0.num_timesteps < total:
            obs = np.stack([np.asarray(m._obs, dtype=np.float32).reshape(m.num_envs, -1) for m in self.members])
            options, params, infos = self._act_members(obs, explore=True, warmup=len(m0.buffer) < cfg.learning_starts)
            episodes = [m._step_env(options[p], params[p], infos[p]) for p, m in enumerate(self.members)]
            self._maybe_update()
            go = [m.loop.after_step(ep) for m, ep in zip(self.members, episodes)]
            if not all(go):
                break
