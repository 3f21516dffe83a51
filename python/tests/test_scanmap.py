"""The Python package against the command line it wraps and against independent readers
(mcap-ros2-support, numpy on the .bin files)."""

import filecmp
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

import scanmap
from conftest import run


def test_process_from_python_writes_the_bytes_the_command_line_writes(drive, processed, tmp_path):
    out = tmp_path / "py.mcap"
    summary = scanmap.process(drive["log"], out, trajectory_out=tmp_path / "py.tum")
    assert summary["scans"] == 12
    assert summary["output"] == str(out)
    assert filecmp.cmp(out, processed["log"], shallow=False)
    assert filecmp.cmp(tmp_path / "py.tum", processed["tum"], shallow=False)


def test_convert_and_info_mirror_the_command_line(cli, drive, tmp_path):
    out = tmp_path / "c.mcap"
    summary = scanmap.convert(drive["seq"], out, compression="lz4")
    assert summary["scans"] == 12
    cli_out = tmp_path / "cli.mcap"
    assert run(cli, "convert", drive["seq"], "-o", cli_out, "-q", "--compression", "lz4").returncode == 0
    assert filecmp.cmp(out, cli_out, shallow=False)
    info = scanmap.info(out)
    assert info["profile"] == "ros2"
    assert info["compression"]["lz4"]["chunks"] >= 1
    assert {c["topic"] for c in info["channels"]} >= {"/kitti/velodyne_points", "/tf"}


def test_options_follow_the_flags_and_bad_ones_raise_the_command_lines_message(cli, drive, tmp_path):
    summary = scanmap.process(drive["log"], tmp_path / "w.mcap", windows=[3, 7], poses="tf",
                              method="height-count", strict=True)
    assert summary["method"] == "height-count"
    topics = {c["topic"] for c in scanmap.info(tmp_path / "w.mcap")["channels"]}
    assert {"/scanmap/grid/window_3", "/scanmap/grid/window_7"} <= topics
    with pytest.raises(scanmap.ScanmapError) as raised:
        scanmap.process(tmp_path / "missing.mcap", tmp_path / "m.mcap")
    cli_err = run(cli, "process", tmp_path / "missing.mcap", "-o", tmp_path / "m.mcap").stderr
    # The command line prints "error: " and each cause on a line of its own, as raised here.
    assert cli_err.startswith("error: ")
    assert cli_err.removeprefix("error: ").strip() == str(raised.value).strip()
    assert not (tmp_path / "m.mcap").exists()
    with pytest.raises(scanmap.ScanmapError, match="unexpected argument '--no-such-flag'"):
        scanmap.process(drive["log"], tmp_path / "x.mcap", no_such_flag=1)


def decoded(log, topic):
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [m for _, c, _, m in reader.iter_decoded_messages(topics=[topic])]


