"""One HPA-MoEC training step (Algorithm 1, lines 12-21) as one function, run eagerly or compiled.

:func:`update_step` is the only implementation of the step: critic loss and gradient, the critic's
Adam step, actor loss and gradient, the actor's Adam step, and the soft updates of every target
network. The single agent (agents/hpamoec.py) and a population (agents/population.py) call it with
their own loss functions (a population's are ``vmap``-ed over its members and return one loss per
member); ``compile_step`` wraps the same function in ``torch.compile`` (docs/performance.md,
"Compiled step").

- **Gradients** come from ``torch.autograd.grad`` of the (summed) loss with respect to the given
  parameter lists, so a population's members keep their own gradients.
- **Adam** runs on the state held by the agent's ``torch.optim.Adam`` (``opt.state[p]``: step,
  exp_avg, exp_avg_sq). Checkpoints therefore keep ``Adam.state_dict()``'s format, and a run saved
  before this module resumes unchanged. Eagerly it is torch's functional ``torch.optim.adam.adam``
  (what ``Adam.step`` calls) in the configured implementation (``HPAMoECConfig.adam``). Under
  ``torch.compile`` it is the update of torch's single-tensor Adam written out (:func:`adam_traced_`),
  with the step-dependent scalars (lr / (1 - beta1^t), sqrt(1 - beta2^t)) computed once per step
  outside the graph: inductor inlines scalar producers into every element's loop, and torch's
  capturable Adam then costs two scalar ``pow`` per 8 floats.
  The fused CPU kernel is opaque to the compiler. Same maths to float32 rounding (tested).
- **Step sizes** arrive as 0-dim tensors (a decaying schedule then does not recompile the step).
- **tanh** is compiled as 2 / (1 + exp(-2x)) - 1 (inductor's ``cpp.use_decompose_tanh``): faster
  than the Sleef tanh inductor emits on a CPU (docs/performance.md, "Compiled step"), within 2e-7
  of torch's tanh (tested).
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Callable, Sequence

import torch
from torch.optim.adam import adam as adam_functional

# torch.compile backend of compile_step; the tests use "aot_eager" (the same traced graphs without
# inductor's code generation, seconds instead of a minute)
COMPILE_BACKEND = "inductor"


def adam_state(opt: torch.optim.Optimizer, params: Sequence[torch.Tensor]) -> tuple[list, list, list]:
    """``opt``'s (exp_avg, exp_avg_sq, step) lists for ``params``, created as ``Adam.step`` would on
    its first call (zero moments, a float32 step counter on the parameter's device)."""
    for p in params:
        if not opt.state.get(p):
            opt.state[p] = {"step": torch.zeros((), dtype=torch.float32, device=p.device),
                            "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                            "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format)}
    states = [opt.state[p] for p in params]
    return [s["exp_avg"] for s in states], [s["exp_avg_sq"] for s in states], [s["step"] for s in states]


def adam_scalars(lr: float, step: float, group: dict[str, Any]) -> tuple[float, float, float]:
    """``(lr, lr / (1 - beta1^t), sqrt(1 - beta2^t))`` for the step ``t`` about to be taken."""
    beta1, beta2 = group["betas"]
    return lr, lr / (1.0 - beta1 ** step), math.sqrt(1.0 - beta2 ** step)


def adam_traced_(params: list[torch.Tensor], grads: list[torch.Tensor], state: tuple[list, list, list],
                 scalars: torch.Tensor, group: dict[str, Any]) -> None:
    """torch's single-tensor Adam update (``torch.optim.adam._single_tensor_adam``, no weight decay,
    no amsgrad), for a traced graph: ``scalars`` = :func:`adam_scalars` as a tensor input."""
    beta1, beta2 = group["betas"]
    step_size, bias_correction2_sqrt = scalars[1], scalars[2]
    for p, g, m, v, t in zip(params, grads, *state):
        t.add_(1)
        m.lerp_(g, 1 - beta1)
        v.mul_(beta2).addcmul_(g, g, value=1 - beta2)
        p.sub_(step_size * m / (v.sqrt() / bias_correction2_sqrt + group["eps"]))


def adam_(params: list[torch.Tensor], grads: list[torch.Tensor], state: tuple[list, list, list],
          scalars: torch.Tensor, group: dict[str, Any], impl: str) -> None:
    """One Adam step in place (``group``: the optimizer's betas, eps; ``scalars``: :func:`adam_scalars`)."""
    if torch.compiler.is_compiling():
        adam_traced_(params, grads, state, scalars, group)
        return
    kw = {"fused": True} if impl == "fused" else {"foreach": impl == "foreach"}
    beta1, beta2 = group["betas"]
    adam_functional(params, grads, *state[:2], [], state[2], amsgrad=False, beta1=beta1, beta2=beta2,
                    lr=float(scalars[0]), weight_decay=0.0, eps=group["eps"], maximize=False, **kw)


