"""highway-env's lane-following and speed controllers, batched (``discrete-acc`` and ``meta`` modes).

These are the exact formulas of highway-env 1.12.1 ``ControlledVehicle.steering_control`` and
``ControlledVehicle.speed_control`` (highway_env/vehicle/controller.py) for the project's straight
lanes along +x (lane heading 0; the lane's lateral coordinate is ``y - y_lane``)::

    v_lat     = -KP_LATERAL (y - y_lane)                                  lateral speed command
    psi_cmd   = asin(clip(v_lat / nz(v), -1, 1))                          lateral speed -> heading
    psi_ref   = 0 + clip(psi_cmd, -pi/4, pi/4)
    r_cmd     = KP_HEADING wrap_to_pi(psi_ref - psi)                      heading-rate command
    beta      = asin(clip(L/2 / nz(v) * r_cmd, -1, 1))                    slip angle
    delta     = clip(atan(2 tan(beta)), -pi/3, pi/3)
    acc       = KP_A (v_target - v)

with nz(v) = v if |v| > 0.01 else +-0.01 (highway-env ``utils.not_zero``), KP_LATERAL = 1/0.6,
KP_HEADING = 1/0.2, KP_A = 1/0.6 and L = 5 m. The operations are written in highway-env's order so
the numbers match it to the last bit (tests/control/test_pid.py).
"""

from __future__ import annotations

import numpy as np

from hpamoec.sim.models import VEHICLE_LENGTH

TAU_ACC = 0.6  #: [s] speed time constant
TAU_HEADING = 0.2  #: [s] heading time constant
TAU_LATERAL = 0.6  #: [s] lateral time constant
KP_A = 1 / TAU_ACC  #: [1/s]
KP_HEADING = 1 / TAU_HEADING  #: [1/s]
KP_LATERAL = 1 / TAU_LATERAL  #: [1/s]
MAX_STEERING_ANGLE = np.pi / 3  #: [rad]
MAX_HEADING_COMMAND = np.pi / 4  #: [rad]


def _not_zero(x: np.ndarray, eps: float = 1e-2) -> np.ndarray:
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def _wrap_to_pi(x: np.ndarray) -> np.ndarray:
    return ((x + np.pi) % (2 * np.pi)) - np.pi


def lane_follow_steering(
    y: np.ndarray,
    heading: np.ndarray,
    speed: np.ndarray,
    target_y: np.ndarray,
) -> np.ndarray:
    """Steering [rad] toward the centre line ``y = target_y`` of a straight lane along +x.

    All arguments broadcast (arrays ``[B]`` or ``[B, N]``): the vehicle's lateral position [m],
    heading [rad], speed [m/s], and the target lane's centre [m] (``lane_index * lane_width``).
    """
    y = np.asarray(y, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    speed = np.asarray(speed, dtype=np.float64)
    target_y = np.asarray(target_y, dtype=np.float64)
    lateral = y - target_y
    lateral_speed_command = -KP_LATERAL * lateral
    v_nz = _not_zero(speed)
    heading_command = np.arcsin(np.clip(lateral_speed_command / v_nz, -1, 1))
    heading_ref = 0.0 + np.clip(heading_command, -MAX_HEADING_COMMAND, MAX_HEADING_COMMAND)
    heading_rate_command = KP_HEADING * _wrap_to_pi(heading_ref - heading)
    slip_angle = np.arcsin(np.clip(VEHICLE_LENGTH / 2 / v_nz * heading_rate_command, -1, 1))
    steering_angle = np.arctan(2 * np.tan(slip_angle))
    return np.clip(steering_angle, -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)


def speed_control(speed: np.ndarray, target_speed: np.ndarray) -> np.ndarray:
    """Acceleration [m/s^2] = KP_A (target_speed - speed), unclipped as in highway-env (the
    bicycle's speed limits +-40 m/s are applied by the simulator's step)."""
    return KP_A * (np.asarray(target_speed, dtype=np.float64) - np.asarray(speed, dtype=np.float64))
