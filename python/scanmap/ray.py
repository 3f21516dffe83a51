"""Processing fleets of logs on a Ray cluster: one Ray task per log.

Each task runs ``scanmap.process`` on one log, single-threaded inside (one Ray CPU), and
returns a row: input, output, status (``ok`` or ``failed``), error, scans, seconds. A log
that fails is a row with its error; the job goes on. Inputs and outputs are paths on a file
system every node sees (NFS, a mounted bucket).

>>> from scanmap.ray import process_logs
>>> rows = process_logs(["a.mcap", "b.bag"], "/shared/maps", poses="tf")   # doctest: +SKIP
"""

from __future__ import annotations

import os
import time
from typing import Any


_CORES = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []


def _take_a_core():
    """Pins this worker process (every thread of it, and so the threads it starts) to a core
    no other task on this node holds, by a lock file per core; returns the held lock, or None
    where there is none free or no affinity to set. Ray's `num_cpus=1` schedules a task on a
    CPU but does not keep its threads there: scanmap's reader, voxel and pool threads would
    spread over every core, and tasks would slow each other down."""
    if not _CORES:
        return None
    import fcntl
    import tempfile

    locks = os.path.join(tempfile.gettempdir(), f"scanmap-cores-{os.getuid()}")
    os.makedirs(locks, exist_ok=True)
    for core in _CORES:
        lock = open(os.path.join(locks, f"{core}.lock"), "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        _pin({core})
        return lock
    return None


def _pin(cores):
    for thread in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(thread), cores)
        except OSError:
            pass  # a thread that ended meanwhile


def _process_one(path: str, out_dir: str, options: dict[str, Any]) -> dict[str, Any]:
    # One thread for scanmap's pool inside a one-CPU task (read before the pool's first use
    # in this worker process), and the whole process on one core.
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    core = _take_a_core()
    try:
        return _run_one(path, out_dir, options)
    finally:
        if core is not None:
            _pin(set(_CORES))
            core.close()


def _run_one(path: str, out_dir: str, options: dict[str, Any]) -> dict[str, Any]:
    import scanmap

    output = os.path.join(out_dir, scanmap._scanmap.output_name(path))
    started = time.perf_counter()
    row: dict[str, Any] = {"input": path, "output": output, "status": "ok", "error": None,
                           "scans": 0, "seconds": 0.0}
    try:
        summary = scanmap.process(path, output, **options)
        row["scans"] = summary["scans"]
    except Exception as e:  # noqa: BLE001 - every failure is the log's row, never the job's
        row.update(status="failed", error=str(e), output=None)
    row["seconds"] = time.perf_counter() - started
    return row


def process_logs(paths: list[str | os.PathLike], out_dir: str | os.PathLike,
                 **options: Any) -> list[dict[str, Any]]:
    """Processes each log of ``paths`` into ``out_dir`` (created if needed) as a Ray task of
    one CPU, with ``scanmap.process``'s options; returns a row per log, in the order given.
    Connects to the running cluster (``ray.init(address="auto")``) unless Ray is initialized
    already."""
    import ray

    from ._scanmap import output_name

    if not ray.is_initialized():
        ray.init(address="auto")
    out = os.fspath(out_dir)
    names: dict[str, str] = {}
    for p in map(os.fspath, paths):
        other = names.setdefault(output_name(p), p)
        if other != p:
            raise ValueError(f"{other} and {p} would both be written to "
                             f"{os.path.join(out, output_name(p))}")
    os.makedirs(out, exist_ok=True)
    task = ray.remote(num_cpus=1, max_retries=0)(_process_one)
    pending = [task.remote(os.fspath(p), out, options) for p in paths]
    return ray.get(pending)
