"""Guiding path (quintic) and the controllers that track it (Stanley, PID lane/speed).

Everything is batched over roads (NumPy arrays ``[B]``) and independent of the simulator's code.
See docs/control.md for the equations, gains and test-proven bounds.
"""

from hpamoec.control.path import (
    MAX_START_HEADING,
    path_curvature_terms,
    path_point,
    path_points,
    quintic_coefficients,
)
from hpamoec.control.pid import lane_follow_steering, speed_control
from hpamoec.control.stanley import StanleyConfig, cross_track_error, stanley_steering

__all__ = [
    "MAX_START_HEADING",
    "StanleyConfig",
    "cross_track_error",
    "lane_follow_steering",
    "path_curvature_terms",
    "path_point",
    "path_points",
    "quintic_coefficients",
    "speed_control",
    "stanley_steering",
]
