#!/usr/bin/env python3
"""Batch throughput of scanmap.ray on a local Ray instance of N CPUs, for tools/bench.

    ray_bench.py N_CPUS OUT_DIR LOG...

Starts Ray with N_CPUS worker CPUs, warms its workers up (each imports scanmap), then times
scanmap.ray.process_logs over the logs. Prints a JSON line: cpus, logs, seconds, failed."""

import json
import os
import sys
import tempfile
import time

import ray

import scanmap.ray


def warm():
    import scanmap  # noqa: F401 - the import is the warm-up
    return os.getpid()


def main():
    cpus, out, logs = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    temp = tempfile.mkdtemp(prefix="rb", dir="/tmp")
    ray.init(num_cpus=cpus, include_dashboard=False, _temp_dir=temp, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(warm)
        ray.get([task.remote() for _ in range(2 * cpus)])
        started = time.perf_counter()
        rows = scanmap.ray.process_logs(logs, out)
        seconds = time.perf_counter() - started
    finally:
        ray.shutdown()
    failed = [r for r in rows if r["status"] != "ok"]
    print(json.dumps({"cpus": cpus, "logs": len(logs), "seconds": seconds, "failed": len(failed),
                      "errors": [r["error"] for r in failed]}))


main()
