"""Reader: road-frame conventions on the hand-written recording, resampling, dense windows."""

import math

import numpy as np
import pytest
from _highd_hand import write_hand_recording

from hpamoec.data.highd import HighDConfig, highd_lane_id, lane_geometry, load_recording
from hpamoec.data.highd_read import HighDFormatError, list_recordings, read_raw
from hpamoec.data.writer import RoadLayout, RoadTracks, write_recording


def test_recording_meta_and_lanes(hand_dir):
    rec = load_recording(hand_dir, 1, frequency=25.0)
    assert rec.frame_rate == 25.0 and rec.location_id == 2
    assert rec.speed_limit == pytest.approx(33.33)
    assert rec.x_extent == pytest.approx(316.0)  # 300 + 16, id 2 at frame 2
    assert set(rec.scenes) == {1, 2}
    up, low = rec.scenes[1], rec.scenes[2]
    # direction 1: lane 0 is the upper lane next to the median (image 15.25..19.00)
    np.testing.assert_allclose(up.lane_boundaries, [-1.875, 1.875, 5.625, 9.125], atol=1e-12)
    np.testing.assert_allclose(up.lane_centres, [0.0, 3.75, 7.375], atol=1e-12)
    np.testing.assert_allclose(up.lane_widths, [3.75, 3.75, 3.5], atol=1e-12)
    assert up.lane_width == pytest.approx(11.0 / 3.0)
    assert up.highd_lane_ids.tolist() == [4, 3, 2]
    # direction 2: lane 0 is the first lower lane (image 21.00..24.75)
    np.testing.assert_allclose(low.lane_boundaries, [-1.875, 1.875, 5.625], atol=1e-12)
    assert low.highd_lane_ids.tolist() == [6, 7]
    assert low.ids.tolist() == [1] and up.ids.tolist() == [2, 3]
    np.testing.assert_allclose(up.length, [16.0, 5.0])
    np.testing.assert_allclose(up.width, [2.5, 2.0])
    assert up.vehicle_class.tolist() == ["Truck", "Car"]
    assert up.num_lane_changes.tolist() == [1, 0]


def test_direction2_positions_headings(hand_dir):
    s = load_recording(hand_dir, 1, frequency=25.0).scenes[2]
    tr = s.track(0)
    assert tr["step"].tolist() == [0, 1, 2, 3]  # frames 1..4
    np.testing.assert_allclose(tr["x"], [12.0, 13.0, 14.0, 15.0], atol=1e-9)  # corner + length / 2
    np.testing.assert_allclose(tr["y"], 0.5 + 0.02 * np.arange(4), atol=1e-9)  # centre 23.375 - 22.875
    np.testing.assert_allclose(tr["vx"], 25.0)
    np.testing.assert_allclose(tr["vy"], 0.5)  # image y down = right of travel for direction 2
    np.testing.assert_allclose(tr["ax"], 0.3)
    np.testing.assert_allclose(tr["heading"], math.atan2(0.5, 25.0))  # positive: turning right
    assert tr["lane"].tolist() == [0, 0, 0, 0]


def test_direction1_rotated(hand_dir):
    s = load_recording(hand_dir, 1, frequency=25.0).scenes[1]
    truck = s.track(s.index_of(2))
    assert truck["step"].tolist() == [1, 2, 3, 4]  # frames 2..5
    # x: 316 - (corner + 8); moving toward +x at 20 m/s
    np.testing.assert_allclose(truck["x"], [8.0, 8.8, 9.6, 10.4], atol=1e-9)
    np.testing.assert_allclose(np.diff(truck["x"]) * 25.0, 20.0, atol=1e-9)
    np.testing.assert_allclose(truck["vx"], 20.0)
    # y: 17.125 - (corner + 1.25); the image's upward drift is a drift to the right of travel
    np.testing.assert_allclose(truck["y"], 3.75 + 0.016 * np.arange(4), atol=1e-9)
    np.testing.assert_allclose(truck["vy"], 0.4)
    np.testing.assert_allclose(truck["ax"], -0.5)  # +0.5 in the image = braking while moving toward -x
    np.testing.assert_allclose(truck["heading"], math.atan2(0.4, 20.0))
    assert truck["lane"].tolist() == [1, 1, 1, 1]
    car = s.track(s.index_of(3))
    np.testing.assert_allclose(car["x"], [213.5, 214.7, 215.9], atol=1e-9)
    np.testing.assert_allclose(car["y"], 0.0, atol=1e-9)
    np.testing.assert_allclose(car["heading"], 0.0, atol=1e-12)
    assert car["lane"].tolist() == [0, 0, 0]


def test_lane_from_y_agrees_with_recorded_lane_id(hand_dir):
    raw = read_raw(hand_dir, 1)
    rec = load_recording(hand_dir, 1, frequency=25.0)
    tr = raw.tracks
    for d, s in rec.scenes.items():
        for v, vid in enumerate(s.ids):
            got = s.highd_lane_ids[s.track(v)["lane"]]
            assert got.tolist() == tr.loc[tr["id"] == vid, "laneId"].tolist()


