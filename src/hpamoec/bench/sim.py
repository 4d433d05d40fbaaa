"""``hpamoec bench sim``: vehicle-ticks per second of our simulator vs highway-env, same run.

A vehicle-tick is one vehicle advanced by one simulation tick (act + step + collision check).
References, both measured here:

- ``highway-env road``: highway-env's own ``Road`` of highway-v0 (lanes_count 3, vehicles_count
  30, 15 Hz) stepped directly (``road.act(); road.step(1/15)``), the simulator alone;
- ``highway-env env``: ``gym.make("highway-v0")`` with ContinuousAction, zero action; ticks =
  env steps x (simulation_frequency / policy_frequency) x vehicles on the road. This includes
  the env's observation and reward work, so it is slower.

Ours: ``TrafficSim`` at B roads, single-threaded (the default) and with ``parallel=True`` (prange
over roads on all Numba threads), (~31 vehicles a road, the default config), ego driven by
``speed_control`` toward 18 m/s; timed after a warm-up (Numba compile excluded). Ratios are to
the faster reference (``highway-env road``), both per wall-clock second and per CPU-second of
the process (``time.process_time``: robust when other jobs share the cores; for the prange rows
it sums both threads).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--roads", default="1,64,256", help="comma-separated list of B (roads in lockstep)")
    parser.add_argument("--seconds", type=float, default=3.0, help="wall-clock seconds per measurement")
    parser.add_argument("--no-reference", action="store_true", help="skip highway-env (ours only)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the scenes")
    parser.add_argument("--serial-only", action="store_true", help="skip the prange (multi-thread) rows")


def _cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _highway_env_config() -> dict:
    return {
        "lanes_count": 3,
        "vehicles_count": 30,
        "simulation_frequency": 15,
        "policy_frequency": 1,
        "duration": 10_000,
        "action": {"type": "ContinuousAction"},
    }


def bench_highway_road(seconds: float, seed: int) -> dict:
    """highway-env's Road of highway-v0, ticked directly."""
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers the envs)

    env = gym.make("highway-v0", config=_highway_env_config())
    env.reset(seed=seed)
    dt = 1.0 / 15.0
    ticks = vticks = 0
    timed = cpu = 0.0
    while timed < seconds:
        road = env.unwrapped.road
        t, c = time.perf_counter(), time.process_time()
        for _ in range(15):
            road.act()
            road.step(dt)
            vticks += len(road.vehicles)
        timed += time.perf_counter() - t
        cpu += time.process_time() - c
        ticks += 15
        if ticks % 600 == 0:  # a fresh scene every 40 s of simulated time (not timed)
            env.reset(seed=seed + ticks)
    env.close()
    return {"vehicle_ticks_per_s": vticks / timed, "vehicle_ticks_per_cpu_s": vticks / cpu,
            "ticks_per_s": ticks / timed, "vehicles": vticks / ticks}


def bench_highway_env(seconds: float, seed: int) -> dict:
    """gym.make('highway-v0') stepped with a zero continuous action; resets are not timed."""
    import gymnasium as gym
    import highway_env  # noqa: F401

    env = gym.make("highway-v0", config=_highway_env_config())
    env.reset(seed=seed)
    per_step = 15 // 1
    action = np.zeros(2, dtype=np.float32)
    steps = vticks = 0
    timed = cpu = 0.0
    while timed < seconds:
        n = len(env.unwrapped.road.vehicles)
        t, c = time.perf_counter(), time.process_time()
        _, _, terminated, truncated, _ = env.step(action)
        timed += time.perf_counter() - t
        cpu += time.process_time() - c
        steps += 1
        vticks += n * per_step
        if terminated or truncated:
            env.reset(seed=seed + steps)
    env.close()
    return {"vehicle_ticks_per_s": vticks / timed, "vehicle_ticks_per_cpu_s": vticks / cpu,
            "ticks_per_s": steps * per_step / timed,
            "vehicles": vticks / (steps * per_step)}


