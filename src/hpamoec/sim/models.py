"""highway-env 1.12.1's vehicle models as Numba functions (scalar cores + array versions).

Every formula here is a transcription of highway-env's code, with its constants, so that our
traffic is highway-env's traffic (proved by ``tests/sim/test_parity.py``):

- :func:`bicycle_step` -- ``Vehicle.step`` / ``Vehicle.clip_actions`` (vehicle/kinematics.py);
- :func:`idm_acceleration`, :func:`idm_desired_gap` -- ``IDMVehicle.acceleration`` /
  ``desired_gap`` (vehicle/behavior.py);
- :func:`steering_control`, :func:`speed_control` -- ``ControlledVehicle.steering_control`` /
  ``speed_control`` (vehicle/controller.py), for a straight lane of heading 0;
- :func:`boxes_intersect` -- the ``intersecting`` output of ``utils.are_polygons_intersecting``
  for two oriented rectangles (separating axis theorem).

Names ending in ``_scalar`` are ``@njit`` scalar functions callable from other jitted code; the
names without the suffix take NumPy arrays (broadcasting) and return arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import float64, njit, vectorize

# --- Vehicle (vehicle/kinematics.py) -------------------------------------------------------------
VEHICLE_LENGTH = 5.0  # [m]
VEHICLE_WIDTH = 2.0  # [m]
MAX_SPEED = 40.0  # [m/s]
MIN_SPEED = -40.0  # [m/s]

# --- ControlledVehicle (vehicle/controller.py) ---------------------------------------------------
TAU_ACC = 0.6  # [s]
TAU_HEADING = 0.2  # [s]
TAU_LATERAL = 0.6  # [s]
TAU_PURSUIT = 0.5 * TAU_HEADING  # [s]
KP_A = 1.0 / TAU_ACC  # [1/s]
KP_HEADING = 1.0 / TAU_HEADING  # [1/s]
KP_LATERAL = 1.0 / TAU_LATERAL  # [1/s]
MAX_STEERING_ANGLE = np.pi / 3  # [rad]
MAX_HEADING_COMMAND = np.pi / 4  # [rad] limit of the heading reference w.r.t. the lane

# --- IDMVehicle (vehicle/behavior.py) ------------------------------------------------------------
ACC_MAX = 6.0  # [m/s^2]
COMFORT_ACC_MAX = 3.0  # [m/s^2]
COMFORT_ACC_MIN = -5.0  # [m/s^2]
DISTANCE_WANTED = 5.0 + VEHICLE_LENGTH  # [m]
TIME_WANTED = 1.5  # [s]
DELTA = 4.0  # []
POLITENESS = 0.0
LANE_CHANGE_MIN_ACC_GAIN = 0.2  # [m/s^2]
LANE_CHANGE_MAX_BRAKING_IMPOSED = 2.0  # [m/s^2]
LANE_CHANGE_DELAY = 1.0  # [s]
LANE_MARGIN = 1.0  # [m] Road.neighbour_vehicles: on_lane(..., margin=1)

_SQRT_AB = math.sqrt(-COMFORT_ACC_MAX * COMFORT_ACC_MIN)
_HALF_DIAGONAL = 0.5 * math.sqrt(VEHICLE_LENGTH**2 + VEHICLE_WIDTH**2)


@njit(cache=True, error_model="numpy")
def not_zero(x: float, eps: float = 1e-2) -> float:
    """highway-env ``utils.not_zero``: x, or +-eps when |x| <= eps."""
    if abs(x) > eps:
        return x
    if x >= 0:
        return eps
    return -eps


@njit(cache=True, error_model="numpy")
def wrap_to_pi(x: float) -> float:
    """highway-env ``utils.wrap_to_pi`` (Python float modulo semantics)."""
    return ((x + np.pi) % (2 * np.pi)) - np.pi


# --- kinematic bicycle ---------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def clip_acceleration_scalar(speed: float, acceleration: float, crashed: bool) -> tuple:
    """``Vehicle.clip_actions``: (steering override flag, acceleration actually applied).

    A crashed vehicle brakes to a stop (steering 0, acceleration -speed); beyond +-40 m/s the
    acceleration is limited so that the speed returns to the limit.
    """
    if crashed:
        acceleration = -1.0 * speed
    if speed > MAX_SPEED:
        acceleration = min(acceleration, 1.0 * (MAX_SPEED - speed))
    elif speed < MIN_SPEED:
        acceleration = max(acceleration, 1.0 * (MIN_SPEED - speed))
    return crashed, acceleration


@njit(cache=True, error_model="numpy")
def bicycle_step_scalar(
    x: float, y: float, heading: float, speed: float, steering: float, acceleration: float,
    dt: float, crashed: bool = False,
) -> tuple:
    """One explicit-Euler step of highway-env's kinematic bicycle (``Vehicle.step``).

    Returns ``(x, y, heading, speed, steering_applied, acceleration_applied)``.
    """
    override, acceleration = clip_acceleration_scalar(speed, acceleration, crashed)
    if override:
        steering = 0.0
    if steering == 0.0 and heading == 0.0:
        # exact shortcut (beta = 0, cos 0 = 1, sin 0 = 0): SVs cruising on a lane centre
        x = x + speed * dt
        y = y + 0.0
    else:
        beta = np.arctan(1 / 2 * np.tan(steering))
        vx = speed * np.cos(heading + beta)
        vy = speed * np.sin(heading + beta)
        x = x + vx * dt
        y = y + vy * dt
        heading = heading + speed * np.sin(beta) / (VEHICLE_LENGTH / 2) * dt
    speed = speed + acceleration * dt
    return x, y, heading, speed, steering, acceleration


@njit(cache=True, error_model="numpy")
def _bicycle_step_arrays(x, y, heading, speed, steering, acceleration, dt, crashed):
    n = x.size
    out = np.empty((6, n))
    for i in range(n):
        r = bicycle_step_scalar(x[i], y[i], heading[i], speed[i], steering[i], acceleration[i], dt, crashed[i])
        for k in range(6):
            out[k, i] = r[k]
    return out


def bicycle_step(x, y, heading, speed, steering, acceleration, dt, crashed=False):
    """Array version of :func:`bicycle_step_scalar` (inputs broadcast together).

    Returns ``(x, y, heading, speed, steering_applied, acceleration_applied)`` as arrays.
    """
    arrs = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (x, y, heading, speed, steering, acceleration)),
        np.asarray(crashed, dtype=np.bool_),
    )
    shape = arrs[0].shape
    flat = [np.ascontiguousarray(a).ravel() for a in arrs]
    out = _bicycle_step_arrays(*flat[:6], float(dt), flat[6])
    return tuple(out[k].reshape(shape) for k in range(6))


# --- IDM -----------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def projected_speed_difference_scalar(speed: float, heading: float, front_speed: float, front_heading: float) -> float:
    """``np.dot(ego.velocity - front.velocity, ego.direction)`` of ``IDMVehicle.desired_gap``."""
    c = np.cos(heading)
    s = np.sin(heading)
    return (speed * c - front_speed * np.cos(front_heading)) * c + (speed * s - front_speed * np.sin(front_heading)) * s


@njit(cache=True, error_model="numpy")
def idm_desired_gap_scalar(speed: float, speed_difference: float) -> float:
    """IDM desired gap d* = d0 + v T + v dv / (2 sqrt(a b)) [m] (``IDMVehicle.desired_gap``)."""
    return DISTANCE_WANTED + speed * TIME_WANTED + speed * speed_difference / (2 * _SQRT_AB)


@njit(cache=True, error_model="numpy")
def idm_acceleration_scalar(
    speed: float, target_speed: float, gap: float, speed_difference: float, delta: float,
    speed_limit: float,
) -> float:
    """``IDMVehicle.acceleration`` (not yet clipped to +-ACC_MAX; ``act`` does that).

    ``gap``: centre-to-centre distance to the leader along the lane [m] (``np.inf``: no leader);
    ``speed_difference``: the leader-projected speed difference (see
    :func:`projected_speed_difference_scalar`); ``target_speed`` is clipped to
    ``[0, speed_limit]`` as highway-env clips to the lane's speed limit.
    """
    v0 = min(max(target_speed, 0.0), speed_limit)
    acc = COMFORT_ACC_MAX * (1 - np.power(max(speed, 0.0) / abs(not_zero(v0)), delta))
    if gap != np.inf:
        r = idm_desired_gap_scalar(speed, speed_difference) / not_zero(gap)
        acc -= COMFORT_ACC_MAX * (r * r)  # np.power(r, 2): both correctly rounded, hence identical
    return acc


@vectorize([float64(float64, float64, float64, float64, float64, float64)], cache=True)
def _idm_acceleration_ufunc(speed, target_speed, gap, speed_difference, delta, speed_limit):
    return idm_acceleration_scalar(speed, target_speed, gap, speed_difference, delta, speed_limit)


def idm_acceleration(speed, target_speed, gap=np.inf, speed_difference=0.0, delta=DELTA, speed_limit=np.inf):
    """Array version of :func:`idm_acceleration_scalar` (broadcasting; ``gap=inf``: no leader)."""
    return _idm_acceleration_ufunc(speed, target_speed, gap, speed_difference, delta, speed_limit)


def mobil_criterion(self_pred_a, self_a, new_fol_pred_a, new_fol_a, old_fol_pred_a, old_fol_a,
                    politeness=POLITENESS, max_braking_imposed=LANE_CHANGE_MAX_BRAKING_IMPOSED):
    """MOBIL (``IDMVehicle.mobil``, highway-env vehicle/behavior.py) on the six IDM accelerations of
    a candidate lane change [m/s^2], arrays or scalars: ``(safe, gain)``. *safe*: the new follower,
    behind the ego, brakes at most ``max_braking_imposed``; *gain*: the ego's acceleration change
    plus ``politeness`` times the followers' (new: behind the ego instead of its leader; old: behind
    the ego's leader instead of the ego). The change is taken when safe and gain >= the minimum
    gain (LANE_CHANGE_MIN_ACC_GAIN for the SVs). The scripted drivers (agents/rule_based.py,
    agents/rule_hybrid.py) call it; the SVs' compiled kernel (sim/kernels.py ``_mobil``) evaluates
    the same terms in the same order inline, skipping the followers' terms at zero politeness."""
    safe = new_fol_pred_a >= -max_braking_imposed
    gain = self_pred_a - self_a + politeness * (new_fol_pred_a - new_fol_a + old_fol_pred_a - old_fol_a)
    return safe, gain


