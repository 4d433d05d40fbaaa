"""Choosing the recorded vehicle the agent takes over (the "ego") in a HighD-format replay.

docs/highd.md: the agent takes over a randomly chosen recorded vehicle that is fully inside the
recording for the episode; every other vehicle follows its recorded trajectory. A candidate is a
vehicle whose resampled track lasts at least ``min_duration`` seconds at the scene's frequency
(optionally: only vehicles that change lanes, only some classes, no track cut by the start or end
of the recording). Choices are reproducible: candidates are sorted by (direction, id) and drawn
with ``numpy.random.default_rng(seed)`` without replacement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hpamoec.data.highd import Recording, Scene
from hpamoec.utils.config import doc


@dataclass(frozen=True)
class EgoSelection:
    """Which recorded vehicles may become the ego."""

    min_duration: float = doc(
        "Minimum time the vehicle is present [s], counted on the scene's time grid: (samples - 1) / frequency.",
        10.0,
    )
    lane_changes_only: bool = doc("Only vehicles with tracksMeta numLaneChanges > 0.", False)
    classes: tuple[str, ...] | None = doc(
        "Allowed tracksMeta classes (case-insensitive); None = all. Default cars: the ego model is a car.",
        ("Car",),
    )
    exclude_truncated: bool = doc(
        "Drop vehicles already present at the recording's first step or still present at its last step.",
        False,
    )

    def __post_init__(self) -> None:
        if not (self.min_duration >= 0 and math.isfinite(self.min_duration)):
            raise ValueError(f"EgoSelection.min_duration must be a finite number of seconds >= 0, got {self.min_duration!r}")


class EgoChoice(NamedTuple):
    """One ego: its scene (driving direction), vehicle index in that scene, HighD id and steps."""

    direction: int
    index: int
    id: int
    first_step: int  # episode starts here (the vehicle's first sample)
    num_steps: int  # samples available for the episode


def min_samples(frequency: float, min_duration: float) -> int:
    """Samples a track needs to last ``min_duration`` seconds at ``frequency`` Hz."""
    return int(math.ceil(min_duration * frequency - 1e-9)) + 1


def ego_candidates(scene: Scene, selection: EgoSelection | None = None) -> np.ndarray:
    """Vehicle indices (ascending) of ``scene`` that satisfy ``selection``."""
    sel = selection or EgoSelection()
    ok = scene.num_samples >= min_samples(scene.frequency, sel.min_duration)
    if sel.lane_changes_only:
        ok &= scene.num_lane_changes > 0
    if sel.classes is not None:
        allowed = {c.lower() for c in sel.classes}
        ok &= np.array([c.lower() in allowed for c in scene.vehicle_class], dtype=bool)
    if sel.exclude_truncated:
        ok &= (scene.first_step > 0) & (scene.first_step + scene.num_samples < scene.num_steps)
    return np.flatnonzero(ok)


def choose_egos(
    recording: Recording | Scene,
    n: int | None,
    seed: int,
    selection: EgoSelection | None = None,
) -> list[EgoChoice]:
    """``n`` distinct egos drawn at random under ``seed`` (None = all candidates, shuffled).

    Raises ``ValueError`` if fewer than ``n`` vehicles qualify.
    """
    scenes = [recording] if isinstance(recording, Scene) else [recording.scenes[d] for d in sorted(recording.scenes)]
    pool = [(s, int(v)) for s in scenes for v in ego_candidates(s, selection)]
    if n is None:
        n = len(pool)
    if n < 0:
        raise ValueError(f"number of egos must be >= 0, got {n}")
    if n > len(pool):
        sel = selection or EgoSelection()
        raise ValueError(
            f"only {len(pool)} vehicle(s) qualify as ego (min_duration {sel.min_duration} s, "
            f"lane_changes_only {sel.lane_changes_only}, classes {sel.classes}), {n} requested"
        )
    rng = np.random.default_rng(seed)
    picks = rng.permutation(len(pool))[:n]
    out = []
    for p in picks:
        s, v = pool[int(p)]
        out.append(EgoChoice(s.direction, v, int(s.ids[v]), int(s.first_step[v]), int(s.num_samples[v])))
    return out


__all__ = ["EgoChoice", "EgoSelection", "choose_egos", "ego_candidates", "min_samples"]
