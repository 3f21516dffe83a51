"""Writes the scans of a KITTI-layout folder (velodyne/NNNNNN.bin) as a folder of PCD or PLY
files, as mapping tools export them, with an extra uint16 `ring` field (point index % 64),
plus poses.tum: the sensor poses of truth/world_from_lidar.txt with the stamps of times.txt.

    write_scan_folder.py SEQ_DIR OUT_DIR FORMAT
    FORMAT: pcd-ascii | pcd-binary | pcd-compressed | ply-ascii | ply-binary | ply-binary-be
"""
import math
import struct
import sys
from pathlib import Path

import numpy as np

seq, out, fmt = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
out.mkdir(parents=True, exist_ok=True)


def lzf_literals(data: bytes) -> bytes:
    """LZF of literal runs only: valid LZF, with no back-references."""
    chunks = [data[i:i + 32] for i in range(0, len(data), 32)]
    return b"".join(bytes([len(c) - 1]) + c for c in chunks)


for scan in sorted((seq / "velodyne").glob("*.bin")):
    xyzi = np.fromfile(scan, dtype="<f4").reshape(-1, 4)
    n = len(xyzi)
    ring = (np.arange(n) % 64).astype("<u2")
    points = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2")])
    for k, name in enumerate(["x", "y", "z", "intensity"]):
        points[name] = xyzi[:, k]
    points["ring"] = ring
    name = out / scan.stem
    if fmt.startswith("pcd"):
        kind = {"pcd-ascii": "ascii", "pcd-binary": "binary", "pcd-compressed": "binary_compressed"}[fmt]
        head = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity ring\n"
                "SIZE 4 4 4 4 2\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n"
                f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {kind}\n").encode()
        if kind == "ascii":
            # repr of a float32 as float64 text round-trips to the same float32.
            body = "".join(f"{float(p['x'])!r} {float(p['y'])!r} {float(p['z'])!r} {float(p['intensity'])!r} {int(p['ring'])}\n"
                           for p in points).encode()
        elif kind == "binary":
            body = points.tobytes()
        else:
            columns = b"".join(points[f].tobytes() for f in points.dtype.names)
            packed = lzf_literals(columns)
            body = struct.pack("<II", len(packed), len(columns)) + packed
        name.with_suffix(".pcd").write_bytes(head + body)
    else:
        kind = {"ply-ascii": "ascii", "ply-binary": "binary_little_endian", "ply-binary-be": "binary_big_endian"}[fmt]
        head = (f"ply\nformat {kind} 1.0\ncomment scanmap test\nelement vertex {n}\n"
                "property float x\nproperty float y\nproperty float z\nproperty float intensity\n"
                "property ushort ring\nend_header\n").encode()
        if kind == "ascii":
            body = "".join(f"{float(p['x'])!r} {float(p['y'])!r} {float(p['z'])!r} {float(p['intensity'])!r} {int(p['ring'])}\n"
                           for p in points).encode()
        elif kind == "binary_little_endian":
            body = points.tobytes()
        else:
            body = points.astype(points.dtype.newbyteorder(">")).tobytes()
        name.with_suffix(".ply").write_bytes(head + body)

times = [float(l) for l in (seq / "times.txt").read_text().split()]
with open(out / "poses.tum", "w") as f:
    for t, line in zip(times, (seq / "truth" / "world_from_lidar.txt").read_text().splitlines()):
        m = np.array([float(v) for v in line.split()]).reshape(3, 4)
        r = m[:, :3]
        # Rotation matrix to quaternion (Shepperd).
        w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
        x = math.copysign(math.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
        y = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
        z = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
        tx, ty, tz = (float(v) for v in m[:, 3])
        f.write(f"{t!r} {tx!r} {ty!r} {tz!r} {x!r} {y!r} {z!r} {w!r}\n")
