"""The Rust side of scanmap (see scanmap/__init__.py for the functions to use)."""

from collections.abc import Iterator
from typing import Any

class ScanmapError(Exception):
    """An error of scanmap's, with the message the command line prints."""

def run(argv: list[str]) -> str:
    """Runs `scanmap ARGV…` (convert, process of one log, or info); its summary as JSON."""

def output_name(path: str) -> str:
    """The file name `process --out-dir` gives the output of the log at `path`."""

def messages(path: str, kind: str, topic: str | None = None) -> Iterator[Any]:
    """The messages of `topic` in a log, decoded as `kind` ("grid", "cloud" or "path")."""

def octomap(path: str) -> tuple[float, bytes, bytes]:
    """The tree of a .bt file or of a log's last /scanmap/octomap: resolution, and the occupied
    and free voxel centres as packed little-endian float64 x y z."""
