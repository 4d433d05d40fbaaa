"""Corruptions of a small HighD-format recording and the plausibility invariants of what the reader accepts.

Used by test_highd_fuzz.py (hypothesis) and runnable as the issue-13 experiment::

    python tests/data/_highd_fuzz.py --n 800 --seed 0      # random corruptions of a simulator recording

which prints how many corruptions gave a clean HighDFormatError, another exception (a traceback),
an accepted recording, and an accepted recording that breaks the invariants (implausible).

A recording is kept as text tables ``{kind: (header, rows)}`` (every cell a string, as in the file);
a mutation edits cells, rows or columns; :func:`outcome` writes the tables and reads them back.
"""

from __future__ import annotations

import csv
import io
import math
import random
import sys
from pathlib import Path

import numpy as np

from hpamoec.data import highd_read as H
from hpamoec.data.highd import load_recording
from hpamoec.data.highd_read import HighDFormatError, recording_paths
from hpamoec.data.writer import RoadLayout, RoadTracks, write_recording

KINDS = ("recordingMeta", "tracksMeta", "tracks")
# cell values a corruption writes: huge, negative, zero, NaN, inf, text, fractions, booleans, overflow
NASTY = ("1e9", "-1e9", "1e12", "1e19", "-1e19", "1e308", "-1", "0", "-0.0", "nan", "NaN", "", "inf", "-inf",
         "abc", "1.5", "True", "2", "99999999999999999999999", " ", "1;2", "0x10")
SHIFTS = (1, 25, 10**4, 10**9, 10**12, -10**9)


# ------------------------------------------------------------------------------------------
# The base recording and its text tables
# ------------------------------------------------------------------------------------------


def small_tracks(frames: int = 30) -> RoadTracks:
    """Six vehicles (both directions, a truck, a lane change) over ``frames`` frames at 25 Hz."""
    rows = []
    specs = [(1, 2, 1, 10.0, 30.0, 0.0), (2, 2, 5, 40.0, 24.0, 3.75), (3, 2, 1, 70.0, 20.0, 7.5),
             (4, 1, 1, 12.0, 28.0, 0.0), (5, 1, 3, 30.0, 22.0, 7.5), (6, 1, 1, 60.0, 35.0, 3.75)]
    for vid, d, f0, x0, v, y0 in specs:
        f = np.arange(f0, f0 + frames)
        t = (f - f0) / 25.0
        y = y0 + (-0.5 * t if vid == 2 else 0.0 * t)
        rows.append(dict(frame=f, id=np.full(frames, vid), direction=np.full(frames, d), x=x0 + v * t, y=y,
                         vx=np.full(frames, v), vy=np.full(frames, -0.5 if vid == 2 else 0.0),
                         ax=np.full(frames, 0.2), ay=np.zeros(frames),
                         length=np.full(frames, 15.0 if vid == 3 else 4.5), width=np.full(frames, 2.5 if vid == 3 else 1.9)))
    cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
    return RoadTracks(**cat, vehicle_class={3: "Truck"})


def write_base(root: Path, synth_seconds: float | None = None) -> Path:
    """Recording 1 in ``root``: :func:`small_tracks`, or ``synth_seconds`` of simulator traffic."""
    if synth_seconds is None:
        write_recording(root, 1, small_tracks(), RoadLayout(), speed_limit=33.33)
    else:
        from hpamoec.data.synth import synthesise

        synthesise(root, seconds=synth_seconds, warmup=5.0, seed=0)
    return root


def read_tables(root: Path, rid: int = 1) -> dict[str, tuple[list[str], list[list[str]]]]:
    out = {}
    for kind, path in recording_paths(root, rid).items():
        rows = list(csv.reader(io.StringIO(path.read_text())))
        out[kind] = (rows[0], rows[1:])
    return out


def write_tables(root: Path, tables, rid: int = 1) -> None:
    root.mkdir(parents=True, exist_ok=True)
    for kind, path in recording_paths(root, rid).items():
        header, rows = tables[kind]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)
        path.write_text(buf.getvalue())


def copy_tables(tables):
    return {k: (list(h), [list(r) for r in rows]) for k, (h, rows) in tables.items()}


# ------------------------------------------------------------------------------------------
# Mutations: each takes the tables and parameters (ints pick rows / columns modulo their count)
# ------------------------------------------------------------------------------------------


def set_cell(t, kind: str, row: int, col: int, value: str) -> str:
    header, rows = t[kind]
    if rows:
        rows[row % len(rows)][col % len(header)] = value
    return f"{kind}[{row % max(len(rows), 1)}, {header[col % len(header)]}] = {value!r}"


def set_column(t, kind: str, col: int, value: str) -> str:
    header, rows = t[kind]
    for r in rows:
        r[col % len(header)] = value
    return f"{kind}[:, {header[col % len(header)]}] = {value!r}"


def scale_column(t, kind: str, col: int, factor: float) -> str:
    header, rows = t[kind]
    c = col % len(header)
    for r in rows:
        try:
            r[c] = repr(float(r[c]) * factor)
        except ValueError:
            pass
    return f"{kind}[:, {header[c]}] *= {factor}"


