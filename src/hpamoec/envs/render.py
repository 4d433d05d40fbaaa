"""Top-down frames of one road (RGB uint8) and GIF/MP4 writing, with Pillow only.

The camera follows the ego along x: the frame shows ``dx = wrap(x - x_ego)`` in
``[window[0], window[1]]`` metres (the observation window of docs/mdp.md by default) and the whole road
width, centred vertically on the road. The road frame is highway-env's: y grows to the right of the
direction of travel, which is **down** in the image (as on highway-env's screen), so a positive
heading turns a vehicle downwards. The scale is isotropic (metres look the same both ways) unless
``lateral_exaggeration`` stretches y.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from hpamoec.sim.models import VEHICLE_LENGTH, VEHICLE_WIDTH, wrap_gap_array
from hpamoec.utils.io import atomic_path, atomic_write

#: Colours (RGB).
OFFROAD_COLOR = (196, 204, 188)
ROAD_COLOR = (96, 96, 96)
LINE_COLOR = (245, 245, 245)
SV_COLOR = (60, 110, 235)
EGO_COLOR = (40, 200, 40)
OUTLINE_COLOR = (20, 20, 20)
PATH_COLOR = (255, 170, 0)
TARGET_COLOR = (230, 60, 200)
TEXT_COLOR = (10, 10, 10)

DASH_LENGTH = 3.0  # m, highway-env's LineType.STRIPED stripe length
DASH_PERIOD = 12.0  # m, dash + gap: 3 m on / 9 m off, a real-road 1:3 ratio (highway-env draws 3 m every 4.33 m)


def _as_1d(name: str, value, n: int | None, dtype) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array (one road's vehicles); got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} entries; expected {n} like x")
    return arr


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: bitmap default font, fixed size
        return ImageFont.load_default()


def render_frame(
    x: Sequence[float],
    y: Sequence[float],
    heading: Sequence[float],
    active: Sequence[bool],
    ego_index: int = 0,
    lanes_count: int = 3,
    lane_width: float = 4.0,
    road_length: float | None = None,
    path_xy: np.ndarray | tuple[Sequence[float], Sequence[float]] | None = None,
    speed: float | None = None,
    width: int = 600,
    height: int = 150,
    window: tuple[float, float] = (-80.0, 160.0),
    lateral_exaggeration: float = 1.0,
    supersample: int = 3,
    target_lane: int | None = None,
    clock: float | None = None,
    caption: str | None = None,
    legend: bool = False,
) -> np.ndarray:
    """Draw one road's state; returns ``uint8 [height, width, 3]``.

    Args:
        x, y, heading, active: the road's vehicles, 1-D arrays ``[N]`` (road frame, m / rad).
        ego_index: the ego's slot (drawn green, on top; the camera follows it). Must be active.
        lanes_count, lane_width: the road (lane i centred at ``y = i * lane_width``).
        road_length: length of the periodic road (``dx = wrap(x - x_ego)``); ``None``: no wrap.
        path_xy: the guiding path in the road frame, drawn as a polyline: an array of points
            ``[K, 2]`` or a pair ``(xs, ys)`` (e.g. from :func:`hpamoec.control.path_points`);
            the xs may be unwrapped (only the first point is wrapped, the rest follow it).
        speed: the ego speed [m/s] written in the top-left corner (omitted if ``None``).
        width, height: image size [px].
        window: longitudinal extent shown, ``(behind, ahead)`` metres relative to the ego.
        lateral_exaggeration: y scale / x scale (1 = isotropic).
        supersample: draw at this many times the size, then downscale (anti-aliasing); 1 = off.
        target_lane: the lane the ego's controller heads for, its centre line drawn dashed in
            magenta (``None`` or outside the road: not drawn).
        clock: the episode time [s], written beside the speed (omitted if ``None``).
        caption: a title (e.g. the method's name) written before the time and speed.
        legend: a key at the bottom: ego, SV, guiding path, target lane.
    """
    x = _as_1d("x", x, None, np.float64)
    n = x.shape[0]
    y = _as_1d("y", y, n, np.float64)
    heading = _as_1d("heading", heading, n, np.float64)
    active = _as_1d("active", active, n, bool)
    if not (0 <= ego_index < n) or not active[ego_index]:
        raise ValueError(f"ego_index {ego_index} must name an active slot among the {n} vehicles")
    if width < 16 or height < 16:
        raise ValueError(f"image must be at least 16x16 px; got {width}x{height}")
    w0, w1 = float(window[0]), float(window[1])
    if not w1 > w0:
        raise ValueError(f"window must be (behind, ahead) with ahead > behind; got {window!r}")
    if lanes_count < 1 or lane_width <= 0:
        raise ValueError(f"need lanes_count >= 1 and lane_width > 0; got {lanes_count}, {lane_width}")
    if road_length is not None and not road_length > 0:
        raise ValueError(f"road_length must be > 0 m or None; got {road_length!r}")
    if not lateral_exaggeration > 0:
        raise ValueError(f"lateral_exaggeration must be > 0; got {lateral_exaggeration!r}")
    if not (isinstance(supersample, (int, np.integer)) and supersample >= 1):
        raise ValueError(f"supersample must be an int >= 1; got {supersample!r}")
    out_size = (width, height)
    width, height = width * supersample, height * supersample

    sx = width / (w1 - w0)  # px per metre along x
    sy = sx * lateral_exaggeration
    y_mid = 0.5 * (lanes_count - 1) * lane_width
    x_ego = x[ego_index]

    def to_px(dx: np.ndarray, yy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (dx - w0) * sx, height / 2 + (yy - y_mid) * sy

    img = Image.new("RGB", (width, height), OFFROAD_COLOR)
    draw = ImageDraw.Draw(img)

    # Road surface and markings.
    y_top, y_bot = -0.5 * lane_width, (lanes_count - 0.5) * lane_width
    _, py_top = to_px(np.array(0.0), np.array(y_top))
    _, py_bot = to_px(np.array(0.0), np.array(y_bot))
    draw.rectangle([0, float(py_top), width, float(py_bot)], fill=ROAD_COLOR)
    line_px = max(supersample, int(round(0.15 * sy)))
    for edge in (py_top, py_bot):
        draw.line([(0, float(edge)), (width, float(edge))], fill=LINE_COLOR, width=line_px)
    # Dashes fixed in the road frame (they scroll past the ego).
    first = np.floor((x_ego + w0) / DASH_PERIOD) * DASH_PERIOD
    starts = first + DASH_PERIOD * np.arange(int(np.ceil((w1 - w0) / DASH_PERIOD)) + 2)
    for lane in range(1, lanes_count):
        _, py = to_px(np.array(0.0), np.array((lane - 0.5) * lane_width))
        for s0 in starts:
            px0, _ = to_px(np.array(s0 - x_ego), np.array(0.0))
            px1, _ = to_px(np.array(s0 + DASH_LENGTH - x_ego), np.array(0.0))
            draw.line([(float(px0), float(py)), (float(px1), float(py))], fill=LINE_COLOR, width=line_px)

    # Target lane's centre line, under the path and the vehicles.
    if target_lane is not None and 0 <= int(target_lane) < lanes_count:
        _, py = to_px(np.array(0.0), np.array(int(target_lane) * lane_width))
        for s0 in starts:
            px0, _ = to_px(np.array(s0 - x_ego + DASH_PERIOD / 2), np.array(0.0))
            px1, _ = to_px(np.array(s0 - x_ego + DASH_PERIOD / 2 + 2 * DASH_LENGTH), np.array(0.0))
            draw.line([(float(px0), float(py)), (float(px1), float(py))], fill=TARGET_COLOR, width=line_px)

    # Guiding path, under the vehicles.
    if path_xy is not None:
        if isinstance(path_xy, np.ndarray):  # points [K, 2]
            if path_xy.ndim != 2 or path_xy.shape[1] != 2:
                raise ValueError(f"path_xy as an array must be points [K, 2]; got shape {path_xy.shape}")
            px_path, py_path = path_xy[:, 0].astype(np.float64), path_xy[:, 1].astype(np.float64)
        else:  # a pair (xs, ys)
            px_path, py_path = (np.asarray(a, dtype=np.float64).ravel() for a in path_xy)
        if px_path.shape != py_path.shape or px_path.size < 2:
            raise ValueError("path_xy must be points [K, 2] or a pair (xs, ys) of equal length >= 2")
        dx_path = wrap_gap_array(px_path[0] - x_ego, road_length) + (px_path - px_path[0])
        u, v = to_px(dx_path, py_path)
        draw.line(list(zip(u.tolist(), v.tolist())), fill=PATH_COLOR, width=2 * line_px, joint="curve")

    # Vehicles: oriented rectangles.
    dx = wrap_gap_array(x - x_ego, road_length)
    dx[ego_index] = 0.0
    margin = VEHICLE_LENGTH
    visible = active & (dx >= w0 - margin) & (dx <= w1 + margin)
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=np.float64) * [VEHICLE_LENGTH / 2, VEHICLE_WIDTH / 2]
    order = [i for i in np.flatnonzero(visible) if i != ego_index] + [ego_index]
    for i in order:
        c, s = np.cos(heading[i]), np.sin(heading[i])
        cx = dx[i] + half[:, 0] * c - half[:, 1] * s
        cy = y[i] + half[:, 0] * s + half[:, 1] * c
        u, v = to_px(cx, cy)
        color = EGO_COLOR if i == ego_index else SV_COLOR
        draw.polygon(list(zip(u.tolist(), v.tolist())), fill=color, outline=OUTLINE_COLOR, width=supersample)

    if supersample > 1:
        img = img.resize(out_size, Image.Resampling.LANCZOS)
        draw = ImageDraw.Draw(img)
    # Text at the output size so that it stays crisp: caption, clock and speed top left, the key
    # bottom left.
    font = _font(max(10, out_size[1] // 10))
    parts = [caption] if caption else []
    if clock is not None:
        parts.append(f"t = {float(clock):5.1f} s")
    if speed is not None:
        parts.append(f"{float(speed):5.1f} m/s")
    if parts:
        text = "   ".join(parts)
        box = draw.textbbox((4, 2), text, font=font)
        draw.rectangle([box[0] - 2, box[1] - 1, box[2] + 2, box[3] + 1], fill=OFFROAD_COLOR)
        draw.text((4, 2), text, fill=TEXT_COLOR, font=font)
    if legend:
        _draw_legend(draw, font, out_size)
    return np.asarray(img, dtype=np.uint8)


def _draw_legend(draw: ImageDraw.ImageDraw, font: ImageFont.ImageFont, size: tuple[int, int]) -> None:
    """The key of :func:`render_frame`'s colours along the bottom edge."""
    h = draw.textbbox((0, 0), "Ag", font=font)[3]
    y = size[1] - h - 3
    x = 4
    for label, color, kind in (("ego", EGO_COLOR, "box"), ("SV", SV_COLOR, "box"),
                               ("guiding path", PATH_COLOR, "line"), ("target lane", TARGET_COLOR, "line")):
        if kind == "box":
            draw.rectangle([x, y + 2, x + 14, y + h - 1], fill=color, outline=OUTLINE_COLOR)
        else:
            draw.line([(x, y + h // 2 + 1), (x + 14, y + h // 2 + 1)], fill=color, width=3)
        x += 18
        box = draw.textbbox((x, y), label, font=font)
        draw.rectangle([box[0] - 1, box[1], box[2] + 1, box[3]], fill=OFFROAD_COLOR)
        draw.text((x, y), label, fill=TEXT_COLOR, font=font)
        x = box[2] + 12


def check_video_writer(path: str | os.PathLike) -> None:
    """ValueError (one line) when ``path`` cannot be written: not .gif/.mp4, or MP4 without imageio-ffmpeg."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"video path must end in .gif or .mp4; got {path.name!r}")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise ValueError(f"writing {path} (MP4) needs the package imageio-ffmpeg (pip install imageio-ffmpeg); "
                         f"or give a .gif path")


def write_video(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: float = 15.0) -> Path:
    """Write RGB uint8 frames ``[H, W, 3]`` as a GIF (Pillow) or MP4 (imageio-ffmpeg), atomically.

    The format follows the suffix (``.gif`` or ``.mp4``). GIF stores frame durations in 1/100 s,
    so ``fps`` is rounded to that; Pillow merges identical consecutive frames (the playback time is
    kept). MP4 needs the optional package ``imageio-ffmpeg``.
    """
    path = Path(path)
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("write_video needs at least one frame")
    shape = frames[0].shape
    for k, f in enumerate(frames):
        if f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3 or f.shape != shape:
            raise ValueError(
                f"frame {k}: expected uint8 [H, W, 3] like frame 0 {shape}; got {f.dtype} {f.shape}"
            )
    if not fps > 0:
        raise ValueError(f"fps must be > 0; got {fps!r}")
    check_video_writer(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        images = [Image.fromarray(f) for f in frames]
        duration = max(10, int(round(1000.0 / fps / 10.0)) * 10)  # ms, GIF resolution 10 ms
        return atomic_write(
            path,
            lambda fh: images[0].save(
                fh, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0
            ),
        )
    if suffix == ".mp4":
        import imageio.v2 as imageio

        with atomic_path(path, suffix=".mp4") as tmp:  # imageio picks the format from the name
            with imageio.get_writer(str(tmp), fps=fps, codec="libx264", macro_block_size=1) as writer:
                for f in frames:
                    writer.append_data(f)
        return path
    raise ValueError(f"video path must end in .gif or .mp4; got {path.name!r}")
