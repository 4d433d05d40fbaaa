"""A hand-written HighD-format recording with known positions (three vehicles, both directions).

Lane markings (image y, metres, y down):
  upper 8.00 ; 11.50 ; 15.25 ; 19.00  -> direction 1 lanes (ours, leftmost first):
        lane 0 = 15.25..19.00 (centre 17.125, HighD laneId 4), lane 1 = 11.50..15.25 (13.375, id 3),
        lane 2 = 8.00..11.50 (9.75, id 2)
  lower 21.00 ; 24.75 ; 28.50         -> direction 2 lanes: lane 0 = 21.00..24.75 (22.875, id 6),
        lane 1 = 24.75..28.50 (26.625, id 7)

Vehicles (x, y = box upper-left corner; 25 Hz):
  id 1, dir 2, car 4.0 x 2.0, frames 1-4: x 10, 11, 12, 13 (xVelocity +25), y 22.375 + 0.02 k
        (yVelocity +0.5, i.e. drifting right), xAcceleration 0.3          -> laneId 6
  id 2, dir 1, truck 16.0 x 2.5, frames 2-5: x 300, 299.2, 298.4, 297.6 (xVelocity -20),
        y 12.125 - 0.016 k (yVelocity -0.4: up = right for direction 1), xAcceleration 0.5 -> laneId 3
  id 3, dir 1, car 5.0 x 2.0, frames 1-3: x 100, 98.8, 97.6 (xVelocity -30), y 16.125 -> laneId 4
The largest x + width is 300 + 16 = 316 (id 2, frame 2): direction 1 is mirrored about x = 316.
"""

from __future__ import annotations

from pathlib import Path

from hpamoec.data.highd_read import NEIGHBOUR_COLUMNS

RECORDING_META = (
    "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,totalDrivenDistance,"
    "totalDrivenTime,numVehicles,numCars,numTrucks,upperLaneMarkings,lowerLaneMarkings\n"
    "1,25,2,33.33,09.2017,Tue,08:38,0.20,10.00,0.44,3,2,1,8.00;11.50;15.25;19.00,21.00;24.75;28.50\n"
)

TRACKS_META = (
    "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,traveledDistance,"
    "minXVelocity,maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,numLaneChanges\n"
    "1,4.00,2.00,1,4,4,Car,2,3.00,25.00,25.00,25.00,-1,-1,-1,0\n"
    "2,16.00,2.50,2,5,4,Truck,1,2.40,20.00,20.00,20.00,-1,-1,-1,1\n"
    "3,5.00,2.00,1,3,3,Car,1,2.40,30.00,30.00,30.00,-1,-1,-1,0\n"
)

_HEADER = (
    "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,frontSightDistance,"
    "backSightDistance,dhw,thw,ttc,precedingXVelocity," + ",".join(NEIGHBOUR_COLUMNS) + ",laneId\n"
)


def _row(frame, vid, x, y, w, h, vx, vy, ax, lane):
    return f"{frame},{vid},{x:.3f},{y:.3f},{w:.2f},{h:.2f},{vx:.2f},{vy:.2f},{ax:.2f},0.00,0,0,0,0,0,0," + \
        ",".join("0" for _ in NEIGHBOUR_COLUMNS) + f",{lane}\n"


def hand_tracks() -> str:
    rows = []
    for k in range(4):
        rows.append(_row(1 + k, 1, 10.0 + k, 22.375 + 0.02 * k, 4.0, 2.0, 25.0, 0.5, 0.3, 6))
    for k in range(4):
        rows.append(_row(2 + k, 2, 300.0 - 0.8 * k, 12.125 - 0.016 * k, 16.0, 2.5, -20.0, -0.4, 0.5, 3))
    for k in range(3):
        rows.append(_row(1 + k, 3, 100.0 - 1.2 * k, 16.125, 5.0, 2.0, -30.0, 0.0, 0.0, 4))
    return _HEADER + "".join(rows)


def write_hand_recording(root: Path, rid: int = 1, tracks: str | None = None, tracks_meta: str | None = None,
                         recording_meta: str | None = None) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / f"{rid:02d}_recordingMeta.csv").write_text(
        recording_meta if recording_meta is not None else RECORDING_META.replace("\n1,25", f"\n{rid},25", 1))
    (root / f"{rid:02d}_tracksMeta.csv").write_text(tracks_meta if tracks_meta is not None else TRACKS_META)
    (root / f"{rid:02d}_tracks.csv").write_text(tracks if tracks is not None else hand_tracks())
    return root
