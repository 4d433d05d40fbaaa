"""The traffic-source contract of the driving MDP and the helpers every source shares.

A traffic source is B independent roads whose vehicle 0 is the ego. :class:`TrafficSource`
declares what :class:`hpamoec.envs.core.HighwayMDP` reads (docs/architecture.md, "How to add a
traffic source"); :class:`hpamoec.sim.TrafficSim` (our simulator),
:class:`hpamoec.data.replay.ReplayTraffic` (HighD replay) and
:class:`hpamoec.envs.highway_engine.HighwayEnvTraffic` (highway-env itself) implement it.

The helpers below are the one definition of each rule the sources share: which roads a
``reset`` selects (:func:`road_indices`), which generators a seed gives them (:func:`road_seeds`),
how the ego commands of a ``step`` are checked (:func:`ego_commands`, :func:`ego_target_lanes`),
and the read-only state views, which survive pickling (:class:`ViewState`; exact resume,
docs/experiments.md "Resumability").
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np


@runtime_checkable
class TrafficSource(Protocol):
    """What the MDP reads from a traffic source (state arrays are read-only NumPy views).

    Per vehicle [B, N] (slot 0 = ego): ``x, y`` [m] (``x`` wraps into [0, road_length) on a
    periodic road), ``heading`` [rad], ``speed`` [m/s], ``acceleration`` [m/s^2], ``target_speed``
    [m/s], ``lane, target_lane`` (int, 0 = the lane at y = 0), ``active`` (bool).
    Per road [B]: ``crashed, offroad`` (bool, terminate the episode), ``time`` [s] and
    ``ego_distance`` [m] since the road's reset.

    Declared optional parts (None where a source has none):

    - ``truncated``: bool [B], the source's data ran out (a replay's recorded section ended);
      the MDP ORs it into its own truncation (``duration``).
    - ``length``: float [B, N] [m], real vehicle lengths; None = every vehicle is
      :data:`hpamoec.sim.models.VEHICLE_LENGTH` long (the bumper gaps of the reward's TTC).
    - ``vehicle_crashed``: bool [B, N], the vehicle has crashed; None = the source's SVs never
      crash (a replay). A crashed SV brakes with a = -v, which stays out of the reward's R_int.

    ``step(ego_steering, ego_acceleration, ego_target_lane=None)`` advances every road by one tick
    of ``config.dt``; ``ego_target_lane`` (int [B], -1 = none) is the lane the ego's controller
    heads for, which a source with reacting traffic shows its vehicles (our simulator's MOBIL
    reads it, as highway-env reads a ControlledVehicle's target lane); a source whose traffic
    cannot see it ignores it. ``neighbours(front, rear)`` gives the int [B, 6] SV slots of
    :func:`hpamoec.sim.kernels.ego_neighbours`. ``config`` has ``lanes_count``, ``lane_width``
    [m], ``road_length`` [m] (``math.inf`` = open road, no wrap), ``dt`` [s], ``speed_limit``
    [m/s] and ``lane_speed_limit`` [m/s] (the lane's speed clip of IDM, highway-env's
    ``Lane.speed_limit``; the rule-based driver reads it).
    """

    config: Any
    num_roads: int
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray
    target_speed: np.ndarray
    lane: np.ndarray
    target_lane: np.ndarray
    active: np.ndarray
    crashed: np.ndarray
    offroad: np.ndarray
    time: np.ndarray
    ego_distance: np.ndarray
    truncated: np.ndarray | None
    length: np.ndarray | None
    vehicle_crashed: np.ndarray | None

    def reset(self, seed: int | Sequence[int] | None = None, roads: Any = None) -> None: ...

    def step(self, ego_steering: Any, ego_acceleration: Any, ego_target_lane: Any = None) -> None: ...

    def neighbours(self, front: float = 160.0, rear: float = 80.0) -> np.ndarray: ...


def missing_members(source: Any) -> list[str]:
    """The :class:`TrafficSource` members ``source`` lacks (empty: it has them all)."""
    names = [n for n in TrafficSource.__annotations__] + ["reset", "step", "neighbours"]
    return [n for n in names if not hasattr(source, n)]


# ------------------------------------------------------------------------------------------------
# construction, reset / step arguments
# ------------------------------------------------------------------------------------------------
def road_count(num_roads: Any) -> int:
    """``num_roads`` B as an int; ValueError unless it is an int >= 1."""
    if isinstance(num_roads, bool) or not isinstance(num_roads, (int, np.integer)) or num_roads < 1:
        raise ValueError(f"num_roads must be an int >= 1, got {num_roads!r}")
    return int(num_roads)


def road_generators(seed: int | None, num_roads: int) -> list[np.random.Generator]:
    """One generator per road at construction: road b gets child b of ``SeedSequence(seed)``."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(num_roads)]


def road_indices(roads: Any, num_roads: int) -> np.ndarray:
    """Road selection of every traffic source's ``reset``: None (all), int indices or a bool mask [B]."""
    B = num_roads
    if roads is None:
        return np.arange(B)
    arr = np.asarray(roads)
    if arr.dtype == np.bool_:
        if arr.shape != (B,):
            raise ValueError(f"roads: a bool mask must have shape ({B},), got {arr.shape}")
        return np.flatnonzero(arr)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1 or not (arr.size == 0 or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"roads must be None, int indices or a bool mask of shape ({B},), got {roads!r}")
    if arr.size and (arr.min() < 0 or arr.max() >= B):
        raise ValueError(f"roads: indices must lie in [0, {B}), got {arr.tolist()}")
    return arr.astype(np.int64)


def road_seeds(seed: Any, idx: np.ndarray, num_roads: int) -> list[tuple[int, np.random.Generator]]:
    """The new generators of a ``reset(seed=...)`` (the same rule for every traffic source).

    None: none (each road's generator keeps running); an int s: road b gets child b of
    ``SeedSequence(s)`` whichever roads are reset with it; a sequence: the k-th reset road gets
    ``default_rng(seed[k])`` (None entries keep their generator).
    """
    if seed is None:
        return []
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        children = np.random.SeedSequence(int(seed)).spawn(num_roads)
        return [(int(b), np.random.default_rng(children[b])) for b in idx]
    seeds = list(seed)
    if len(seeds) != len(idx):
        raise ValueError(f"seed: a sequence needs one seed per reset road ({len(idx)}), got {len(seeds)}")
    return [(int(b), np.random.default_rng(int(s))) for b, s in zip(idx, seeds) if s is not None]


def ego_commands(ego_steering: Any, ego_acceleration: Any, num_roads: int) -> tuple[np.ndarray, np.ndarray]:
    """The ego commands of a ``step`` as float arrays [B]; ValueError on a wrong shape or NaN/inf."""
    B = num_roads
    steer = np.asarray(ego_steering, dtype=np.float64)
    acc = np.asarray(ego_acceleration, dtype=np.float64)
    if steer.shape != (B,) or acc.shape != (B,):
        raise ValueError(
            f"step: ego_steering and ego_acceleration must have shape ({B},), got {steer.shape} and {acc.shape}")
    if not (np.isfinite(steer).all() and np.isfinite(acc).all()):
        raise ValueError("step: ego_steering and ego_acceleration must be finite (got NaN or inf)")
    return steer, acc


def ego_target_lanes(ego_target_lane: Any, num_roads: int, lanes_count: int) -> np.ndarray | None:
    """``step``'s ``ego_target_lane`` as int64 [B] (-1 = none), or None when not given."""
    if ego_target_lane is None:
        return None
    B = num_roads
    tl = np.asarray(ego_target_lane)
    if tl.shape != (B,) or not np.issubdtype(tl.dtype, np.integer):
        raise ValueError(f"step: ego_target_lane must be an int array of shape ({B},), got {tl!r}")
    if tl.min() < -1 or tl.max() >= lanes_count:
        raise ValueError(f"step: ego_target_lane values must lie in [-1, {lanes_count}), got {tl}")
    return tl.astype(np.int64, copy=False)


# ------------------------------------------------------------------------------------------------
# read-only views that survive pickling
# ------------------------------------------------------------------------------------------------
def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (shares its memory)."""
    v = a.view()
    v.flags.writeable = False
    return v


class ViewState:
    """Mixin for a source whose public state attributes are read-only views of owned arrays.

    Pickle copies each NumPy view into an array of its own, so an unpickled copy's views would
    no longer follow its state: its observations would freeze (the resume defect of
    docs/experiments.md "Resumability"). A subclass lists its views in :meth:`_views`
    (attribute name -> the owned array or slice to view); :meth:`_bind_views` sets them, and
    pickling stores only the owned arrays and rebuilds the views (and :meth:`_rebuild`'s derived
    attributes) on load.
    """

    _derived: tuple[str, ...] = ()  # attributes rebuilt by _rebuild instead of pickled

    def _views(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _bind_views(self) -> None:
        views = self._views()
        for name, arr in views.items():
            setattr(self, name, readonly(arr))
        self._view_names = tuple(views)

    def _rebuild(self) -> None:
        """Recompute the attributes named in ``_derived`` (after unpickling)."""

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for name in (*self._view_names, *self._derived):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._rebuild()
        self._bind_views()
