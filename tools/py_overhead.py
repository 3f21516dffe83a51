#!/usr/bin/env python3
"""The Python package's overhead over the command line, for tools/bench.

    py_overhead.py SCANMAP_BIN LOG OUT_DIR [RUNS]

In one interpreter (as a notebook has it), alternates `scanmap process LOG` run as a command
and `scanmap.process(LOG)` called in-process, RUNS times each after one warm-up of each.
Prints a JSON line: the median seconds of each, and their ratio."""

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import scanmap


def main():
    binary, log, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    runs = int(sys.argv[4]) if len(sys.argv) > 4 else 5
    out.mkdir(parents=True, exist_ok=True)
    cli_out, py_out = out / "cli.mcap", out / "py.mcap"
    cli, py = [], []
    for k in range(runs + 1):
        cli_out.unlink(missing_ok=True)
        started = time.perf_counter()
        subprocess.run([binary, "process", log, "-o", cli_out, "-q"], check=True)
        wall_cli = time.perf_counter() - started
        py_out.unlink(missing_ok=True)
        started = time.perf_counter()
        scanmap.process(log, py_out, quiet=True)
        wall_py = time.perf_counter() - started
        if k:  # the first round warms the page cache and the interpreter
            cli.append(wall_cli)
            py.append(wall_py)
    same = cli_out.read_bytes() == py_out.read_bytes()
    c, p = statistics.median(cli), statistics.median(py)
    print(json.dumps({"cli_s": c, "python_s": p, "ratio": p / c, "identical": same}))


main()
