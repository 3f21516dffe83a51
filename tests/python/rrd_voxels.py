"""The 3D map's voxels in a Rerun recording, read with Rerun's own CLI.

usage: rrd_voxels.py FILE.rrd RERUN_CLI

Prints JSON: the rows logged to /world/voxels and the radius each row's points have, from
`rerun rrd print -vvv --entity /world/voxels`.
"""

import json
import subprocess
import sys

rrd, rerun = sys.argv[1], sys.argv[2]
out = subprocess.run([rerun, "rrd", "print", "-vvv", "--entity", "/world/voxels", rrd],
                     capture_output=True, text=True, check=True).stdout
header, radii = None, []
for line in out.splitlines():
    cells = [c.strip(" │") for c in line.split("┆")]
    if header is None and "Points3D:radii" in cells and "Points3D:positions" in cells:
        header = cells
    elif header is not None and len(cells) == len(header) and cells[0].startswith("row_"):
        radii.append(json.loads(cells[header.index("Points3D:radii")]))
print(json.dumps({"rows": len(radii), "radii": sorted({r for row in radii for r in row})}))
