"""Top-down frames and GIF writing."""

import numpy as np
import pytest
from PIL import Image

from hpamoec.control import path_points, quintic_coefficients
from hpamoec.envs import render
from hpamoec.envs.render import EGO_COLOR, PATH_COLOR, SV_COLOR, render_frame, write_video

W, H, WINDOW = 600, 150, (-80.0, 160.0)
PX_PER_M = W / (WINDOW[1] - WINDOW[0])  # 2.5


def _px(dx, y, lanes=3, lane_width=4.0):
    """Pixel (col, row) of road point (dx from the ego, y) at the default isotropic scale."""
    y_mid = 0.5 * (lanes - 1) * lane_width
    return int((dx - WINDOW[0]) * PX_PER_M), int(H / 2 + (y - y_mid) * PX_PER_M)


def _near(frame, col, row, color, radius=2, tol=30):
    patch = frame[row - radius: row + radius + 1, col - radius: col + radius + 1].astype(int)
    return bool((np.abs(patch - np.array(color)).max(axis=-1) < tol).any())


def _count(frame, color, tol=30):
    return int((np.abs(frame.astype(int) - np.array(color)).max(axis=-1) < tol).sum())


def _scene():
    # Ego at x = 995 in the middle lane; SV 1 just ahead; SV 2 at x = 30 is 35 m ahead across the
    # wrap of a 1000 m road, in the left lane; slot 3 is inactive (must not be drawn).
    x = np.array([995.0, 1015.0, 30.0, 995.0])
    y = np.array([4.0, 4.0, 0.0, 8.0])
    heading = np.array([0.0, 0.0, 0.0, 0.0])
    active = np.array([True, True, True, False])
    return x, y, heading, active


