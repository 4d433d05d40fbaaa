"""Ego selection: the minimum duration on the scene's grid, filters, reproducible random draws."""

import numpy as np
import pytest

from hpamoec.data.egos import EgoSelection, choose_egos, ego_candidates, min_samples
from hpamoec.data.highd import load_recording
from hpamoec.data.writer import RoadTracks, write_recording

FR = 25.0
# id -> (direction, first frame, frames, class, lane change)
SPECS = {
    1: (2, 1, 251, "Car", False),  # exactly 10.0 s, starts with the recording
    2: (2, 30, 250, "Car", False),  # 9.96 s: too short
    3: (2, 10, 400, "Car", True),  # 15.96 s, changes lanes
    4: (2, 40, 300, "Truck", False),  # long enough but a truck
    5: (1, 5, 600, "Car", False),  # 23.96 s
    6: (1, 20, 330, "Car", True),  # 13.16 s, changes lanes
    7: (1, 1, 100, "Car", False),  # 3.96 s
    8: (1, 200, 451, "Car", False),  # ends with the recording (last frame 650)
}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    root = tmp_path_factory.mktemp("egos")
    rows = []
    for vid, (d, f0, n, _, change) in SPECS.items():
        f = np.arange(f0, f0 + n)
        t = (f - f0) / FR
        ramp = np.clip((t - 0.5 * t[-1]) / 2.0, 0.0, 1.0)  # a 2 s lane change to the right, half way
        y = 3.75 * ramp if change else np.zeros(n)
        vy = np.where((ramp > 0) & (ramp < 1), 3.75 / 2.0, 0.0) if change else np.zeros(n)
        rows.append(dict(frame=f, id=np.full(n, vid), direction=np.full(n, d), x=5.0 + 25.0 * t, y=y,
                         vx=np.full(n, 25.0), vy=vy, ax=np.zeros(n), ay=np.zeros(n),
                         length=np.full(n, 4.5), width=np.full(n, 1.8)))
    cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
    classes = {vid: spec[3] for vid, spec in SPECS.items()}
    # x runs to 605 m (id 5, 24 s at 25 m/s): mirror direction 1 about 620 m so that its image x stays
    # inside the section (the reader refuses boxes more than X_MIN before the image)
    write_recording(root, 1, RoadTracks(**cat, vehicle_class=classes), x_extent=620.0)
    return root


def _ids(scene, idx):
    return sorted(int(scene.ids[i]) for i in idx)


def test_min_samples():
    assert min_samples(15.0, 10.0) == 151
    assert min_samples(25.0, 10.0) == 251
    assert min_samples(10.0, 0.0) == 1


@pytest.mark.parametrize("frequency", [15.0, 25.0])
def test_candidates_respect_min_duration(recording, frequency):
    rec = load_recording(recording, 1, frequency=frequency)
    low, up = rec.scenes[2], rec.scenes[1]
    assert _ids(low, ego_candidates(low)) == [1, 3]  # 2 too short, 4 a truck
    assert _ids(up, ego_candidates(up)) == [5, 6, 8]
    assert _ids(low, ego_candidates(low, EgoSelection(classes=None))) == [1, 3, 4]
    assert _ids(up, ego_candidates(up, EgoSelection(lane_changes_only=True))) == [6]
    assert _ids(low, ego_candidates(low, EgoSelection(exclude_truncated=True))) == [3]
    assert _ids(up, ego_candidates(up, EgoSelection(exclude_truncated=True))) == [5, 6]
    assert _ids(up, ego_candidates(up, EgoSelection(min_duration=14.0))) == [5, 8]
    for s in (low, up):
        for v in ego_candidates(s, EgoSelection(classes=None)):
            assert (s.num_samples[v] - 1) / s.frequency >= 10.0 - 1e-9


def test_choice_reproducible(recording):
    rec = load_recording(recording, 1, frequency=15.0)
    a = choose_egos(rec, 3, seed=7)
    b = choose_egos(rec, 3, seed=7)
    assert a == b
    assert len({(c.direction, c.id) for c in a}) == 3
    every = {tuple(choose_egos(rec, None, seed=s)) for s in range(20)}
    assert len(every) > 1  # the seed matters
    assert all(sorted((c.direction, c.id) for c in e) == [(1, 5), (1, 6), (1, 8), (2, 1), (2, 3)] for e in every)
    for c in a:
        s = rec.scenes[c.direction]
        assert s.ids[c.index] == c.id and c.first_step == s.first_step[c.index]
        assert c.num_steps == s.num_samples[c.index] >= 151
    # one scene only
    only = choose_egos(rec.scenes[2], None, seed=1)
    assert sorted(c.id for c in only) == [1, 3] and all(c.direction == 2 for c in only)


def test_too_many_requested(recording):
    rec = load_recording(recording, 1, frequency=15.0)
    with pytest.raises(ValueError, match="only 1 vehicle"):
        choose_egos(rec, 2, seed=0, selection=EgoSelection(lane_changes_only=True, classes=("Car",), min_duration=14.0))
    with pytest.raises(ValueError, match="min_duration"):
        EgoSelection(min_duration=-1.0)
