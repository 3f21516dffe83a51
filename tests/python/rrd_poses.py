"""Read the sensor poses of a scanmap Rerun recording with Rerun's own CLI, as JSON.

usage: rrd_poses.py FILE.rrd RERUN_CLI [ENTITY]

`rerun rrd verify` must accept the file. Then, from the data tables of
`rerun rrd print -vvv --entity ENTITY` (default /world/sensor), every row that holds a
Transform3D translation and quaternion, by its `scan` index:

    [{"scan": 0, "translation": [x, y, z], "quaternion": [x, y, z, w]}, ...]
"""

import json
import sys

from rrd_rows import run


def cells(line):
    """The cells of a table row `│ │ a ┆ b ┆ c │ │`."""
    return [c.strip() for c in line.strip().strip("│").strip().strip("│").split("┆")]


def main():
    rrd, rerun = sys.argv[1], sys.argv[2]
    entity = sys.argv[3] if len(sys.argv) > 3 else "/world/sensor"
    run(rerun, "rrd", "verify", rrd)
    poses, header = [], None
    for line in run(rerun, "rrd", "print", "-vvv", "--entity", entity, rrd).splitlines():
        if "┆" not in line:
            continue
        row = cells(line)
        if row[0] == "RowId":
            header = row
            continue
        if header is None or not row[0].startswith("row_") or len(row) != len(header):
            continue
        values = dict(zip(header, row))
        translation = values.get("Transform3D:translation")
        quaternion = values.get("Transform3D:quaternion")
        if translation in (None, "", "null") or quaternion in (None, "", "null"):
            continue
        poses.append(
            {
                "scan": int(values["scan"]),
                "translation": json.loads(translation)[0],
                "quaternion": json.loads(quaternion)[0],
            }
        )
    poses.sort(key=lambda p: p["scan"])
    print(json.dumps(poses))


if __name__ == "__main__":
    main()