def drop_rows(t, kind: str, row: int, n: int) -> str:
    header, rows = t[kind]
    if rows:
        i = row % len(rows)
        del rows[i:i + n]
    return f"drop {n} row(s) of {kind} at {row}"


def duplicate_row(t, kind: str, row: int) -> str:
    header, rows = t[kind]
    if rows:
        i = row % len(rows)
        rows.insert(i, list(rows[i]))
    return f"duplicate row {row} of {kind}"


def drop_column(t, kind: str, col: int) -> str:
    header, rows = t[kind]
    c = col % len(header)
    name = header.pop(c)
    for r in rows:
        if c < len(r):
            r.pop(c)
    return f"drop column {kind}.{name}"


def _ids_of_meta(t) -> list[str]:
    header, rows = t["tracksMeta"]
    return [r[header.index("id")] for r in rows] if "id" in header else []


def swap_directions(t, vehicle: int | None) -> str:
    """Swap drivingDirection 1 <-> 2 of every vehicle (``vehicle`` None) or of one."""
    header, rows = t["tracksMeta"]
    if "drivingDirection" not in header or not rows:
        return "swap directions (no column)"
    c = header.index("drivingDirection")
    for k, r in enumerate(rows):
        if vehicle is None or k == vehicle % len(rows):
            r[c] = {"1": "2", "2": "1"}.get(r[c], r[c])
    return f"swap drivingDirection of {'every vehicle' if vehicle is None else f'vehicle row {vehicle}'}"


def shift_frames(t, vehicle: int, by: int) -> str:
    """Shift one vehicle's frames by ``by`` in tracks and tracksMeta (consistently)."""
    ids = _ids_of_meta(t)
    if not ids:
        return "shift frames (no ids)"
    vid = ids[vehicle % len(ids)]
    mh, mrows = t["tracksMeta"]
    for r in mrows:
        if r[mh.index("id")] == vid:
            for col in ("initialFrame", "finalFrame"):
                if col in mh:
                    r[mh.index(col)] = str(_int(r[mh.index(col)]) + by)
    th, trows = t["tracks"]
    if "id" in th and "frame" in th:
        for r in trows:
            if r[th.index("id")] == vid:
                r[th.index("frame")] = str(_int(r[th.index("frame")]) + by)
    return f"shift frames of id {vid} by {by}"


def _int(text: str) -> int:
    try:
        return int(float(text))
    except (ValueError, OverflowError):
        return 0


MUTATIONS = {
    "set_cell": set_cell, "set_column": set_column, "scale_column": scale_column, "drop_rows": drop_rows,
    "duplicate_row": duplicate_row, "drop_column": drop_column, "swap_directions": swap_directions,
    "shift_frames": shift_frames,
}


