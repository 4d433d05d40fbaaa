"""The formulas of HPA-MoEC (§III.B-C) as small functions on tensors, each named by its LaTeX label.

Shapes: ``N`` objectives, ``M`` critics per ensemble, ``B`` batch, ``K`` options, ``D`` = sum of all
options' parameter sizes. Q-value tensors are ``[N, M, B, K]`` (every option) or ``[N, M, B]`` (the
taken option). Parameters are in normalised units ([-1, 1] per entry; the env's Box is an affine map).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hpamoec.agents.health import OPTION_NAMES, OPTION_PARAMETERS
from hpamoec.agents.networks import Actor, MultiPassCritic


@dataclass(frozen=True)
class Targets:
    y_ij: torch.Tensor  # [N, M, B]  Eq. y_ij (each critic's own target net)
    y_i: torch.Tensor  # [N, B]     Eq. y_i (ensemble mean of the target critics)
    y_all: torch.Tensor  # [B]      Eq. y_all (r_all and Q'_all)


def ensemble_mean(q: torch.Tensor) -> torch.Tensor:
    """Qbar_i = (1/M) sum_j Q_ij (Eq. Q_i): mean over the critic axis 1."""
    return q.mean(dim=1)


def q_all(q: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """Q_all = sum_i omega_i Qbar_i (Eq. Q_all). ``q``: ``[N, M, ...]`` -> ``[...]``."""
    qbar = ensemble_mean(q)
    return torch.tensordot(omega, qbar, dims=([0], [0]))


@torch.no_grad()
def compute_targets(critic_target: MultiPassCritic, actor_target: Actor, next_obs: torch.Tensor,
                    rewards: torch.Tensor, not_terminal: torch.Tensor, omega: torch.Tensor,
                    gamma: float) -> Targets:
    """The three TD targets with the target networks mu', Q'_ij (no gradient).

    ``rewards``: ``[B, N]``; ``not_terminal``: ``[B]`` (0 where the episode *terminated*; a
    truncated episode still bootstraps).
    """
    a_next = actor_target(next_obs)  # mu'(s_{t+1})
    qn = critic_target.q_all_options(next_obs, a_next)  # [N, M, B, K]
    disc = gamma * not_terminal  # [B]
    r = rewards.T  # [N, B]
    y_ij = r.unsqueeze(1) + disc * qn.max(dim=-1).values  # max over o per critic
    y_i = r + disc * ensemble_mean(qn).max(dim=-1).values  # max over o of Qbar'_i
    r_all = omega @ r  # r_all = sum_i omega_i r_i
    y_all = r_all + disc * q_all(qn, omega).max(dim=-1).values  # max over o of Q'_all
    return Targets(y_ij, y_i, y_all)


def critic_losses(q: torch.Tensor, targets: Targets, omega: torch.Tensor,
                  loss_weights: tuple[float, float, float, float]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Eqs. L_ij, L_i, L_all, L_conv and L_Q_ij for the taken action; ``q``: ``[N, M, B]``.

    Each critic minimises its own L(theta_ij) = lambda . [L_ij, L_i, L_all, L_conv]. Summing these
    over critics would count L_i M times and L_all N*M times; the scalar we differentiate is instead
    ``lambda1 sum_ij L_ij + lambda2 sum_i L_i + lambda3 L_all + lambda4 sum_ij L_conv,ij``, whose
    gradient w.r.t. theta_ij is exactly grad L(theta_ij) (theta_ij enters L_i only for its own i).
    Batch means throughout. Returned terms for logging are averaged over critics / objectives.
    """
    l1, l2, l3, l4 = loss_weights
    qbar = ensemble_mean(q)  # [N, B]
    L_ij = 0.5 * (targets.y_ij - q).pow(2).mean(dim=-1)  # [N, M]
    L_i = 0.5 * (targets.y_i - qbar).pow(2).mean(dim=-1)  # [N]
    L_all = 0.5 * (targets.y_all - q_all(q, omega)).pow(2).mean()
    # decision, docs/paper-notes.md: the ensemble mean in L_conv is a stop-gradient target (pulls each critic to it).
    L_conv = 0.5 * (q - qbar.detach().unsqueeze(1)).pow(2).mean(dim=-1)  # [N, M]
    total = l1 * L_ij.sum() + l2 * L_i.sum() + l3 * L_all + l4 * L_conv.sum()
    terms = {"L_ij": L_ij.mean(), "L_i": L_i.mean(), "L_all": L_all, "L_conv": L_conv.mean()}
    return total, terms