# --- ControlledVehicle's low-level controllers ----------------------------------------------------
@njit(cache=True, error_model="numpy")
def steering_control_scalar(y: float, heading: float, speed: float, target_y: float) -> float:
    """``ControlledVehicle.steering_control`` toward the centre line ``y = target_y`` of a straight
    lane of heading 0 [rad]: lateral P (KP_LATERAL) -> heading reference (limited to +-pi/4) ->
    heading P (KP_HEADING) -> steering through the bicycle's slip relation, clipped to +-pi/3."""
    lateral = y - target_y
    if lateral == 0.0 and heading == 0.0:
        return 0.0  # exact shortcut: every term below is zero
    lateral_speed_command = -KP_LATERAL * lateral
    heading_command = np.arcsin(min(max(lateral_speed_command / not_zero(speed), -1.0), 1.0))
    heading_ref = 0.0 + min(max(heading_command, -MAX_HEADING_COMMAND), MAX_HEADING_COMMAND)
    heading_rate_command = KP_HEADING * wrap_to_pi(heading_ref - heading)
    slip_angle = np.arcsin(min(max(VEHICLE_LENGTH / 2 / not_zero(speed) * heading_rate_command, -1.0), 1.0))
    steering_angle = np.arctan(2 * np.tan(slip_angle))
    return min(max(steering_angle, -MAX_STEERING_ANGLE), MAX_STEERING_ANGLE)


