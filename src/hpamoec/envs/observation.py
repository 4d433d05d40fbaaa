"""The paper's 42-number state (label ``state``, docs/mdp.md), batched over roads.

``[lane id, x, y, heading, vx, vy]`` of the EV in the road frame, then six SV slots
``[presence, dx, dy, heading, dvx, dvy]`` relative to the EV, in the order
ahead/behind in the current lane, ahead/behind in the left lane, ahead/behind in the right lane.
Only SVs with dx in [-rear_range, front_range] are seen; an empty slot is all zeros.

Normalisation (every feature clipped to [-1, 1]):

=============  =======================================================================
feature        scaling
=============  =======================================================================
lane id        2 lane / (lanes - 1) - 1   (0 when there is one lane)
x              2 d / (v_ref T) - 1, d = distance travelled this episode (Decision: the
               road is periodic, so an absolute x carries no information; progress does)
y              (y - y_mid) / (lanes w / 2), y_mid = the road's centre line
heading        psi / (pi / 2)
vx, vy         vx / (2 v_ref), vy / V_LAT
presence       0 or 1
dx             dx / front_range if dx >= 0 else dx / rear_range
dy             dy / (lanes w)
SV heading     psi_n / (pi / 2)   (absolute heading, as the paper's varphi_n)
dvx, dvy       dvx / v_ref, dvy / V_LAT
=============  =======================================================================
"""

from __future__ import annotations

import math

import numpy as np

from hpamoec.sim.models import wrap_gap_array

OBS_DIM = 42
EGO_FEATURES = ("lane", "x", "y", "heading", "vx", "vy")
SV_FEATURES = ("presence", "dx", "dy", "heading", "dvx", "dvy")
SV_SLOTS = ("ahead", "behind", "left_ahead", "left_behind", "right_ahead", "right_behind")
V_LAT = 5.0  # [m/s] lateral-speed scale


def observe(sim, neighbours: np.ndarray, *, lanes: int, lane_width: float, v_ref: float,
            duration: float, front_range: float, rear_range: float) -> np.ndarray:
    """Observation float32 [B, 42] from the simulator state and the SV slot indices [B, 6]."""
    B = neighbours.shape[0]
    rows = np.arange(B)
    obs = np.zeros((B, 7, 6), dtype=np.float64)
    x, y, psi, v = sim.x[:, 0], sim.y[:, 0], sim.heading[:, 0], sim.speed[:, 0]
    vx, vy = v * np.cos(psi), v * np.sin(psi)
    lane = sim.lane[:, 0].astype(np.float64)
    obs[:, 0, 0] = 2.0 * lane / (lanes - 1) - 1.0 if lanes > 1 else 0.0
    obs[:, 0, 1] = 2.0 * sim.ego_distance / (v_ref * duration) - 1.0
    obs[:, 0, 2] = (y - 0.5 * (lanes - 1) * lane_width) / (0.5 * lanes * lane_width)
    obs[:, 0, 3] = psi / (math.pi / 2)
    obs[:, 0, 4] = vx / (2.0 * v_ref)
    obs[:, 0, 5] = vy / V_LAT
    present = neighbours >= 0
    idx = np.where(present, neighbours, 0)
    sx = sim.x[rows[:, None], idx]
    sy = sim.y[rows[:, None], idx]
    spsi = sim.heading[rows[:, None], idx]
    sv = sim.speed[rows[:, None], idx]
    dx = wrap_gap_array(sx - x[:, None], sim.config.road_length)
    dy = sy - y[:, None]
    dvx = sv * np.cos(spsi) - vx[:, None]
    dvy = sv * np.sin(spsi) - vy[:, None]
    p = present.astype(np.float64)
    obs[:, 1:, 0] = p
    obs[:, 1:, 1] = p * np.where(dx >= 0, dx / front_range, dx / rear_range)
    obs[:, 1:, 2] = p * dy / (lanes * lane_width)
    obs[:, 1:, 3] = p * spsi / (math.pi / 2)
    obs[:, 1:, 4] = p * dvx / v_ref
    obs[:, 1:, 5] = p * dvy / V_LAT
    return np.clip(obs.reshape(B, OBS_DIM), -1.0, 1.0).astype(np.float32)
