"""Stanley steering along the quintic guiding path (the paper's "Stanley algorithm").

Sign convention (road frame, docs/architecture.md): y grows to the right and a positive heading
or steering angle turns the vehicle to the right. The law, per road::

    x_f, y_f   = x + a cos(psi), y + a sin(psi)          front axle, a = L/2 = 2.5 m ahead of the centre
    s          = wrap(x_f - x0)                            longitudinal distance along the path
    y_p, th_p  = path lateral position and heading at s
    e          = (y_p - y_f) cos(th_p)                     signed cross-track error, > 0: path to the right
    delta      = wrap(th_p - psi) + atan2(k e, k_soft + max(v, 0))
    delta      = clip(delta, -delta_max, delta_max)

Both terms are positive when the vehicle must turn right, so the vehicle steers toward the path
and toward the path's heading. ``(y_p - y_f) cos(th_p)`` is the vertical gap to the curve y(x)
projected on the path's normal: the first-order distance from the front axle to the path
(exact on straight parts).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hpamoec.control.path import path_point
from hpamoec.sim.models import wrap_gap_array
from hpamoec.utils.config import doc


@dataclasses.dataclass(frozen=True)
class StanleyConfig:
    """Gains and limits of the Stanley path-tracking law."""

    gain: float = doc(
        "Cross-track gain k [1/s]; the front-axle error decays at about exp(-k t). Chosen by "
        "simulation on highway-env's bicycle at 15 Hz (docs/control.md).",
        2.0,
    )
    softening: float = doc(
        "Softening speed k_soft [m/s] added to v in atan2(k e, k_soft + v); keeps the law bounded "
        "at standstill.",
        1.0,
    )
    max_steering: float = doc(
        "Steering clip delta_max [rad]; pi/4 = the SAC-C continuous steering range (docs/mdp.md).",
        float(np.pi / 4),
    )
    front_axle: float = doc(
        "Distance from the vehicle centre to the front axle [m]; highway-env's bicycle has the "
        "centre midway on a 5 m vehicle, so L/2 = 2.5.",
        2.5,
    )

    def __post_init__(self) -> None:
        if not (self.gain > 0):
            raise ValueError(f"StanleyConfig.gain must be > 0 (1/s); got {self.gain!r}")
        if not (self.softening > 0):
            raise ValueError(f"StanleyConfig.softening must be > 0 m/s; got {self.softening!r}")
        if not (0 < self.max_steering <= np.pi / 2):
            raise ValueError(f"StanleyConfig.max_steering must be in (0, pi/2] rad; got {self.max_steering!r}")
        if not (self.front_axle >= 0):
            raise ValueError(f"StanleyConfig.front_axle must be >= 0 m; got {self.front_axle!r}")


def cross_track_error(
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
    x0: np.ndarray,
    coeffs: np.ndarray,
    l: np.ndarray,
    y_end: np.ndarray,
    road_length: float | None = None,
    front_axle: float = 2.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Signed front-axle cross-track error ``e`` [m] (> 0: the path lies to the right) and the path
    heading ``th_p`` [rad] at the front axle's x. Arrays ``[B]``; see the module doc.

    ``road_length``: the periodic road's length, so that ``s = wrap(x_f - x0)`` stays right when the
    vehicle's x wraps past the road's end; ``None`` for an unwrapped (infinite) road.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    x_f = x + front_axle * np.cos(heading)
    y_f = y + front_axle * np.sin(heading)
    s = x_f - np.asarray(x0, dtype=np.float64)
    if road_length is not None:
        if not road_length > 0:
            raise ValueError(f"road_length must be > 0 m or None; got {road_length!r}")
        s = wrap_gap_array(s, road_length)
    y_p, _, th_p = path_point(coeffs, l, y_end, s)
    return (y_p - y_f) * np.cos(th_p), th_p


def stanley_steering(
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
    speed: np.ndarray,
    x0: np.ndarray,
    coeffs: np.ndarray,
    l: np.ndarray,
    y_end: np.ndarray,
    config: StanleyConfig = StanleyConfig(),
    road_length: float | None = None,
) -> np.ndarray:
    """Steering angle ``[B]`` [rad] that tracks the path planned at ``x0`` with ``coeffs, l, y_end``
    (from :func:`hpamoec.control.quintic_coefficients`). Recompute it every simulation tick.

    Args:
        x, y, heading, speed: the vehicle's centre pose and speed, arrays ``[B]``.
        x0: the path's start x (the EV's x when the path was planned), ``[B]``.
        coeffs, l, y_end: the path (``[B, 6]``, ``[B]``, ``[B]``).
        config: gains and limits.
        road_length: periodic road length for the wrap of ``x - x0`` (``None``: no wrap).
    """
    e, th_p = cross_track_error(
        x, y, heading, x0, coeffs, l, y_end, road_length=road_length, front_axle=config.front_axle
    )
    heading = np.asarray(heading, dtype=np.float64)
    # Interpretation: reversing is outside Stanley's scope; v < 0 is treated as standstill.
    v = np.maximum(np.asarray(speed, dtype=np.float64), 0.0)
    delta = wrap_gap_array(th_p - heading, 2.0 * np.pi) + np.arctan2(config.gain * e, config.softening + v)
    return np.clip(delta, -config.max_steering, config.max_steering)
