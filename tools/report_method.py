#!/usr/bin/env python3
"""The method peer: the course report's occupancy grids (../shared/seed/), re-implemented in
Python/pandas as the report describes them.

    report_method.py SEQ_DIR OUT_DIR

Each scan is registered (world_from_cam0 · P_i · Tr) and rounded to 1 m; duplicate rows are
dropped, rows grouped by (x, y), and the distinct z values counted. A 400 × 400 grid (1 m
cells, the first pose at its centre) is occupied where the count is > 1, or > 2 for the
combined first 5, 10 and 15 scans. Each grid is saved as a binary PNG scaled to 700 × 700, as
the report's figures are. No log is written. Used by `tools/bench`.
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from PIL import Image

WORLD_FROM_CAM0 = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)
SIDE = 400


def homogeneous(values):
    m = np.eye(4)
    m[:3, :4] = np.asarray(values, float).reshape(3, 4)
    return m


def register(scan, world_from_lidar):
    points = np.fromfile(scan, dtype=np.float32).reshape(-1, 4)[:, :3].astype(np.float64)
    return points @ world_from_lidar[:3, :3].T + world_from_lidar[:3, 3]


def grid(points, threshold, centre):
    df = pd.DataFrame(np.round(points - centre), columns=["x", "y", "z"]).drop_duplicates()
    counts = df.groupby(["x", "y"])["z"].nunique().reset_index()
    occupied = counts[counts["z"] > threshold]
    i = occupied["x"].to_numpy().astype(int) + SIDE // 2
    j = occupied["y"].to_numpy().astype(int) + SIDE // 2
    keep = (i >= 0) & (i < SIDE) & (j >= 0) & (j < SIDE)
    img = np.zeros((SIDE, SIDE), np.uint8)
    img[SIDE - 1 - j[keep], i[keep]] = 255
    return img


def save(img, path):
    Image.fromarray(img).resize((700, 700), Image.NEAREST).save(path)


def main():
    seq, out = Path(sys.argv[1]), Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    calib = {l.split(":")[0]: l.split(":")[1] for l in open(seq / "calib.txt") if ":" in l}
    tr = homogeneous([float(v) for v in calib["Tr"].split()])
    poses = [homogeneous([float(v) for v in l.split()]) for l in open(seq / "poses.txt") if l.strip()]
    scans = sorted((seq / "velodyne").glob("*.bin"))
    centre = None
    registered = []
    for scan in scans:
        world_from_lidar = WORLD_FROM_CAM0 @ poses[int(scan.stem)] @ tr
        if centre is None:
            centre = np.round(world_from_lidar[:3, 3])
        points = register(scan, world_from_lidar)
        if len(registered) < 15:
            registered.append(points)
        save(grid(points, 1, centre), out / f"grid{int(scan.stem):02d}.png")
    for n in (5, 10, 15):
        if len(registered) >= n:
            save(grid(np.concatenate(registered[:n]), 2, centre), out / f"grid_first_{n}.png")


if __name__ == "__main__":
    main()
