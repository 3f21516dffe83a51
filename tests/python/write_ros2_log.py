"""Write a ROS 2 MCAP log of a moving LiDAR the way other tools do, with the Python
`mcap-ros2-support` writer (or, unchunked, the `mcap` writer with its CDR encoders).

usage: write_ros2_log.py OUT.mcap [--scans N] [--rate HZ] [--start-ns NS] [--points N]
                         [--chunk-size BYTES | --unchunked] [--tf-every K | --tf-static]
                         [--pairs]

Clouds are `sensor_msgs/msg/PointCloud2` on /velodyne_points in frame `velodyne`, x y z
intensity float32. The sensor moves at constant velocity and turns at a constant rate, so
tf2's interpolation (linear translation, spherical rotation) is exact between any two
samples. `world -> velodyne` goes on /tf every K-th scan's time (and once past the last scan,
so that every cloud lies between two samples), or once on /tf_static. A chatter topic of
`std_msgs/msg/String` is written beside them, so that chunks hold mixed topics.

Every message's log time is its stamp; with `--pairs`, clouds go in pairs logged at the same
time, the second one's stamp (as a driver that publishes two sensors' clouds at once). Prints, as JSON on stdout, the true pose of each cloud:
[{"stamp_ns": …, "translation": [x, y, z], "rotation": [x, y, z, w]}, …].
"""

import argparse
import json
import math
import struct
from pathlib import Path

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer as Ros2Writer

SCHEMAS = Path(__file__).resolve().parent.parent / "fixtures" / "ros2-schemas"
STRING = "string data\n"


def pose_at(t, static):
    """(translation, quaternion xyzw) of world <- velodyne at t seconds since the start."""
    if static:
        return [3.0, -2.0, 1.8], [0.0, 0.0, math.sin(0.2), math.cos(0.2)]
    yaw = 0.3 + 0.05 * t
    return [4.0 * t, 1.0 + 0.5 * t, 1.8], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def cloud_bytes(points):
    """A ring of walls and the ground around the sensor, in its own frame."""
    out = bytearray()
    for i in range(points):
        azimuth = 2 * math.pi * i / points
        if i % 2 == 0:
            r, z = 12.0 + 3.0 * math.sin(3 * azimuth), -0.5 + (i % 7) * 0.3
        else:
            r, z = 4.0 + (i % 11), -1.8
        out += struct.pack("<ffff", r * math.cos(azimuth), r * math.sin(azimuth), z, (i % 100) / 100)
    return bytes(out)


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class Unchunked:
    """The `mcap` writer without chunks, encoding with mcap-ros2-support's encoders."""

    def __init__(self, path):
        self.file = open(path, "wb")
        self.writer = McapWriter(self.file, use_chunking=False, compression=CompressionType.NONE)
        self.writer.start(profile="ros2", library="write_ros2_log.py (mcap, unchunked)")
        self.encoders, self.channels = {}, {}

    def register_msgdef(self, name, text):
        schema_id = self.writer.register_schema(name, "ros2msg", text.encode())
        self.encoders[schema_id] = serialize_dynamic(name, text)[name]
        return schema_id

    def write_message(self, topic, schema_id, message, log_time):
        if topic not in self.channels:
            self.channels[topic] = self.writer.register_channel(topic, "cdr", schema_id)
        data = self.encoders[schema_id](message)
        self.writer.add_message(self.channels[topic], log_time, data, log_time)

    def finish(self):
        self.writer.finish()
        self.file.close()


def main():
    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("--scans", type=int, default=30)
    p.add_argument("--rate", type=float, default=10.0)
    p.add_argument("--start-ns", type=int, default=1_700_000_000_000_000_000)
    p.add_argument("--points", type=int, default=4000)
    p.add_argument("--chunk-size", type=int, default=1024 * 1024)
    p.add_argument("--unchunked", action="store_true")
    p.add_argument("--tf-every", type=int, default=1)
    p.add_argument("--tf-static", action="store_true")
    p.add_argument("--pairs", action="store_true")
    a = p.parse_args()

    if a.unchunked:
        writer = Unchunked(a.out)
    else:
        writer = Ros2Writer(a.out, chunk_size=a.chunk_size)
    schema = lambda name: writer.register_msgdef(name, (SCHEMAS / (name.replace("/", "__") + ".ros2msg")).read_text())
    cloud_schema = schema("sensor_msgs/msg/PointCloud2")
    tf_schema = schema("tf2_msgs/msg/TFMessage")
    chatter_schema = writer.register_msgdef("std_msgs/msg/String", STRING)
    period = round(1e9 / a.rate)
    data = cloud_bytes(a.points)
    fields = [
        {"name": n, "offset": 4 * k, "datatype": 7, "count": 1} for k, n in enumerate(["x", "y", "z", "intensity"])
    ]

    def tf_message(ns):
        translation, rotation = pose_at((ns - a.start_ns) / 1e9, a.tf_static)
        return {
            "transforms": [
                {
                    "header": {"stamp": stamp(ns), "frame_id": "world"},
                    "child_frame_id": "velodyne",
                    "transform": {
                        "translation": dict(zip("xyz", translation)),
                        "rotation": dict(zip("xyzw", rotation)),
                    },
                }
            ]
        }

    if a.tf_static:
        writer.write_message("/tf_static", tf_schema, tf_message(a.start_ns), log_time=a.start_ns)
    truth = []
    last_tf = a.start_ns + ((a.scans - 1 + a.tf_every - 1) // a.tf_every) * a.tf_every * period
    for i in range(a.scans):
        ns = a.start_ns + i * period
        if not a.tf_static and i % a.tf_every == 0:
            writer.write_message("/tf", tf_schema, tf_message(ns), log_time=ns)
        cloud = {
            "header": {"stamp": stamp(ns), "frame_id": "velodyne"},
            "height": 1,
            "width": a.points,
            "fields": fields,
            "is_bigendian": False,
            "point_step": 16,
            "row_step": 16 * a.points,
            "data": data,
            "is_dense": True,
        }
        cloud_log_time = a.start_ns + (i | 1) * period if a.pairs else ns
        writer.write_message("/velodyne_points", cloud_schema, cloud, log_time=cloud_log_time)
        writer.write_message("/chatter", chatter_schema, {"data": f"scan {i}"}, log_time=ns + 1000)
        translation, rotation = pose_at(i * period / 1e9, a.tf_static)
        truth.append({"stamp_ns": ns, "translation": translation, "rotation": rotation})
    if not a.tf_static and last_tf > a.start_ns + (a.scans - 1) * period:
        writer.write_message("/tf", tf_schema, tf_message(last_tf), log_time=last_tf)
    writer.finish()
    print(json.dumps(truth))


if __name__ == "__main__":
    main()
