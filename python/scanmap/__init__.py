"""scanmap from Python: LiDAR logs into MCAP, and maps out of them.

The functions run scanmap's own commands, in this process, with the command line's
parameters and defaults: a keyword ``cloud_topic="/points"`` is the flag ``--cloud-topic
/points``, ``strict=True`` is ``--strict``, ``windows=[5, 10]`` is ``--windows 5,10``. They
return the summary ``--json`` prints, as a dict. Errors raise :class:`ScanmapError` with the
message the command line prints. The GIL is released while scanmap works, and Ctrl-C stops a
run cleanly: nothing is left under the output's name.

The readers give numpy arrays: grids as int8 (-1 unknown, 0 free … 100 occupied, row 0 at
the lowest y), clouds as N×k float32 with their field names, the trajectory as N×8 float64.
They read every log form ``process`` reads (MCAP, ROS 1 ``.bag``, ROS 2 bags).

>>> import scanmap
>>> summary = scanmap.process("drive.mcap", "drive-map.mcap", poses="tf")   # doctest: +SKIP
>>> for stamp, cells, origin, resolution in scanmap.read_grids("drive-map.mcap"):  # doctest: +SKIP
...     print(stamp, cells.shape, (cells == 100).sum())
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np

from . import _scanmap
from ._scanmap import ScanmapError

__all__ = [
    "Cloud",
    "Grid",
    "Octomap",
    "ScanmapError",
    "convert",
    "info",
    "process",
    "read_clouds",
    "read_grids",
    "read_octomap",
    "read_trajectory",
    "synth",
]

PathLike = str | os.PathLike


def _flags(options: dict[str, Any]) -> list[str]:
    """Keyword options as command-line flags (see the module's docstring)."""
    flags: list[str] = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            flags.append(flag)
        elif isinstance(value, (list, tuple)):
            flags += [flag, ",".join(str(v) for v in value)]
        else:
            flags += [flag, os.fspath(value) if isinstance(value, os.PathLike) else str(value)]
    return flags


def _run(argv: list[str]) -> dict[str, Any]:
    return json.loads(_scanmap.run(argv))


def convert(seq_dir: PathLike, out: PathLike, **options: Any) -> dict[str, Any]:
    """``scanmap convert SEQ_DIR -o OUT``: a dataset (KITTI odometry sequence, KITTI raw
    drive, folder of PCD or PLY scans) into one ROS 2 MCAP log. Options are ``convert``'s
    flags (``format``, ``poses``, ``times``, ``rate``, ``start_time``, ``compression``,
    ``compression_level``, ``chunk_size``). Returns the summary: scans, points, bytes,
    seconds, warnings."""
    return _run(["convert", os.fspath(seq_dir), "-o", os.fspath(out), *_flags(options)])


def process(inp: PathLike, out: PathLike, **options: Any) -> dict[str, Any]:
    """``scanmap process INP -o OUT``: maps a log (any form) into a new MCAP log with every
    input message and the registered clouds, grids, map, trajectory and voxel cloud. Options
    are ``process``'s flags (``cloud_topic``, ``world_frame``, ``poses``, ``method``,
    ``resolution``, ``extent``, ``windows``, ``map_every``, ``voxel``, ``png_dir``,
    ``trajectory_out``, ``strict``, ``compression``, …). Returns the summary: scans mapped,
    clouds skipped and why, messages copied and added, seconds, warnings."""
    return _run(["process", os.fspath(inp), "-o", os.fspath(out), *_flags(options)])


def synth(out_dir: PathLike, **options: Any) -> dict[str, Any]:
    """``scanmap synth OUT_DIR``: a synthetic street drive as a KITTI sequence, with its
    ground truth. Options are ``synth``'s flags (``scans``, ``seed``, ``beams``,
    ``azimuth_steps``, ``turn_rate``, ``motion_distortion``)."""
    return _run(["synth", os.fspath(out_dir), *_flags(options)])


def info(path: PathLike) -> dict[str, Any]:
    """``scanmap info PATH --json``: profile, time range, channels with their counts and rates,
    chunks by compression."""
    return _run(["info", os.fspath(path), "--json"])


class Grid(NamedTuple):
    """An occupancy grid message."""

    stamp: float
    """Its header's stamp, seconds."""
    cells: np.ndarray
    """int8, shape (height, width); -1 unknown, 0 free … 100 occupied; row 0 at the lowest y."""
    origin: tuple[float, float, float]
    """The world position of cell (0, 0)'s corner, m."""
    resolution: float
    """The side of a cell, m."""


def read_grids(path: PathLike, topic: str = "/scanmap/grid/map") -> Iterator[Grid]:
    """Every ``nav_msgs/OccupancyGrid`` on ``topic`` of a log, in log-time order:
    ``/scanmap/grid/map`` (the cumulative map, the default), ``/scanmap/grid/scan`` or
    ``/scanmap/grid/window_N``."""
    for stamp, _frame, width, height, resolution, origin, cells in _scanmap.messages(
        os.fspath(path), "grid", topic
    ):
        array = np.frombuffer(cells, dtype=np.int8).reshape(height, width)
        yield Grid(stamp, array, (origin[0], origin[1], origin[2]), float(resolution))


class Cloud(NamedTuple):
    """A point cloud message."""

    stamp: float
    """Its header's stamp, seconds."""
    frame: str
    """Its header's frame."""
    points: np.ndarray
    """float32, shape (N, k): every point, every numeric field as float32."""
    fields: list[str]
    """The k field names (a field of count c gives name_0 … name_{c-1})."""


def read_clouds(path: PathLike, topic: str | None = None) -> Iterator[Cloud]:
    """Every ``sensor_msgs/PointCloud2`` on ``topic`` (default: the log's only PointCloud2
    topic but scanmap's own) in log-time order, every point kept (NaN included)."""
    for stamp, frame, names, count, values in _scanmap.messages(os.fspath(path), "cloud", topic):
        array = np.frombuffer(values, dtype="<f4").reshape(count, len(names))
        yield Cloud(stamp, frame, array, list(names))


class Octomap(NamedTuple):
    """A 3D occupancy map: OctoMap's tree, its pruned leaves expanded to voxels."""

    occupied: np.ndarray
    """float64, shape (N, 3): the centre of each occupied voxel, m."""
    free: np.ndarray
    """float64, shape (M, 3): the centre of each free voxel, m."""
    resolution: float
    """The edge of a voxel, m."""


def read_octomap(path: PathLike) -> Octomap:
    """The 3D map in an OctoMap ``.bt`` file (``process --octomap-out``, or any OctoMap binary
    tree), or the last ``/scanmap/octomap`` message of a log that ``process --map-3d`` wrote."""
    resolution, occupied, free = _scanmap.octomap(os.fspath(path))
    return Octomap(
        np.frombuffer(occupied, dtype="<f8").reshape(-1, 3),
        np.frombuffer(free, dtype="<f8").reshape(-1, 3),
        float(resolution),
    )


TRAJECTORY_COLUMNS = ["stamp", "x", "y", "z", "qx", "qy", "qz", "qw"]


def read_trajectory(path: PathLike, topic: str = "/scanmap/trajectory", as_dataframe: bool = False):
    """The sensor's poses in a processed log: the last ``nav_msgs/Path`` on ``topic``, as an
    N×8 float64 array of stamp (s), x, y, z, qx, qy, qz, qw, or with ``as_dataframe`` a pandas
    DataFrame with those columns."""
    poses = None
    for poses in _scanmap.messages(os.fspath(path), "path", topic):
        pass
    if poses is None:
        raise ScanmapError(f"{os.fspath(path)}: no message on {topic}")
    array = np.array(poses, dtype=np.float64).reshape(-1, 8)
    if as_dataframe:
        import pandas as pd

        return pd.DataFrame(array, columns=TRAJECTORY_COLUMNS)
    return array
