"""`tools/bench --baseline REV`: the main rows of the bench, paired against another commit.

Builds REV (a commit, a tag, a branch) from `git archive` into target/bench/baseline/<sha>/ with
its own target folder (target/bench/baseline/target, shared by every baseline, so a second
baseline builds only the crate; the first compiles every dependency, 10–15 minutes on 2
cores), then runs each row's command with the baseline's binary and
this checkout's, alternated A B A B, `pairs` times after one warm-up of each. Outputs go to
/dev/shm where it exists, so the disk is not what is measured. For each row it prints both
medians and the ratio this checkout / baseline of wall time and of CPU time (user + system):
the median of the per-pair ratios, with their range. With `load`, a busy loop at nice 19 runs
beside every command, as another program's background work would on a user's machine.

The rows:
- convert: the 30-scan KITTI-size sequence into MCAP;
- process with TF: its converted log (poses from TF, every output);
- process of a bare log: 200 64-beam scans converted without poses (scan matching and loop
  closure; the drive does not come back);
- process --map-3d: the log with TF and the 3D map;
- view --save: the processed log into a Rerun recording.
"""

import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / "target" / "bench"
BIN = ROOT / "target" / "release" / "scanmap"


def build_baseline(rev):
    """The baseline's binary, built once per commit."""
    sha = subprocess.run(["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=ROOT,
                         capture_output=True, text=True)
    if sha.returncode != 0:
        sys.exit(f"bench: --baseline {rev}: not a commit here ({sha.stderr.strip()})")
    sha = sha.stdout.strip()
    src = CACHE / "baseline" / sha[:12]
    if not (src / "Cargo.toml").exists():
        shutil.rmtree(src, ignore_errors=True)
        src.mkdir(parents=True)
        archive = subprocess.Popen(["git", "archive", sha], cwd=ROOT, stdout=subprocess.PIPE)
        subprocess.run(["tar", "-x", "-C", src], stdin=archive.stdout, check=True)
        if archive.wait() != 0:
            sys.exit(f"bench: git archive {sha} failed")
    target = CACHE / "baseline" / "target"
    binary = src / "scanmap"
    if binary.exists():
        return sha, binary
    print(f"bench: building the baseline {rev} ({sha[:12]}) in {target}", file=sys.stderr)
    env = dict(os.environ, CARGO_TARGET_DIR=str(target))
    # Every baseline is the same package to cargo, and its dep-info names the last baseline's
    # sources, unchanged: without this, cargo would call that binary fresh.
    subprocess.run(["cargo", "clean", "--release", "--quiet", "-p", "scanmap"], cwd=src, env=env,
                   check=True)
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=src, env=env, check=True)
    built = target / "release" / "scanmap"
    # The shared target folder holds the last baseline built: each keeps its own copy.
    shutil.copy2(built, binary)
    return sha, binary


class Unsupported(Exception):
    """The baseline does not know the command (clap's usage error, exit 2)."""


def measured(argv, env):
    """Runs argv: (wall s, CPU s of the process and its children). Fails loudly, but for a
    usage error, which raises Unsupported."""
    start = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    stderr = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    code = os.waitstatus_to_exitcode(status)
    if code == 2 and "Usage:" in stderr:
        raise Unsupported(stderr.strip().splitlines()[0])
    if code != 0:
        sys.exit(f"bench: {' '.join(map(str, argv))} exited {code}:\n{stderr[-3000:]}")
    return wall, usage.ru_utime + usage.ru_stime


def bare_log(binary, scans=200):
    """A cached drive of `scans` 64-beam scans along a street, converted without its poses."""
    seq = CACHE / f"baseline-bare-{scans}"
    log = CACHE / f"baseline-bare-{scans}.mcap"
    if not (seq / "times.txt").exists():
        shutil.rmtree(seq, ignore_errors=True)
        subprocess.run([binary, "synth", seq, "--scans", str(scans), "--quiet"], check=True)
        log.unlink(missing_ok=True)
    if not log.exists():
        hidden, kept = seq / "poses.txt", seq / "poses.kept"
        hidden.rename(kept)
        try:
            subprocess.run([binary, "convert", seq, "-o", log, "-q"], check=True)
        finally:
            kept.rename(hidden)
    return log