@vectorize([float64(float64, float64, float64, float64)], cache=True)
def steering_control(y, heading, speed, target_y):
    """Array version of :func:`steering_control_scalar` (a NumPy ufunc)."""
    return steering_control_scalar(y, heading, speed, target_y)


@njit(cache=True, error_model="numpy")
def speed_control_scalar(speed: float, target_speed: float) -> float:
    """``ControlledVehicle.speed_control``: KP_A (target_speed - speed) [m/s^2]."""
    return KP_A * (target_speed - speed)


@vectorize([float64(float64, float64)], cache=True)
def speed_control(speed, target_speed):
    """Array version of :func:`speed_control_scalar` (a NumPy ufunc)."""
    return speed_control_scalar(speed, target_speed)


# --- collisions ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", inline="always")
def boxes_overlap_scalar(dx: float, dy: float, ha: float, la: float, wa: float, hb: float, lb: float,
                         wb: float) -> bool:
    """Do two oriented rectangles intersect (touching counts)? Box a (heading ``ha``, length ``la``,
    width ``wa``) at the origin, box b at ``(dx, dy)`` (centre of b minus centre of a). Separating
    axis test on the four edge normals: the ``intersecting`` result of highway-env's
    ``utils.are_polygons_intersecting``. Used with real sizes by the HighD replay."""
    hla, hwa, hlb, hwb = 0.5 * la, 0.5 * wa, 0.5 * lb, 0.5 * wb
    reach = math.sqrt(hla * hla + hwa * hwa) + math.sqrt(hlb * hlb + hwb * hwb)
    if dx * dx + dy * dy > reach * reach:
        return False
    ca = np.cos(ha)
    sa = np.sin(ha)
    cb = np.cos(hb)
    sb = np.sin(hb)
    # |cos| and |sin| of the relative angle, projected half-extents of the other box.
    c = abs(ca * cb + sa * sb)
    s = abs(ca * sb - sa * cb)
    # axes of a: (ca, sa) and (-sa, ca)
    if abs(dx * ca + dy * sa) > hla + hlb * c + hwb * s:
        return False
    if abs(-dx * sa + dy * ca) > hwa + hlb * s + hwb * c:
        return False
    # axes of b
    if abs(dx * cb + dy * sb) > hlb + hla * c + hwa * s:
        return False
    if abs(-dx * sb + dy * cb) > hwb + hla * s + hwa * c:
        return False
    return True


