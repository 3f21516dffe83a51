"""The log-form rows of tools/bench: the 30-scan log read whole as MCAP, ROS 1 .bag and ROS 2
.db3 (and lz4, bz2 and uncompressed variants), through the reader `process` uses
(`cargo bench --bench read`), interleaved."""

import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / "target" / "bench"
BIN = ROOT / "target" / "release" / "scanmap"
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"


def run(ratio, log):
    """Reading the log in MCAP, as a ROS 1 bag and as a ROS 2 .db3 bag, interleaved."""
    forms_dir = CACHE / "forms-30"
    if not (forms_dir / "ros2_db3" / "metadata.yaml").exists():
        subprocess.run([VENV_PYTHON, ROOT / "tests" / "python" / "write_bags.py", log, forms_dir], check=True)
    plain = forms_dir / "uncompressed.mcap"
    if not plain.exists():
        subprocess.run([BIN, "convert", CACHE / "synth-30-64", "-o", plain, "-q", "--compression", "none"],
                       check=True)
    forms = {"MCAP (zstd)": log, "ROS 1 .bag": forms_dir / "ros1.bag", "ROS 2 .db3": forms_dir / "ros2_db3",
             "MCAP (uncompressed)": plain, "ROS 1 .bag (lz4)": forms_dir / "ros1_lz4.bag",
             "ROS 1 .bag (bz2)": forms_dir / "ros1_bz2.bag"}
    subprocess.run(["cargo", "bench", "--bench", "read", "--no-run", "--quiet"], cwd=ROOT, check=True)
    seconds = {name: [] for name in forms}
    counted = {}
    for _ in range(6):  # the first round warms the page cache
        for name, path in forms.items():
            result = subprocess.run(["cargo", "bench", "--quiet", "--bench", "read", "--", path],
                                    cwd=ROOT, capture_output=True, text=True, check=True)
            line = json.loads(result.stdout.strip().splitlines()[-1])
            seconds[name].append(line["seconds"])
            counted[name] = (line["messages"], line["bytes"])
    rows = []
    for name, path in forms.items():
        wall = statistics.median(seconds[name][1:])
        files = [path] if path.is_file() else [p for p in path.iterdir() if p.suffix == ".db3"]
        rows.append({"form": name, "file_mb": sum(f.stat().st_size for f in files) / 1e6,
                     "messages": counted[name][0], "seconds": wall,
                     "mb_per_s": counted[name][1] / 1e6 / wall})
    mcap_s = rows[0]["seconds"]
    for r in rows[1:]:
        if r["messages"] != rows[0]["messages"]:
            sys.exit(f"bench: {r['form']} has {r['messages']} messages, the MCAP {rows[0]['messages']}")
    # The bags as rosbag and rosbag2 write them by default (uncompressed), against the MCAP
    # scanmap writes; the other rows are for information.
    for r in rows[1:3]:
        value = r["seconds"] / mcap_s
        ratio(f"reading the {r['form']} / reading the MCAP", value, "≤ 1.2", value <= 1.2)
    return rows