def rows(seq, log, bare, out):
    """Each row: its name and, for a binary, its command and output."""
    processed = CACHE / "baseline-processed.mcap"
    if not processed.exists():
        subprocess.run([BIN, "process", log, "-o", processed, "-q"], check=True)
    return {
        "convert": lambda b: ([b, "convert", seq, "-o", out / "c.mcap", "-q"], out / "c.mcap"),
        "process (TF)": lambda b: ([b, "process", log, "-o", out / "p.mcap", "-q"], out / "p.mcap"),
        "process (bare log)": lambda b: ([b, "process", bare, "-o", out / "b.mcap", "-q"], out / "b.mcap"),
        "process --map-3d": lambda b: (
            [b, "process", log, "-o", out / "m.mcap", "-q", "--map-3d"], out / "m.mcap"),
        "view --save": lambda b: ([b, "view", processed, "--save", out / "v.rrd", "-q"], out / "v.rrd"),
    }


def spread(values):
    return f"{statistics.median(values):.3f} [{min(values):.3f}–{max(values):.3f}]"


def run(rev, pairs, load, seq, log):
    """Builds `rev`, runs the rows paired, prints the table; returns its rows as dicts."""
    sha, old = build_baseline(rev)
    bare = bare_log(BIN)
    shm = Path("/dev/shm")
    out = Path(shm if shm.is_dir() else CACHE) / f"scanmap-baseline-{os.getpid()}"
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, RERUN_ANALYTICS="0")
    busy = None
    if load:
        busy = subprocess.Popen(["nice", "-n", "19", "sh", "-c", "while :; do :; done"])
    table = []
    try:
        for name, command in rows(seq, log, bare, out).items():
            times = {"old": [], "new": []}
            try:
                for i in range(pairs + 1):
                    for side, binary in (("old", old), ("new", BIN)):
                        argv, output = command(binary)
                        output.unlink(missing_ok=True)
                        figures = measured(argv, env)
                        if i > 0:  # the first round warms the page cache
                            times[side].append(figures)
            except Unsupported as e:
                print(f"bench: {name}: not in {rev} ({e})", file=sys.stderr)
                table.append({"row": name, "unsupported": str(e)})
                continue
            wall = [n[0] / o[0] for o, n in zip(times["old"], times["new"])]
            cpu = [n[1] / o[1] for o, n in zip(times["old"], times["new"])]
            table.append({
                "row": name,
                "baseline_s": statistics.median(t[0] for t in times["old"]),
                "new_s": statistics.median(t[0] for t in times["new"]),
                "wall_ratio": statistics.median(wall),
                "wall_range": [min(wall), max(wall)],
                "cpu_ratio": statistics.median(cpu),
                "cpu_range": [min(cpu), max(cpu)],
                "wall_spread": spread(wall),
                "cpu_spread": spread(cpu),
            })
            print(f"bench: {name}: wall {spread(wall)}, CPU {spread(cpu)}", file=sys.stderr)
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
        shutil.rmtree(out, ignore_errors=True)
    beside = ", a nice-19 busy loop beside" if load else ""
    print(f"\n## Against {rev} ({sha[:12]}): {pairs} pairs, A B A B{beside}\n")
    print("| row | baseline s | this s | wall this / baseline [range] | CPU this / baseline [range] |")
    print("|---|---:|---:|---:|---:|")
    for r in table:
        if "unsupported" in r:
            print(f"| {r['row']} | | | not in the baseline | |")
            continue
        print(f"| {r['row']} | {r['baseline_s']:.3f} | {r['new_s']:.3f} | {r['wall_spread']} | {r['cpu_spread']} |")
    return table
