"""The batched tick: highway-env's ``Road.act`` / ``Road.step`` for B periodic roads in Numba.

State layout (one block per road, so a road's data is contiguous): ``F[b, k, i]`` float64 with
``k`` in ``F_*``, ``I[b, k, i]`` int64 with ``k`` in ``I_*``, ``V[b, k, i]`` bool with ``k`` in
``V_*``; ``i`` is the vehicle slot (0 = ego). One tick of one road (:func:`tick_road`):

1. sort the slots by x (insertion sort: the order of the previous tick is almost right) and build,
   per lane, the x-sorted list of vehicles "on" it (``|y - lane y| <= w/2 + 1 m``, the margin of
   ``Road.neighbour_vehicles``); a vehicle between two lanes is on both, as in highway-env;
2. act, slot by slot in index order (highway-env acts in list order, and a vehicle's MOBIL
   abort test reads the target lanes already updated this tick): the ego takes the command; each
   SV runs ``IDMVehicle.act`` (MOBIL, steering control, IDM);
3. step every vehicle with the kinematic bicycle; SV timers += dt; x wraps into [0, L);
4. sort again and test each pair closer than a vehicle diagonal for rectangle overlap.

Neighbour queries are binary searches in the per-lane lists (O(log N)); the whole tick is
O(N log N) per road (O(N) when the order barely changes). Gaps wrap into [-L/2, L/2).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .models import (
    ACC_MAX,
    LANE_CHANGE_DELAY,
    LANE_CHANGE_MAX_BRAKING_IMPOSED,
    LANE_CHANGE_MIN_ACC_GAIN,
    LANE_MARGIN,
    POLITENESS,
    VEHICLE_LENGTH,
    VEHICLE_WIDTH,
    bicycle_step_scalar,
    boxes_intersect_scalar,
    idm_acceleration_scalar,
    idm_desired_gap_scalar,
    steering_control_scalar,
    wrap_gap,
)

# float state
F_X, F_Y, F_HEADING, F_SPEED, F_TARGET_SPEED, F_DELTA, F_TIMER, F_ACC, F_STEER, F_COS, F_SIN = range(11)
NF = 11  # F_COS, F_SIN: cos/sin of the heading, cached at the start of each act phase
# int state
I_LANE, I_TARGET_LANE, I_ORDER = range(3)
NI = 3
# bool state
V_ACTIVE, V_CRASHED, V_RESPAWN, V_LANE_CHANGE = range(4)
NV = 4  # V_LANE_CHANGE: this SV may change lanes (MOBIL runs); drawn per SV at spawn
# per-road floats / bools
R_TIME, R_DISTANCE = range(2)
NR = 2
RB_CRASHED, RB_OFFROAD = range(2)
NRB = 2

COLLIDE_RESPAWN = 0
COLLIDE_CRASH = 1

_COLLISION_RANGE = float(np.sqrt(VEHICLE_LENGTH**2 + VEHICLE_WIDTH**2))  # two half-diagonals


@njit(cache=True, error_model="numpy")
def closest_lane(y: float, lanes: int, lane_width: float) -> int:
    """``RoadNetwork.get_closest_lane_index`` on straight parallel lanes: argmin |y - i w|, the
    lowest index on a tie (np.argmin)."""
    best = 0
    best_d = abs(y)
    for i in range(1, lanes):
        d = abs(y - i * lane_width)
        if d < best_d:
            best = i
            best_d = d
    return best


@njit(cache=True, error_model="numpy")
def sort_order(f, order, active_mask):
    """Insertion sort of ``order`` by x (nearly sorted input: O(N)). Inactive slots go last."""
    n = order.shape[0]
    for k in range(1, n):
        j = order[k]
        xj = f[F_X, j] if active_mask[j] else np.inf
        m = k - 1
        while m >= 0:
            o = order[m]
            xo = f[F_X, o] if active_mask[o] else np.inf
            if xo > xj:
                order[m + 1] = o
                m -= 1
            else:
                break
        order[m + 1] = j


@njit(cache=True, error_model="numpy")
def build_lane_lists(f, order, active_mask, lanes, lane_width, members, members_x, counts):
    """Per lane, the x-sorted slots on it (|y - lane y| <= w/2 + LANE_MARGIN)."""
    for lane in range(lanes):
        counts[lane] = 0
    half = lane_width / 2 + LANE_MARGIN
    n = order.shape[0]
    for k in range(n):
        i = order[k]
        if not active_mask[i]:
            break  # inactive slots are sorted last
        y = f[F_Y, i]
        for lane in range(lanes):
            if abs(y - lane * lane_width) <= half:
                c = counts[lane]
                members[lane, c] = i
                members_x[lane, c] = f[F_X, i]
                counts[lane] = c + 1


@njit(cache=True, error_model="numpy")
def lane_neighbours(f, i, lane, members, members_x, counts, road_length):
    """``Road.neighbour_vehicles(vehicle i, lane)``: (front slot, rear slot), -1 for none.

    Front: the smallest wrapped gap >= 0; rear: the largest gap < 0 (highway-env's ``s <= s_v`` /
    ``s_v < s``), among the vehicles on ``lane`` other than i.
    """
    cnt = counts[lane]
    if cnt == 0:
        return -1, -1
    xi = f[F_X, i]
    # bisect_left: first position with x >= xi
    lo = 0
    hi = cnt
    while lo < hi:
        mid = (lo + hi) // 2
        if members_x[lane, mid] < xi:
            lo = mid + 1
        else:
            hi = mid
    front = -1
    for s in range(cnt):
        j = members[lane, (lo + s) % cnt]
        if j != i:
            front = j
            break
    if front == -1:
        return -1, -1
    rear = -1
    for s in range(1, cnt + 1):
        j = members[lane, (lo - s) % cnt]
        if j != i:
            rear = j
            break
    if wrap_gap(f[F_X, front] - xi, road_length) < 0:
        front = -1
    if rear != -1 and wrap_gap(f[F_X, rear] - xi, road_length) >= 0:
        rear = -1
    return front, rear


@njit(cache=True, error_model="numpy")
def _dv(f, j, k):
    """``projected_speed_difference_scalar`` of j w.r.t. its leader k, from the cached cos/sin."""
    c = f[F_COS, j]
    s = f[F_SIN, j]
    vj = f[F_SPEED, j]
    vk = f[F_SPEED, k]
    return (vj * c - vk * f[F_COS, k]) * c + (vj * s - vk * f[F_SIN, k]) * s


@njit(cache=True, error_model="numpy")
def _idm(f, j, k, delta, speed_limit, road_length):
    """``self.acceleration(ego_vehicle=j, front_vehicle=k)`` with the deciding vehicle's DELTA;
    0 when j is none (highway-env returns 0 for a missing ego_vehicle)."""
    if j < 0:
        return 0.0
    if k < 0:
        return idm_acceleration_scalar(f[F_SPEED, j], f[F_TARGET_SPEED, j], np.inf, 0.0, delta, speed_limit)
    gap = wrap_gap(f[F_X, k] - f[F_X, j], road_length)
    dv = _dv(f, j, k)
    return idm_acceleration_scalar(f[F_SPEED, j], f[F_TARGET_SPEED, j], gap, dv, delta, speed_limit)


@njit(cache=True, error_model="numpy")
def _mobil(f, il, i, cand, members, members_x, counts, speed_limit, road_length):
    """``IDMVehicle.mobil(lane)`` for a vehicle without a route (POLITENESS applies)."""
    delta = f[F_DELTA, i]
    new_pre, new_fol = lane_neighbours(f, i, cand, members, members_x, counts, road_length)
    new_fol_pred_a = _idm(f, new_fol, i, delta, speed_limit, road_length)
    if new_fol_pred_a < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    old_pre, old_fol = lane_neighbours(f, i, il[I_LANE, i], members, members_x, counts, road_length)
    self_pred_a = _idm(f, i, new_pre, delta, speed_limit, road_length)
    self_a = _idm(f, i, old_pre, delta, speed_limit, road_length)
    jerk = self_pred_a - self_a
    if POLITENESS != 0.0:  # compile-time constant; with 0 the (finite) followers' terms add exactly 0
        new_fol_a = _idm(f, new_fol, new_pre, delta, speed_limit, road_length)
        old_fol_a = _idm(f, old_fol, i, delta, speed_limit, road_length)
        old_fol_pred_a = _idm(f, old_fol, old_pre, delta, speed_limit, road_length)
        jerk += POLITENESS * (new_fol_pred_a - new_fol_a + old_fol_pred_a - old_fol_a)
    if jerk < LANE_CHANGE_MIN_ACC_GAIN:
        return False
    return True


@njit(cache=True, error_model="numpy")
def _change_lane_policy(f, il, vb, i, lanes, members, members_x, counts, speed_limit, road_length):
    """``IDMVehicle.change_lane_policy`` (straight road: every side lane is reachable)."""
    n = f.shape[1]
    lane = il[I_LANE, i]
    target = il[I_TARGET_LANE, i]
    if lane != target:
        # Abort if a vehicle changing into the same lane is ahead within the desired gap.
        for j in range(n):
            if j == i or not vb[V_ACTIVE, j]:
                continue
            if il[I_LANE, j] != target and il[I_TARGET_LANE, j] == target:
                d = wrap_gap(f[F_X, j] - f[F_X, i], road_length)
                dv = _dv(f, i, j)
                d_star = idm_desired_gap_scalar(f[F_SPEED, i], dv)
                if 0 < d < d_star:
                    il[I_TARGET_LANE, i] = lane
                    break
        return
    if not LANE_CHANGE_DELAY < f[F_TIMER, i]:  # utils.do_every
        return
    f[F_TIMER, i] = 0.0
    for cand in (lane - 1, lane + 1):  # network.side_lanes order: left, then right
        if cand < 0 or cand >= lanes:
            continue
        if abs(f[F_SPEED, i]) < 1:
            continue
        if _mobil(f, il, i, cand, members, members_x, counts, speed_limit, road_length):
            il[I_TARGET_LANE, i] = cand


@njit(cache=True, error_model="numpy")
def tick_road(f, il, vb, rf, rb, cmd_steer, cmd_acc, ego_target_lane, members, members_x, counts,
              lanes, lane_width, road_length, dt, speed_limit, lane_change, collide_mode):
    """One tick of one road (see the module docstring). Returns the number of SVs flagged for
    respawn (``V_RESPAWN``) by an SV-SV collision in ``collide_mode == COLLIDE_RESPAWN``."""
    n = f.shape[1]
    order = il[I_ORDER]
    active = vb[V_ACTIVE]
    crashed = vb[V_CRASHED]
    sort_order(f, order, active)
    build_lane_lists(f, order, active, lanes, lane_width, members, members_x, counts)

    for i in range(n):
        if active[i]:
            f[F_COS, i] = np.cos(f[F_HEADING, i])
            f[F_SIN, i] = np.sin(f[F_HEADING, i])

    # --- act (Road.act: list order) ---
    for i in range(n):
        if not active[i]:
            continue
        if i == 0:
            il[I_TARGET_LANE, 0] = il[I_LANE, 0] if ego_target_lane < 0 else min(ego_target_lane, lanes - 1)
            f[F_STEER, 0] = cmd_steer
            f[F_ACC, 0] = cmd_acc
            continue
        if crashed[i]:
            continue  # IDMVehicle.act returns; the bicycle's clip_actions brakes it
        # (the cheap tests of change_lane_policy first: most vehicles neither change nor decide)
        if lane_change and vb[V_LANE_CHANGE, i] and (il[I_LANE, i] != il[I_TARGET_LANE, i]
                                                    or LANE_CHANGE_DELAY < f[F_TIMER, i]):
            _change_lane_policy(f, il, vb, i, lanes, members, members_x, counts, speed_limit, road_length)
        target = il[I_TARGET_LANE, i]
        f[F_STEER, i] = steering_control_scalar(f[F_Y, i], f[F_HEADING, i], f[F_SPEED, i], target * lane_width)
        delta = f[F_DELTA, i]
        front, _ = lane_neighbours(f, i, il[I_LANE, i], members, members_x, counts, road_length)
        acc = _idm(f, i, front, delta, speed_limit, road_length)
        if il[I_LANE, i] != target:
            front, _ = lane_neighbours(f, i, target, members, members_x, counts, road_length)
            acc = min(acc, _idm(f, i, front, delta, speed_limit, road_length))
        f[F_ACC, i] = min(max(acc, -ACC_MAX), ACC_MAX)

    # --- step (Road.step: Vehicle.step for each, then collisions) ---
    for i in range(n):
        if not active[i]:
            continue
        if i > 0:
            f[F_TIMER, i] += dt  # IDMVehicle.step
        x0 = f[F_X, i]
        x, y, h, v, steer, acc = bicycle_step_scalar(
            x0, f[F_Y, i], f[F_HEADING, i], f[F_SPEED, i], f[F_STEER, i], f[F_ACC, i], dt, crashed[i])
        if i == 0:
            rf[R_DISTANCE] += x - x0
        if x >= road_length or x < 0:
            x = x - road_length * np.floor(x / road_length)
            if x >= road_length:
                x -= road_length
        f[F_X, i] = x
        f[F_Y, i] = y
        f[F_HEADING, i] = h
        f[F_SPEED, i] = v
        f[F_STEER, i] = steer
        f[F_ACC, i] = acc
        il[I_LANE, i] = closest_lane(y, lanes, lane_width)
    rf[R_TIME] += dt
    if active[0]:
        y0 = f[F_Y, 0]
        rb[RB_OFFROAD] = y0 < -lane_width / 2 or y0 > (lanes - 0.5) * lane_width

    # --- collisions (pairs closer than a diagonal, found along the x order) ---
    sort_order(f, order, active)
    n_active = 0
    for i in range(n):
        if active[i]:
            n_active += 1
    respawns = 0
    for p in range(n_active):
        a = order[p]
        for q in range(1, n_active):
            b = order[(p + q) % n_active]
            dx = f[F_X, b] - f[F_X, a]
            if dx < 0:
                dx += road_length
            if dx > _COLLISION_RANGE:
                break
            dx = wrap_gap(f[F_X, b] - f[F_X, a], road_length)
            if not boxes_intersect_scalar(dx, f[F_Y, b] - f[F_Y, a], f[F_HEADING, a], f[F_HEADING, b]):
                continue
            if a == 0 or b == 0:
                rb[RB_CRASHED] = True
                crashed[a] = True
                crashed[b] = True
            elif collide_mode == COLLIDE_CRASH:
                crashed[a] = True
                crashed[b] = True
            else:
                if not vb[V_RESPAWN, a]:
                    vb[V_RESPAWN, a] = True
                    respawns += 1
                if not vb[V_RESPAWN, b]:
                    vb[V_RESPAWN, b] = True
                    respawns += 1
    return respawns


@njit(cache=True, error_model="numpy")
def tick_serial(F, I, V, R, RB, cmd_steer, cmd_acc, ego_target_lane, members, members_x, counts,
                lanes, lane_width, road_length, dt, speed_limit, lane_change, collide_mode):
    """:func:`tick_road` for every road, one thread. Returns the total respawn count."""
    total = 0
    for b in range(F.shape[0]):
        total += tick_road(F[b], I[b], V[b], R[b], RB[b], cmd_steer[b], cmd_acc[b], ego_target_lane[b],
                           members[b], members_x[b], counts[b], lanes, lane_width, road_length, dt,
                           speed_limit, lane_change, collide_mode)
    return total


@njit(cache=True, parallel=True, error_model="numpy")
def tick_parallel(F, I, V, R, RB, cmd_steer, cmd_acc, ego_target_lane, members, members_x, counts,
                  lanes, lane_width, road_length, dt, speed_limit, lane_change, collide_mode):
    """:func:`tick_road` for every road, roads spread over the Numba threads (prange)."""
    B = F.shape[0]
    out = np.zeros(B, dtype=np.int64)
    for b in prange(B):
        out[b] = tick_road(F[b], I[b], V[b], R[b], RB[b], cmd_steer[b], cmd_acc[b], ego_target_lane[b],
                           members[b], members_x[b], counts[b], lanes, lane_width, road_length, dt,
                           speed_limit, lane_change, collide_mode)
    return out.sum()


@njit(cache=True, error_model="numpy")
def sort_roads(F, I, V, roads):
    """Re-sort the x order of the given roads (after an external change of positions)."""
    for r in range(roads.shape[0]):
        b = roads[r]
        sort_order(F[b], I[b, I_ORDER], V[b, V_ACTIVE])


@njit(cache=True, error_model="numpy")
def ego_neighbours(x, lane, active, front_range, rear_range, road_length, out):
    """Per road: the nearest SV ahead (0 <= gap <= front) and behind (-rear <= gap < 0) of the ego
    in its lane, the lane to its left (index - 1) and to its right (index + 1), by the SVs'
    closest lane; -1 where none; the lowest slot wins a tie. ``x, lane, active``: [B, N] (slot 0 =
    the ego; any memory layout, so every traffic source's packed state serves); ``road_length``:
    the period of the gaps (:func:`wrap_gap`), ``math.inf`` on an open road (gaps unwrapped: the
    HighD replay). ``out``: int [B, 6] in the order of ``TrafficSim.neighbours``."""
    B = x.shape[0]
    n = x.shape[1]
    periodic = road_length < np.inf
    for b in range(B):
        best = np.full(6, np.inf)
        for k in range(6):
            out[b, k] = -1
        x0 = x[b, 0]
        lane0 = lane[b, 0]
        for i in range(1, n):
            if not active[b, i]:
                continue
            dl = lane[b, i] - lane0
            if dl == 0:
                slot = 0
            elif dl == -1:
                slot = 2
            elif dl == 1:
                slot = 4
            else:
                continue
            g = x[b, i] - x0
            if periodic:
                g = wrap_gap(g, road_length)
            if 0 <= g <= front_range:
                if g < best[slot]:
                    best[slot] = g
                    out[b, slot] = i
            elif -rear_range <= g < 0:
                if -g < best[slot + 1]:
                    best[slot + 1] = -g
                    out[b, slot + 1] = i