def bench_ours(num_roads: int, seconds: float, seed: int, parallel: bool = False) -> dict:
    from hpamoec.sim import SimConfig, TrafficSim, speed_control

    cfg = SimConfig(parallel=parallel, parallel_min_roads=1)
    sim = TrafficSim(cfg, num_roads=num_roads, seed=seed)
    steer = np.zeros(num_roads)
    target = np.full(num_roads, cfg.speed_limit)
    for _ in range(30):  # warm-up: Numba compile / cache load excluded
        sim.step(steer, speed_control(sim.speed[:, 0], target))
    ticks = 0
    t0, c0 = time.perf_counter(), time.process_time()
    while True:
        for _ in range(15):
            sim.step(steer, speed_control(sim.speed[:, 0], target))
        ticks += 15
        el = time.perf_counter() - t0
        if el >= seconds:
            break
    cpu = time.process_time() - c0
    n = int(sim.active.sum()) / num_roads
    return {"vehicle_ticks_per_s": ticks * num_roads * n / el, "vehicle_ticks_per_cpu_s": ticks * num_roads * n / cpu,
            "ticks_per_s": ticks / el,
            "vehicles": n, "parallel": sim.parallel}


def run(args: argparse.Namespace) -> int:
    try:
        roads = [int(r) for r in str(args.roads).split(",") if r.strip()]
    except ValueError as exc:
        raise ValueError(f"--roads must be a comma-separated list of ints, got {args.roads!r}") from exc
    if not roads or min(roads) < 1:
        raise ValueError(f"--roads needs positive ints, got {args.roads!r}")
    if not args.seconds > 0:
        raise ValueError(f"--seconds must be > 0, got {args.seconds}")
    import numba

    result: dict = {
        "cpu": _cpu_model(),
        "cores": __import__("os").cpu_count(),
        "numba_threads": numba.get_num_threads(),
        "seconds_per_measurement": args.seconds,
        "reference": {},
        "ours": {},
    }
    if not args.no_reference:
        result["reference"]["highway-env road"] = bench_highway_road(args.seconds, args.seed)
        result["reference"]["highway-env env"] = bench_highway_env(args.seconds, args.seed)
    ref = result["reference"].get("highway-env road", {}).get("vehicle_ticks_per_s")
    ref_cpu = result["reference"].get("highway-env road", {}).get("vehicle_ticks_per_cpu_s")
    for b in roads:
        for parallel in (False, True) if b > 1 and not args.serial_only else (False,):
            r = bench_ours(b, args.seconds, args.seed, parallel)
            if ref:
                r["ratio"] = r["vehicle_ticks_per_s"] / ref
                r["ratio_cpu"] = r["vehicle_ticks_per_cpu_s"] / ref_cpu
            result["ours"][f"{b}{' prange' if parallel else ''}"] = r
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"CPU: {result['cpu']} ({result['cores']} cores, {result['numba_threads']} Numba threads)")
    print("wall = wall-clock throughput; cpu = per CPU-second of this process (robust to other load)")
    print(f"{'simulator':<26}{'veh/road':>9}{'ticks/s':>10}{'veh-ticks/s':>13}{'ratio':>8}"
          f"{'veh-ticks/cpu-s':>17}{'ratio cpu':>10}")

    def row(name: str, r: dict, ratio: str, ratio_cpu: str) -> None:
        print(f"{name:<26}{r['vehicles']:>9.1f}{r['ticks_per_s']:>10.3g}{r['vehicle_ticks_per_s']:>13.3g}{ratio:>8}"
              f"{r['vehicle_ticks_per_cpu_s']:>17.3g}{ratio_cpu:>10}")

    for name, r in result["reference"].items():
        row(name, r, f"{r['vehicle_ticks_per_s'] / ref:.2f}", f"{r['vehicle_ticks_per_cpu_s'] / ref_cpu:.2f}")
    for b, r in result["ours"].items():
        row(f"hpamoec.sim B={b}", r, f"{r['ratio']:.0f}" if "ratio" in r else "-",
            f"{r['ratio_cpu']:.0f}" if "ratio_cpu" in r else "-")
    return 0