def test_frame_shape_colours_and_positions():
    x, y, heading, active = _scene()
    frame = render_frame(x, y, heading, active, road_length=1000.0, speed=18.0)
    assert frame.shape == (H, W, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 6  # road, off-road, lines, ego, SVs, text
    assert _near(frame, *_px(0.0, 4.0), EGO_COLOR, radius=1)  # the ego at the camera point
    assert _near(frame, *_px(20.0, 4.0), SV_COLOR, radius=1)  # the SV 20 m ahead
    assert _near(frame, *_px(35.0, 0.0), SV_COLOR, radius=1)  # the SV across the wrap
    assert not _near(frame, *_px(0.0, 8.0), SV_COLOR, radius=3)  # the inactive slot
    assert not _near(frame, *_px(50.0, 4.0), SV_COLOR, radius=3)  # nothing there
    assert _count(frame, EGO_COLOR) >= 10  # a 12.5 x 5 px car, less outline
    assert _count(frame, PATH_COLOR) == 0


def test_without_wrap_the_far_vehicle_is_off_screen():
    x, y, heading, active = _scene()
    frame = render_frame(x, y, heading, active, road_length=None)
    assert not _near(frame, *_px(35.0, 0.0), SV_COLOR, radius=3)


def test_positive_heading_points_the_nose_down():
    """y grows downwards on screen, so a positive heading (turning right) tilts the nose down."""
    x, y, active = np.array([0.0]), np.array([4.0]), np.array([True])
    for psi, sign in ((0.4, 1), (-0.4, -1)):
        frame = render_frame(x, y, np.array([psi]), active, width=240, height=120, window=(-12.0, 12.0))
        rows, cols = np.nonzero(np.abs(frame.astype(int) - EGO_COLOR).max(-1) < 30)
        front, rear = rows[cols > 120].mean(), rows[cols < 120].mean()  # ego centre at col 120
        assert sign * (front - rear) > 5


def test_path_pixels_appear_when_given():
    x, y, heading, active = _scene()
    c = quintic_coefficients(4.0, 0.0, 60.0, 8.0)
    path = path_points(995.0, c, 60.0, 8.0, num=40)
    frame = render_frame(x, y, heading, active, road_length=1000.0, path_xy=path)
    assert _count(frame, PATH_COLOR) > 100
    assert _near(frame, *_px(70.0, 8.0), PATH_COLOR)  # on the straight continuation, right lane
    # The same path as points [K, 2] draws the same frame.
    points = np.stack(path, axis=-1)
    same = render_frame(x, y, heading, active, road_length=1000.0, path_xy=points)
    np.testing.assert_array_equal(same, frame)


def test_bad_inputs():
    x, y, heading, active = _scene()
    with pytest.raises(ValueError, match="ego_index"):
        render_frame(x, y, heading, active, ego_index=3)
    with pytest.raises(ValueError, match="heading has 2 entries"):
        render_frame(x, y, heading[:2], active)
    with pytest.raises(ValueError, match="window"):
        render_frame(x, y, heading, active, window=(10.0, -10.0))
    with pytest.raises(ValueError, match="path_xy"):
        render_frame(x, y, heading, active, path_xy=([1.0, 2.0], [1.0]))
    with pytest.raises(ValueError, match="path_xy"):
        render_frame(x, y, heading, active, path_xy=np.zeros((5, 3)))


def test_gif_roundtrip(tmp_path):
    x, y, heading, active = _scene()
    frames = []
    for k in range(5):
        xk = x + np.array([k, 2.0 * k, 3.0 * k, 0.0])
        frames.append(render_frame(xk, y, heading, active, road_length=1000.0, speed=18.0 + k))
    path = write_video(frames, tmp_path / "clip.gif", fps=5)
    with Image.open(path) as img:
        assert img.n_frames == 5
        assert img.size == (W, H)
        assert img.info["duration"] == 200
        img.seek(2)
        assert img.convert("RGB").size == (W, H)


def test_video_errors(tmp_path):
    frame = np.zeros((16, 16, 3), np.uint8)
    with pytest.raises(ValueError, match=".gif or .mp4"):
        write_video([frame], tmp_path / "clip.avi")
    with pytest.raises(ValueError, match="at least one frame"):
        write_video([], tmp_path / "clip.gif")
    with pytest.raises(ValueError, match="frame 1"):
        write_video([frame, np.zeros((8, 8, 3), np.uint8)], tmp_path / "clip.gif")


def test_mp4_needs_imageio_ffmpeg(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(render.importlib.util, "find_spec",
                        lambda name, *a: None if name == "imageio_ffmpeg" else real(name, *a))
    with pytest.raises(ValueError, match="imageio-ffmpeg"):
        write_video([np.zeros((16, 16, 3), np.uint8)], tmp_path / "clip.mp4")
    assert not (tmp_path / "clip.mp4").exists()


def test_annotations_legend_target_lane_clock_and_caption():
    from hpamoec.envs.render import TARGET_COLOR

    x, y, heading, active = _scene()
    plain = render_frame(x, y, heading, active, road_length=1000.0)
    assert _count(plain, TARGET_COLOR) == 0
    marked = render_frame(x, y, heading, active, road_length=1000.0, target_lane=0, clock=12.5,
                          caption="HPA-MoEC", legend=True)
    # the target lane's centre line (lane 0, y = 0) is dashed in magenta; the key repeats the colours
    col, row = _px(0.0, 0.0)
    assert _count(marked[row - 2: row + 3], TARGET_COLOR) > 20
    bottom = marked[-20:, :300]
    for color in (EGO_COLOR, SV_COLOR, PATH_COLOR, TARGET_COLOR):
        assert _count(bottom, color) > 10, color
    # the caption and clock widen the text box at the top left (dark text pixels beyond the plain frame's)
    dark = lambda f: int((f[:18].astype(int).max(axis=-1) < 60).sum())  # noqa: E731
    assert dark(marked) > dark(plain) + 50
    off_road = render_frame(x, y, heading, active, road_length=1000.0, target_lane=5)  # outside the road: not drawn
    assert _count(off_road, TARGET_COLOR) == 0


def test_render_command_annotates_its_frames(tmp_path):
    from hpamoec.envs.render import TARGET_COLOR
    from hpamoec.experiments.render import render_episode

    out = render_episode(None, tmp_path / "rule.gif", algo="rule", seconds=1.0)
    with Image.open(out["path"]) as im:
        frame = np.asarray(im.convert("RGB"))
    assert _count(frame[-20:], TARGET_COLOR) > 10 and _count(frame[-20:], EGO_COLOR) > 10  # the key
    plain = render_episode(None, tmp_path / "plain.gif", algo="rule", seconds=1.0,
                           env_overrides={"render": {"annotate": False}})
    with Image.open(plain["path"]) as im:
        assert _count(np.asarray(im.convert("RGB"))[-20:], TARGET_COLOR) == 0