def test_highd_lane_id_numbering():
    # 3 + 3 lanes (4 markings each): upper lanes 2, 3, 4; lower lanes 6, 7, 8
    assert [highd_lane_id(1, i, 4, 4) for i in range(3)] == [4, 3, 2]
    assert [highd_lane_id(2, i, 4, 4) for i in range(3)] == [6, 7, 8]
    # 2 + 2 lanes: 2, 3 / 5, 6
    assert [highd_lane_id(1, i, 3, 3) for i in range(2)] == [3, 2]
    assert [highd_lane_id(2, i, 3, 3) for i in range(2)] == [5, 6]
    with pytest.raises(ValueError):
        highd_lane_id(2, 3, 4, 4)


def test_lane_geometry_both_directions():
    b, c0 = lane_geometry(2, np.array([21.0, 25.0, 29.0]))
    assert c0 == 23.0 and b.tolist() == [-2.0, 2.0, 6.0]
    b, c0 = lane_geometry(1, np.array([5.0, 9.0, 13.0]))
    assert c0 == 11.0 and b.tolist() == [-2.0, 2.0, 6.0]


def test_explicit_x_extent(hand_dir):
    s = load_recording(hand_dir, 1, frequency=25.0, x_extent=400.0).scenes[1]
    np.testing.assert_allclose(s.track(s.index_of(2))["x"], [92.0, 92.8, 93.6, 94.4], atol=1e-9)


def test_list_recordings(hand_dir, tmp_path):
    write_hand_recording(hand_dir, rid=12)
    (hand_dir / "notes.csv").write_text("not HighD")  # other files are not HighD names: ignored
    assert list_recordings(hand_dir) == [1, 12]
    (hand_dir / "05_tracks.csv").write_text("incomplete")  # a partly copied recording beside complete ones
    with pytest.raises(HighDFormatError, match=r"recording 05 lacks 05_recordingMeta.csv, 05_tracksMeta.csv "
                                               r"\(recordings 01, 12 are complete\)"):
        list_recordings(hand_dir)
    (hand_dir / "05_tracks.csv").unlink()
    (hand_dir / "3_tracks.csv").write_text("x")
    with pytest.raises(HighDFormatError, match=r"3_tracks.csv: a HighD file name has a two-digit recording id \(03_tracks.csv\)"):
        list_recordings(hand_dir)
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "01_tracks.csv").write_text("x")
    assert list_recordings(lone) == []  # no recording at all: the callers' "no recordings" error says so


def test_resampling_to_10hz_on_hand_recording(hand_dir):
    s = load_recording(hand_dir, 1, frequency=10.0)
    low = s.scenes[2].track(0)
    # frames 1..4 span t = 0..0.12 s: grid steps 0 and 1 (t = 0.0, 0.1)
    assert low["step"].tolist() == [0, 1]
    np.testing.assert_allclose(low["x"], [12.0, 14.5], atol=1e-9)
    truck = s.scenes[1].track(s.scenes[1].index_of(2))
    # frames 2..5 span t = 0.04..0.16: only step 1 (t = 0.1): x = 8 + 20 * 0.06
    assert truck["step"].tolist() == [1]
    np.testing.assert_allclose(truck["x"], [9.2], atol=1e-9)
    np.testing.assert_allclose(truck["y"], [3.75 + 0.4 * 0.06], atol=1e-9)
    assert s.scenes[1].num_steps == 2  # last frame 5 -> t = 0.16 -> steps 0, 1


def _linear_tracks(fr=25.0):
    """Three vehicles in straight-line motion with non-aligned start frames, both directions."""
    rows = []
    specs = [  # id, direction, first frame, frames, x0, vx, y0, vy
        (1, 2, 1, 400, 10.0, 31.0, 0.0, 0.0),
        (2, 2, 7, 313, 50.0, 22.5, 3.75, -0.35),
        (3, 1, 4, 500, 15.0, 27.3, 7.5, 0.12),
    ]
    for vid, d, f0, n, x0, vx, y0, vy in specs:
        f = np.arange(f0, f0 + n)
        t = (f - f0) / fr
        rows.append(dict(frame=f, id=np.full(n, vid), direction=np.full(n, d), x=x0 + vx * t, y=y0 + vy * t,
                         vx=np.full(n, vx), vy=np.full(n, vy), ax=np.zeros(n), ay=np.zeros(n),
                         length=np.full(n, 4.8), width=np.full(n, 1.9)))
    cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
    return RoadTracks(**cat), specs


@pytest.mark.parametrize("frequency", [15.0, 10.0, 7.3, 25.0])
def test_linear_motion_stays_exact(tmp_path, frequency):
    tracks, specs = _linear_tracks()
    write_recording(tmp_path, 3, tracks, RoadLayout(), decimals=4)
    rec = load_recording(tmp_path, 3, frequency=frequency)
    for vid, d, f0, n, x0, vx, y0, vy in specs:
        s = rec.scenes[d]
        tr = s.track(s.index_of(vid))
        t0, t1 = (f0 - 1) / 25.0, (f0 + n - 2) / 25.0
        # every grid time inside the track, and only those
        expected_steps = [k for k in range(s.num_steps) if t0 - 1e-9 <= k / frequency <= t1 + 1e-9]
        assert tr["step"].tolist() == expected_steps
        dt = tr["t"] - t0
        np.testing.assert_allclose(tr["x"], x0 + vx * dt, atol=2e-4)
        np.testing.assert_allclose(tr["y"], y0 + vy * dt, atol=2e-4)
        np.testing.assert_allclose(tr["vx"], vx, atol=1e-9)
        np.testing.assert_allclose(tr["heading"], math.atan2(vy, vx), atol=1e-5)


