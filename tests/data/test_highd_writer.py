"""Writer: HighD conventions in the files, round trip writer -> reader, neighbour ids and headways."""

import numpy as np
import pandas as pd
import pytest

from hpamoec.data.highd import HighDConfig, lane_geometry, load_recording
from hpamoec.data.highd_read import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS
from hpamoec.data.writer import RoadLayout, RoadTracks, write_recording

FR = 25.0
LAYOUT = RoadLayout(lane_widths_upper=(3.5, 3.75, 3.8), lane_widths_lower=(3.6, 3.75, 3.7), top=9.0, median=2.5)


def _vehicle(vid, direction, f0, n, x0, v0, acc, y0, dy=0.0, t_change=None, length=4.6, width=1.9):
    """x(t) = x0 + v0 t + acc t^2 / 2; y moves by dy along a smooth cosine step centred at t_change."""
    f = np.arange(f0, f0 + n)
    t = (f - f0) / FR
    x = x0 + v0 * t + 0.5 * acc * t ** 2
    vx = v0 + acc * t
    ax = np.full(n, acc)
    y, vy, ay = np.full(n, y0), np.zeros(n), np.zeros(n)
    if t_change is not None:  # 4 s lane change
        tau = np.clip((t - t_change + 2.0) / 4.0, 0.0, 1.0)
        inside = (tau > 0) & (tau < 1)
        y = y0 + dy * 0.5 * (1 - np.cos(np.pi * tau))
        vy = np.where(inside, dy * 0.5 * np.pi / 4.0 * np.sin(np.pi * tau), 0.0)
        ay = np.where(inside, dy * 0.5 * (np.pi / 4.0) ** 2 * np.cos(np.pi * tau), 0.0)
    return dict(frame=f, id=np.full(n, vid), direction=np.full(n, direction), x=x, y=y, vx=vx, vy=vy, ax=ax, ay=ay,
                length=np.full(n, length), width=np.full(n, width))


def _trajectories():
    vs = [
        _vehicle(1, 2, 1, 300, 10.0, 30.0, 0.0, 0.0),
        _vehicle(2, 2, 20, 350, 40.0, 24.0, 0.4, 3.675, dy=-3.675, t_change=6.0),  # lane 1 -> lane 0
        _vehicle(3, 2, 50, 200, 5.0, 20.0, -0.5, 7.4, length=15.0, width=2.55),  # truck, rightmost lane
        _vehicle(4, 1, 1, 280, 12.0, 28.0, 0.2, 0.0, dy=3.625, t_change=5.0),  # lane 0 -> lane 1
        _vehicle(5, 1, 30, 330, 30.0, 22.0, 0.0, 7.4),
        _vehicle(6, 1, 5, 150, 60.0, 35.0, -1.0, 3.625, length=12.0, width=2.5),
    ]
    cat = {k: np.concatenate([v[k] for v in vs]) for k in vs[0]}
    return RoadTracks(**cat, vehicle_class={3: "Truck", 6: "Truck"})


def test_round_trip_within_5cm(tmp_path):
    tracks = _trajectories()
    w = write_recording(tmp_path, 2, tracks, LAYOUT, speed_limit=36.11)
    rec = load_recording(tmp_path, 2, frequency=FR)
    assert rec.x_extent == pytest.approx(w.x_extent, abs=0.006)
    assert rec.speed_limit == pytest.approx(36.11)
    for d, widths in ((1, LAYOUT.lane_widths_upper), (2, LAYOUT.lane_widths_lower)):
        np.testing.assert_allclose(rec.scenes[d].lane_widths, widths, atol=0.011)
        np.testing.assert_allclose(rec.scenes[d].lane_centres[0], 0.0, atol=1e-12)
    for vid in np.unique(tracks.id):
        rows = tracks.id == vid
        d = int(tracks.direction[rows][0])
        s = rec.scenes[d]
        v = s.index_of(int(vid))
        tr = s.track(v)
        assert (tr["step"] + 1).tolist() == tracks.frame[rows].tolist()  # frames -> steps at 25 Hz
        for name in ("x", "y", "vx", "vy", "ax", "ay"):
            np.testing.assert_allclose(tr[name], getattr(tracks, name)[rows], atol=0.05, err_msg=f"id {vid} {name}")
        np.testing.assert_allclose(tr["heading"], np.arctan2(tracks.vy[rows], tracks.vx[rows]), atol=1e-3)
        bounds, _ = lane_geometry(d, LAYOUT.markings()[0 if d == 1 else 1])
        expected_lane = np.clip(np.searchsorted(bounds[1:-1], tracks.y[rows], side="right"), 0, len(bounds) - 2)
        ambiguous = np.min(np.abs(tracks.y[rows][:, None] - bounds[None, 1:-1]), axis=1) < 0.02
        assert (tr["lane"] == expected_lane)[~ambiguous].all()
        assert s.length[v] == pytest.approx(tracks.length[rows][0])
        assert s.width[v] == pytest.approx(tracks.width[rows][0])
        assert s.vehicle_class[v] == ("Truck" if vid in (3, 6) else "Car")
        assert s.num_lane_changes[v] == (1 if vid in (2, 4) else 0)


