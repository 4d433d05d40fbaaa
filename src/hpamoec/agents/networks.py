"""Networks of HPA-MoEC: all N x M critics as one batched MLP, and the actor.

Critic input (decision, docs/paper-notes.md H1, MP-DQN multi-pass, Bester et al. 2019): ``[s, a_masked]`` where
``a_masked`` holds only option o's parameters (the other options' entries are zero); the critic has
one output head per option and head o of pass o is Q(s, o, a_o). The K passes are one batch.
"""

from __future__ import annotations

import math

import torch
from torch import nn

_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu, "leaky_relu": nn.functional.leaky_relu}
_MODULES = {"tanh": nn.Tanh, "relu": nn.ReLU, "leaky_relu": nn.LeakyReLU}  # leaky_relu: slope 0.01 (torch's)


def init_uniform_(weight: torch.Tensor, bias: torch.Tensor, scale: float) -> None:
    """The authors' initialisation (docs/paper-notes.md, "Training recipes"): weights U(-scale,
    scale), biases 0."""
    with torch.no_grad():
        weight.uniform_(-scale, scale)
        bias.zero_()


class EnsembleMLP(nn.Module):
    """``E`` independent MLPs evaluated in one batched matmul per layer (weights ``[E, in, out]``).

    Each member is initialised like ``torch.nn.Linear`` (U(-1/sqrt(in), 1/sqrt(in)) for weights and
    biases), so an ensemble member is statistically the same network as a separate ``nn.Sequential``;
    ``init_scale`` > 0 instead draws weights U(-init_scale, init_scale) with zero biases.
    """

    def __init__(self, num_members: int, in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: str = "tanh",
                 init_scale: float = 0.0):
        super().__init__()
        self.num_members, self.in_dim, self.out_dim = num_members, in_dim, out_dim
        self.act = _ACTIVATIONS[activation]
        sizes = (in_dim, *hidden, out_dim)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(num_members, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(num_members, 1, fan_out).uniform_(-bound, bound)))
            if init_scale > 0:
                init_uniform_(self.weights[-1], self.biases[-1], init_scale)

    def layer_params(self, detach: bool = False) -> list[tuple[torch.Tensor, torch.Tensor]]:
        pairs = list(zip(self.weights, self.biases))
        return [(w.detach(), b.detach()) for w, b in pairs] if detach else pairs

    def forward(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """``x``: ``[P, in]`` (one input shared by all members) or ``[E, P, in]`` -> ``[E, P, out]``.

        ``detach_params`` evaluates with the weights detached (the actor loss needs d/da only).
        """
        params = self.layer_params(detach_params)
        w0, b0 = params[0]
        h = torch.matmul(x, w0) + b0  # [P,in] @ [E,in,H] broadcasts to [E,P,H]
        for w, b in params[1:]:
            # bmm then in-place bias: on CPU baddbmm first copies the broadcast bias into the output.
            h = torch.bmm(self.act(h), w).add_(b)
        return h


class MultiPassCritic(nn.Module):
    """N x M critics Q_ij(s, o, a_o) with MP-DQN inputs, one ``EnsembleMLP`` (members ordered i-major)."""

    def __init__(self, state_dim: int, param_dims: tuple[int, ...], num_objectives: int, num_critics: int,
                 hidden: tuple[int, ...], activation: str = "tanh", init_scale: float = 0.0):
        super().__init__()
        self.state_dim, self.param_dims = state_dim, tuple(param_dims)
        self.num_options, self.param_dim = len(param_dims), int(sum(param_dims))
        self.N, self.M = num_objectives, num_critics
        self.net = EnsembleMLP(self.N * self.M, state_dim + self.param_dim, hidden, self.num_options, activation,
                               init_scale)
        mask = torch.zeros(self.num_options, self.param_dim)  # mask[o] selects option o's parameter slice
        start = 0
        for o, d in enumerate(param_dims):
            mask[o, start:start + d] = 1.0
            start += d
        self.register_buffer("mask", mask)

    def q_all_options(self, s: torch.Tensor, params: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """Q_ij(s, o, a_o) for every option o, the K passes batched: ``[N, M, B, K]``.

        ``params``: ``[B, D]`` all options' parameters (normalised); pass o sees only a_o.
        """
        B, K = s.shape[0], self.num_options
        out = self.net(self.pass_inputs(s, params), detach_params).reshape(self.N * self.M, K, B, K)
        q = torch.diagonal(out, dim1=1, dim2=3)  # [E, B, K]: head o of pass o
        return q.reshape(self.N, self.M, B, K)

    def pass_inputs(self, s: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """The K passes' inputs ``[s, a_masked]`` stacked: ``[K * B, state + D]`` (pass-major)."""
        B, K = s.shape[0], self.num_options
        masked = params.unsqueeze(0) * self.mask.unsqueeze(1)  # [K, B, D]
        return torch.cat([s.unsqueeze(0).expand(K, B, -1), masked], dim=-1).reshape(K * B, -1)

    def q_taken(self, s: torch.Tensor, option: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """Q_ij(s, o_t, a_{o,t}) of the taken option only (one pass): ``[N, M, B]``."""
        B = s.shape[0]
        masked = params * self.mask[option]  # only a_{o_t} is fed, as in pass o_t
        out = self.net(torch.cat([s, masked], dim=-1))  # [E, B, K]
        q = out.gather(2, option.view(1, B, 1).expand(out.shape[0], B, 1)).squeeze(2)
        return q.reshape(self.N, self.M, B)


class Actor(nn.Module):
    """mu(s): an MLP (paper: 3 x 256, Tanh) -> every option's parameters, tanh-squashed into [-1, 1]
    (``init_scale`` > 0: weights U(-init_scale, init_scale), biases 0)."""

    def __init__(self, state_dim: int, param_dim: int, hidden: tuple[int, ...], activation: str = "tanh",
                 init_scale: float = 0.0):
        super().__init__()
        act = _MODULES[activation]
        layers: list[nn.Module] = []
        prev = state_dim
        for h in hidden:
            layers += [nn.Linear(prev, h), act()]
            prev = h
        layers.append(nn.Linear(prev, param_dim))
        self.body = nn.Sequential(*layers)
        if init_scale > 0:
            for layer in layers:
                if isinstance(layer, nn.Linear):
                    init_uniform_(layer.weight, layer.bias, init_scale)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.body(s))
