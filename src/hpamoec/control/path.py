"""The quintic guiding path of the hybrid action (paper label ``polynomial curve``).

Road frame (docs/architecture.md): x along the road, y to the right, heading measured from +x
toward +y. The path is the lateral offset as a quintic in the longitudinal distance ``s`` from the
start point ``x0`` (the EV's x when the path is planned)::

    y(x0 + s) = c0 + c1 s + c2 s^2 + c3 s^3 + c4 s^4 + c5 s^5        0 <= s <= l
    y(x0 + s) = y_end                                                 s > l   (straight continuation)
    y(x0 + s) = y0 + tan(psi0) s                                      s < 0   (start tangent)

with the six boundary conditions y(0) = y0, y'(0) = tan(psi0), y''(0) = 0 (the EV's pose, zero
curvature) and y(l) = y_end, y'(l) = 0, y''(l) = 0 (the lane's heading, zero curvature).
The linear system has the closed form (D = y_end - y0 - tan(psi0) l, the end offset left after
following the start tangent)::

    c0 = y0,  c1 = tan(psi0),  c2 = 0,
    c3 = (10 D + 4 c1 l) / l^3,  c4 = -(15 D + 7 c1 l) / l^4,  c5 = (6 D + 3 c1 l) / l^5

so no per-road linear solve is needed. Every function broadcasts over roads (arrays ``[B]``) and,
for ``s``, over extra trailing sample axes (``[B, K]``).
"""

from __future__ import annotations

import numpy as np

#: Start headings are clipped to +-this before taking tan() (rad). Interpretation: the paper's
#: path is a function y(x), which cannot start at |psi0| >= pi/2; pi/3 (slope 1.73) is far beyond
#: any heading a lane-keeping EV reaches and keeps the quintic bounded. The Stanley heading term
#: still uses the EV's true heading, so steering stays correct when the clip is active.
MAX_START_HEADING = np.pi / 3


def _wrap_to_pi(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _check_length(l: np.ndarray) -> None:
    if not np.all(np.isfinite(l)) or np.any(l <= 0.0):
        bad = l[~(np.isfinite(l) & (l > 0.0))] if l.ndim else l
        raise ValueError(
            f"path length l must be finite and > 0 m (the endpoint lies ahead of the start); got {bad!r}"
        )


def quintic_coefficients(
    y0: np.ndarray | float,
    psi0: np.ndarray | float,
    l: np.ndarray | float,
    y_end: np.ndarray | float,
    max_start_heading: float = MAX_START_HEADING,
) -> np.ndarray:
    """Coefficients ``[..., 6]`` (c0..c5, ascending powers of s) of the guiding path.

    Args:
        y0: lateral position of the start (the EV's y) [m], shape ``[B]`` or scalar.
        psi0: start heading (the EV's heading) [rad]; wrapped to [-pi, pi) and clipped to
            +-``max_start_heading`` before ``tan``.
        l: longitudinal length of the curved part (endpoint at ``x0 + l``) [m], must be > 0.
        y_end: lateral position of the endpoint (target lane centre + b) [m].
        max_start_heading: clip of the start heading [rad], in (0, pi/2).

    Raises:
        ValueError: if any ``l`` is not finite and > 0, or ``max_start_heading`` is outside (0, pi/2).
    """
    if not (0.0 < max_start_heading < np.pi / 2):
        raise ValueError(f"max_start_heading must be in (0, pi/2) rad; got {max_start_heading!r}")
    y0, psi0, l, y_end = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (y0, psi0, l, y_end))
    )
    _check_length(l)
    slope0 = np.tan(np.clip(_wrap_to_pi(psi0), -max_start_heading, max_start_heading))
    d = y_end - y0 - slope0 * l
    sl = slope0 * l
    coeffs = np.empty(y0.shape + (6,), dtype=np.float64)
    coeffs[..., 0] = y0
    coeffs[..., 1] = slope0
    coeffs[..., 2] = 0.0
    coeffs[..., 3] = (10.0 * d + 4.0 * sl) / l**3
    coeffs[..., 4] = -(15.0 * d + 7.0 * sl) / l**4
    coeffs[..., 5] = (6.0 * d + 3.0 * sl) / l**5
    return coeffs


