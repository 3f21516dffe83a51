"""Read what `process` wrote for loop closure with mcap-ros2-support, and Rerun's importer.

usage: check_loops.py OUT.mcap RERUN_CLI OUT.rrd

Prints JSON: the markers on /scanmap/loop_closures (decoded by mcap-ros2-support), the
parent -> child pairs of /tf, the frames of /scanmap/odometry, and which frames `rerun mcap
convert` names in its transforms (after `rerun rrd verify` accepts the recording).
"""

import json
import subprocess
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def run(*args):
    out = subprocess.run(args, capture_output=True, text=True)
    if out.returncode != 0:
        print(f"FAIL: {' '.join(args)} exited {out.returncode}:\n{out.stderr}", file=sys.stderr)
        sys.exit(1)
    return out.stdout


def main():
    log, rerun, rrd = sys.argv[1], sys.argv[2], sys.argv[3]
    markers, pairs, odometry = [], {}, set()
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = ["/scanmap/loop_closures", "/tf", "/scanmap/odometry"]
        for _, channel, _, m in reader.iter_decoded_messages(topics=topics):
            if channel.topic == "/scanmap/loop_closures":
                for marker in m.markers:
                    markers.append({
                        "frame": marker.header.frame_id, "ns": marker.ns, "id": marker.id,
                        "type": marker.type, "points": [[p.x, p.y, p.z] for p in marker.points],
                    })
            elif channel.topic == "/tf":
                for t in m.transforms:
                    key = f"{t.header.frame_id} -> {t.child_frame_id}"
                    pairs[key] = pairs.get(key, 0) + 1
            else:
                odometry.add(f"{m.header.frame_id} -> {m.child_frame_id}")
    run(rerun, "mcap", "convert", log, "-o", rrd)
    run(rerun, "rrd", "verify", rrd)
    verbose = run(rerun, "rrd", "print", "-vvv", rrd)
    frames = [f for f in ("map", "odom", "velodyne") if f'"{f}"' in verbose or f" {f}" in verbose]
    print(json.dumps({"markers": markers, "tf": pairs, "odometry": sorted(odometry),
                      "rerun_frames": frames}))


if __name__ == "__main__":
    main()