def test_files_follow_highd_conventions(tmp_path):
    tracks = _trajectories()
    w = write_recording(tmp_path, 2, tracks, LAYOUT)
    tr = pd.read_csv(w.paths["tracks"])
    meta = pd.read_csv(w.paths["tracksMeta"])
    rec = pd.read_csv(w.paths["recordingMeta"])
    assert tuple(tr.columns) == TRACKS_COLUMNS
    assert tuple(meta.columns) == TRACKS_META_COLUMNS
    assert tuple(rec.columns) == RECORDING_META_COLUMNS
    up, low = LAYOUT.markings()
    # upper: from the top 3.8 (our lane 2), 3.75, 3.5 (our lane 0, next to the median)
    np.testing.assert_allclose(up, [9.0, 12.8, 16.55, 20.05])
    np.testing.assert_allclose(low, [22.55, 26.15, 29.9, 33.6])
    assert rec["upperLaneMarkings"][0] == "9.00;12.80;16.55;20.05"
    assert rec["frameRate"][0] == 25 and rec["speedLimit"][0] == -1
    assert rec["month"][0] == "synthetic" and rec["locationId"][0] == 0
    # id 1 (direction 2, lane 0) at frame 1: centre (10, 0) -> corner (10 - 2.3, 24.35 - 0.95)
    row = tr[(tr["id"] == 1) & (tr["frame"] == 1)].iloc[0]
    assert row["x"] == pytest.approx(7.7) and row["y"] == pytest.approx(0.5 * (22.55 + 26.15) - 0.95)
    assert row["width"] == pytest.approx(4.6) and row["height"] == pytest.approx(1.9)
    assert row["xVelocity"] == pytest.approx(30.0) and row["laneId"] == 6
    # id 4 (direction 1, lane 0) at frame 1: x -> x_extent - 12, y -> centre of image lane 16.55..20.05
    row = tr[(tr["id"] == 4) & (tr["frame"] == 1)].iloc[0]
    assert row["x"] == pytest.approx(w.x_extent - 12.0 - 2.3, abs=0.006)
    assert row["y"] == pytest.approx(0.5 * (16.55 + 20.05) - 0.95)
    assert row["xVelocity"] == pytest.approx(-28.0) and row["laneId"] == 4
    # direction 1 lane 1 is HighD lane 3; its lane change shows in laneId
    assert sorted(tr.loc[tr["id"] == 4, "laneId"].unique()) == [3, 4]
    assert sorted(tr.loc[tr["id"] == 2, "laneId"].unique()) == [6, 7]
    m = meta.set_index("id")
    assert m.loc[3, "class"] == "Truck" and m.loc[3, "width"] == 15.0 and m.loc[3, "height"] == 2.55
    assert m.loc[2, "initialFrame"] == 20 and m.loc[2, "finalFrame"] == 369 and m.loc[2, "numFrames"] == 350
    assert m.loc[4, "drivingDirection"] == 1 and m.loc[1, "drivingDirection"] == 2
    assert m.loc[4, "numLaneChanges"] == 1 and m.loc[5, "numLaneChanges"] == 0
    assert rec["numVehicles"][0] == 6 and rec["numTrucks"][0] == 2


def _frame_scene(direction, id0):
    """One frame: A, B lane 0; C, D, E lane 1 (right of lane 0). x along travel."""
    spec = [  # id, x, lane, v
        (id0 + 1, 100.0, 0, 30.0),
        (id0 + 2, 130.0, 0, 25.0),
        (id0 + 3, 102.0, 1, 28.0),
        (id0 + 4, 160.0, 1, 26.0),
        (id0 + 5, 60.0, 1, 27.0),
    ]
    n = len(spec)
    lane_w = 3.75
    return dict(frame=np.ones(n), id=np.array([s[0] for s in spec]), direction=np.full(n, direction),
                x=np.array([s[1] for s in spec]), y=np.array([s[2] * lane_w for s in spec]),
                vx=np.array([s[3] for s in spec]), vy=np.zeros(n), ax=np.zeros(n), ay=np.zeros(n),
                length=np.full(n, 5.0), width=np.full(n, 2.0), lane=np.array([s[2] for s in spec]))


