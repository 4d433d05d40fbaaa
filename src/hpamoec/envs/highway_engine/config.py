"""``HighwayEngineConfig``: the highway-env engine's frozen, validated configuration.

The scenario (lanes, lane width, V/C density, SV speed distributions, spawn spacing, tick length,
SV-SV collision handling) is a :class:`hpamoec.sim.SimConfig`, the same object our simulator
takes, so both engines run one scenario. The fields here only say how that scenario is laid out on
highway-env's open road.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from hpamoec.sim import SimConfig
from hpamoec.utils.config import doc, replace_checked

NEIGHBOUR_MODES = ("highway-env", "closest-lane")
MAX_SPEED = 40.0  # [m/s] highway-env Vehicle.MAX_SPEED: the ego cannot drive further than this x duration
ROAD_MARGIN = 50.0  # [m] free road before the last vehicle behind the ego and after the last one ahead


def _fail(key: str, expected: str, value: Any) -> None:
    raise ValueError(f"HighwayEngineConfig.{key}: expected {expected}, got {value!r}")


@dataclasses.dataclass(frozen=True)
class HighwayEngineConfig:
    """B highway-env roads (``Road`` on ``RoadNetwork.straight_road_network``) running one scenario."""

    scenario: SimConfig = doc(
        "The scenario, as for our simulator (lanes, width, V/C, SV speeds, spacing, 15 Hz, SV-SV "
        "collisions); its road_length is the length of the window kept around the ego.",
        SimConfig(),
    )
    duration: float = doc(
        "Longest episode the road must hold [s] (env duration; the road is long enough for the ego "
        "at highway-env's 40 m/s speed cap for this long).",
        200.0,
    )
    neighbours: str = doc(
        "How neighbours() finds the six SV slots: 'highway-env' (Road.neighbour_vehicles per lane: "
        "a vehicle within w/2 + 1 m of a lane centre is on it) or 'closest-lane' (our simulator's rule).",
        "highway-env",
    )
    ego_target_speed: bool = doc(
        "Give the ego (a plain highway-env Vehicle) a target_speed attribute = speed_limit, read by "
        "SVs' MOBIL as our simulator does (docs/simulator.md deviation 5); False = highway-env's "
        "plain Vehicle (target 0: SVs never cut in ahead of the ego).",
        True,
    )

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, SimConfig):
            _fail("scenario", "a hpamoec.sim.SimConfig", self.scenario)
        d = self.duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not (math.isfinite(d) and d > 0):
            _fail("duration", "a finite number > 0 [s]", d)
        if self.neighbours not in NEIGHBOUR_MODES:
            _fail("neighbours", f"one of {NEIGHBOUR_MODES}", self.neighbours)
        if not isinstance(self.ego_target_speed, bool):
            _fail("ego_target_speed", "a bool", self.ego_target_speed)

    @classmethod
    def from_dict(cls, overrides: Mapping[str, Any] | None = None, scenario: Mapping[str, Any] | None = None
                  ) -> "HighwayEngineConfig":
        """Defaults with ``overrides`` (own fields) and ``scenario`` (SimConfig fields) applied."""
        over = dict(overrides or {})
        if scenario:
            over["scenario"] = SimConfig.from_dict(dict(scenario))
        return replace_checked(cls(), over)

    # --- the part of TrafficSim's config the MDP reads ------------------------------------------
    @property
    def road_length(self) -> float:
        """``math.inf``: highway-env's road is open (no longitudinal wrap)."""
        return math.inf

    @property
    def lanes_count(self) -> int:
        return self.scenario.lanes_count

    @property
    def lane_width(self) -> float:
        return self.scenario.lane_width

    @property
    def dt(self) -> float:
        """Tick length 1 / simulation_frequency [s]."""
        return self.scenario.dt

    @property
    def simulation_frequency(self) -> float:
        return self.scenario.simulation_frequency

    @property
    def speed_limit(self) -> float:
        return self.scenario.speed_limit

    @property
    def lane_speed_limit(self) -> float:
        """The lanes' speed_limit (IDM clips desired speeds to it, as highway-v0's 30 m/s)."""
        return self.scenario.lane_speed_limit

    # --- layout on the open road ----------------------------------------------------------------
    @property
    def window(self) -> float:
        """Half-length D [m] of the window [x_ego - D, x_ego + D) that holds the traffic: half the
        scenario's (periodic) road length, so both engines carry the same vehicles per lane."""
        return 0.5 * self.scenario.road_length

    @property
    def ego_start(self) -> float:
        """The ego's x at a reset [m]."""
        return self.window + ROAD_MARGIN

    @property
    def open_road_length(self) -> float:
        """Length of highway-env's straight lanes [m]: the window behind, the ego's longest drive
        (40 m/s x duration), the window ahead, and a margin at each end."""
        return self.ego_start + MAX_SPEED * self.duration + self.window + ROAD_MARGIN

    @property
    def max_vehicles(self) -> int:
        """N: the ego plus lanes x vehicles_per_lane SVs (constant: vehicles are recycled, not added)."""
        return self.scenario.max_vehicles