def actor_loss(critic: MultiPassCritic, actor: Actor, obs: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """Eq. L_mu with mu(s_t) (the printed mu(s_{t+1}) is a typo, docs/agent.md), batch mean:

    -(1/M) sum_i omega_i sum_j sum_o Q_ij(s_t, o, mu(s_t)). Critic weights are detached: only
    the actor receives gradient.
    """
    q = critic.q_all_options(obs, actor(obs), detach_params=True)  # [N, M, B, K]
    per_obj = q.sum(dim=(1, 3)).mean(dim=-1)  # sum_j sum_o, batch mean -> [N]
    return -(omega @ per_obj) / critic.M


def epistemic_uncertainty(q: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """sigma^2_e = sum_i omega_i Var_j Q_ij (Eqs. sigma_e,i and sigma_e); ``[N, M, ...]`` -> ``[...]``.

    Interpretation: the population variance (1/M), so M = 1 gives 0 rather than NaN.
    """
    var_i = q.var(dim=1, unbiased=False)
    return torch.tensordot(omega, var_i, dims=([0], [0]))


@dataclass(frozen=True)
class ParameterExploration:
    params: torch.Tensor  # [B, D] the selected a_o of every option (Eq. a_o_select)
    sigma2: torch.Tensor  # [B, K] sigma^2_e(s, o, a_o) at the selected a_o
    q_all: torch.Tensor  # [B, K] Q_all(s, o, a_o) at the selected a_o
    sigma2_mu: torch.Tensor  # [B, K] sigma^2_e(s, o, mu(s)_o) (logged)
    gradient: torch.Tensor  # [B, D] G of Eq. gradient (before normalisation)


def uncertainty_gradient(critic: MultiPassCritic, obs: torch.Tensor, params: torch.Tensor,
                         omega: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """G = grad_{a_o} sigma^2_e(s, o, a_o) at a_o = ``params`` (Eq. gradient), by autograd.

    Pass o sees only a_o, so the slice of option o in the returned ``[B, D]`` gradient is exactly
    d sigma^2_e(s, o, a_o) / d a_o. Also returns sigma^2_e and Q_all at ``params`` (``[B, K]``).
    ``torch.func.grad`` (not ``torch.autograd.grad``) so a population can ``vmap`` it over members
    (agents/population.py); it differentiates with respect to ``params`` only, under ``no_grad`` too.
    """
    def sigma_sum(a: torch.Tensor):
        q = critic.q_all_options(obs, a, detach_params=True)
        sig = epistemic_uncertainty(q, omega)  # [B, K]
        return sig.sum(), (sig.detach(), q_all(q.detach(), omega))

    grad, (sig, qa) = torch.func.grad(sigma_sum, has_aux=True)(params.detach())
    return grad, sig, qa


def option_norms(vec: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Euclidean norm of each option's slice, broadcast back to ``[B, D]``."""
    per_opt = torch.sqrt(vec.pow(2) @ mask.T)  # [B, K]
    return per_opt @ mask  # [B, D]


@torch.no_grad()
def explore_parameters(critic: MultiPassCritic, obs: torch.Tensor, mu: torch.Tensor, omega: torch.Tensor,
                       varsigma: float, num_candidates: int, normalize: bool = True) -> ParameterExploration:
    """Eqs. A^- and a_o_select: per option, the candidate of largest sigma^2_e among
    sat(mu(s) + (k varsigma / K) G), k = 1..K (docs/paper-notes.md H5: every k, not a random draw).

    ``normalize`` (decision, docs/paper-notes.md) scales G per option to unit length first; a zero gradient gives
    K copies of mu(s).
    """
    grad, sig_mu, _ = uncertainty_gradient(critic, obs, mu, omega)
    mask = critic.mask
    step = grad
    if normalize:
        norms = option_norms(grad, mask)
        step = torch.where(norms > 0, grad / norms.clamp_min(1e-12), torch.zeros_like(grad))
    B, D = mu.shape
    k = torch.arange(1, num_candidates + 1, dtype=mu.dtype, device=mu.device).view(-1, 1, 1)
    cands = (mu.unsqueeze(0) + (k * varsigma / num_candidates) * step.unsqueeze(0)).clamp(-1.0, 1.0)  # [Kc, B, D]
    obs_rep = obs.unsqueeze(0).expand(num_candidates, *obs.shape).reshape(num_candidates * B, -1)
    q = critic.q_all_options(obs_rep, cands.reshape(num_candidates * B, D))  # [N, M, Kc*B, K]
    K = mask.shape[0]
    sig = epistemic_uncertainty(q, omega).reshape(num_candidates, B, K)
    qa = q_all(q, omega).reshape(num_candidates, B, K)
    best = sig.argmax(dim=0)  # [B, K]; sigma^2_e(s, o, .) depends on slice o only
    owner = mask.argmax(dim=0)  # [D] option owning each parameter entry
    params = cands.gather(0, best[:, owner].unsqueeze(0)).squeeze(0)
    sig_sel = sig.gather(0, best.unsqueeze(0)).squeeze(0)
    q_sel = qa.gather(0, best.unsqueeze(0)).squeeze(0)
    return ParameterExploration(params, sig_sel, q_sel, sig_mu, grad)


def softmax_probs(sigma2: np.ndarray, temperature: float = 1.0) -> np.ndarray:
    """Eq. epsilon: exp(sigma^2_e(s, o, a_o) / T) normalised over o (T = 1 in the paper)."""
    z = sigma2 / temperature
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def entropy(probs: np.ndarray) -> np.ndarray:
    """Shannon entropy [nats] of each row of ``probs`` ``[..., K]`` (log K = uniform, 0 = one option)."""
    p = np.clip(probs, 1e-300, 1.0)
    return -(probs * np.log(p)).sum(axis=-1)


def select_options(sigma2: np.ndarray, q_all_values: np.ndarray, varsigma: float, threshold: float,
                   rng: np.random.Generator, temperature: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Eq. o_select per env row: sample o from the softmax of sigma^2_e if varsigma sigma^2_e(s) >
    sigma^2_th (sigma^2_e(s) = mean over o, Eq. sigma_e_s), else argmax_o Q_all.

    ``sigma2``, ``q_all_values``: ``[B, K]``. Returns (options [B] int64, explored [B] bool). One
    uniform draw per row is consumed either way, so the RNG stream does not depend on the branch.
    """
    return choose_options(sigma2, q_all_values, varsigma, threshold, rng.random(sigma2.shape[0]), temperature)


def choose_options(sigma2: np.ndarray, q_all_values: np.ndarray, varsigma: float, threshold: float,
                   u: np.ndarray, temperature: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`select_options` given its uniform draws ``u`` (``sigma2.shape[:-1]``): any leading
    shape, so a population ``[P, B, K]`` selects in one call from its members' own draws."""
    sigma2_s = sigma2.mean(axis=-1)
    explore = varsigma * sigma2_s > threshold
    probs = softmax_probs(sigma2, temperature)
    sampled = np.minimum((np.cumsum(probs, axis=-1) < u[..., None]).sum(axis=-1), sigma2.shape[-1] - 1)
    greedy = q_all_values.argmax(axis=-1)
    return np.where(explore, sampled, greedy).astype(np.int64), explore


def epsilon_options(exploration: str, u: np.ndarray, random_options: np.ndarray, greedy: np.ndarray,
                    sigma2: np.ndarray, epsilon: float, gate_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """The option of the epsilon-gated explorations (not 'uncertainty'), any leading shape ``[..., B]``:

    - ``'random'`` (the ablations): ``random_options`` where ``u < epsilon``, else ``greedy``;
    - ``'authors-gate'`` (the authors' code, docs/paper-notes.md "Training recipes" R7): inside the
      same epsilon draw, the most uncertain option ``argmax_o sigma2`` when
      ``mean_o tanh(sigma2) >= gate_threshold``, else ``random_options``; outside it ``greedy``.

    ``sigma2`` ``[..., B, K]``: sigma^2_e(s, o, mu(s)_o). Returns (options int64, explored = u < epsilon).
    """
    explored = u < epsilon
    chosen = random_options
    if exploration == "authors-gate":
        chosen = np.where(gate_uncertain(sigma2, gate_threshold), np.tanh(sigma2).argmax(axis=-1), random_options)
    return np.where(explored, chosen, greedy).astype(np.int64), explored


def gate_uncertain(sigma2: np.ndarray, gate_threshold: float) -> np.ndarray:
    """Where the authors' gate takes the most uncertain option: ``mean_o tanh(sigma2) >= gate_threshold``
    (the authors' tanh(variance), agent:125-127, 154), ``[..., B, K]`` -> ``[..., B]`` bool."""
    return np.tanh(sigma2).mean(axis=-1) >= gate_threshold


def deterministic_options(test_option: str, greedy: np.ndarray, sigma2: np.ndarray, threshold: float) -> np.ndarray:
    """The deterministic policy's option, any leading shape: ``greedy``, or under ``'least-uncertain'``
    (the authors' test-time rule, docs/paper-notes.md "Training recipes" R8) ``argmin_o sigma2``
    where ``mean_o sigma2`` (no tanh, unlike training) exceeds ``threshold``. ``sigma2``
    ``[..., B, K]`` at mu(s)."""
    if test_option == "greedy":
        return greedy
    return np.where(sigma2.mean(axis=-1) > threshold, sigma2.argmin(axis=-1), greedy).astype(np.int64)


def decay(start: float, end: float, progress: float, shape: str = "exponential") -> float:
    """A value moving from ``start`` (progress 0) to ``end`` (progress >= 1), then constant."""
    p = min(max(progress, 0.0), 1.0)
    if shape == "exponential":
        return float(start * (end / start) ** p)
    return float(start + (end - start) * p)


def lr_factor(update: int, total_updates: float, schedule: str = "constant", end_factor: float = 1.0) -> float:
    """The step-size multiplier at ``update``: 1 ('constant'), or torch's ``LinearLR`` from 1 to
    ``end_factor`` over ``total_updates`` updates, then constant ('linear')."""
    if schedule == "constant":
        return 1.0
    return 1.0 + (end_factor - 1.0) * min(max(update / total_updates, 0.0), 1.0)


# first-layer tanh inputs beyond +-3 have tanh' < 0.01: such a unit passes almost no gradient
SATURATION_BOUND = 3.0
# an actor output beyond 0.99 in [-1, 1] sits at its bound (tanh' < 0.02)
PINNED_BOUND = 0.99
HEALTH_ROWS = 256  # the newest buffer rows the training-health signals of a progress row are measured on


def first_layer_inputs(critic: MultiPassCritic, obs: torch.Tensor, mu: torch.Tensor) -> torch.Tensor:
    """Every critic's first-layer inputs z [E, K*B, H] on ``obs`` with the parameters ``mu``."""
    return torch.matmul(critic.pass_inputs(obs, mu), critic.net.weights[0]) + critic.net.biases[0]


def first_layer_health(z: torch.Tensor) -> dict[str, float]:
    """``critic_saturated`` and ``critic_dead_units`` of first-layer inputs ``z`` [..., rows, units]."""
    return {"critic_saturated": float((z.abs() > SATURATION_BOUND).float().mean()),
            "critic_dead_units": float((z <= 0).all(dim=-2).float().mean())}


def option_share(options: torch.Tensor, num_options: int) -> float:
    """``top_option_share``: the share of the rows whose option is the most common one."""
    counts = torch.bincount(options.reshape(-1), minlength=num_options)
    return float(counts.max()) / max(1, options.numel())


def pinned_by_parameter(params: torch.Tensor, names: tuple[str, ...]) -> dict[str, float]:
    """``pinned_<name>``: the share of rows whose parameter column ``name`` is beyond +-0.99, one
    signal per column of ``params`` [B, len(names)] (docs/agent.md, "Training health")."""
    pinned = (params.abs() > PINNED_BOUND).float().mean(dim=0)
    return {f"pinned_{n}": float(v) for n, v in zip(names, pinned)}


def option_parameter_names(param_dims: tuple[int, ...]) -> tuple[str, ...]:
    """Column names of an actor's output: ``<option>_<parameter>`` with the options LLC, LK, RLC and
    the parameters (l, acc) of the hybrid action or (acc,) of DA-Mo's (agents/health.py; another
    env's option sizes give the parameters' indices)."""
    names = []
    for option, d in zip(OPTION_NAMES, param_dims):
        names += [f"{option}_{p}" for p in OPTION_PARAMETERS.get(d, range(d))]
    return tuple(names)


@torch.no_grad()
def training_health(critic: MultiPassCritic, actor: Actor, obs: torch.Tensor, omega: torch.Tensor) -> dict[str, float]:
    """Training-health signals on the observations ``obs`` (docs/agent.md, "Training health";
    each declared in agents/health.py):

    - ``critic_w1_abs``, ``actor_w1_abs``: mean |w| of the first layer (grows when a step size is too big);
    - ``critic_saturated``: share of the critics' first-layer inputs beyond +-3 (a tanh there is flat);
    - ``critic_dead_units``: share of first-layer units whose input is <= 0 on every row (a ReLU there is dead);
    - ``top_option_share``: share of the rows whose greedy option is the most common one (option collapse);
    - ``pinned_params``: share of mu(s) entries beyond +-0.99 (parameters at their bounds), and
      ``pinned_<option>_<parameter>`` the same share per parameter (:func:`pinned_by_parameter`).
    """
    mu = actor(obs)
    w0, z = critic.net.weights[0], first_layer_inputs(critic, obs, mu)
    greedy = q_all(critic.q_all_options(obs, mu), omega).argmax(dim=-1)  # [B]
    return {"critic_w1_abs": float(w0.abs().mean()), "actor_w1_abs": float(actor.body[0].weight.abs().mean()),
            **first_layer_health(z), "top_option_share": option_share(greedy, critic.num_options),
            "pinned_params": float((mu.abs() > PINNED_BOUND).float().mean()),
            **pinned_by_parameter(mu, option_parameter_names(critic.param_dims))}
