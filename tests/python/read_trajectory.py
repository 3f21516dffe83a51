"""Read a trajectory file with evo's own readers and print it as JSON.

usage: read_trajectory.py FILE tum|kitti

    {"stamps": [...] (TUM only), "positions": [[x, y, z], ...], "quaternions_wxyz": [[w, x, y, z], ...]}
"""

import json
import sys

from evo.tools import file_interface


def main():
    path, kind = sys.argv[1], sys.argv[2]
    if kind == "tum":
        trajectory = file_interface.read_tum_trajectory_file(path)
        stamps = trajectory.timestamps.tolist()
    else:
        trajectory = file_interface.read_kitti_poses_file(path)
        stamps = None
    print(
        json.dumps(
            {
                "stamps": stamps,
                "positions": trajectory.positions_xyz.tolist(),
                "quaternions_wxyz": trajectory.orientations_quat_wxyz.tolist(),
            }
        )
    )


if __name__ == "__main__":
    main()
