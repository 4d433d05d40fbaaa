"""``hpamoec highd ...``: HighD-format tools.

- ``hpamoec highd synth OUT_DIR [--seconds S --recordings N --seed K ...]``: write synthetic
  HighD-format recordings simulated by ``hpamoec.sim`` (NOT HighD data; see docs/highd.md).
- ``hpamoec highd info DIR [--recording ID]``: validate recordings and print a summary.
"""

from __future__ import annotations

import argparse
import json

from hpamoec.utils.config import parse_overrides


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="highd_command", metavar="SUBCOMMAND")
    p = sub.add_parser("synth", help="write synthetic HighD-format recordings from the simulator (not HighD data)",
                       description="Simulate traffic with hpamoec.sim and write it as HighD-format recordings "
                                   "(XX_recordingMeta.csv, XX_tracksMeta.csv, XX_tracks.csv). Synthetic: not HighD.")
    p.add_argument("out_dir", metavar="OUT_DIR", help="directory to write the recordings into")
    p.add_argument("--seconds", type=float, default=60.0, help="recorded seconds per recording (default 60)")
    p.add_argument("--recordings", type=int, default=1, help="number of recordings (default 1)")
    p.add_argument("--seed", type=int, default=0, help="traffic seed (default 0)")
    p.add_argument("--first-id", type=int, default=1, help="id of the first recording (default 1 -> 01_*.csv)")
    p.add_argument("--warmup", type=float, default=20.0, help="simulated seconds before recording (default 20)")
    p.add_argument("--section-length", type=float, default=420.0, help="observed window length in m (default 420)")
    p.add_argument("--frame-rate", type=float, default=25.0,
                   help="frames per second written, and the simulator's tick rate [Hz] (default 25, HighD's)")
    p.add_argument("--set", dest="sim_set", action="append", metavar="KEY=VALUE",
                   help="hpamoec.sim.SimConfig override, repeatable (e.g. --set vc_ratio=0.8)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace recordings of the same ids already in OUT_DIR (refused without it)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,  # keeps `highd --debug ACTION`'s
                   help="show tracebacks")
    p.set_defaults(_highd=_run_synth)

    p = sub.add_parser("info", help="validate HighD-format recordings and print a summary",
                       description="Read and validate HighD-format recordings and print one JSON line each.")
    p.add_argument("root", metavar="DIR", help="directory holding XX_tracks.csv, XX_tracksMeta.csv, XX_recordingMeta.csv")
    p.add_argument("--recording", type=int, action="append", help="recording id (repeatable; default: all in DIR)")
    p.add_argument("--frequency", type=float, default=15.0, help="resampling frequency in Hz (default 15)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,  # keeps `highd --debug ACTION`'s
                   help="show tracebacks")
    p.set_defaults(_highd=_run_info)
    parser.set_defaults(_highd_parser=parser)


def run(args: argparse.Namespace) -> int:
    fn = getattr(args, "_highd", None)
    if fn is None:
        args._highd_parser.print_help()
        return 0
    return fn(args)


def _run_synth(args: argparse.Namespace) -> int:
    from hpamoec.data.synth import SynthConfig, synthesise

    sim = {}
    for key, value in parse_overrides(args.sim_set).items():
        sim[key] = value
    cfg = SynthConfig(seconds=args.seconds, recordings=args.recordings, seed=args.seed, first_id=args.first_id,
                      warmup=args.warmup, section_length=args.section_length, frame_rate=args.frame_rate,
                      sim=sim or None)
    for w in synthesise(args.out_dir, cfg, overwrite=args.overwrite):
        print(f"wrote {w.paths['tracks'].parent}/{w.paths['tracks'].name[:2]}_* (synthetic, not HighD)")
    return 0


def _run_info(args: argparse.Namespace) -> int:
    from hpamoec.data.highd import load_recording
    from hpamoec.data.highd_read import list_recordings

    ids = args.recording or list_recordings(args.root)
    if not ids:
        raise ValueError(f"no HighD-format recordings (XX_tracks.csv + XX_tracksMeta.csv + XX_recordingMeta.csv) in {args.root}")
    for rid in ids:
        rec = load_recording(args.root, rid, frequency=args.frequency)
        summary = {
            "recording": rec.recording_id, "frame_rate": rec.frame_rate, "location": rec.location_id,
            "speed_limit": rec.speed_limit, "x_extent": round(rec.x_extent, 2),
            "directions": {
                str(d): {"vehicles": s.num_vehicles, "lanes": s.lanes_count,
                         "lane_widths": [round(float(v), 3) for v in s.lane_widths],
                         "mean_lane_width": round(s.lane_width, 3), "lane_changes": int(s.num_lane_changes.sum())}
                for d, s in rec.scenes.items()
            },
        }
        print(json.dumps(summary))
    return 0
