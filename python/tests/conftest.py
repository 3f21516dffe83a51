"""Fixtures: the scanmap command line next to the package (target/release/scanmap, built by
tools/test before these run), and small synthetic logs it writes."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli() -> Path:
    path = Path(os.environ.get("SCANMAP_BIN", ROOT / "target" / "release" / "scanmap"))
    if not path.is_file():
        pytest.fail(f"no scanmap command line at {path}: build it first (cargo build --release)")
    return path


def run(cli: Path, *args) -> subprocess.CompletedProcess:
    return subprocess.run([str(cli), *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="session")
def drive(cli, tmp_path_factory) -> dict[str, Path]:
    """A 12-scan 16-beam synthetic drive: its KITTI sequence and the log `convert` made."""
    dir = tmp_path_factory.mktemp("drive")
    seq = dir / "seq"
    done = run(cli, "synth", seq, "--scans", 12, "--beams", 16, "--azimuth-steps", 600, "-q")
    assert done.returncode == 0, done.stderr
    log = dir / "drive.mcap"
    done = run(cli, "convert", seq, "-o", log, "-q")
    assert done.returncode == 0, done.stderr
    return {"dir": dir, "seq": seq, "log": log}


@pytest.fixture(scope="session")
def processed(cli, drive) -> dict[str, Path]:
    """The drive processed by the command line, with its trajectory file."""
    out = drive["dir"] / "cli-processed.mcap"
    tum = drive["dir"] / "cli.tum"
    done = run(cli, "process", drive["log"], "-o", out, "-q", "--trajectory-out", tum)
    assert done.returncode == 0, done.stderr
    return {"log": out, "tum": tum}