@pytest.mark.filterwarnings("ignore:recording 01. the reader will mirror")
@pytest.mark.parametrize("direction", [1, 2])
def test_neighbours_and_headways(tmp_path, direction):
    other = 3 - direction
    a, b = _frame_scene(direction, 0), _frame_scene(other, 10)
    b["x"] = b["x"] + 500.0  # far away in the other direction: must not interfere
    cat = {k: np.concatenate([a[k], b[k]]) for k in a}
    w = write_recording(tmp_path, 1, RoadTracks(**cat), RoadLayout(), x_extent=800.0)
    tr = pd.read_csv(w.paths["tracks"]).set_index("id")
    nb = ["precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
          "rightPrecedingId", "rightAlongsideId", "rightFollowingId"]
    assert tr.loc[1, nb].tolist() == [2, 0, 0, 0, 0, 4, 3, 5]
    assert tr.loc[3, nb].tolist() == [4, 5, 2, 1, 0, 0, 0, 0]
    assert tr.loc[2, nb].tolist() == [0, 1, 0, 0, 0, 4, 0, 3]
    assert tr.loc[5, nb].tolist() == [3, 0, 1, 0, 0, 0, 0, 0]
    assert tr.loc[11, nb].tolist() == [12, 0, 0, 0, 0, 14, 13, 15]  # the other direction alike
    # dhw: distance between the two boxes' reference x (equal lengths: 30 m); thw = dhw / v
    assert tr.loc[1, "dhw"] == pytest.approx(30.0)
    assert tr.loc[1, "thw"] == pytest.approx(1.0)
    # ttc: bumper gap 25 m closing at 5 m/s
    assert tr.loc[1, "ttc"] == pytest.approx(5.0)
    assert tr.loc[1, "precedingXVelocity"] == pytest.approx(25.0 if direction == 2 else -25.0)
    assert tr.loc[2, "dhw"] == 0 and tr.loc[2, "ttc"] == 0  # no preceding vehicle
    # C (lane 1, 28 m/s) behind D (26 m/s) at 58 m: gap 53 m closing at 2 m/s
    assert tr.loc[3, "dhw"] == pytest.approx(58.0)
    assert tr.loc[3, "thw"] == pytest.approx(58.0 / 28.0, abs=0.006)
    assert tr.loc[3, "ttc"] == pytest.approx(26.5)
    # E (27 m/s) behind C (28 m/s): opening gap -> ttc 0
    assert tr.loc[5, "dhw"] == pytest.approx(42.0) and tr.loc[5, "ttc"] == 0
    # sight distances: to the section ends 0 and 800
    assert tr.loc[1, "frontSightDistance"] == pytest.approx(800.0 - 102.5)
    assert tr.loc[1, "backSightDistance"] == pytest.approx(97.5)


def test_writer_validation():
    base = _frame_scene(2, 0)
    with pytest.raises(ValueError, match="id must be >= 1"):
        RoadTracks(**{**base, "id": np.arange(5)})
    with pytest.raises(ValueError, match="direction must be 1"):
        RoadTracks(**{**base, "direction": np.full(5, 3)})
    with pytest.raises(ValueError, match="has 4 rows"):
        RoadTracks(**{**base, "x": np.zeros(4)})
    with pytest.raises(ValueError, match="non-finite"):
        RoadTracks(**{**base, "y": np.full(5, np.nan)})
    gap = _vehicle(1, 2, 1, 10, 0.0, 20.0, 0.0, 0.0)
    gap["frame"] = np.array([1, 2, 3, 4, 5, 7, 8, 9, 10, 11])
    with pytest.raises(ValueError, match="consecutive"):
        write_recording("/nonexistent-never-written", 1, RoadTracks(**gap))
    bad_lane = {**base, "lane": np.full(5, 3)}
    with pytest.raises(ValueError, match="lane 3 outside 0..2"):
        write_recording("/nonexistent-never-written", 1, RoadTracks(**bad_lane))


def test_mirror_warning_and_explicit_extent(tmp_path):
    """Without direction-2 traffic the reader's inferred mirror line differs: the writer warns,
    and reading with the returned x_extent gives the input back."""
    v = _vehicle(1, 1, 1, 50, 40.0, 20.0, 0.0, 0.0)
    with pytest.warns(UserWarning, match="x_extent"):
        w = write_recording(tmp_path, 1, RoadTracks(**v), x_extent=500.0)
    s = load_recording(tmp_path, 1, HighDConfig(frequency=FR, x_extent=w.x_extent)).scenes[1]
    np.testing.assert_allclose(s.track(0)["x"], v["x"], atol=0.01)