def test_resampling_is_linear_interpolation_of_frames(tmp_path):
    fr, n = 25.0, 120
    f = np.arange(1, n + 1)
    t = (f - 1) / fr
    x = 5.0 + 20.0 * t + 3.0 * t ** 2
    y = 1.5 * np.sin(t)
    tracks = RoadTracks(frame=f, id=np.ones(n), direction=np.full(n, 2), x=x, y=y, vx=20.0 + 6.0 * t,
                        vy=1.5 * np.cos(t), ax=np.full(n, 6.0), ay=-1.5 * np.sin(t),
                        length=np.full(n, 4.0), width=np.full(n, 2.0))
    write_recording(tmp_path, 4, tracks, decimals=4)
    s = load_recording(tmp_path, 4, frequency=15.0).scenes[2]
    tr = s.track(0)
    np.testing.assert_allclose(tr["x"], np.interp(tr["t"], t, x), atol=2e-4)
    np.testing.assert_allclose(tr["y"], np.interp(tr["t"], t, y), atol=2e-4)
    np.testing.assert_allclose(tr["vy"], np.interp(tr["t"], t, 1.5 * np.cos(t)), atol=2e-4)
    assert len(tr["t"]) == math.floor((n - 1) / fr * 15.0) + 1


def test_heading_held_when_slow(tmp_path):
    n = 10
    f = np.arange(1, n + 1)
    vx = np.array([5.0, 4.0, 0.1, 0.0, 0.2, 3.0, 3.0, 3.0, 3.0, 3.0])
    vy = np.array([1.0, 1.0, 0.3, 0.0, -0.1, -1.0, -1.0, -1.0, -1.0, -1.0])
    x = 10.0 + np.cumsum(vx) / 25.0
    # the accelerations the velocity steps imply (the reader checks them against the velocities)
    tracks = RoadTracks(frame=f, id=np.ones(n), direction=np.full(n, 2), x=x, y=np.zeros(n), vx=vx, vy=vy,
                        ax=np.gradient(vx, 1 / 25), ay=np.gradient(vy, 1 / 25), length=np.full(n, 4.0),
                        width=np.full(n, 2.0))
    write_recording(tmp_path, 5, tracks, decimals=4)
    h = load_recording(tmp_path, 5, frequency=25.0, heading_min_speed=0.5).scenes[2].track(0)["heading"]
    np.testing.assert_allclose(h[:2], np.arctan2(vy[:2], vx[:2]), atol=1e-4)
    np.testing.assert_allclose(h[2:5], np.arctan2(1.0, 4.0), atol=1e-4)  # held from frame 2
    np.testing.assert_allclose(h[5:], np.arctan2(-1.0, 3.0), atol=1e-4)


def test_at_and_window_match_tracks(tmp_path):
    tracks, specs = _linear_tracks()
    write_recording(tmp_path, 3, tracks, decimals=4)
    s = load_recording(tmp_path, 3, frequency=15.0).scenes[2]
    k = 20
    at = s.at(k)
    assert at["ids"].tolist() == [1, 2]
    for j, v in enumerate(at["index"]):
        tr = s.track(v)
        i = tr["step"].tolist().index(k)
        assert at["x"][j] == tr["x"][i] and at["lane"][j] == tr["lane"][i]
    w = s.window(0, s.num_steps)
    assert w.present.shape == (s.num_steps, 2)
    for c, v in enumerate(w.index):
        tr = s.track(v)
        rows = tr["step"]
        assert w.present[:, c].sum() == len(rows) and w.present[rows, c].all()
        np.testing.assert_array_equal(w.x[rows, c], tr["x"])
        np.testing.assert_array_equal(w.heading[rows, c], tr["heading"])
        assert np.isnan(w.x[~w.present[:, c], c]).all()
        assert (w.lane[~w.present[:, c], c] == -1).all()
    # a window in which only vehicle 1 is present (vehicle 2 starts at frame 7: step 4 at 15 Hz)
    w = s.window(0, 3)
    assert w.ids.tolist() == [1] and w.present.all()


def test_config_validation():
    with pytest.raises(ValueError, match="frequency"):
        HighDConfig(frequency=0.0)
    with pytest.raises(ValueError, match="x_extent"):
        HighDConfig(x_extent=-1.0)


def test_a_recording_named_twice_is_refused():
    from hpamoec.data.replay import parse_recordings

    assert parse_recordings("2,1") == [2, 1]
    with pytest.raises(ValueError, match=r"recordings: 1 given twice in '1,1,2'; give each id once"):
        parse_recordings("1,1,2")
