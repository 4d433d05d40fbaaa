"""The paper's per-episode metrics (§IV.D), accumulated for B roads at once.

==========  ==========================================================================
key         meaning
==========  ==========================================================================
AR          mean per-decision-step R_base, mapped to [0, 1] by R_base's attainable range
AS          mean ego speed [m/s], sampled every simulation tick
NL          completed lane changes: lanes between the successive lanes the ego settles in (its centre
            within :data:`SETTLED_OFFSET` lane widths of a lane's centre line at the end of a
            decision step, :meth:`EpisodeMetrics.add_settled`), so a change that is
            aborted before the ego settles in the new lane counts 0, however often it crosses
            (docs/mdp.md, "Metrics"; the paper's NL, docs/paper-notes.md)
NL_crossings  lane-boundary crossings (the ego's closest lane index changed; the NL of the reports
            before 2026-12-22): an aborted change that oscillates across a boundary counts 2-4
VS          variance of the applied steering angle over the episode [rad^2], every tick
VA          variance of the applied acceleration over the episode [m^2/s^4], every tick
CR_step     collisions per decision step in % (100 * unsafe / steps)
CR_episode  100 if the episode ended unsafe (collision or road departure), else 0
collision   1 if the ego collided with a vehicle, else 0
offroad     1 if the ego left the road, else 0
steps       decision steps;  duration: seconds simulated
return_safe, return_gen, return_base: undiscounted episode sums of R_safe, R_gen, R_base
==========  ==========================================================================

Aggregated over episodes, CR_episode's mean is the share of unsafe episodes and the pooled
per-step rate is ``100 * sum(unsafe) / sum(steps)`` (:func:`aggregate`).
"""

from __future__ import annotations

from typing import Iterable, Mapping

import numpy as np

#: [lane widths] the ego has settled in a lane when its centre is this close to the lane's centre
#: line (1 m on the paper's 4 m lanes): the end of a completed lane change (Decision, docs/mdp.md)
SETTLED_OFFSET = 0.25

METRIC_KEYS = (
    "AR", "AS", "NL", "NL_crossings", "VS", "VA", "CR_step", "CR_episode", "collision", "offroad",
    "steps", "duration", "return_safe", "return_gen", "return_base",
)


class EpisodeMetrics:
    """Running sums for B roads; :meth:`finish` reads and :meth:`reset` clears roads."""

    def __init__(self, num_roads: int, r_base_range: tuple[float, float]):
        self.num_roads = num_roads
        self.r_base_lo, self.r_base_hi = r_base_range
        self._fields = (
            "ticks", "speed_sum", "steer_sum", "steer_sq", "acc_sum", "acc_sq", "lane_changes", "completed_changes",
            "steps", "r_safe", "r_gen", "r_base", "collision", "offroad",
        )
        for name in self._fields:
            setattr(self, name, np.zeros(num_roads, dtype=np.float64))
        self.settled = np.full(num_roads, -1, dtype=np.int64)  # last lane the ego settled in (-1: none yet)

    def reset(self, roads: np.ndarray | slice = slice(None)) -> None:
        for name in self._fields:
            getattr(self, name)[roads] = 0.0
        self.settled[roads] = -1

    def add_tick(self, mask: np.ndarray, speed, steering, acceleration, lane_changed) -> None:
        """One simulation tick for the roads in ``mask`` (roads already unsafe this step are masked
        out); ``lane_changed``: 1 where the ego's closest lane changed this tick."""
        m = mask.astype(np.float64)
        self.ticks += m
        self.speed_sum += m * speed
        self.steer_sum += m * steering
        self.steer_sq += m * steering * steering
        self.acc_sum += m * acceleration
        self.acc_sq += m * acceleration * acceleration
        self.lane_changes += m * lane_changed

    def add_settled(self, mask: np.ndarray, settled: np.ndarray) -> None:
        """At the end of a decision step, for the roads in ``mask`` (still safe): ``settled`` [B],
        the lane the ego is settled in (:func:`settled_lane`, -1 between lanes). A settled lane
        other than the last one completes ``|new - last|`` lane changes. Once a step, not every
        tick, so the per-tick loop stays as cheap as it was; a settle that begins and ends between two
        decision ends (a change that reaches the new lane and leaves it again within one decision
        step) is not seen: on the 200 test episodes the rule drivers' NL is 0.14-0.21 lower than
        per-tick sampling gave (docs/baselines.md)."""
        now = np.where(mask, settled, -1)
        seen = (now >= 0) & (self.settled >= 0)
        self.completed_changes += np.abs(now - self.settled) * seen
        self.settled = np.where(now >= 0, now, self.settled)

    def add_step(self, reward_vec: np.ndarray, r_base: np.ndarray, collision, offroad) -> None:
        self.steps += 1.0
        self.r_safe += reward_vec[:, 0]
        self.r_gen += reward_vec[:, 1]
        self.r_base += r_base
        self.collision = np.maximum(self.collision, np.asarray(collision, dtype=np.float64))
        self.offroad = np.maximum(self.offroad, np.asarray(offroad, dtype=np.float64))

    def finish(self, roads: np.ndarray, dt: float) -> dict[str, np.ndarray]:
        """Metrics of the episodes of ``roads`` (index array), as arrays [len(roads)]."""
        ticks = np.maximum(self.ticks[roads], 1.0)
        steps = np.maximum(self.steps[roads], 1.0)
        mean_s = self.steer_sum[roads] / ticks
        mean_a = self.acc_sum[roads] / ticks
        unsafe = np.maximum(self.collision[roads], self.offroad[roads])
        ar_raw = self.r_base[roads] / steps
        return {
            "AR": (ar_raw - self.r_base_lo) / (self.r_base_hi - self.r_base_lo),
            "AS": self.speed_sum[roads] / ticks,
            "NL": self.completed_changes[roads].copy(),
            "NL_crossings": self.lane_changes[roads].copy(),
            "VS": np.maximum(self.steer_sq[roads] / ticks - mean_s**2, 0.0),
            "VA": np.maximum(self.acc_sq[roads] / ticks - mean_a**2, 0.0),
            "CR_step": 100.0 * unsafe / steps,
            "CR_episode": 100.0 * unsafe,
            "collision": self.collision[roads].copy(),
            "offroad": self.offroad[roads].copy(),
            "steps": self.steps[roads].copy(),
            "duration": self.ticks[roads] * dt,
            "return_safe": self.r_safe[roads].copy(),
            "return_gen": self.r_gen[roads].copy(),
            "return_base": self.r_base[roads].copy(),
        }


def settled_lane(lane: np.ndarray, y: np.ndarray, lane_width: float) -> np.ndarray:
    """The lane [B] each ego is settled in: its closest ``lane`` where its lateral position ``y``
    [m] is within :data:`SETTLED_OFFSET` lane widths of that lane's centre line, else -1."""
    lane = np.asarray(lane, dtype=np.int64)
    near = np.abs(np.asarray(y, dtype=np.float64) - lane * lane_width) <= SETTLED_OFFSET * lane_width
    return np.where(near, lane, -1)


def aggregate(episodes: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Means over episodes, with the pooled per-step collision rate (the paper's CR scale)."""
    rows = list(episodes)
    if not rows:
        raise ValueError("aggregate() needs at least one episode")
    out = {k: float(np.mean([r[k] for r in rows])) for k in METRIC_KEYS if k in rows[0]}
    unsafe = sum(max(r["collision"], r["offroad"]) for r in rows)
    out["CR_step"] = 100.0 * unsafe / max(sum(r["steps"] for r in rows), 1.0)
    out["episodes"] = float(len(rows))
    return out
