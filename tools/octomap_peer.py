#!/usr/bin/env python3
"""The mapping peer: OctoMap's insertPointCloud (PyPI `pyoctomap`) over a synthetic sequence's
scans, at the same resolution and range limit as `scanmap process`.

usage: octomap_peer.py SEQ_DIR [--scans N] [--resolution 0.2] [--max-range 40]

Reads the world-frame returns (SEQ/truth/NNNNNN.bin) and sensor positions
(SEQ/truth/world_from_lidar.txt), inserts each scan, and prints JSON: seconds per scan.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pyoctomap


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("seq")
    parser.add_argument("--scans", type=int, default=3)
    parser.add_argument("--resolution", type=float, default=0.2)
    parser.add_argument("--max-range", type=float, default=40.0)
    args = parser.parse_args()
    seq = Path(args.seq)
    poses = [np.array(l.split(), float).reshape(3, 4) for l in open(seq / "truth" / "world_from_lidar.txt")]
    tree = pyoctomap.OcTree(args.resolution)
    times = []
    for frame in range(args.scans):
        world = np.fromfile(seq / "truth" / f"{frame:06d}.bin", dtype=np.float32).reshape(-1, 4)[:, :3]
        points = np.ascontiguousarray(world, dtype=np.float64)
        origin = poses[frame][:, 3].astype(np.float64)
        start = time.perf_counter()
        tree.insertPointCloud(points, origin, max_range=args.max_range)
        times.append(time.perf_counter() - start)
    print(json.dumps({"scans": args.scans, "seconds_per_scan": sum(times) / len(times), "points": int(len(points))}))


if __name__ == "__main__":
    main()
