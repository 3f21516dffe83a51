"""A PLY or PCD file as Open3D reads it.

usage: read_cloud_file.py FILE OUT.bin

Reads FILE with Open3D's tensor reader (which keeps the intensity) and saves its points as an
N x 4 little-endian float32 array (x y z intensity) to OUT.bin; prints JSON: the count and the attributes.
"""

import json
import sys

import numpy as np
import open3d as o3d

cloud = o3d.t.io.read_point_cloud(sys.argv[1])
positions = cloud.point.positions.numpy().astype(np.float32)
intensity = cloud.point.intensity.numpy().astype(np.float32).reshape(-1, 1)
np.hstack([positions, intensity]).astype("<f4").tofile(sys.argv[2])
legacy = o3d.io.read_point_cloud(sys.argv[1])
print(json.dumps({"points": len(positions), "legacy_points": len(legacy.points),
                  "attributes": sorted(cloud.point)}))
