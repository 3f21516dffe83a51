#!/usr/bin/env python3
"""The converter peer: a KITTI sequence into a ROS 2 MCAP log the way kitti2mcap does it, with
`mcap-ros2-support`'s writer (PointCloud2 + TF + PoseStamped per scan, zstd chunks).

    py_convert.py SEQ_DIR OUT.mcap

Same topics, frames and stamps as `scanmap convert`, so the two are compared doing the same
job: read each `.bin` with numpy, pose it with poses.txt and calib.txt's `Tr`, hand dicts to
the writer. Used by `tools/bench`.
"""

import sys
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer

SCHEMAS = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "ros2-schemas"
WORLD_FROM_CAM0 = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)


def msgdef(name):
    return (SCHEMAS / f"{name.replace('/', '__')}.ros2msg").read_text()


def rows(path):
    return [np.array([float(v) for v in line.split()]) for line in open(path) if line.strip()]


def homogeneous(row):
    m = np.eye(4)
    m[:3, :4] = row.reshape(3, 4)
    return m


def quaternion(r):
    """xyzw of a rotation matrix."""
    w = np.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return x, y, z, w


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def transform(parent, child, m, ns):
    x, y, z, w = quaternion(m[:3, :3])
    return {
        "header": {"stamp": stamp(ns), "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": m[0, 3], "y": m[1, 3], "z": m[2, 3]},
            "rotation": {"x": x, "y": y, "z": z, "w": w},
        },
    }


def main():
    seq, out = Path(sys.argv[1]), sys.argv[2]
    calib = {line.split(":")[0]: line.split(":")[1] for line in open(seq / "calib.txt") if ":" in line}
    tr = homogeneous(np.array([float(v) for v in calib["Tr"].split()]))
    poses = rows(seq / "poses.txt")
    times = [float(line) for line in open(seq / "times.txt") if line.strip()]
    fields = [
        {"name": n, "offset": 4 * i, "datatype": 7, "count": 1} for i, n in enumerate(["x", "y", "z", "intensity"])
    ]
    with open(out, "wb") as f:
        writer = Writer(f)
        cloud_schema = writer.register_msgdef("sensor_msgs/msg/PointCloud2", msgdef("sensor_msgs/msg/PointCloud2"))
        tf_schema = writer.register_msgdef("tf2_msgs/msg/TFMessage", msgdef("tf2_msgs/msg/TFMessage"))
        pose_schema = writer.register_msgdef("geometry_msgs/msg/PoseStamped", msgdef("geometry_msgs/msg/PoseStamped"))
        static = {"transforms": [transform("velodyne", "camera_0", np.linalg.inv(tr), 0)]}
        writer.write_message("/tf_static", tf_schema, static, log_time=0, publish_time=0)
        for i, scan in enumerate(sorted((seq / "velodyne").glob("*.bin"))):
            frame = int(scan.stem)
            ns = int(round(times[frame] * 1e9))
            data = np.fromfile(scan, dtype=np.float32)
            n = len(data) // 4
            world_from_lidar = WORLD_FROM_CAM0 @ homogeneous(poses[frame]) @ tr
            cloud = {
                "header": {"stamp": stamp(ns), "frame_id": "velodyne"},
                "height": 1,
                "width": n,
                "fields": fields,
                "is_bigendian": False,
                "point_step": 16,
                "row_step": 16 * n,
                "data": data.tobytes(),
                "is_dense": True,
            }
            tf = transform("world", "velodyne", world_from_lidar, ns)
            x, y, z, w = quaternion(world_from_lidar[:3, :3])
            pose = {
                "header": {"stamp": stamp(ns), "frame_id": "world"},
                "pose": {
                    "position": {"x": world_from_lidar[0, 3], "y": world_from_lidar[1, 3], "z": world_from_lidar[2, 3]},
                    "orientation": {"x": x, "y": y, "z": z, "w": w},
                },
            }
            writer.write_message("/tf", tf_schema, {"transforms": [tf]}, log_time=ns, publish_time=ns, sequence=i)
            writer.write_message("/kitti/pose", pose_schema, pose, log_time=ns, publish_time=ns, sequence=i)
            writer.write_message("/kitti/velodyne_points", cloud_schema, cloud, log_time=ns, publish_time=ns, sequence=i)
        writer.finish()


if __name__ == "__main__":
    main()