def path_point(
    coeffs: np.ndarray,
    l: np.ndarray | float,
    y_end: np.ndarray | float,
    s: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lateral position, slope dy/dx and heading atan(slope) of the path at distance ``s``.

    Args:
        coeffs: ``[B, 6]`` from :func:`quintic_coefficients` (or ``[6]`` for one road).
        l, y_end: the same ``l`` and ``y_end`` as given to :func:`quintic_coefficients`, ``[B]``.
        s: longitudinal distance from the start ``x - x0`` [m], ``[B]`` or ``[B, K]`` (K samples
            per road). ``s > l`` lies on the straight continuation ``y = y_end`` (slope 0);
            ``s < 0`` on the start tangent (interpretation: the path is extended backwards along
            the EV's initial heading so that a point behind the start still has a reference).

    Returns:
        ``(y, slope, heading)``, each of the shape of ``s`` broadcast against the roads.
    """
    coeffs = np.asarray(coeffs, dtype=np.float64)
    if coeffs.shape[-1:] != (6,):
        raise ValueError(f"coeffs must have a last axis of 6 (c0..c5); got shape {coeffs.shape}")
    s = np.asarray(s, dtype=np.float64)
    l = np.asarray(l, dtype=np.float64)
    y_end = np.asarray(y_end, dtype=np.float64)
    extra = max(s.ndim - coeffs.ndim + 1, 0)  # trailing sample axes of s beyond the road axes
    expand = (Ellipsis,) + (None,) * extra
    c = [coeffs[..., m][expand] for m in range(6)]
    l = l[expand]
    y_end = y_end[expand]
    sc = np.clip(s, 0.0, l)
    y_poly = c[0] + sc * (c[1] + sc * (c[2] + sc * (c[3] + sc * (c[4] + sc * c[5]))))
    dy_poly = c[1] + sc * (2.0 * c[2] + sc * (3.0 * c[3] + sc * (4.0 * c[4] + sc * 5.0 * c[5])))
    y = np.where(s > l, y_end, np.where(s < 0.0, c[0] + c[1] * s, y_poly))
    slope = np.where(s > l, 0.0, np.where(s < 0.0, c[1], dy_poly))
    y, slope = np.broadcast_arrays(y, slope)
    return y.copy(), slope.copy(), np.arctan(slope)


def path_curvature_terms(coeffs: np.ndarray, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Second and third derivatives of the polynomial part at ``s`` (for the boundary-condition
    tests and for plotting curvature); ``s`` is not clipped, shapes as in :func:`path_point`."""
    coeffs = np.asarray(coeffs, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    extra = max(s.ndim - coeffs.ndim + 1, 0)
    expand = (Ellipsis,) + (None,) * extra
    c = [coeffs[..., m][expand] for m in range(6)]
    d2 = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
    d3 = 6.0 * c[3] + s * (24.0 * c[4] + s * 60.0 * c[5])
    return d2, d3


def path_points(
    x0: np.ndarray | float,
    coeffs: np.ndarray,
    l: np.ndarray | float,
    y_end: np.ndarray | float,
    num: int = 50,
    extend: float = 20.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Points of the path for drawing: ``(x, y)`` each ``[B, num]`` (or ``[num]`` for one road).

    The samples run from ``s = 0`` to ``s = l + extend`` (the curved part then ``extend`` metres of
    the straight continuation). ``x = x0 + s`` is not wrapped on the periodic road; the caller
    wraps it relative to its camera.
    """
    if num < 2:
        raise ValueError(f"num must be >= 2 points; got {num}")
    if extend < 0:
        raise ValueError(f"extend must be >= 0 m; got {extend}")
    l = np.asarray(l, dtype=np.float64)
    _check_length(l)
    frac = np.linspace(0.0, 1.0, num)
    s = (l + extend)[..., None] * frac
    y, _, _ = path_point(coeffs, l, y_end, s)
    return np.asarray(x0, dtype=np.float64)[..., None] + s, y
