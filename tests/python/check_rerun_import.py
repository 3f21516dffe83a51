"""Import a converted log with Rerun's own MCAP importer and check what it made of it.

usage: check_rerun_import.py LOG.mcap SCANS RERUN_CLI OUT.rrd

`rerun mcap convert` must turn every cloud into Points3D positions and every /tf message into
a Transform3D (world -> velodyne), and `rerun rrd verify` must accept the result.
"""

import collections
import re
import subprocess
import sys


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def run(*args):
    out = subprocess.run(args, capture_output=True, text=True)
    if out.returncode != 0:
        fail(f"{' '.join(args)} exited {out.returncode}:\n{out.stderr}")
    return out.stdout


def main():
    log, scans, rerun, rrd = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    run(rerun, "mcap", "convert", log, "-o", rrd)
    run(rerun, "rrd", "verify", rrd)
    rows = collections.Counter()
    chunk = re.compile(r"with (\d+) rows .* - (\S+) - data columns: \[(.*)\]")
    for line in run(rerun, "rrd", "print", rrd).splitlines():
        m = chunk.search(line)
        if m:
            for column in m.group(3).split():
                rows[(m.group(2), column)] += int(m.group(1))
    expect = {
        ("/kitti/velodyne_points", "Points3D:positions"): scans,
        ("/tf", "Transform3D:translation"): scans,
        ("/tf", "Transform3D:quaternion"): scans,
        ("/tf_static", "Transform3D:translation"): 1,
    }
    for key, n in expect.items():
        if rows[key] != n:
            fail(f"{key}: {rows[key]} rows, expected {n}; rows seen: {dict(rows)}")
    # The transforms name their frames.
    verbose = run(rerun, "rrd", "print", "-vvv", rrd)
    for frame in ("world", "velodyne", "camera_0"):
        if frame not in verbose:
            fail(f"frame {frame!r} not in the imported transforms")
    print({f"{k[0]} {k[1]}": v for k, v in rows.items() if k in expect})


if __name__ == "__main__":
    main()
