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
from pathlib import Path
from typing import Any


def _output_name(path: str) -> str:
    """The output's file name, as ``process --out-dir`` names it."""
    p = Path(path)
    if p.is_dir():
        return p.name + ".mcap"
    if p.name == "metadata.yaml":
        return p.resolve().parent.name + ".mcap"
    return p.with_suffix(".mcap").name


def _process_one(path: str, out_dir: str, options: dict[str, Any]) -> dict[str, Any]:
    # One thread for scanmap's pool inside a one-CPU task (read before the pool's first use
    # in this worker process).
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    import scanmap

    output = os.path.join(out_dir, _output_name(path))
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

    if not ray.is_initialized():
        ray.init(address="auto")
    out = os.fspath(out_dir)
    names: dict[str, str] = {}
    for p in map(os.fspath, paths):
        other = names.setdefault(_output_name(p), p)
        if other != p:
            raise ValueError(f"{other} and {p} would both be written to "
                             f"{os.path.join(out, _output_name(p))}")
    os.makedirs(out, exist_ok=True)
    task = ray.remote(num_cpus=1, max_retries=0)(_process_one)
    pending = [task.remote(os.fspath(p), out, options) for p in paths]
    return ray.get(pending)
