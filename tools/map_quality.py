#!/usr/bin/env python3
"""The final map of a processed log against the generator's truth, as tests/process.rs judges it.

    map_quality.py OUT.mcap SEQ [--odometry]

Reads the last /scanmap/grid/map with mcap-ros2-support, and from SEQ/truth the scene's objects,
the true poses and every return's world point and object id. Within 30 m of the true path:

- precision: the share of occupied cells (> 50) within one cell of an object's footprint;
- recall: the share of cells holding object returns 0.3–2 m up with an occupied cell within
  one cell.

The map's frame is the world's (poses from TF), or with --odometry the first scan's sensor
frame (poses from scan matching start at the identity). Prints JSON.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from scipy import ndimage


def last_map(log):
    grid = None
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, m in reader.iter_decoded_messages(topics=["/scanmap/grid/map"]):
            grid = m
    return grid


def main():
    log, seq = sys.argv[1], Path(sys.argv[2])
    odometry = "--odometry" in sys.argv[3:]
    poses = np.loadtxt(seq / "truth" / "world_from_lidar.txt").reshape(-1, 3, 4)
    world_from_map = np.eye(4)
    if odometry:
        world_from_map[:3, :4] = poses[0]
    map_from_world = np.linalg.inv(world_from_map)
    grid = last_map(log)
    res = grid.info.resolution
    w, h = grid.info.width, grid.info.height
    ox, oy = grid.info.origin.position.x, grid.info.origin.position.y
    cells = np.array(grid.data, dtype=np.int8).reshape(h, w)
    # Cell centres in the world.
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    mx, my = ox + (jj + 0.5) * res, oy + (ii + 0.5) * res
    wx = world_from_map[0, 0] * mx + world_from_map[0, 1] * my + world_from_map[0, 3]
    wy = world_from_map[1, 0] * mx + world_from_map[1, 1] * my + world_from_map[1, 3]

    def to_cells(x, y):
        """World points to (row, column) of the map, and whether they fall on it."""
        px = map_from_world[0, 0] * x + map_from_world[0, 1] * y + map_from_world[0, 3]
        py = map_from_world[1, 0] * x + map_from_world[1, 1] * y + map_from_world[1, 3]
        c = np.floor((px - ox) / res).astype(np.int64)
        r = np.floor((py - oy) / res).astype(np.int64)
        on = (c >= 0) & (c < w) & (r >= 0) & (r < h)
        return r[on], c[on]

    # Within 30 m of the true path.
    path = np.zeros((h, w), bool)
    r, c = to_cells(poses[:, 0, 3], poses[:, 1, 3])
    path[r, c] = True
    near_path = ndimage.distance_transform_edt(~path) * res <= 30.0

    inside = np.zeros((h, w), bool)
    for o in json.loads((seq / "truth" / "scene.json").read_text())["objects"]:
        cx, cy = o["center"]
        reach = math.hypot(*o["half_extents"]) if o["shape"] == "box" else o["radius"]
        box = (np.abs(wx - cx) <= reach + res) & (np.abs(wy - cy) <= reach + res)
        if not box.any():
            continue
        dx, dy = wx[box] - cx, wy[box] - cy
        if o["shape"] == "box":
            s, k = math.sin(o["yaw"]), math.cos(o["yaw"])
            hx, hy = o["half_extents"]
            hit = (np.abs(k * dx + s * dy) <= hx) & (np.abs(-s * dx + k * dy) <= hy)
        else:
            hit = np.hypot(dx, dy) <= o["radius"]
        inside[box] |= hit
    near_object = ndimage.binary_dilation(inside, np.ones((3, 3), bool))
    occupied = (cells > 50) & near_path
    precision = near_object[occupied].mean() if occupied.any() else 0.0

    objects = np.zeros((h, w), bool)
    for frame in range(len(poses)):
        truth = np.fromfile(seq / "truth" / f"{frame:06}.bin", dtype=np.float32).reshape(-1, 4)
        label = truth[:, 3].view(np.uint32)
        keep = (label != 0) & (truth[:, 2] >= 0.3) & (truth[:, 2] <= 2.0)
        r, c = to_cells(truth[keep, 0].astype(np.float64), truth[keep, 1].astype(np.float64))
        objects[r, c] = True
    objects &= near_path
    occupied_near = ndimage.binary_dilation(cells > 50, np.ones((3, 3), bool))
    recall = occupied_near[objects].mean() if objects.any() else 0.0
    print(json.dumps({"precision": float(precision), "recall": float(recall),
                      "occupied": int(occupied.sum()), "object_cells": int(objects.sum())}))


if __name__ == "__main__":
    main()
