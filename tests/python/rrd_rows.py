"""Read a Rerun recording with Rerun's own CLI and print what it holds, as JSON.

usage: rrd_rows.py FILE.rrd RERUN_CLI

`rerun rrd verify` must accept the file. Then, from `rerun rrd print -vv`, for each entity and
component column the number of rows logged (static rows under "static"), and the timelines
the chunks are indexed by:

    {"rows": {"world/scan Points3D:positions": 30, ...},
     "static": {"world ViewCoordinates:xyz": 1, ...},
     "timelines": ["scan", "time"]}
"""

import collections
import json
import re
import subprocess
import sys


def run(*args):
    out = subprocess.run(args, capture_output=True, text=True)
    if out.returncode != 0:
        print(f"FAIL: {' '.join(args)} exited {out.returncode}:\n{out.stderr}", file=sys.stderr)
        sys.exit(1)
    return out.stdout


def main():
    rrd, rerun = sys.argv[1], sys.argv[2]
    run(rerun, "rrd", "verify", rrd)
    rows = collections.Counter()
    blueprint = collections.Counter()
    chunk = re.compile(r"with (\d+) rows .* - (\S+) - data columns: \[(.*)\]")
    # A blueprint's entities are its views, containers and panels.
    in_blueprint = re.compile(r"^(view|container)/|^(viewport|\w+_panel)$")
    for line in run(rerun, "rrd", "print", rrd).splitlines():
        m = chunk.search(line)
        if not m:
            continue
        entity = m.group(2).lstrip("/")
        into = blueprint if in_blueprint.search(entity) else rows
        for column in m.group(3).split():
            column = column.split("@", 1)[-1]
            into[f"{entity} {column}"] += int(m.group(1))
    # The verbose print names each chunk's index columns: the timelines.
    verbose = run(rerun, "rrd", "print", "-vv", rrd)
    timelines = set(re.findall(r"index_name: (\w+)", verbose))
    print(json.dumps({"rows": rows, "blueprint": blueprint, "timelines": sorted(timelines)}, indent=1))


if __name__ == "__main__":
    main()
