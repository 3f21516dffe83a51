#!/usr/bin/env python3
"""OctoMap trees through pyoctomap, for tests/octomap.rs.

    octomap_trees.py read FILE.bt            JSON: resolution, nodes, leaves [x, y, z, size, occupied]
    octomap_trees.py write FILE.bt RES JSON  voxel centres [[x, y, z, occupied], ...] from the file
                                             JSON, one updateNode each, written by writeBinary
"""

import json
import sys

import numpy as np
import pyoctomap


def read(path):
    tree = pyoctomap.OcTree(0.1)
    if not tree.readBinary(path):
        sys.exit(f"pyoctomap could not read {path}")
    leaves = []
    for it in tree.begin_leafs():
        x, y, z = it.getCoordinate()
        leaves.append([x, y, z, it.getSize(), bool(tree.isNodeOccupied(it.current_node))])
    print(json.dumps({"resolution": tree.getResolution(), "nodes": tree.size(), "leaves": leaves}))


def write(path, resolution, voxels_json):
    tree = pyoctomap.OcTree(resolution)
    for x, y, z, occupied in json.load(open(voxels_json)):
        tree.updateNode(np.array([x, y, z], dtype=np.float64), bool(occupied))
    if not tree.writeBinary(path):
        sys.exit(f"pyoctomap could not write {path}")


if __name__ == "__main__":
    if sys.argv[1] == "read":
        read(sys.argv[2])
    elif sys.argv[1] == "write":
        write(sys.argv[2], float(sys.argv[3]), sys.argv[4])
    else:
        sys.exit(__doc__)