def clip_grads_(grads: list[torch.Tensor], max_norm: float, members: int) -> None:
    """``clip_grad_norm_`` per member: scale each member's gradients to total norm <= ``max_norm``
    (``members`` = 1 for a single agent, P for a population's stacked ``[P, ...]`` gradients)."""
    norm = torch.stack([g.pow(2).reshape(members, -1).sum(1) for g in grads]).sum(0).sqrt()
    coef = (max_norm / (norm + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(-1, *([1] * (g.dim() - 1))))


def descend_(loss: torch.Tensor, params: list[torch.Tensor], state: tuple[list, list, list], sizes: torch.Tensor,
             group: dict[str, Any], impl: str, max_grad_norm: float, members: int) -> None:
    """One gradient step on ``loss`` (summed over members): gradient, optional clip, Adam."""
    # contiguous as .grad would be (autograd's layout contract): the fused kernel assumes the param's strides
    grads = [g.contiguous() for g in torch.autograd.grad(loss.sum(), params)]
    with torch.no_grad():
        if max_grad_norm > 0:
            clip_grads_(grads, max_grad_norm, members)
        adam_(params, grads, state, sizes, group, impl)


def update_step(critic_loss: Callable[..., tuple[torch.Tensor, torch.Tensor]],
                actor_loss: Callable[[torch.Tensor], torch.Tensor], batch: tuple[torch.Tensor, ...],
                nets: dict[str, list[torch.Tensor]], adam: dict[str, tuple[list, list, list]],
                sizes: dict[str, torch.Tensor], groups: dict[str, dict[str, Any]], impl: str, tau: float,
                max_grad_norm: float, members: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Algorithm 1 lines 12-21 on a sampled ``batch`` (obs, option, params, reward, next_obs,
    not_terminal). ``nets``: the parameter lists "critic", "actor", "critic_target",
    "actor_target"; ``adam`` (state), ``sizes`` (:func:`adam_scalars`), ``groups``: per "critic" and
    "actor". Returns the critic diagnostics (``critic_objective``'s) and the actor loss, detached."""
    # line 12: targets and the critic objective; lines 13-14: critic step (Adam, alpha)
    total, diag = critic_loss(*batch)
    descend_(total, nets["critic"], adam["critic"], sizes["critic"], groups["critic"], impl, max_grad_norm, members)
    # line 15: actor loss L_mu at mu(s_t) through the updated critics; lines 16-17: actor step (Adam, beta)
    a_loss = actor_loss(batch[0])
    descend_(a_loss, nets["actor"], adam["actor"], sizes["actor"], groups["actor"], impl, max_grad_norm, members)
    # lines 18-21: soft-update every target network
    with torch.no_grad():
        torch._foreach_lerp_(nets["critic_target"], nets["critic"], tau)
        torch._foreach_lerp_(nets["actor_target"], nets["actor"], tau)
    return diag, a_loss.detach()


def compile_step(fn: Callable[..., Any] = update_step) -> Callable[..., Any]:
    """``fn`` under ``torch.compile`` as one graph (``fullgraph``: a graph break is an error, not a
    silent slowdown). Compiles on the first call per process and input shapes (docs/performance.md)."""
    options = {"cpp.use_decompose_tanh": True} if COMPILE_BACKEND == "inductor" else None
    compiled = torch.compile(fn, fullgraph=True, dynamic=False, backend=COMPILE_BACKEND, options=options)

    def call(*args: Any, **kwargs: Any) -> Any:
        # dynamo traces torch.autograd.grad only with this flag; scoped to our calls. Inductor's own
        # use of a deprecated torch helper warns at every compile: nothing our users can act on.
        with torch._dynamo.config.patch(trace_autograd_ops=True), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"`torch\._prims_common\.check` is deprecated",
                                    category=FutureWarning)
            return compiled(*args, **kwargs)

    return call


def choose_step(compiled: bool) -> Callable[..., Any]:
    """:func:`update_step` itself, or compiled (the agent's and the population's one rule:
    ``HPAMoEC.uses_compiled_step``)."""
    return compile_step() if compiled else update_step


def run_step(step_fn: Callable[..., Any], critic_loss: Callable[..., Any], actor_loss: Callable[..., Any],
             batch: tuple[torch.Tensor, ...], nets: dict[str, list[torch.Tensor]],
             opts: dict[str, torch.optim.Optimizer], lr: dict[str, float], impl: str, tau: float,
             max_grad_norm: float, members: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``step_fn`` (:func:`choose_step`) with the optimizers ``opts`` ("critic", "actor") at the step
    sizes ``lr``: their Adam state, their betas/eps, and ``lr`` recorded in their param groups."""
    device = nets["critic"][0].device
    state = {k: adam_state(opt, nets[k]) for k, opt in opts.items()}
    scalars = {}
    for k, opt in opts.items():
        group = opt.param_groups[0]
        group["lr"] = float(lr[k])
        scalars[k] = torch.tensor(adam_scalars(float(lr[k]), float(state[k][2][0]) + 1.0, group), device=device)
    return step_fn(critic_loss, actor_loss, batch, nets, state, scalars,
                   {k: opt.param_groups[0] for k, opt in opts.items()}, impl, tau, max_grad_norm, members)