def test_grids_are_the_messages_mcap_ros2_decodes(processed):
    for topic in ["/scanmap/grid/scan", "/scanmap/grid/map"]:
        ours = list(scanmap.read_grids(processed["log"], topic))
        theirs = decoded(processed["log"], topic)
        assert len(ours) == len(theirs) > 0
        for grid, m in zip(ours, theirs):
            assert grid.cells.dtype == np.int8
            assert grid.cells.shape == (m.info.height, m.info.width)
            np.testing.assert_array_equal(grid.cells.ravel(), np.array(m.data, dtype=np.int8))
            assert grid.stamp == pytest.approx(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
            assert grid.origin == (m.info.origin.position.x, m.info.origin.position.y,
                                   m.info.origin.position.z)
            assert grid.resolution == pytest.approx(m.info.resolution)
    occupied = (ours[-1].cells > 50).sum()
    assert 0 < occupied < ours[-1].cells.size


def test_the_trajectory_is_the_command_lines_tum_file(processed):
    ours = scanmap.read_trajectory(processed["log"])
    tum = np.loadtxt(processed["tum"])
    assert ours.shape == tum.shape == (12, 8)
    np.testing.assert_allclose(ours, tum, rtol=0, atol=1e-6)
    frame = scanmap.read_trajectory(processed["log"], as_dataframe=True)
    assert list(frame.columns) == scanmap.TRAJECTORY_COLUMNS
    assert len(frame) == 12


def voxel_keys(centres, resolution):
    return {tuple(k) for k in np.floor(centres / resolution).astype(np.int64)}


def test_the_3d_map_is_the_tree_pyoctomap_reads_from_the_bt_file_and_the_log(cli, drive, tmp_path):
    import pyoctomap
    out, bt = tmp_path / "3d.mcap", tmp_path / "map.bt"
    done = run(cli, "process", drive["log"], "-o", out, "-q", "--poses", "tf", "--octomap-out", bt)
    assert done.returncode == 0, done.stderr
    ours = scanmap.read_octomap(bt)
    assert ours.resolution == pytest.approx(0.2)
    assert ours.occupied.dtype == np.float64 and ours.occupied.shape[1] == 3
    assert len(ours.occupied) > 1000 and len(ours.free) > len(ours.occupied)
    theirs = pyoctomap.OcTree(0.1)
    assert theirs.readBinary(str(bt))
    occupied, free = set(), set()
    res = theirs.getResolution()
    for it in theirs.begin_leafs():
        n = round(it.getSize() / res)
        corner = np.array(it.getCoordinate()) - it.getSize() / 2
        base = np.floor(corner / res + 0.5).astype(np.int64)
        keys = {tuple(base + [i, j, k]) for i in range(n) for j in range(n) for k in range(n)}
        (occupied if theirs.isNodeOccupied(it.current_node) else free).update(keys)
    assert voxel_keys(ours.occupied, res) == occupied
    assert voxel_keys(ours.free, res) == free
    # The log's last /scanmap/octomap holds the same tree.
    from_log = scanmap.read_octomap(out)
    np.testing.assert_array_equal(from_log.occupied, ours.occupied)
    np.testing.assert_array_equal(from_log.free, ours.free)
    with pytest.raises(scanmap.ScanmapError, match="/scanmap/octomap"):
        scanmap.read_octomap(drive["log"])


def test_clouds_are_the_scan_files_points(drive):
    bins = sorted((drive["seq"] / "velodyne").glob("*.bin"))
    clouds = list(scanmap.read_clouds(drive["log"]))
    assert len(clouds) == len(bins)
    for cloud, path in zip(clouds, bins):
        assert cloud.fields == ["x", "y", "z", "intensity"]
        assert cloud.frame == "velodyne"
        np.testing.assert_array_equal(cloud.points, np.fromfile(path, dtype="<f4").reshape(-1, 4))


def test_work_runs_without_the_gil(drive, tmp_path):
    ticks = 0
    done = threading.Event()

    def work():
        scanmap.process(drive["log"], tmp_path / "gil.mcap", poses="odometry")
        done.set()

    thread = threading.Thread(target=work)
    started = time.perf_counter()
    thread.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    thread.join()
    elapsed = time.perf_counter() - started
    # This thread kept running all along: with the GIL held through the run it would tick
    # once or twice. (A busy machine slows the ticks, and the run with them.)
    assert ticks >= 50, (ticks, elapsed)


def test_ctrl_c_stops_a_run_and_leaves_no_output(cli, tmp_path):
    seq, log = tmp_path / "long", tmp_path / "long.mcap"
    assert run(cli, "synth", seq, "--scans", 300, "--beams", 16, "--azimuth-steps", 900, "-q").returncode == 0
    assert run(cli, "convert", seq, "-o", log, "-q").returncode == 0
    out = tmp_path / "interrupted.mcap"
    script = (f"import scanmap\ntry:\n    scanmap.process({str(log)!r}, {str(out)!r}, poses='odometry')\n"
              "except KeyboardInterrupt:\n    print('interrupted')\n")
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)

    def temporary():
        return [p.name for p in tmp_path.iterdir() if p.name.startswith(".interrupted")]

    # The interrupt goes once the run is under way, inside the try: its temporary output
    # exists (however slow the machine is to import and start).
    while not temporary():
        assert child.poll() is None, "the run ended before it wrote anything"
        time.sleep(0.002)
    child.send_signal(signal.SIGINT)
    stdout, _ = child.communicate(timeout=300)
    # Stopped mid-run: an interrupt seen only at the end would have put the output in place.
    assert stdout.strip() == "interrupted"
    assert not out.exists()
    assert temporary() == []


def test_the_example_renders_its_picture(tmp_path):
    example = Path(__file__).resolve().parents[1] / "examples" / "map_demo.py"
    done = subprocess.run([sys.executable, str(example), str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    picture = tmp_path / "map_demo.png"
    from PIL import Image

    with Image.open(picture) as image:
        assert image.size == (1000, 500)
        pixels = np.asarray(image.convert("L"))
    assert pixels.std() > 10  # a picture, not a blank page
    rows = [line.split() for line in done.stdout.splitlines() if line[:4].strip().isdigit()]
    assert len(rows) == 20
    for _, free, occupied, unknown in rows:
        assert abs(float(free) + float(occupied) + float(unknown) - 100) < 0.2
