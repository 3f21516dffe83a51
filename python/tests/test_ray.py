"""scanmap.ray on a real local Ray cluster: a head node and a second worker node, one CPU
each, started with `ray start` and stopped by the test itself, failing or not."""

import filecmp
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from conftest import run

RAY = Path(sys.executable).parent / "ray"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    """`ray start --head` and a second node joining it, each with one CPU; the address. The
    cluster uses token authentication, Ray's default, with a token of its own that this
    process (the driver) is given too."""
    port = free_port()
    address = f"127.0.0.1:{port}"
    token = tmp_path / "auth_token"
    token.write_text(os.urandom(32).hex())
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    env = dict(os.environ)
    common = ["--num-cpus", "1", "--disable-usage-stats", "--node-ip-address", "127.0.0.1"]

    def ray(*args):
        done = subprocess.run([RAY, *args], capture_output=True, text=True, env=env, timeout=180)
        assert done.returncode == 0, f"ray {' '.join(args)}:\n{done.stdout}\n{done.stderr}"

    # Ray's sockets live under its temp dir, and a socket's path has at most 107 bytes.
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")
    try:
        ray("start", "--head", "--port", str(port), "--include-dashboard", "false",
            "--temp-dir", temp, *common)
        ray("start", "--address", address, *common)
        yield address
    finally:
        subprocess.run([RAY, "stop", "--force"], capture_output=True, env=env, timeout=180)
        shutil.rmtree(temp, ignore_errors=True)


def test_eight_logs_on_two_nodes_match_the_command_line_and_the_corrupt_one_is_a_row(
        cli, drive, tmp_path, cluster):
    import ray

    import scanmap.ray

    logs = []
    for k in range(8):
        log = tmp_path / f"log{k}.mcap"
        if k == 5:
            log.write_bytes(b"\x89MCAP0\r\n" + os.urandom(4096))  # a log that is not one
        else:
            shutil.copy(drive["log"], log)
        logs.append(log)
    ray.init(address=cluster)
    try:
        assert len(ray.nodes()) == 2
        assert ray.cluster_resources()["CPU"] == 2
        rows = scanmap.ray.process_logs(logs, tmp_path / "out", poses="tf")
    finally:
        ray.shutdown()
    assert [r["input"] for r in rows] == [str(p) for p in logs]
    for k, row in enumerate(rows):
        if k == 5:
            assert row["status"] == "failed"
            assert row["output"] is None
            assert "log5.mcap" in row["error"], row
            assert not (tmp_path / "out" / "log5.mcap").exists()
            continue
        assert row["status"] == "ok", row
        assert row["error"] is None
        assert row["scans"] == 12
        assert row["seconds"] > 0
        expected = tmp_path / f"cli{k}.mcap"
        assert run(cli, "process", logs[k], "-o", expected, "-q", "--poses", "tf").returncode == 0
        assert filecmp.cmp(row["output"], expected, shallow=False), row
