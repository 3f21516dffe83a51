"""A notebook's worth of scanmap in Python: make a demo log, map it, plot the map and the
trajectory, and print how much of each scan's grid is free, occupied and unknown.

    python python/examples/map_demo.py [OUT_DIR]

Writes OUT_DIR/map_demo.png (default: ./scanmap-python-demo/) and prints a table."""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt
import numpy as np

import scanmap

out = Path(sys.argv[1] if len(sys.argv) > 1 else "scanmap-python-demo")
out.mkdir(parents=True, exist_ok=True)

# 1. A demo log: a synthetic 20-scan street drive, converted to MCAP, then mapped.
scanmap.synth(out / "sequence", scans=20, beams=32, azimuth_steps=1000)
scanmap.convert(out / "sequence", out / "demo.mcap")
summary = scanmap.process(out / "demo.mcap", out / "demo-map.mcap")
print(f"mapped {summary['scans']} scans in {summary['seconds']:.2f} s")

# 2. The final map: the last message on /scanmap/grid/map.
*_, final = scanmap.read_grids(out / "demo-map.mcap")
height, width = final.cells.shape
x0, y0, _ = final.origin
extent = [x0, x0 + width * final.resolution, y0, y0 + height * final.resolution]
shade = np.where(final.cells < 0, 0.5, 1.0 - final.cells / 100.0)  # map_server colours

# 3. The trajectory, over the map.
poses = scanmap.read_trajectory(out / "demo-map.mcap")

figure, (left, right) = plt.subplots(1, 2, figsize=(10, 5), dpi=100)
left.imshow(shade, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent)
left.plot(poses[:, 1], poses[:, 2], "r-", label="trajectory")
left.set_title("map and trajectory")
left.set_xlabel("x (m)")
left.set_ylabel("y (m)")
left.legend()
right.plot(poses[:, 0] - poses[0, 0], np.hypot(*np.diff(poses[:, 1:3], axis=0, prepend=poses[:1, 1:3]).T))
right.set_title("distance per scan")
right.set_xlabel("time (s)")
right.set_ylabel("m")
figure.tight_layout()
figure.savefig(out / "map_demo.png")
print(f"wrote {out / 'map_demo.png'}")

# 4. Per-scan occupancy statistics from each scan's own grid.
print(f"{'scan':>4} {'free %':>7} {'occupied %':>10} {'unknown %':>9}")
for k, grid in enumerate(scanmap.read_grids(out / "demo-map.mcap", "/scanmap/grid/scan")):
    cells = grid.cells
    free, occupied, unknown = ((cells >= 0) & (cells < 50)).mean(), (cells >= 50).mean(), (cells < 0).mean()
    print(f"{k:>4} {100 * free:7.1f} {100 * occupied:10.1f} {100 * unknown:9.1f}")
