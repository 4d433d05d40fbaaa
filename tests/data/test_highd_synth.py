"""``hpamoec highd synth``: simulator traffic written as HighD-format files and read back."""

import numpy as np
import pandas as pd
import pytest

from hpamoec.data.highd import load_recording
from hpamoec.data.writer import write_recording

try:  # the simulator is another part of the project; skip only if it is not importable
    from hpamoec.sim import TrafficSim  # noqa: F401
except ImportError:  # pragma: no cover
    pytest.skip("hpamoec.sim.TrafficSim is not importable", allow_module_level=True)

from hpamoec.data.synth import SynthConfig, simulate, synthesise

SMALL = dict(seconds=8.0, warmup=2.0, recordings=2, seed=3)


@pytest.fixture(scope="module")
def traffic():
    return simulate(SynthConfig(**SMALL))


def test_sim_round_trip_within_5cm(traffic, tmp_path):
    for r, tracks in enumerate(traffic.tracks):
        w = write_recording(tmp_path, r + 1, tracks, traffic.layout, speed_limit=traffic.speed_limit)
        rec = load_recording(tmp_path, r + 1, frequency=25.0)
        assert rec.x_extent == pytest.approx(w.x_extent, abs=0.006)
        assert set(rec.scenes) == {1, 2}
        for d, s in rec.scenes.items():
            np.testing.assert_allclose(s.lane_widths, 4.0, atol=1e-9)
            assert s.speed_limit == pytest.approx(18.0)
            for v in range(s.num_vehicles):
                rows = tracks.id == s.ids[v]
                assert (tracks.direction[rows] == d).all()
                tr = s.track(v)
                for name in ("x", "y", "vx", "vy"):
                    np.testing.assert_allclose(tr[name], getattr(tracks, name)[rows], atol=0.05)
        assert sum(s.num_vehicles for s in rec.scenes.values()) == len(np.unique(tracks.id))


def test_synthetic_traffic_is_plausible(traffic):
    for tracks in traffic.tracks:
        half = 0.5 * tracks.length
        assert (tracks.x - half >= 0).all() and (tracks.x + half <= 420.0).all()  # inside the window
        assert (np.abs(tracks.y - np.round(tracks.y / 4.0) * 4.0) < 2.0).all() and (tracks.y > -2).all()
        assert (tracks.vx > 0).all() and (tracks.vx < 40).all()
        assert set(np.unique(tracks.direction)) == {1, 2}
        # x advances by vx dt between frames of one track (no teleports inside a track)
        same = tracks.id[1:] == tracks.id[:-1]
        dx = np.diff(tracks.x)[same]
        np.testing.assert_allclose(dx, 0.5 * (tracks.vx[1:] + tracks.vx[:-1])[same] / 25.0, atol=0.05)
    # two recordings are different traffic
    a, b = traffic.tracks
    assert len(a.x) != len(b.x) or not np.allclose(a.x, b.x)


def test_cli_synth_and_info(tmp_path, capsys):
    from hpamoec.cli import main

    out = tmp_path / "syn"
    assert main(["highd", "synth", str(out), "--seconds", "4", "--warmup", "1", "--recordings", "1",
                 "--seed", "5", "--set", "vc_ratio=0.6"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["01_recordingMeta.csv", "01_tracks.csv", "01_tracksMeta.csv"]
    assert "synthetic" in capsys.readouterr().out
    assert main(["highd", "info", str(out)]) == 0
    assert '"recording": 1' in capsys.readouterr().out
    assert main(["highd", "info", str(out), "--recording", "9"]) == 2
    assert "recording 09 does not exist" in capsys.readouterr().err
    # the same ids again (e.g. a folder of real HighD data): refused before anything is written
    tracks = (out / "01_tracks.csv").read_bytes()
    again = ["highd", "synth", str(out), "--seconds", "4", "--warmup", "1", "--seed", "6"]
    assert main(again) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "01_recordingMeta.csv exists; synth would overwrite 3 recording" in err
    assert (out / "01_tracks.csv").read_bytes() == tracks
    assert main([*again, "--first-id", "2"]) == 0 and (out / "02_tracks.csv").exists()
    assert main([*again, "--overwrite"]) == 0 and (out / "01_tracks.csv").read_bytes() != tracks
    # --frame-rate reaches the recording (it was fixed at 25 Hz from the command line)
    assert main(["highd", "synth", str(tmp_path / "f10"), "--seconds", "2", "--warmup", "1", "--frame-rate", "10"]) == 0
    assert pd.read_csv(tmp_path / "f10" / "01_recordingMeta.csv")["frameRate"].iloc[0] == 10


def test_synth_is_deterministic(tmp_path):
    a = synthesise(tmp_path / "a", seconds=3.0, warmup=1.0, seed=11)
    b = synthesise(tmp_path / "b", seconds=3.0, warmup=1.0, seed=11)
    for kind in ("tracks", "tracksMeta", "recordingMeta"):
        assert a[0].paths[kind].read_text() == b[0].paths[kind].read_text()


def test_synth_config_validation():
    with pytest.raises(ValueError, match="seconds"):
        SynthConfig(seconds=0)
    with pytest.raises(ValueError, match="0..99"):
        SynthConfig(recordings=5, first_id=97)
    with pytest.raises(ValueError, match="unknown config key"):
        simulate(SynthConfig(seconds=1.0, sim={"bogus": 1}))
    with pytest.raises(ValueError, match="section_length"):
        simulate(SynthConfig(seconds=1.0, section_length=5000.0))
    with pytest.raises(ValueError, match=r"sim simulation_frequency=10: the recordings' simulator steps at their "
                                         r"frame rate \(25 Hz\); set it with --frame-rate"):
        simulate(SynthConfig(seconds=1.0, sim={"simulation_frequency": 10}))
