"""Compares a log `scanmap convert` wrote from a KITTI raw drive (argv[1]) with the drive
(argv[2]) as pykitti reads it: the Velodyne poses pykitti computes from the OXTS records and
the calibration (T_w_velo = T_w_imu · inv(T_velo_imu)) against the log's /tf, the stamps
against timestamps.txt, the GPS fixes and IMU messages against the records, and the clouds'
bytes against the .bin files. Every message is decoded with mcap-ros2-support. Prints JSON."""
import importlib.util
import json
import sys
import zlib
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

# pykitti's __init__ imports OpenCV for its tracking module; its utils need only numpy.
where = Path(importlib.util.find_spec("pykitti").submodule_search_locations[0]) / "utils.py"
spec = importlib.util.spec_from_file_location("pykitti_utils", where)
utils = importlib.util.module_from_spec(spec)
spec.loader.exec_module(utils)

log, drive = sys.argv[1], Path(sys.argv[2])
oxts = utils.load_oxts_packets_and_poses(sorted((drive / "oxts/data").glob("*.txt")))
calib = utils.read_calib_file(drive.parent / "calib_imu_to_velo.txt")
T_velo_imu = utils.transform_from_rot_trans(calib["R"], calib["T"])
T_w_velo = [o.T_w_imu @ np.linalg.inv(T_velo_imu) for o in oxts]
scans = sorted((drive / "velodyne_points/data").glob("*.bin"))


def ns(line):
    whole, fraction = line.strip().split(".")
    from datetime import datetime, timezone
    t = datetime.strptime(whole, "%Y-%m-%d %H:%M:%S").replace(tzinfo=timezone.utc)
    return int(t.timestamp()) * 10**9 + int(fraction.ljust(9, "0"))


scan_ns = [ns(l) for l in open(drive / "velodyne_points/timestamps.txt") if l.strip()]
oxts_ns = [ns(l) for l in open(drive / "oxts/timestamps.txt") if l.strip()]


def matrix(t):
    q = t.rotation
    x, y, z, w = q.x, q.y, q.z, q.w
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = R
    m[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
    return m


tf, fixes, imus, clouds, decoded = [], [], [], [], 0
with open(log, "rb") as f:
    for schema, channel, message, m in make_reader(f, decoder_factories=[DecoderFactory()]) \
            .iter_decoded_messages():
        decoded += 1
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec if hasattr(m, "header") else None
        if channel.topic == "/tf":
            for t in m.transforms:
                tf.append((t.header.stamp.sec * 10**9 + t.header.stamp.nanosec,
                           t.header.frame_id, t.child_frame_id, matrix(t.transform)))
        elif channel.topic == "/kitti/oxts/gps/fix":
            fixes.append((stamp, m.latitude, m.longitude, m.altitude))
        elif channel.topic == "/kitti/oxts/imu":
            imus.append((stamp, m.linear_acceleration.x, m.angular_velocity.z))
        elif channel.topic == "/kitti/velo/pointcloud":
            clouds.append((stamp, m.header.frame_id, zlib.crc32(bytes(m.data))))

pose_error = max(np.abs(a[3] - b).max() for a, b in zip(tf, T_w_velo))
print(json.dumps({
    "decoded": decoded,
    "scans": len(scans),
    "tf": len(tf),
    "frames": sorted({(a, b) for _, a, b, _ in tf}),
    "pose_error": float(pose_error),
    "tf_stamps_exact": [t[0] for t in tf] == scan_ns,
    "cloud_stamps_exact": [c[0] for c in clouds] == scan_ns,
    "cloud_frames": sorted({c[1] for c in clouds}),
    "cloud_bytes_exact": [c[2] for c in clouds] == [zlib.crc32(p.read_bytes()) for p in scans],
    "fix_stamps_exact": [f[0] for f in fixes] == oxts_ns,
    "fixes_exact": [f[1:] for f in fixes] == [(o.packet.lat, o.packet.lon, o.packet.alt) for o in oxts],
    "imu_exact": [i[1:] for i in imus] == [(o.packet.af, o.packet.wu) for o in oxts],
}))
