"""``hpamoec bench update``: one HPA-MoEC training update, batched ensemble vs a per-critic loop.

Both sides run Algorithm 1 lines 11-21 on batches sampled the same way from the same replay
buffer. The reference is the straightforward implementation (as in the authors' public code):
one ``nn.Sequential`` and one Adam per critic, Python loops over critics, every critic evaluated
for all K options (MP-DQN multi-pass) and the taken option gathered. Ours is
``HPAMoEC._update``: one batched module (``[N*M, in, out]`` weights), one Adam, the taken option's
pass only for Q(s_t, o_t, a_t), and the actor loss through detached critic weights; it is timed
twice in the same run, with the eager and with the compiled training step (agents/step.py; the
compile time is reported apart, not timed).
GFLOP/s counts the matmul FLOPs of our update and compares them with a plain ``torch.bmm`` of
the ensemble's hidden-layer shape on the same machine.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from hpamoec.agents.networks import MultiPassCritic
from hpamoec.bench import add_torch_threads


class ReferenceUpdate:
    """Per-critic reference of the HPA-MoEC update; critics ``self.critics[i][j]``."""

    def __init__(self, critic: MultiPassCritic, critic_target: MultiPassCritic, actor: nn.Module,
                 actor_target: nn.Module, omega: torch.Tensor, gamma: float, loss_weights, tau: float,
                 critic_lr: float, actor_lr: float):
        self.N, self.M, self.K = critic.N, critic.M, critic.num_options
        self.mask = critic.mask.clone()
        self.critics = [[self._extract(critic, i * self.M + j) for j in range(self.M)] for i in range(self.N)]
        self.targets = [[self._extract(critic_target, i * self.M + j) for j in range(self.M)] for i in range(self.N)]
        self.actor = actor
        self.actor_target = actor_target
        self.omega, self.gamma, self.lam, self.tau = omega, gamma, loss_weights, tau
        self.opts = [[torch.optim.Adam(c.parameters(), lr=critic_lr) for c in row] for row in self.critics]
        self.actor_opt = torch.optim.Adam(actor.parameters(), lr=actor_lr)

    @staticmethod
    def _extract(ens: MultiPassCritic, e: int) -> nn.Sequential:
        """Member ``e`` of the batched critic as a plain ``nn.Sequential`` (same weights)."""
        layers: list[nn.Module] = []
        n = len(ens.net.weights)
        for k, (w, b) in enumerate(zip(ens.net.weights, ens.net.biases)):
            lin = nn.Linear(w.shape[1], w.shape[2])
            with torch.no_grad():
                lin.weight.copy_(w[e].T)
                lin.bias.copy_(b[e, 0])
            layers.append(lin)
            if k < n - 1:
                layers.append(nn.Tanh())
        return nn.Sequential(*layers).to(w.device)

    def _q_all_options(self, net: nn.Module, s: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """[B, K]: pass o with only a_o fed, head o."""
        outs = []
        for o in range(self.K):
            outs.append(net(torch.cat([s, params * self.mask[o]], dim=-1))[:, o])
        return torch.stack(outs, dim=-1)

    def update(self, obs, option, params, reward, next_obs, not_term) -> dict[str, float]:
        N, M = self.N, self.M
        with torch.no_grad():
            a_next = self.actor_target(next_obs)
            qn = [[self._q_all_options(self.targets[i][j], next_obs, a_next) for j in range(M)] for i in range(N)]
            qbar_n = [sum(qn[i]) / M for i in range(N)]
            disc = self.gamma * not_term
            y_ij = [[reward[:, i] + disc * qn[i][j].max(dim=-1).values for j in range(M)] for i in range(N)]
            y_i = [reward[:, i] + disc * qbar_n[i].max(dim=-1).values for i in range(N)]
            r_all = sum(self.omega[i] * reward[:, i] for i in range(N))
            y_all = r_all + disc * sum(self.omega[i] * qbar_n[i] for i in range(N)).max(dim=-1).values
        idx = option.view(-1, 1)
        q = [[self._q_all_options(self.critics[i][j], obs, params).gather(1, idx).squeeze(1) for j in range(M)]
             for i in range(N)]
        qbar = [sum(q[i]) / M for i in range(N)]
        qall = sum(self.omega[i] * qbar[i] for i in range(N))
        l1, l2, l3, l4 = self.lam
        total = l3 * 0.5 * (y_all - qall).pow(2).mean()
        for i in range(N):
            total = total + l2 * 0.5 * (y_i[i] - qbar[i]).pow(2).mean()
            for j in range(M):
                total = total + l1 * 0.5 * (y_ij[i][j] - q[i][j]).pow(2).mean()
                total = total + l4 * 0.5 * (q[i][j] - qbar[i].detach()).pow(2).mean()
        for row in self.opts:
            for opt in row:
                opt.zero_grad()
        total.backward()
        for row in self.opts:
            for opt in row:
                opt.step()
        mu = self.actor(obs)
        a_loss = 0.0
        for i in range(N):
            for j in range(M):
                a_loss = a_loss + self.omega[i] * self._q_all_options(self.critics[i][j], obs, mu).sum(-1).mean()
        a_loss = -a_loss / M
        self.actor_opt.zero_grad()
        a_loss.backward()
        self.actor_opt.step()
        with torch.no_grad():
            for i in range(N):
                for j in range(M):
                    for pt, p in zip(self.targets[i][j].parameters(), self.critics[i][j].parameters()):
                        pt.mul_(1 - self.tau).add_(self.tau * p)
            for pt, p in zip(self.actor_target.parameters(), self.actor.parameters()):
                pt.mul_(1 - self.tau).add_(self.tau * p)
        return {"critic_loss": float(total.item()), "actor_loss": float(a_loss.item())}


class _SpacesOnlyEnv(gym.Env):
    """An env with the right spaces; only used to build an agent for the benchmark."""

    def __init__(self, state_dim: int, options: int, param_dim: int, objectives: int):
        box = gym.spaces.Box(-1.0, 1.0, (param_dim,), np.float32)
        self.action_space = gym.spaces.Tuple((gym.spaces.Discrete(options), gym.spaces.Tuple([box] * options)))
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (state_dim,), np.float32)
        self.reward_space = gym.spaces.Box(-np.inf, np.inf, (objectives,), np.float32)
        self.reward_dim = objectives  # the declared reward length (docs/architecture.md)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), np.zeros(self.reward_space.shape, np.float32), False, False, {}


def _linear_flops(rows: int, sizes: list[int]) -> float:
    return float(sum(2 * rows * a * b for a, b in zip(sizes[:-1], sizes[1:])))


def update_flops(N: int, M: int, B: int, K: int, S: int, D: int, hidden: list[int], reference: bool = False) -> float:
    """Matmul FLOPs of one update (forward 1x, backward 2x for weight + input grads)."""
    E = N * M
    fc = lambda rows: E * _linear_flops(rows, [S + D, *hidden, K])  # noqa: E731
    fa = lambda rows: _linear_flops(rows, [S, *hidden, D])  # noqa: E731
    target = fa(B) + fc(K * B)
    if reference:  # all K passes for Q(s_t, o_t, .); actor loss also computes critic weight grads
        current, actor = 3 * fc(K * B), 3 * fa(B) + 3 * fc(K * B)
    else:
        current, actor = 3 * fc(B), 3 * fa(B) + 2 * fc(K * B)
    return target + current + actor


def _time(fn, repeats: int, warmup: int, device) -> float:
    for _ in range(warmup):
        fn()
    if device.type == "cuda":
        torch.cuda.synchronize()
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t)
    return best


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--critics", type=int, default=6, help="M (paper: 6)")
    parser.add_argument("--objectives", type=int, default=2, help="N (paper: 2)")
    parser.add_argument("--batch", type=int, default=256, help="batch size (paper: 256)")
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256, 256], help="hidden sizes (paper: 3 x 256)")
    parser.add_argument("--state-dim", type=int, default=42, help="state size (paper: 42)")
    parser.add_argument("--options", type=int, default=3, help="K discrete options (paper: 3)")
    parser.add_argument("--param-dim", type=int, default=2, help="parameters per option (paper: 2)")
    add_torch_threads(parser)
    parser.add_argument("--repeats", type=int, default=10, help="timed updates per side (best is reported)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed updates per side first")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda")
    parser.add_argument("--adam", default="fused", choices=["fused", "foreach", "single"],
                        help="Adam implementation of ours (HPAMoECConfig.adam; default fused)")
    parser.add_argument("--no-compile", action="store_true",
                        help="skip the compiled step (agents/step.py; its compile takes about a minute on a CPU)")


def run(args: argparse.Namespace) -> int:
    from hpamoec.agents import HPAMoEC, make_config
    from hpamoec.utils.device import resolve_device

    device = resolve_device(args.device)
    N, M, B, K, S, D = args.objectives, args.critics, args.batch, args.options, args.state_dim, args.param_dim
    omega = tuple([1.0 / N] * N)
    def build(compile: str) -> HPAMoEC:
        cfg = make_config("hpa-moec", "paper", {"num_critics": M, "omega": omega, "batch_size": B,
                                               "hidden_sizes": tuple(args.hidden), "device": str(device),
                                               "buffer_size": 4096, "adam": args.adam, "compile": compile})
        agent = HPAMoEC(_SpacesOnlyEnv(S, K, D, N), cfg)
        rng = np.random.default_rng(0)
        n = 4096
        agent.buffer.add_batch(rng.uniform(-1, 1, (n, S)), rng.integers(0, K, n), rng.uniform(-1, 1, (n, K * D)),
                               rng.normal(size=(n, N)), rng.uniform(-1, 1, (n, S)), rng.random(n) < 0.05)
        return agent

    agent = build("off")
    cfg = agent.config
    import copy

    ref = ReferenceUpdate(agent.critic, agent.critic_target, copy.deepcopy(agent.actor),
                          copy.deepcopy(agent.actor_target), agent.omega, cfg.gamma, cfg.loss_weights, cfg.tau,
                          cfg.critic_lr, cfg.actor_lr)

    def ref_step():
        b = agent.buffer.sample(B, agent.rng)
        t = {k: torch.as_tensor(v, device=device) for k, v in b.items()}
        ref.update(t["obs"], t["option"], t["params"], t["reward"], t["next_obs"], 1.0 - t["terminated"])

    t_ours = _time(agent._update, args.repeats, args.warmup, device)
    t_ref = _time(ref_step, args.repeats, args.warmup, device)
    t_comp = compile_s = None
    if not args.no_compile:
        compiled = build("on")
        t0 = time.perf_counter()
        compiled._update()  # compiles
        compile_s = time.perf_counter() - t0
        t_comp = _time(compiled._update, args.repeats, args.warmup, device)
        t_ours = min(t_ours, _time(agent._update, args.repeats, 0, device))  # eager again, after: same load
    H = args.hidden[0]
    E = N * M
    x = torch.randn(E, K * B, H, device=device)
    w = torch.randn(E, H, H, device=device)
    t_mm = _time(lambda: torch.bmm(x, w), args.repeats * 3, args.warmup, device)
    mm_rate = 2 * E * K * B * H * H / t_mm / 1e9
    flops = update_flops(N, M, B, K, S, K * D, list(args.hidden))
    flops_ref = update_flops(N, M, B, K, S, K * D, list(args.hidden), reference=True)
    result = {
        "device": str(device), "threads": torch.get_num_threads(), "adam": args.adam,
        "compiled_ms": None if t_comp is None else t_comp * 1e3, "compile_s": compile_s,
        "compiled_speedup": None if t_comp is None else t_ours / t_comp,
        "sizes": {"N": N, "M": M, "batch": B, "hidden": list(args.hidden), "state": S, "options": K, "param_per_option": D},
        "ours_ms": t_ours * 1e3, "reference_ms": t_ref * 1e3, "speedup": t_ref / t_ours,
        "ours_gflop": flops / 1e9, "reference_gflop": flops_ref / 1e9,
        "ours_gflops": flops / t_ours / 1e9, "reference_gflops": flops_ref / t_ref / 1e9,
        "matmul_gflops": mm_rate, "ours_share_of_matmul": flops / t_ours / 1e9 / mm_rate,
        "matmul_shape": f"bmm [{E}, {K * B}, {H}] x [{E}, {H}, {H}]",
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"HPA-MoEC update, {result['sizes']}, device {result['device']}, {result['threads']} threads")
    print("| implementation | ms / update | GFLOP / update | GFLOP/s |")
    print("|---|---|---|---|")
    print(f"| batched ensemble (ours), eager step | {result['ours_ms']:.1f} | {result['ours_gflop']:.2f} | "
          f"{result['ours_gflops']:.1f} |")
    if t_comp is not None:
        print(f"| batched ensemble (ours), compiled step | {result['compiled_ms']:.1f} | {result['ours_gflop']:.2f} | "
              f"{flops / t_comp / 1e9:.1f} |")
    print(f"| per-critic loop (reference) | {result['reference_ms']:.1f} | {result['reference_gflop']:.2f} | "
          f"{result['reference_gflops']:.1f} |")
    print(f"| plain {result['matmul_shape']} | | | {mm_rate:.1f} |")
    print(f"speedup {result['speedup']:.2f}x; ours at {100 * result['ours_share_of_matmul']:.0f} % of the matmul rate")
    if t_comp is not None:
        print(f"compiled step {result['compiled_speedup']:.2f}x the eager step; compile {compile_s:.0f} s "
              f"(once per process and shapes)")
    return 0