@njit(cache=True, error_model="numpy")
def boxes_intersect_scalar(dx: float, dy: float, heading_a: float, heading_b: float) -> bool:
    """Do two VEHICLE_LENGTH x VEHICLE_WIDTH rectangles intersect (touching counts)? (``(dx, dy)`` =
    centre of b minus centre of a; :func:`boxes_overlap_scalar` with highway-env's vehicle size.)"""
    return boxes_overlap_scalar(dx, dy, heading_a, VEHICLE_LENGTH, VEHICLE_WIDTH,
                                heading_b, VEHICLE_LENGTH, VEHICLE_WIDTH)


@vectorize(["boolean(float64, float64, float64, float64)"], cache=True)
def boxes_intersect(dx, dy, heading_a, heading_b):
    """Array version of :func:`boxes_intersect_scalar` (a NumPy ufunc)."""
    return boxes_intersect_scalar(dx, dy, heading_a, heading_b)


@njit(cache=True, error_model="numpy")
def wrap_gap(d: float, length: float) -> float:
    """A longitudinal difference wrapped into ``[-length/2, length/2)`` (periodic road)."""
    return d - length * np.floor((d + 0.5 * length) / length)


@vectorize(["float64(float64, float64)"], cache=True)
def _wrap_gap_ufunc(d, length):
    return wrap_gap(d, length)


def wrap_gap_array(d, length: float | None) -> np.ndarray:
    """:func:`wrap_gap` for arrays (the same formula, so NumPy code and the kernels agree to the
    bit); ``length`` None or infinite (an open road, e.g. a HighD replay): ``d`` unchanged."""
    if length is None or not math.isfinite(length):
        return np.asarray(d, dtype=np.float64)
    return _wrap_gap_ufunc(d, float(length))
