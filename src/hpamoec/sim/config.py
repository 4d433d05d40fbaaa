"""``SimConfig``: the simulator's frozen, validated configuration."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from hpamoec.utils.config import doc, replace_checked

from .models import VEHICLE_LENGTH

SV_COLLISION_MODES = ("respawn", "crash")

# The traffic of the first reading of the paper ("SV desired speeds around the limit"), kept as the
# env's ``free-flow`` preset (docs/simulator.md): SimConfig fields over the defaults, which are the
# paper's operating point.
FREE_FLOW_TRAFFIC = {
    "sv_target_speed_range": (0.8, 1.2),
    "sv_initial_speed_range": (0.8, 1.0),
    "lane_speed_limit": 30.0,
    "ego_initial_speed_range": (15.0, 20.0),
    "lane_change_share": 1.0,
}


def _fail(key: str, expected: str, value: Any) -> None:
    raise ValueError(f"SimConfig.{key}: expected {expected}, got {value!r}")


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """B periodic straight multi-lane roads with highway-env's IDM/MOBIL traffic (docs/simulator.md)."""

    # --- road ---
    lanes_count: int = doc("Number of lanes (paper: three-lane highway).", 3)
    lane_width: float = doc("Lane width w_r [m] (paper and highway-env: 4).", 4.0)
    road_length: float = doc(
        "Length of the periodic road [m]; must exceed twice the observation range plus a vehicle "
        "length so a vehicle is never both ahead and behind (640 m: 30 SVs at V/C 0.5).",
        640.0,
    )
    simulation_frequency: float = doc("Physics ticks per second [Hz] (decision, docs/paper-notes.md: 15, as highway-v0).", 15.0)
    # --- traffic density (decision, docs/simulator.md) ---
    vc_ratio: float = doc("Volume/capacity ratio V/C in (0, 1.5] (paper: 0.5).", 0.5)
    lane_capacity: float = doc("Lane capacity C [veh/h/lane] (decision, docs/paper-notes.md: 2000).", 2000.0)
    speed_limit: float = doc(
        "Road speed limit [m/s]: v_ref of the density k = (V/C) C / v_ref, the scale of SV desired "
        "speeds and the ego's IDM target speed (authors' code: 18).",
        18.0,
    )
    lane_speed_limit: float = doc(
        "The lanes' speed_limit attribute [m/s]: IDM clips desired speeds to [0, this] as highway-env "
        "does (the paper's operating point, authors' code: 18; highway-v0 and the free-flow preset: 30).",
        18.0,
    )
    # --- spawning ---
    sv_target_speed_range: tuple[float, float] = doc(
        "SV desired (IDM target) speed ~ U(lo, hi) x speed_limit [-] (the paper's operating point, "
        "authors' code: (0.3, 0.9); the free-flow preset: (0.8, 1.2)).",
        (0.3, 0.9),
    )
    sv_initial_speed_range: tuple[float, float] = doc(
        "SV initial speed ~ U(lo, hi) x its own desired speed [-] (authors' code: (1, 1), the desired "
        "speed itself; free-flow preset: (0.8, 1.0)).", (1.0, 1.0)
    )
    ego_initial_speed_range: tuple[float, float] = doc(
        "Ego initial speed ~ U(lo, hi) [m/s] (authors' code: 10; free-flow preset: (15, 20)).", (10.0, 10.0))
    min_spacing: float = doc(
        "Minimum centre-to-centre spacing of spawned vehicles in a lane [m] (no initial overlap: >= 5).", 20.0
    )
    ego_clearance_front: float = doc("Free lane ahead of the ego at spawn, centre to centre [m].", 30.0)
    ego_clearance_rear: float = doc("Free lane behind the ego at spawn, centre to centre [m].", 20.0)
    delta_range: tuple[float, float] = doc(
        "IDM exponent DELTA per SV ~ U(lo, hi) (highway-env randomize_behavior: [3.5, 4.5]).", (3.5, 4.5)
    )
    # --- behaviour ---
    enable_lane_change: bool = doc("SVs change lanes with MOBIL (highway-env IDMVehicle default: on).", True)
    lane_change_share: float = doc(
        "Share of SVs that may change lanes, in [0, 1]: each new SV gets the flag with this "
        "probability at (re)spawn and only flagged SVs run MOBIL (authors' code: 0.25; free-flow "
        "preset: 1, every SV, as highway-env).", 0.25)
    sv_collision: str = doc(
        "What an SV-SV collision does: 'respawn' (both re-enter in free gaps outside the ego's view) "
        "or 'crash' (highway-env: both brake to a stop and stay).",
        "respawn",
    )
    view_front: float = doc("Ego view ahead [m]: respawns land outside it; the road must exceed it.", 160.0)
    view_rear: float = doc("Ego view behind [m]: respawns land outside it; the road must exceed it.", 80.0)
    # --- performance ---
    parallel: bool = doc(
        "Step the roads on all Numba threads (prange). Faster on an idle multi-core machine, but "
        "when the cores are shared (e.g. with torch) a descheduled thread stalls every tick, so off.",
        False,
    )
    parallel_min_roads: int = doc("With parallel on: use threads only when num_roads >= this.", 16)

    def __post_init__(self) -> None:
        def num(key: str) -> float:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                _fail(key, "a finite number", v)
            return float(v)

        if isinstance(self.lanes_count, bool) or not isinstance(self.lanes_count, int) or self.lanes_count < 1:
            _fail("lanes_count", "an int >= 1", self.lanes_count)
        for key in ("lane_width", "road_length", "simulation_frequency", "lane_capacity", "speed_limit",
                    "lane_speed_limit", "min_spacing", "ego_clearance_front", "ego_clearance_rear",
                    "view_front", "view_rear"):
            if num(key) <= 0:
                _fail(key, "a number > 0", getattr(self, key))
        share = num("lane_change_share")
        if not 0.0 <= share <= 1.0:
            _fail("lane_change_share", "a share in [0, 1]", self.lane_change_share)
        vc = num("vc_ratio")
        if not 0 < vc <= 1.5:
            _fail("vc_ratio", "a number in (0, 1.5]", vc)
        for key, lo_min in (("sv_target_speed_range", 0.0), ("sv_initial_speed_range", 0.0),
                            ("ego_initial_speed_range", 0.0), ("delta_range", 0.0)):
            r = getattr(self, key)
            if (not isinstance(r, (tuple, list)) or len(r) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in r)
                    or not lo_min <= r[0] <= r[1]):
                _fail(key, f"a pair (lo, hi) with {lo_min} <= lo <= hi", r)
            object.__setattr__(self, key, (float(r[0]), float(r[1])))
        if self.delta_range[0] <= 0:
            _fail("delta_range", "a pair (lo, hi) with 0 < lo <= hi", self.delta_range)
        if max(self.ego_initial_speed_range) > 40.0:
            _fail("ego_initial_speed_range", "speeds within highway-env's [-40, 40] m/s", self.ego_initial_speed_range)
        if self.sv_collision not in SV_COLLISION_MODES:
            _fail("sv_collision", f"one of {SV_COLLISION_MODES}", self.sv_collision)
        for key in ("enable_lane_change", "parallel"):
            if not isinstance(getattr(self, key), bool):
                _fail(key, "a bool", getattr(self, key))
        if (isinstance(self.parallel_min_roads, bool) or not isinstance(self.parallel_min_roads, int)
                or self.parallel_min_roads < 0):
            _fail("parallel_min_roads", "an int >= 0", self.parallel_min_roads)
        if self.min_spacing < VEHICLE_LENGTH:
            _fail("min_spacing", f"a spacing >= the vehicle length {VEHICLE_LENGTH} m (no initial overlap)",
                  self.min_spacing)
        for key in ("ego_clearance_front", "ego_clearance_rear"):
            if getattr(self, key) < VEHICLE_LENGTH:
                _fail(key, f"a clearance >= the vehicle length {VEHICLE_LENGTH} m", getattr(self, key))
        # A periodic road: gaps wrap into [-L/2, L/2), so L/2 must exceed the view on each side.
        min_length = 2.0 * (max(self.view_front, self.view_rear) + VEHICLE_LENGTH)
        if self.road_length < min_length:
            _fail("road_length", f"a length >= 2 (max(view_front, view_rear) + {VEHICLE_LENGTH}) = {min_length:g} m "
                  "(a vehicle must not be seen both ahead and behind on the periodic road)", self.road_length)
        n = self.vehicles_per_lane
        if n * self.min_spacing > self.road_length:
            _fail("road_length", f"a length >= vehicles_per_lane x min_spacing = {n} x {self.min_spacing:g} m "
                  f"at vc_ratio {self.vc_ratio:g}", self.road_length)
        ego_lane_room = self.road_length - self.ego_clearance_front - self.ego_clearance_rear
        if n > 0 and ego_lane_room < (n - 1) * self.min_spacing:
            _fail("road_length", f"room for {n} vehicles in the ego's lane besides the ego's clearance "
                  f"(need road_length >= {(n - 1) * self.min_spacing + self.ego_clearance_front + self.ego_clearance_rear:g} m)",
                  self.road_length)

    # ------------------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, overrides: Mapping[str, Any] | None = None) -> "SimConfig":
        """The default config with ``overrides`` applied (ValueError on unknown keys / bad values)."""
        return replace_checked(cls(), dict(overrides or {}))

    @property
    def dt(self) -> float:
        """Tick length 1 / simulation_frequency [s]."""
        return 1.0 / self.simulation_frequency

    @property
    def density(self) -> float:
        """Vehicles per metre per lane: k = (V/C) C / v_ref, C converted to veh/s."""
        return self.vc_ratio * self.lane_capacity / 3600.0 / self.speed_limit

    @property
    def vehicles_per_lane(self) -> int:
        """SVs spawned in each lane: round(k x road_length)."""
        return int(round(self.density * self.road_length))

    @property
    def max_vehicles(self) -> int:
        """Per-road capacity N: the ego plus lanes_count x vehicles_per_lane SVs."""
        return 1 + self.lanes_count * self.vehicles_per_lane