def random_mutation(rng: random.Random) -> tuple[str, tuple]:
    """One mutation with random parameters (the experiment's generator)."""
    kind = rng.choice(KINDS)
    name = rng.choice(list(MUTATIONS))
    big = rng.randrange(10**6)
    value = rng.choice(NASTY) if rng.random() < 0.7 else repr(rng.uniform(-1e3, 1e3))
    args = {
        "set_cell": (kind, big, big // 7, value),
        "set_column": (kind, big, value),
        "scale_column": (kind, big, rng.choice((-1.0, 0.0, 1e3, 1e9, 1e-9, 3.6))),
        "drop_rows": (kind, big, rng.choice((1, 2, 10, 10**6))),
        "duplicate_row": (kind, big),
        "drop_column": (kind, big),
        "swap_directions": (None if rng.random() < 0.5 else big,),
        "shift_frames": (big, rng.choice(SHIFTS)),
    }[name]
    return name, args


# ------------------------------------------------------------------------------------------
# What the reader returns, and whether it is plausible
# ------------------------------------------------------------------------------------------


def implausible(rec, rows: int) -> str | None:
    """The first plausibility invariant an accepted recording breaks (None = plausible).

    The ranges are the reader's documented constants (docs/highd.md, "Plausibility"), checked on the
    converted recording (road frame), not on the files; ``rows`` = data rows of tracks.csv.
    """
    lo, hi = H.FRAME_RATE_RANGE
    if not lo <= rec.frame_rate <= hi:
        return f"frame rate {rec.frame_rate}"
    if rec.speed_limit is not None and not H.SPEED_LIMIT_RANGE[0] <= rec.speed_limit <= H.SPEED_LIMIT_RANGE[1]:
        return f"speed limit {rec.speed_limit}"
    if not 0 < rec.x_extent <= H.SECTION_LENGTH_MAX:
        return f"x_extent {rec.x_extent}"
    samples = 0
    for d, s in rec.scenes.items():
        if s.num_steps > H.DURATION_MAX * s.frequency + 2:
            return f"direction {d}: {s.num_steps} steps"
        if s.lanes_count > H.LANES_MAX or np.any(s.lane_widths < H.LANE_WIDTH_RANGE[0]) \
                or np.any(s.lane_widths > H.LANE_WIDTH_RANGE[1]):
            return f"direction {d}: lane widths {s.lane_widths}"
        if s.num_vehicles and (s.ids[0] < 1 or s.ids[-1] > H.ID_MAX or np.any(np.diff(s.ids) <= 0)):
            return f"direction {d}: ids {s.ids[:3]}.."
        for name, (a, b) in (("length", H.LENGTH_RANGE), ("width", H.WIDTH_RANGE)):
            v = getattr(s, name)
            if np.any(v < a) or np.any(v > b):
                return f"direction {d}: {name} {v.min()}..{v.max()}"
        if not set(s.vehicle_class) <= set(H.VEHICLE_CLASSES):
            return f"direction {d}: classes {set(s.vehicle_class)}"
        if s.x.size:
            if s.vx.min() < -H.REVERSE_SPEED_MAX - 1e-9:
                return f"direction {d}: drives backwards (vx {s.vx.min()})"
            if np.hypot(s.vx, s.vy).max() > H.SPEED_MAX + 1e-9:
                return f"direction {d}: speed {np.hypot(s.vx, s.vy).max()}"
            if max(np.abs(s.ax).max(), np.abs(s.ay).max()) > H.ACCELERATION_MAX + 1e-9:
                return f"direction {d}: acceleration"
            if np.abs(s.x).max() > 2 * H.SECTION_LENGTH_MAX:
                return f"direction {d}: x {s.x.min()}..{s.x.max()}"
            outer = H.OFF_CARRIAGEWAY_MAX + 1e-6
            if s.y.min() < s.lane_boundaries[0] - outer or s.y.max() > s.lane_boundaries[-1] + outer:
                return f"direction {d}: y {s.y.min()}..{s.y.max()} outside the carriageway"
            # positions move as the velocities say (resampled: a grid step spans frameRate/frequency frames)
            same = np.ones(s.x.size - 1, dtype=bool)
            ends = s.offset + s.num_samples - 1  # a vehicle's last sample: no pair with the next vehicle's
            same[ends[(ends >= 0) & (ends < same.size)]] = False
            tol = H.MOTION_MISMATCH_MAX * (rec.frame_rate / s.frequency + 2)
            for pos, vel in (("x", "vx"), ("y", "vy")):
                p, v = getattr(s, pos), getattr(s, vel)
                miss = np.abs(np.diff(p) - 0.5 * (v[1:] + v[:-1]) / s.frequency)[same[: p.size - 1]]
                if miss.size and miss.max() > tol:
                    return f"direction {d}: {pos} moves {miss.max()} m away from its velocity per step"
        span = (s.final_frame - s.initial_frame) / rec.frame_rate * s.frequency + 1
        if np.any(s.num_samples > span + 1e-6):
            return f"direction {d}: more samples than the track's frames span"
        samples += int(s.num_samples.sum())
    if samples > rows * max(1.0, rec.frequency / rec.frame_rate) + 2 * rows:
        return f"{samples} samples from {rows} rows"
    return None


def outcome(root: Path, tables, rid: int = 1) -> tuple[str, str]:
    """Write ``tables`` to ``root`` and read them: ('clean' | 'accepted' | 'implausible' | 'traceback', detail).

    'clean' also requires the message to be one line naming one of the recording's files.
    """
    write_tables(root, tables, rid)
    names = [p.name for p in recording_paths(root, rid).values()]
    try:
        rec = load_recording(root, rid)
    except HighDFormatError as exc:
        msg = str(exc)
        if "\n" in msg or not any(n in msg for n in names):
            return "traceback", f"badly formed message: {msg!r}"
        return "clean", msg
    except Exception as exc:  # noqa: BLE001 -- that is what is counted
        return "traceback", f"{type(exc).__name__}: {exc}"
    rows = len(tables["tracks"][1])
    why = implausible(rec, rows)
    return ("implausible", why) if why else ("accepted", "")


def experiment(n: int, seed: int, work: Path, synth_seconds: float = 10.0) -> dict[str, int]:
    """The issue-13 experiment: ``n`` random corruptions (1-3 mutations each) of a simulator recording."""
    base = read_tables(write_base(work / "base", synth_seconds))
    rng = random.Random(seed)
    counts = {"clean": 0, "traceback": 0, "accepted": 0, "implausible": 0}
    examples: dict[str, list[str]] = {"traceback": [], "implausible": []}
    for i in range(n):
        t = copy_tables(base)
        done = [MUTATIONS[name](t, *args) for name, args in
                (random_mutation(rng) for _ in range(rng.choice((1, 1, 2, 3))))]
        kind, detail = outcome(work / "case", t)
        counts[kind] += 1
        if kind in examples and len(examples[kind]) < 5:
            examples[kind].append(f"{'; '.join(done)} -> {detail}")
    for kind, ex in examples.items():
        for e in ex:
            print(f"{kind}: {e}")
    return counts


if __name__ == "__main__":
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=800)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds of the base recording")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        c = experiment(a.n, a.seed, Path(d), a.seconds)
    accepted = c["accepted"] + c["implausible"]
    print(f"{a.n} corruptions: {c['clean']} clean errors, {c['traceback']} tracebacks, {accepted} accepted, "
          f"{c['implausible']} of them implausible")
    sys.exit(1 if c["traceback"] or c["implausible"] else 0)
