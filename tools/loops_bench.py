"""Loop closure rows of tools/bench: scanmap against KISS-SLAM on drives with known truth.

Two synthetic drives of 64 beams by 1000 columns, cached in target/bench/ and converted
without their poses: 1.4 laps of a block (`synth --route loop --laps 1.4`) and 600 scans of a
street whose blocks repeat every 60 m (`--route aliased`). On each, medians of `runs` wall
times for:

- `scanmap process` (loop closure on, every output), and with `--no-loop-closure`;
- the loop-closure peer, `kiss_slam_pipeline` of PyPI `kiss-slam` 0.0.2 with its defaults, on
  the same `.bin` scans, in its own venv (`.venv-slam`, from tools/slam-requirements.txt:
  kiss-slam pins an older numpy than the tests' venv);

with the outputs (and KISS-SLAM's) on /dev/shm; then against the generator's truth: the ATE (`scanmap evaluate`), the closures found (and
those between places truly more than 5 m apart), the worst relative-pose error over the
true revisits (`truth/revisits.txt`), and the final map's occupied precision and recall
(tools/map_quality.py) against the map `process` makes from the true poses.
"""

import json
import math
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / "target" / "bench"
BIN = ROOT / "target" / "release" / "scanmap"
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"
SLAM_VENV = ROOT / ".venv-slam"
TOOLS = ROOT / "tools"


