"""One lane change through the hybrid action's guiding path and Stanley, per l_min bound.

``python scripts/lane_change_study.py`` prints the table of docs/control.md ("l_min: min or
max"): for an ego alone on the road at a constant speed, one left lane change (LLC) planned with
the shortest admissible path l = l_min (the most aggressive choice the agent has, parameter -1)
and with the middle of [l_min, l_max] (parameter 0), followed to its end without re-planning.
Reported: l [m], the peak lateral acceleration v * dpsi/dt [m/s^2] and the peak steering [rad],
the overshoot beyond the target lane centre [m] and the time until the ego stays within 0.1 m of
it [s]; "-" when it never settles in the simulated 8 s.
"""

from __future__ import annotations

import numpy as np

from hpamoec.envs.actions import LLC, HybridAction
from hpamoec.envs.config import resolve_config
from hpamoec.sim import SimConfig, TrafficSim

SETTLE_TOL = 0.1  # [m] |y - y_target| within which the lane change counts as done
HORIZON = 8.0  # [s] simulated after the decision


def lane_change_profile(speed: float, bound: str, param: float = -1.0, config: dict | None = None) -> dict[str, float]:
    """One LLC from lane 1 at ``speed`` [m/s] (held: acc = 0) with ``action.path_length_bound`` =
    ``bound`` and the path-length parameter ``param`` in [-1, 1]; the metrics of the module doc."""
    cfg = resolve_config({**(config or {}), "action": {**(config or {}).get("action", {}), "type": "hybrid",
                                                         "path_length_bound": bound}})
    sim = TrafficSim(SimConfig(lanes_count=cfg["lanes_count"], lane_width=cfg["lane_width"],
                               simulation_frequency=float(cfg["simulation_frequency"]), enable_lane_change=False),
                     num_roads=1, seed=0)
    w = cfg["lane_width"]
    sim.set_road(0, x=[100.0], y=[w], speed=[speed])
    mode = HybridAction(cfg, 1)
    mode.reset(np.array([0]), sim)
    mode.decide({"option": np.array([LLC]), "params": np.array([[param, 0.0]])}, sim)
    target = 0.0
    dt = sim.dt
    n = int(round(HORIZON / dt))
    ys, headings, steers = [], [], []
    for _ in range(n):
        steer, _ = mode.command(sim)
        sim.step(steer, np.zeros(1))
        ys.append(float(sim.y[0, 0]))
        headings.append(float(sim.heading[0, 0]))
        steers.append(float(steer[0]))
    ys, headings = np.array(ys), np.array(headings)
    lat_acc = speed * np.abs(np.diff(np.concatenate(([0.0], headings)))) / dt
    err = np.abs(ys - target)
    outside = np.flatnonzero(err > SETTLE_TOL)
    settle = float("nan") if outside.size and outside[-1] == n - 1 else (0 if not outside.size else outside[-1] + 1) * dt + dt
    return {
        "speed": speed, "bound": bound, "param": param, "l": float(mode.length[0]),
        "peak_lat_acc": float(lat_acc.max()), "peak_steer": float(np.max(np.abs(steers))),
        "overshoot": float(max(0.0, -(ys.min() - target))), "settle_time": settle,
        "offroad": bool(ys.min() < -w / 2),
    }


def table(speeds=(10.0, 18.0), bounds=("min", "max"), params=(-1.0, 0.0)) -> str:
    """The markdown table of docs/control.md."""
    rows = ["| v [m/s] | bound | parameter | l [m] | peak lat. acc [m/s^2] | peak steering [rad] | overshoot [m] | time to lane [s] |",
            "|---|---|---|---|---|---|---|---|"]
    for v in speeds:
        for b in bounds:
            for p in params:
                r = lane_change_profile(v, b, p)
                t = "-" if np.isnan(r["settle_time"]) else f"{r['settle_time']:.2f}"
                rows.append(f"| {v:g} | {b} | {p:+g} | {r['l']:.1f} | {r['peak_lat_acc']:.2f} | {r['peak_steer']:.3f} | "
                            f"{r['overshoot']:.2f} | {t} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(table())
