"""``hpamoec bench train``: transitions per second of a whole ``learn`` loop (env, exploration,
updates, logging) for HPA-MoEC alone (P = 1), HPA-MoEC populations (P > 1, agents/population.py)
and Stable-Baselines3 SAC-H on the same env, preset and roads, in the same run.

Every HPA-MoEC row is timed with the eager training step and with the compiled one
(agents/step.py; ``--steps`` picks), and carries ``"step": "eager"`` or ``"compiled"``. The
compiled row's ``compile_s`` is its untimed warm-up minus the eager row's: the one-off cost of
``torch.compile`` (paid once per process and shapes; a warm inductor cache makes it smaller).

Each row first trains past ``learning_starts`` (untimed: the warm-up acts at random and does not
update), then trains for ``--seconds`` of wall time and counts the transitions of every member
(aggregate; ``per_member`` divides by P). A population stops after the vector step in which the
time ran out, so a row can run over its budget by one step (P x B updates).

For every P > 1 the peer of a population is also timed (unless ``--no-processes``): P separate
processes, each training one agent alone (seed p) with ``--threads`` threads on the same cores,
started together after their warm-ups (a barrier) and timed for the same ``--seconds``; the row's
``processes`` is P and its rate the sum of theirs. ``vs P processes`` compares a population with
that row: the population's advantage per member over running its members as separate jobs.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import time
from typing import Any

import torch

from hpamoec.bench import add_torch_threads

ENV_OVERRIDES: dict[str, Any] = {}  # the method's default env (docs/mdp.md)
STEP_COMPILE = {"eager": "off", "compiled": "on"}  # a row's "step" -> HPAMoECConfig.compile


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--presets", nargs="+", default=["cpu", "paper"], choices=["cpu", "paper"],
                        help="agent presets to time (default: cpu paper)")
    parser.add_argument("--populations", type=int, nargs="+", default=[1, 2, 4, 8],
                        help="HPA-MoEC population sizes P (1 = one agent alone; default: 1 2 4 8)")
    parser.add_argument("--num-envs", type=int, default=16, help="roads B per member (default 16)")
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="timed wall time per row [s] after the warm-up (default 10: about 4 min in all)")
    parser.add_argument("--no-sb3", action="store_true", help="skip the SB3 SAC-H peer rows")
    parser.add_argument("--no-processes", action="store_true",
                        help="skip the rows of P separate single-agent processes (the peer of each population P > 1)")
    add_torch_threads(parser)
    parser.add_argument("--device", default="cpu", help="auto | cpu | cuda (default cpu)")
    parser.add_argument("--steps", nargs="+", default=["eager", "compiled"], choices=["eager", "compiled"],
                        help="training steps to time for HPA-MoEC (default: both, eager first; agents/step.py)")


def _configs(method: str, preset: str, P: int, device: str, step: str = "eager") -> tuple[list[Any], list[dict]]:
    from hpamoec.agents.methods import method_spec

    spec = method_spec(method)
    out = [spec.resolve(preset, {"seed": p, "device": device, "checkpoint_every": 0, "log_interval": 10**9,
                                 "schedule_timesteps": 200_000, "compile": STEP_COMPILE[step]}
                        if method.startswith("hpa") else {"seed": p, "device": device}, ENV_OVERRIDES)
           for p in range(P)]
    return [a for a, _ in out], [e for _, e in out]


def _timed(learner: Any, warm: int, seconds: float, ready: Any = None) -> tuple[int, float, float]:
    """Transitions per member and wall time of ``learner.learn`` for ``seconds`` after ``warm``,
    and the warm-up's wall time (``ready()``, when given, is called between the two: the separate
    processes' barrier). The warm-up ends with the first vector step of updates (a compile)."""
    t_warm = time.perf_counter()
    learner.learn(warm)
    t_warm = time.perf_counter() - t_warm
    if ready is not None:
        ready()
    n0, deadline = learner.num_timesteps, time.perf_counter() + seconds
    t0 = time.perf_counter()
    learner.learn(10**9, callback=lambda _: time.perf_counter() < deadline)
    return learner.num_timesteps - n0, time.perf_counter() - t0, t_warm


def time_hpamoec(preset: str, P: int, num_envs: int, seconds: float, device: str, step: str = "eager") -> dict[str, Any]:
    from hpamoec.agents import HPAMoEC
    from hpamoec.agents.population import HPAMoECPopulation
    from hpamoec.envs import make_vector_env

    cfgs, env_cfgs = _configs("hpa-moec", preset, P, device, step)
    envs = [make_vector_env(num_envs, config=e, seed=c.seed) for c, e in zip(cfgs, env_cfgs)]
    learner = HPAMoEC(envs[0], cfgs[0]) if P == 1 else HPAMoECPopulation.build(envs, cfgs)
    n, dt, warm = _timed(learner, cfgs[0].learning_starts + num_envs, seconds)
    return {"method": "hpa-moec", "preset": preset, "population": P, "processes": 1, "num_envs": num_envs,
            "step": step, "transitions_per_s": P * n / dt, "per_member_per_s": n / dt, "seconds": dt,
            "warmup_s": warm}


def _one_process(preset: str, seed: int, num_envs: int, seconds: float, device: str, threads: int,
                 barrier: Any, results: Any, step: str = "eager") -> None:
    """One of :func:`time_processes`' processes: HPA-MoEC alone with seed ``seed``."""
    from hpamoec.agents import HPAMoEC
    from hpamoec.envs import make_vector_env
    from hpamoec.utils.device import set_torch_threads

    set_torch_threads(threads)  # a fresh process: the same rule as the command's
    cfgs, env_cfgs = _configs("hpa-moec", preset, seed + 1, device, step)
    agent = HPAMoEC(make_vector_env(num_envs, config=env_cfgs[seed], seed=cfgs[seed].seed), cfgs[seed])
    try:
        n, dt, _ = _timed(agent, cfgs[seed].learning_starts + num_envs, seconds, ready=barrier.wait)
    except BaseException as exc:  # the parent reports it; the others are not left at the barrier
        barrier.abort()
        results.put((seed, None, f"{type(exc).__name__}: {exc}"))
        raise
    results.put((seed, n, dt))