def timed(argv, cwd=None):
    """Runs argv: (wall seconds, stdout). Fails loudly on a non-zero exit."""
    start = time.perf_counter()
    result = subprocess.run(argv, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        sys.exit(f"bench: {' '.join(map(str, argv))} exited {result.returncode}:\n{result.stderr[-3000:]}")
    return wall, result.stdout


def drive(name, synth_args):
    """A cached drive: its sequence, the log without poses, and the log with them."""
    seq = CACHE / f"loops-{name}"
    bare, posed = CACHE / f"loops-{name}.mcap", CACHE / f"loops-{name}-tf.mcap"
    if not (seq / "truth" / "revisits.txt").exists():
        shutil.rmtree(seq, ignore_errors=True)
        print(f"bench: generating the {name} drive in {seq}", file=sys.stderr)
        timed([BIN, "synth", seq, "--beams", "64", "--azimuth-steps", "1000", "-q", *synth_args])
        bare.unlink(missing_ok=True)
        posed.unlink(missing_ok=True)
    if not posed.exists():
        timed([BIN, "convert", seq, "-o", posed, "-q"])
    if not bare.exists():
        (seq / "poses.txt").rename(seq / "poses.kept")
        try:
            timed([BIN, "convert", seq, "-o", bare, "-q"])
        finally:
            (seq / "poses.kept").rename(seq / "poses.txt")
    return seq, bare, posed


def slam_pipeline():
    """kiss_slam_pipeline in its own venv, made on first use."""
    exe = SLAM_VENV / "bin" / "kiss_slam_pipeline"
    if not exe.exists():
        print("bench: installing tools/slam-requirements.txt into .venv-slam", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", SLAM_VENV], check=True)
        subprocess.run([SLAM_VENV / "bin" / "python", "-m", "pip", "install", "-q", "-r",
                        TOOLS / "slam-requirements.txt"], check=True)
    return exe


def poses_of(path):
    """Poses of a TUM (8 columns) or KITTI (12 columns) file, as (rotation rows, translation)."""
    poses = []
    for line in Path(path).read_text().split("\n"):
        v = [float(w) for w in line.split()]
        if len(v) == 12:
            poses.append(([v[0:3], v[4:7], v[8:11]], [v[3], v[7], v[11]]))
        elif len(v) == 8:
            x, y, z, w = v[4:8]
            rotation = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
            poses.append((rotation, v[1:4]))
    return poses


def relative(a, b):
    """The translation of a⁻¹ · b: b's position in a's frame."""
    d = [b[1][k] - a[1][k] for k in range(3)]
    return [sum(a[0][r][k] * d[r] for r in range(3)) for k in range(3)]


def revisit_error(seq, estimate):
    """The worst error of the true revisits' relative translations, metres."""
    truth = poses_of(seq / "truth" / "world_from_lidar.txt")
    worst = None
    for line in (seq / "truth" / "revisits.txt").read_text().splitlines():
        i, j = (int(w) for w in line.split()[:2])
        t, e = relative(truth[j], truth[i]), relative(estimate[j], estimate[i])
        worst = max(worst or 0.0, math.dist(t, e))
    return worst


def ate(seq, estimate_file):
    out = subprocess.run([BIN, "evaluate", seq / "truth" / "world_from_lidar.txt", estimate_file, "--json"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)["ate_m"]


def map_quality(log, seq, odometry):
    args = [VENV_PYTHON, TOOLS / "map_quality.py", log, seq] + (["--odometry"] if odometry else [])
    return json.loads(timed(args)[1])


def run(ratio, peers, runs):
    """Measures both drives; returns the rows, and reports the ratios through `ratio`."""
    # KISS-SLAM writes no log: the outputs go to tmpfs where there is one, so that the ratio
    # measures the work, not this machine's disk (the final fsync stays).
    shm = Path("/dev/shm")
    out = (shm / "scanmap-bench-loops") if shm.is_dir() else CACHE / "out" / "loops"
    out.mkdir(parents=True, exist_ok=True)
    drives = {
        "loop, 1.4 laps": drive("loop", ["--route", "loop", "--laps", "1.4"]),
        "aliased street": drive("aliased", ["--route", "aliased", "--scans", "600"]),
    }
    slam = slam_pipeline() if peers else None
    rows, got = [], {}
    for name, (seq, bare, posed) in drives.items():
        truth = poses_of(seq / "truth" / "world_from_lidar.txt")
        scans = len(truth)
        commands = {
            "scanmap process": [BIN, "process", bare, "-o", out / "closed.mcap", "--json",
                                "--trajectory-out", out / "closed.tum"],
            "scanmap process --no-loop-closure": [BIN, "process", bare, "-o", out / "odometry.mcap", "-q",
                                                  "--no-loop-closure", "--trajectory-out", out / "odometry.tum"],
        }
        walls = {k: [] for k in commands}
        summary = None
        for _ in range(runs):
            for key, argv in commands.items():
                Path(argv[4]).unlink(missing_ok=True)
                wall, stdout = timed(argv)
                walls[key].append(wall)
                if key == "scanmap process":
                    summary = json.loads(stdout)
        timed([BIN, "process", posed, "-o", out / "truth.mcap", "-q"])
        true_map = map_quality(out / "truth.mcap", seq, False)
        apart = [math.dist(truth[c["scans"][0]][1], truth[c["scans"][1]][1]) for c in summary["loop_closures"]]
        for key, tum in (("scanmap process", out / "closed.tum"),
                         ("scanmap process --no-loop-closure", out / "odometry.tum")):
            quality = map_quality(out / ("closed.mcap" if tum.stem == "closed" else "odometry.mcap"), seq, True)
            row = {"drive": name, "command": key, "seconds": statistics.median(walls[key]),
                   "ate_m": ate(seq, tum), "revisit_m": revisit_error(seq, poses_of(tum)),
                   "precision": quality["precision"], "recall": quality["recall"],
                   "true_recall": true_map["recall"]}
            if key == "scanmap process":
                row["closures"] = len(apart)
                row["false_closures"] = sum(d > 5.0 for d in apart)
            row["scans_per_s"] = scans / row["seconds"]
            rows.append(row)
            got[(name, key)] = row
        if slam:
            work = out / "slam"
            slam_walls = []
            for _ in range(min(runs, 3)):
                shutil.rmtree(work, ignore_errors=True)
                work.mkdir()
                slam_walls.append(timed([slam, seq / "velodyne"], cwd=work)[0])
            latest = work / "slam_output" / "latest"
            metrics = (latest / "result_metrics.log").read_text()
            closures = next((int(line.split("|")[2]) for line in metrics.splitlines()
                             if "Number of closures" in line), None)
            row = {"drive": name, "command": "loop-closure peer: kiss_slam_pipeline",
                   "seconds": statistics.median(slam_walls), "closures": closures,
                   "ate_m": ate(seq, latest / "velodyne_poses_kitti.txt"),
                   "revisit_m": revisit_error(seq, poses_of(latest / "velodyne_poses_kitti.txt"))}
            row["scans_per_s"] = scans / row["seconds"]
            rows.append(row)
            got[(name, "slam")] = row
    report(ratio, got, peers)
    if out.parent == shm:
        shutil.rmtree(out, ignore_errors=True)
    return rows


def report(ratio, got, peers):
    loop, aliased = "loop, 1.4 laps", "aliased street"
    ours = got[(loop, "scanmap process")]
    alone = got[(loop, "scanmap process --no-loop-closure")]
    ratio("loop: closures found", ours["closures"], "≥ 1", ours["closures"] >= 1)
    ratio("loop: worst revisit error, m", ours["revisit_m"], "≤ 0.05", ours["revisit_m"] <= 0.05)
    v = ours["ate_m"] / alone["ate_m"]
    ratio("loop: ATE, loop closure / --no-loop-closure", v, "≤ 0.5", v <= 0.5)
    ratio("loop: map occupied precision", ours["precision"], "≥ 0.97", ours["precision"] >= 0.97)
    v = ours["recall"] / ours["true_recall"]
    ratio("loop: map recall / the true poses' map's", v, "≥ 0.95", v >= 0.95)
    flat = got[(aliased, "scanmap process")]
    ratio("aliased: closures between places > 5 m apart", flat["false_closures"], "= 0",
          flat["false_closures"] == 0)
    v = flat["seconds"] / got[(aliased, "scanmap process --no-loop-closure")]["seconds"]
    ratio("aliased (no revisit): time, loop closure / --no-loop-closure", v, "≤ 1.15", v <= 1.15)
    if peers:
        slam = got[(loop, "slam")]
        v = ours["ate_m"] / slam["ate_m"]
        ratio("loop: ATE, scanmap / KISS-SLAM", v, "≤ 0.5", v <= 0.5)
        v = ours["scans_per_s"] / slam["scans_per_s"]
        ratio("loop: scans/s (wall, all outputs), scanmap / KISS-SLAM", v, "≥ 3", v >= 3)


def print_rows(rows):
    print("\nLoop closure (synthetic 64-beam drives with truth, poses by scan matching):\n")
    print("| drive | command | s | scans/s | closures (> 5 m apart) | ATE m | worst revisit m "
          "| map precision | recall (true poses') |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        closures = "" if r.get("closures") is None else str(r["closures"])
        if "false_closures" in r:
            closures += f" ({r['false_closures']})"
        revisit = "" if r.get("revisit_m") is None else f"{r['revisit_m']:.3f}"
        quality = (f"{r['precision']:.3f} | {r['recall']:.3f} ({r['true_recall']:.3f})"
                   if "precision" in r else " | ")
        print(f"| {r['drive']} | {r['command']} | {r['seconds']:.2f} | {r['scans_per_s']:.1f} | {closures} "
              f"| {r['ate_m']:.3f} | {revisit} | {quality} |")
