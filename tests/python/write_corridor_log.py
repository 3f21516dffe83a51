"""Write a ROS 2 MCAP log, with the Python `mcap-ros2-support` writer, of a LiDAR driving down
a corridor that has no end in sight: two walls, a floor and a ceiling, the same at every step
along it. Scan matching cannot see the motion along the corridor.

usage: write_corridor_log.py OUT.mcap [--scans N] [--empty K]

Clouds are `sensor_msgs/msg/PointCloud2` on /ouster/points in frame `os_sensor`, with the
fields Ouster's driver gives: x y z intensity float32 and `t`, uint32 nanoseconds after the
stamp. 16 beams, 512 columns, 10 Hz; the sensor moves 0.5 m a scan along x. With `--empty K`,
cloud K has no points (width 0). There is no TF.
"""

import argparse
import math
import struct
from pathlib import Path

from mcap_ros2.writer import Writer

SCHEMAS = Path(__file__).resolve().parent.parent / "fixtures" / "ros2-schemas"
HALF_WIDTH, FLOOR, CEILING, RANGE = 1.2, -1.0, 1.5, 40.0


def sweep():
    """The corridor as the sensor sees it: (x, y, z, intensity, t) per return."""
    points = []
    for column in range(512):
        azimuth = 2 * math.pi * column / 512
        t = column * 100_000_000 // 512
        for beam in range(16):
            elevation = math.radians(-15 + 2 * beam)
            d = (math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation))
            hits = []
            if abs(d[1]) > 1e-9:
                hits.append(HALF_WIDTH / abs(d[1]))
            if d[2] < -1e-9:
                hits.append(FLOOR / d[2])
            if d[2] > 1e-9:
                hits.append(CEILING / d[2])
            r = min(hits, default=math.inf)
            if r <= RANGE:
                points.append((r * d[0], r * d[1], r * d[2], 0.5, t))
    return points


def main():
    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("--scans", type=int, default=20)
    p.add_argument("--empty", type=int, default=-1)
    a = p.parse_args()
    points = sweep()
    data = b"".join(struct.pack("<ffffI", *q) for q in points)
    fields = [{"name": n, "offset": 4 * k, "datatype": 7, "count": 1} for k, n in enumerate("x y z intensity".split())]
    fields.append({"name": "t", "offset": 16, "datatype": 6, "count": 1})
    with open(a.out, "wb") as f:
        writer = Writer(f)
        text = (SCHEMAS / "sensor_msgs__msg__PointCloud2.ros2msg").read_text()
        schema = writer.register_msgdef("sensor_msgs/msg/PointCloud2", text)
        start = 1_700_000_000_000_000_000
        for i in range(a.scans):
            ns = start + i * 100_000_000
            n = 0 if i == a.empty else len(points)
            cloud = {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "os_sensor"},
                "height": 1,
                "width": n,
                "fields": fields,
                "is_bigendian": False,
                "point_step": 20,
                "row_step": 20 * n,
                "data": data if n else b"",
                "is_dense": True,
            }
            writer.write_message("/ouster/points", schema, cloud, log_time=ns, publish_time=ns)
        writer.finish()


if __name__ == "__main__":
    main()
