#!/usr/bin/env python3
"""The 2D map against a slice of the 3D map: the last /scanmap/grid/map of a processed log
(decoded with mcap-ros2-support) beside the occupied voxels of its .bt (read by pyoctomap)
whose centres lie in the 2D grid's height band above the flat ground of a generated drive.

usage: map_slice.py LOG.mcap MAP.bt [--band 0.3 2.0]

Prints JSON: the 2D map's occupied cells (value ≥ 65), the cells under the band's occupied
voxels, and for each the share that has one of the other within one cell.
"""

import argparse
import json

import numpy as np
import pyoctomap
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

parser = argparse.ArgumentParser()
parser.add_argument("log")
parser.add_argument("bt")
parser.add_argument("--band", type=float, nargs=2, default=[0.3, 2.0])
args = parser.parse_args()

grid = None
with open(args.log, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    for _, _, _, m in reader.iter_decoded_messages(topics=["/scanmap/grid/map"]):
        grid = m
info = grid.info
assert abs(info.origin.orientation.w - 1.0) < 1e-9, "an unrotated grid"
res, ox, oy = info.resolution, info.origin.position.x, info.origin.position.y
cells = np.asarray(grid.data, dtype=np.int16).reshape(info.height, info.width)
rows, cols = np.nonzero(cells >= 65)
flat = {(int(c), int(r)) for r, c in zip(rows, cols)}

tree = pyoctomap.OcTree(0.1)
assert tree.readBinary(args.bt)
lo, hi = args.band
sliced = set()
for it in tree.begin_leafs():
    if not tree.isNodeOccupied(it.current_node):
        continue
    size = it.getSize()
    x, y, z = it.getCoordinate()
    if z + size / 2 < lo or z - size / 2 > hi:
        continue
    n = max(1, round(size / res))
    for i in range(n):
        for j in range(n):
            cx = x - size / 2 + (i + 0.5) * size / n
            cy = y - size / 2 + (j + 0.5) * size / n
            sliced.add((int(np.floor((cx - ox) / res)), int(np.floor((cy - oy) / res))))


def near(a, b):
    hits = sum(any((x + i, y + j) in b for i in (-1, 0, 1) for j in (-1, 0, 1)) for x, y in a)
    return hits / max(len(a), 1)


print(json.dumps({"map_2d": len(flat), "slice_3d": len(sliced),
                  "map_2d_in_slice": near(flat, sliced), "slice_in_map_2d": near(sliced, flat)}))
