"""Writes a KITTI odometry sequence (argv[1], e.g. from `scanmap synth`) again as a KITTI raw
drive, argv[2]/2011_09_26/2011_09_26_drive_0001_sync, with the layout of the KITTI raw data
set: velodyne_points/data/NNNNNNNNNN.bin and timestamps.txt, oxts/data/NNNNNNNNNN.txt and
timestamps.txt, and calib_imu_to_velo.txt in the date folder.

The OXTS records hold the sequence's true Velodyne poses: each IMU pose (the Velodyne's pose
times a fixed IMU → Velodyne calibration) as latitude, longitude and altitude by the inverse of
the devkit's Mercator projection, and roll, pitch and yaw. Times start at 13:02:25.964389445
and follow times.txt to the nanosecond. Prints the drive's folder."""
import math
import shutil
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

EARTH_RADIUS = 6378137.0
LAT0, LON0, ALT0 = 49.011212804408, 8.4228850417969, 112.83492279053
START_NS = int(datetime(2011, 9, 26, 13, 2, 25, tzinfo=timezone.utc).timestamp()) * 10**9 + 964389445
# The IMU in the Velodyne's frame: behind, to the side and below it, slightly turned.
VELO_FROM_IMU_R = np.array([[0.9999976, 0.0007553, -0.0020358],
                            [-0.0007854, 0.9998898, -0.0148230],
                            [0.0020244, 0.0148245, 0.9998881]])
VELO_FROM_IMU_T = np.array([-0.8086759, 0.3195559, -0.7997231])


def rows(path):
    return [[float(v) for v in line.split()] for line in open(path) if line.strip()]


def main():
    seq, out = Path(sys.argv[1]), Path(sys.argv[2])
    date = out / "2011_09_26"
    drive = date / "2011_09_26_drive_0001_sync"
    shutil.rmtree(out, ignore_errors=True)
    (drive / "velodyne_points/data").mkdir(parents=True)
    (drive / "oxts/data").mkdir(parents=True)

    # The sequence's true poses: world_from_velo = world_from_cam0 · P · cam0_from_velo.
    calib = {l.split(":")[0]: [float(v) for v in l.split(":")[1].split()]
             for l in open(seq / "calib.txt") if ":" in l}
    cam0_from_velo = np.vstack([np.array(calib["Tr"]).reshape(3, 4), [0, 0, 0, 1]])
    world_from_cam0 = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]])
    poses_file = next(p for p in [seq / "poses.txt", seq.parent.parent / "poses" / f"{seq.name}.txt"]
                      if p.is_file())
    poses = [np.vstack([np.array(r).reshape(3, 4), [0, 0, 0, 1]]) for r in rows(poses_file)]
    times = [float(line) for line in open(seq / "times.txt") if line.strip()]
    velo_from_imu = np.eye(4)
    velo_from_imu[:3, :3] = VELO_FROM_IMU_R
    velo_from_imu[:3, 3] = VELO_FROM_IMU_T

    scale = math.cos(math.radians(LAT0))
    mx0 = scale * math.radians(LON0) * EARTH_RADIUS
    my0 = scale * EARTH_RADIUS * math.log(math.tan(math.radians(90 + LAT0) / 2))
    scans = sorted((seq / "velodyne").glob("*.bin"))
    first = None
    stamps = []
    for k, scan in enumerate(scans):
        frame = int(scan.stem)
        shutil.copy(scan, drive / "velodyne_points/data" / f"{k:010d}.bin")
        world_from_imu = world_from_cam0 @ poses[frame] @ cam0_from_velo @ velo_from_imu
        t = world_from_imu[:3, 3]
        if first is None:
            first = t.copy()
        x, y, z = t - first
        lon = math.degrees((mx0 + x) / (scale * EARTH_RADIUS))
        lat = math.degrees(2 * math.atan(math.exp((my0 + y) / (scale * EARTH_RADIUS)))) - 90
        R = world_from_imu[:3, :3]
        yaw = math.atan2(R[1, 0], R[0, 0])
        pitch = math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2]))
        roll = math.atan2(R[2, 1], R[2, 2])
        # lat lon alt roll pitch yaw, vn ve vf vl vu, ax ay az, af al au, wx wy wz, wf wl wu,
        # pos_accuracy vel_accuracy, then navstat numsats posmode velmode orimode.
        values = [lat, lon, ALT0 + z, roll, pitch, yaw,
                  -7.47, -9.24, 11.88, 0.06, -0.11,
                  0.14, -0.41, 9.79,
                  -0.094 + 0.01 * k, -0.46, 9.81,
                  -0.0135, 0.0076, -0.0036,
                  -0.0129, 0.0078, -0.0042 * (k + 1),
                  0.644 + 0.01 * k, 0.173]
        flags = [4, 10, 4, 4, 0]
        line = " ".join(repr(float(v)) for v in values) + " " + " ".join(str(f) for f in flags)
        assert len(line.split()) == 30
        (drive / "oxts/data" / f"{k:010d}.txt").write_text(line + "\n")
        stamps.append(START_NS + round((times[frame] - times[int(scans[0].stem)]) * 1e9))

    def stamp_text(ns):
        when = datetime.fromtimestamp(ns // 10**9, tz=timezone.utc)
        return when.strftime("%Y-%m-%d %H:%M:%S") + f".{ns % 10**9:09d}"

    (drive / "velodyne_points/timestamps.txt").write_text("".join(stamp_text(ns) + "\n" for ns in stamps))
    # The OXTS a few ms off the scans, as in the real drives.
    (drive / "oxts/timestamps.txt").write_text(
        "".join(stamp_text(ns - 3_217_911) + "\n" for ns in stamps))
    (date / "calib_imu_to_velo.txt").write_text(
        "calib_time: 25-May-2012 16:47:16\n"
        "R: " + " ".join(repr(float(v)) for v in VELO_FROM_IMU_R.flatten()) + "\n"
        "T: " + " ".join(repr(float(v)) for v in VELO_FROM_IMU_T) + "\n")
    print(drive)


main()