def time_processes(preset: str, P: int, num_envs: int, seconds: float, device: str, threads: int,
                   step: str = "eager") -> dict[str, Any]:
    """P separate processes, each training HPA-MoEC alone (seeds 0..P-1, ``threads`` torch threads),
    timed together for ``seconds`` after their warm-ups; the rate is the sum of theirs."""
    ctx = mp.get_context("spawn")  # fresh interpreters, as separate jobs are (no forked torch state)
    barrier, results = ctx.Barrier(P), ctx.Queue()
    procs = [ctx.Process(target=_one_process, args=(preset, p, num_envs, seconds, device, threads, barrier, results, step))
             for p in range(P)]
    for proc in procs:
        proc.start()
    try:
        got = [results.get(timeout=600 + 10 * seconds) for _ in procs]
    finally:
        for proc in procs:
            proc.join(timeout=30)
            if proc.is_alive():
                proc.terminate()
    failed = [f"process {seed}: {dt}" for seed, n, dt in got if n is None]
    if failed:
        raise RuntimeError(f"bench train --processes at P = {P}: " + "; ".join(failed))
    rates = [n / dt for _, n, dt in got]
    return {"method": "hpa-moec", "preset": preset, "population": 1, "processes": P, "num_envs": num_envs,
            "step": step, "transitions_per_s": sum(rates), "per_member_per_s": sum(rates) / P,
            "seconds": max(dt for _, _, dt in got)}


def time_sb3(preset: str, num_envs: int, seconds: float, device: str) -> dict[str, Any]:
    from hpamoec.agents.methods import method_spec
    from hpamoec.envs import make_vector_env

    (cfg,), (env_cfg,) = _configs("sac-h", preset, 1, device)
    agent = method_spec("sac-h").build(make_vector_env(num_envs, config=env_cfg, seed=0), cfg)
    n, dt, _ = _timed(agent, int(getattr(cfg, "learning_starts", 0)) + num_envs, seconds)
    return {"method": "sb3-sac-h", "preset": preset, "population": 1, "processes": 1, "num_envs": num_envs,
            "transitions_per_s": n / dt, "per_member_per_s": n / dt, "seconds": dt}


def machine(device: str) -> dict[str, Any]:
    return {"machine": platform.processor() or platform.machine(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
            "device": device, "load_average": [round(x, 2) for x in os.getloadavg()]}


def run(args: argparse.Namespace) -> int:
    from hpamoec.utils.device import resolve_device

    if any(P < 1 for P in args.populations) or args.num_envs < 1 or args.seconds <= 0:
        raise ValueError("--populations and --num-envs take integers >= 1 and --seconds a positive time")
    device = str(resolve_device(args.device))
    facts = machine(device)
    rows = []
    for preset in args.presets:
        for P in args.populations:
            for step in args.steps:
                rows.append(time_hpamoec(preset, P, args.num_envs, args.seconds, device, step))
        if not args.no_processes:
            for P in (P for P in args.populations if P > 1):
                for step in args.steps:
                    rows.append(time_processes(preset, P, args.num_envs, args.seconds, device, args.torch_threads,
                                               step))
        if not args.no_sb3:
            rows.append(time_sb3(preset, args.num_envs, args.seconds, device))
    facts["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    eager = {(r["preset"], r["population"], r["processes"]): r for r in rows if r.get("step") == "eager"}
    for r in rows:
        peer = eager.get((r["preset"], r["population"], r["processes"]))
        if r.get("step") == "compiled" and peer is not None:
            r["vs_eager"] = r["transitions_per_s"] / peer["transitions_per_s"]
            if "warmup_s" in r:
                r["compile_s"] = r["warmup_s"] - peer["warmup_s"]
    if args.json:
        print(json.dumps({"rows": rows, **facts}))
        return 0
    print(f"whole learn loop, {args.num_envs} roads per member, {facts['torch_threads']} torch thread(s), device "
          f"{device}, {facts['cpus']} CPUs, load {facts['load_average']} -> {facts['load_average_end']}")
    print("| method | preset | P | processes | step | transitions/s (all members) | per member | vs P = 1 | "
          "vs P processes | vs eager | compile [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    hpa = [r for r in rows if r["method"] == "hpa-moec"]
    alone = {(r["preset"], r["step"]): r["transitions_per_s"] for r in hpa if r["population"] == 1 and r["processes"] == 1}
    procs = {(r["preset"], r["processes"], r["step"]): r["transitions_per_s"] for r in hpa if r["processes"] > 1}
    for r in rows:
        step = r.get("step", "")
        ref = alone.get((r["preset"], step or "eager"))
        peer = procs.get((r["preset"], r["population"], step))
        ratio = f"{r['transitions_per_s'] / ref:.2f}x" if ref else ""
        vs_procs = f"{r['transitions_per_s'] / peer:.2f}x" if peer and r["processes"] == 1 else ""
        vs_eager = f"{r['vs_eager']:.2f}x" if "vs_eager" in r else ""
        compile_s = f"{r['compile_s']:.0f}" if "compile_s" in r else ""
        print(f"| {r['method']} | {r['preset']} | {r['population']} | {r['processes']} | {step} | "
              f"{r['transitions_per_s']:.0f} | {r['per_member_per_s']:.0f} | {ratio} | {vs_procs} | {vs_eager} | {compile_s} |")
    return 0
