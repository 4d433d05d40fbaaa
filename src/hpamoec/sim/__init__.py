"""Batched highway traffic engine: B straight multi-lane roads stepped in lockstep (highway-env models).

``TrafficSim`` (state arrays [B, N], vehicle 0 = ego) and ``SimConfig`` are the API of
docs/architecture.md ("sim"); the highway-env model functions are re-exported so other parts (the
env's controllers) use exactly the same formulas. See docs/simulator.md.
"""

from .config import SimConfig
from .models import (
    ACC_MAX,
    COMFORT_ACC_MAX,
    COMFORT_ACC_MIN,
    DISTANCE_WANTED,
    KP_A,
    KP_HEADING,
    KP_LATERAL,
    LANE_CHANGE_DELAY,
    LANE_CHANGE_MAX_BRAKING_IMPOSED,
    LANE_CHANGE_MIN_ACC_GAIN,
    MAX_STEERING_ANGLE,
    POLITENESS,
    TIME_WANTED,
    VEHICLE_LENGTH,
    VEHICLE_WIDTH,
    bicycle_step,
    bicycle_step_scalar,
    boxes_intersect,
    boxes_intersect_scalar,
    idm_acceleration,
    idm_acceleration_scalar,
    idm_desired_gap_scalar,
    mobil_criterion,
    projected_speed_difference_scalar,
    speed_control,
    speed_control_scalar,
    steering_control,
    steering_control_scalar,
    wrap_gap,
    wrap_gap_array,
)
from .source import TrafficSource
from .traffic import TrafficSim

__all__ = [
    "SimConfig", "TrafficSim", "TrafficSource",
    "bicycle_step", "bicycle_step_scalar", "idm_acceleration", "idm_acceleration_scalar",
    "idm_desired_gap_scalar", "mobil_criterion", "projected_speed_difference_scalar", "steering_control",
    "steering_control_scalar", "speed_control", "speed_control_scalar", "boxes_intersect",
    "boxes_intersect_scalar", "wrap_gap", "wrap_gap_array",
    "VEHICLE_LENGTH", "VEHICLE_WIDTH", "ACC_MAX", "COMFORT_ACC_MAX", "COMFORT_ACC_MIN",
    "DISTANCE_WANTED", "TIME_WANTED", "POLITENESS", "LANE_CHANGE_MIN_ACC_GAIN",
    "LANE_CHANGE_MAX_BRAKING_IMPOSED", "LANE_CHANGE_DELAY", "KP_A", "KP_HEADING", "KP_LATERAL",
    "MAX_STEERING_ANGLE",
]
