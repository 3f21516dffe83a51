"""3D map rows of tools/bench: `process --map-3d` on the 30-scan KITTI-size log, beside
`process` without it and OctoMap's own `insertPointCloud` (PyPI `pyoctomap`) on the same
returns and sensor positions.

`process` and `process --octomap-out` run `runs` times interleaved after a warm-up, with
their outputs on /dev/shm (OctoMap writes nothing). Then `tests/python/map3d_quality.py`
reads the `.bt` with pyoctomap, builds OctoMap's tree of all the scans (timing each
`insertPointCloud`), and scores both against the generator's scene: precision, recall, and
free voxels inside solids.
"""

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "scanmap"
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"
QUALITY = ROOT / "tests" / "python" / "map3d_quality.py"


def timed(argv):
    start = time.perf_counter()
    result = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, argv))} exited {result.returncode}:\n{result.stderr[-3000:]}")
    return wall, result.stdout


def run(ratio, seq, log, scans, runs, process_s):
    """The 3D map's rows, and its ratios through `ratio(name, value, target, met)`, with
    OctoMap's time per scan against `process_s`, the main table's `process` median."""
    shm = Path(tempfile.mkdtemp(prefix="scanmap-bench-3d-", dir="/dev/shm"))
    try:
        plain = [BIN, "process", log, "-o", shm / "p.mcap", "-q"]
        bt = shm / "map.bt"
        with_3d = [BIN, "process", log, "-o", shm / "p3d.mcap", "-q", "--octomap-out", bt]
        bt_far = shm / "map-far.bt"
        far = [BIN, "process", log, "-o", shm / "pfar.mcap", "-q", "--octomap-out", bt_far, "--range-3d", "0"]
        commands = {"plain": plain, "3d": with_3d, "far": far}
        walls = {name: [] for name in commands}
        for argv in commands.values():
            timed(argv)
        for _ in range(runs):
            for name, argv in commands.items():
                for stale in shm.glob("*.mcap"):
                    stale.unlink()
                walls[name].append(timed(argv)[0])
        _, out = timed([VENV_PYTHON, QUALITY, seq, bt, "--scans", str(scans), "--octomap"])
        quality = json.loads(out)
        _, out = timed([VENV_PYTHON, QUALITY, seq, bt_far, "--scans", str(scans), "--octomap",
                        "--max-range", "-1"])
        quality_far = json.loads(out)
    finally:
        shutil.rmtree(shm, ignore_errors=True)
    plain_s, with_s = statistics.median(walls["plain"]), statistics.median(walls["3d"])
    octomap_per_scan = quality["octomap"]["seconds_per_scan"]
    ours, theirs = quality["ours"], quality["octomap"]
    rows = [
        {"command": "scanmap process (outputs on tmpfs)", "s": plain_s, "ms_per_scan": 1000 * plain_s / scans},
        {"command": "scanmap process --octomap-out (outputs on tmpfs)", "s": with_s,
         "ms_per_scan": 1000 * with_s / scans, **{k: ours[k] for k in ("occupied", "precision", "recall", "free_inside")}},
        {"command": "OctoMap insertPointCloud (pyoctomap)", "s": octomap_per_scan * scans,
         "ms_per_scan": 1000 * octomap_per_scan, **{k: theirs[k] for k in ("occupied", "precision", "recall", "free_inside")}},
    ]
    far_s, ours_far, theirs_far = statistics.median(walls["far"]), quality_far["ours"], quality_far["octomap"]
    rows += [
        {"command": "scanmap process --octomap-out --range-3d 0 (no limit)", "s": far_s,
         "ms_per_scan": 1000 * far_s / scans, **{k: ours_far[k] for k in ("occupied", "precision", "recall", "free_inside")}},
        {"command": "OctoMap insertPointCloud, no limit (its default)", "s": theirs_far["seconds_per_scan"] * scans,
         "ms_per_scan": 1000 * theirs_far["seconds_per_scan"],
         **{k: theirs_far[k] for k in ("occupied", "precision", "recall", "free_inside")}},
    ]
    value = octomap_per_scan / (process_s / scans)
    ratio("OctoMap per scan / process per scan", value, "≥ 20", value >= 20)
    ratio("OctoMap insertPointCloud, s per scan", octomap_per_scan, "", True)
    value = octomap_per_scan / (with_s / scans)
    ratio("OctoMap per scan / process --map-3d per scan", value, "≥ 20", value >= 20)
    ratio("process --map-3d / process, time (what the 3D map adds)", with_s / plain_s, "", True)
    ratio("3D map precision", ours["precision"], "≥ 0.95", ours["precision"] >= 0.95)
    ratio("3D map precision, scanmap − OctoMap", ours["precision"] - theirs["precision"], "≥ 0",
          ours["precision"] >= theirs["precision"])
    ratio("3D map recall", ours["recall"], "≥ 0.95", ours["recall"] >= 0.95)
    ratio("3D map recall, scanmap − OctoMap", ours["recall"] - theirs["recall"], "≥ 0",
          ours["recall"] >= theirs["recall"])
    ratio("3D map free voxels inside solids", ours["free_inside"], "≤ 0.01", ours["free_inside"] <= 0.01)
    ratio("3D map voxels agreeing with OctoMap's", quality["agreement"], "", True)
    value = theirs_far["seconds_per_scan"] / (far_s / scans)
    ratio("OctoMap (no limit) per scan / process --octomap-out --range-3d 0 per scan", value, "≥ 20", value >= 20)
    for what in ("precision", "recall"):
        value = ours_far[what] - theirs_far[what]
        ratio(f"3D map {what} with no range limit, scanmap − OctoMap's default", value, "≥ −0.005",
              value >= -0.005)
    return rows


def memory(ratio, run_measured, logs, big, target):
    """Peak RSS of `process --map-3d` on the 300- and `big`-scan street (its bricks behind
    the drive are compressed): long-log rows, and their ratio."""
    rows, peaks = [], {}
    for n in (300, big):
        wall, peaks[n] = run_measured([BIN, "process", logs[n], "-o", target, "-q", "--map-3d"])
        target.unlink()
        rows.append({"scans": n, "map_3d": True, "seconds": wall, "ms_per_scan": 1000 * wall / n,
                     "peak_rss_mb": peaks[n] / 1e6, "output_mb": float("nan"), "output_kb_per_scan": float("nan")})
    v = peaks[big] / peaks[300]
    ratio(f"peak RSS of process --map-3d, {big} / 300 scans", v, "≤ 1.5", v <= 1.5)
    return rows


def print_rows(rows):
    print("\n3D map (the 30-scan log, poses from TF, 0.2 m voxels, 40 m rays unless said):\n")
    print("| command | s | ms / scan | occupied voxels | precision | recall | free inside solids |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        q = "| | | | |" if "precision" not in r else (
            f"| {r['occupied']} | {r['precision']:.3f} | {r['recall']:.3f} | {r['free_inside']:.4f} |")
        print(f"| {r['command']} | {r['s']:.2f} | {r['ms_per_scan']:.1f} {q}")
