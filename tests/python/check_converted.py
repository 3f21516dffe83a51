"""Decode a converted log with readers scanmap did not write (mcap + mcap-ros2-support) and
compare it with the KITTI sequence it came from.

usage: check_converted.py LOG.mcap SEQ_DIR POSES_FILE

Checks, and exits non-zero on the first failure:
- profile ros2; every message decodes with mcap_ros2's decoder;
- each cloud's point bytes are bit-identical to its .bin file, fields x, y, z, intensity;
- each /kitti/pose and /tf pose equals world_from_cam0 · P · Tr within 1e-6 m and 1e-6 rad;
- header.stamp == log_time == publish_time == times.txt value;
- /tf_static holds velodyne -> camera_0 = Tr⁻¹.
Prints a JSON summary on success.
"""

import json
import os
import sys

import numpy as np
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory

WORLD_FROM_CAM0 = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def rows_to_4x4(values):
    m = np.eye(4)
    m[:3, :4] = np.array(values, float).reshape(3, 4)
    return m


def quat_to_matrix(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if abs(n - 1) > 1e-9:
        fail(f"quaternion norm {n}")
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def check_pose(name, translation, rotation, expected):
    err_t = np.abs(np.array(translation) - expected[:3, 3]).max()
    if err_t > 1e-6:
        fail(f"{name}: translation off by {err_t} m")
    r_exp = expected[:3, :3]
    # Expected rotation as printed is only nearly orthonormal; compare to its nearest rotation.
    u, _, vt = np.linalg.svd(r_exp)
    r_exp = u @ vt
    err_r = np.abs(rotation - r_exp).max()
    if err_r > 1e-6:
        fail(f"{name}: rotation off by {err_r}")


def main():
    log_path, seq_dir, poses_path = sys.argv[1:4]
    poses = [rows_to_4x4(l.split()) for l in open(poses_path) if l.strip()]
    times = [float(l) for l in open(os.path.join(seq_dir, "times.txt")) if l.strip()]
    tr = None
    for line in open(os.path.join(seq_dir, "calib.txt")):
        if line.startswith("Tr:"):
            tr = rows_to_4x4(line.split()[1:])
    frames = sorted(int(f[:-4]) for f in os.listdir(os.path.join(seq_dir, "velodyne")) if f.endswith(".bin"))

    counts = {}
    clouds = []
    with open(log_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        if reader.get_header().profile != "ros2":
            fail("profile is not ros2")
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            if message.log_time != message.publish_time:
                fail(f"{topic}: log_time {message.log_time} != publish_time {message.publish_time}")
            if topic == "/kitti/velodyne_points":
                clouds.append((message.log_time, decoded))
            elif topic == "/kitti/pose":
                i = frames[counts[topic] - 1]
                expected = WORLD_FROM_CAM0 @ poses[i] @ tr
                p = decoded.pose.position
                check_pose(f"/kitti/pose frame {i}", [p.x, p.y, p.z], quat_to_matrix(decoded.pose.orientation), expected)
                check_stamp(topic, decoded.header.stamp, message.log_time, times[i])
                if decoded.header.frame_id != "world":
                    fail(f"pose frame_id {decoded.header.frame_id}")
            elif topic == "/tf":
                i = frames[counts[topic] - 1]
                (t,) = decoded.transforms
                if (t.header.frame_id, t.child_frame_id) != ("world", "velodyne"):
                    fail(f"/tf frames {t.header.frame_id} -> {t.child_frame_id}")
                v = t.transform.translation
                check_pose(f"/tf frame {i}", [v.x, v.y, v.z], quat_to_matrix(t.transform.rotation), WORLD_FROM_CAM0 @ poses[i] @ tr)
                check_stamp(topic, t.header.stamp, message.log_time, times[i])
            elif topic == "/tf_static":
                (t,) = decoded.transforms
                if (t.header.frame_id, t.child_frame_id) != ("velodyne", "camera_0"):
                    fail(f"/tf_static frames {t.header.frame_id} -> {t.child_frame_id}")
                v = t.transform.translation
                check_pose("/tf_static", [v.x, v.y, v.z], quat_to_matrix(t.transform.rotation), np.linalg.inv(tr))
            else:
                fail(f"unexpected topic {topic}")

    # A second, linear pass that checks every CRC (chunks, data section, summary).
    with open(log_path, "rb") as f:
        linear = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages())
    if linear != sum(counts.values()):
        fail(f"linear read found {linear} messages, indexed read {sum(counts.values())}")

    if len(clouds) != len(frames):
        fail(f"{len(clouds)} clouds for {len(frames)} scans")
    points = 0
    for (log_time, cloud), frame in zip(clouds, frames):
        raw = open(os.path.join(seq_dir, "velodyne", f"{frame:06d}.bin"), "rb").read()
        if bytes(cloud.data) != raw:
            fail(f"frame {frame}: cloud bytes differ from the .bin")
        names = [(fl.name, fl.offset, fl.datatype, fl.count) for fl in cloud.fields]
        if names != [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]:
            fail(f"frame {frame}: fields {names}")
        if (cloud.height, cloud.width, cloud.point_step) != (1, len(raw) // 16, 16):
            fail(f"frame {frame}: layout {cloud.height}x{cloud.width} step {cloud.point_step}")
        if cloud.header.frame_id != "velodyne":
            fail(f"frame {frame}: frame_id {cloud.header.frame_id}")
        check_stamp("/kitti/velodyne_points", cloud.header.stamp, log_time, times[frame])
        points += cloud.width
    print(json.dumps({"counts": counts, "points": points}))


def check_stamp(topic, stamp, log_time, seconds):
    ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    if ns != log_time:
        fail(f"{topic}: header.stamp {ns} != log_time {log_time}")
    if abs(ns - round(seconds * 1e9)) > 1:
        fail(f"{topic}: stamp {ns} ns, times.txt says {seconds} s")


if __name__ == "__main__":
    main()
