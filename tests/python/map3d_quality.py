#!/usr/bin/env python3
"""The 3D map of a synthetic drive against its known geometry, and against OctoMap's own.

usage: map3d_quality.py SEQ_DIR MAP.bt [--scans N] [--max-range 40 (-1: no limit)] [--octomap]

Reads the tree with pyoctomap's readBinary and scores its voxels against the scene
(SEQ/truth/scene.json: the ground z = 0, boxes and cylinders standing on it):
- precision: the share of occupied voxels whose centre lies within one voxel of a surface;
- recall: the share of the voxels holding a return of the first N scans (SEQ/truth/NNNNNN.bin,
  world frame, within the range) with an occupied voxel within one voxel (of the 27 around
  and at it: the tolerance precision has, and the 2D map's recall); exact_recall: the share
  that are occupied themselves (rays that graze a surface at a shallow angle clear some of
  them: the ground, far off);
- free_inside: the share of free voxels whose centre lies more than half a voxel inside a solid
  (or under the ground).
With --octomap, OctoMap builds its own tree from the same returns and sensor positions
(insertPointCloud at the same resolution and range, one call a scan), scored alike, with its
seconds per scan and the share of voxels both trees know that they agree on. Prints JSON.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pyoctomap


def voxels_of(tree):
    """The tree's leaves expanded to voxels: (occupied centres, free centres), N x 3 each."""
    res = tree.getResolution()
    groups = {}
    for it in tree.begin_leafs():
        key = (round(it.getSize() / res), bool(tree.isNodeOccupied(it.current_node)))
        groups.setdefault(key, []).append(it.getCoordinate())
    out = {True: [np.zeros((0, 3))], False: [np.zeros((0, 3))]}
    for (n, occupied), centres in groups.items():
        centres = np.asarray(centres, dtype=np.float64)
        steps = (np.arange(n) - (n - 1) / 2.0) * res
        offsets = np.stack(np.meshgrid(steps, steps, steps, indexing="ij"), -1).reshape(-1, 3)
        out[occupied].append((centres[:, None, :] + offsets[None, :, :]).reshape(-1, 3))
    return np.concatenate(out[True]), np.concatenate(out[False])


def signed_distance(scene, p):
    """The distance from each point to the scene's solids: negative inside (under the ground
    counts as inside)."""
    sdf = p[:, 2].copy()
    for o in scene["objects"]:
        cx, cy = o["center"]
        reach = (max(o["half_extents"]) * 1.5 if o["shape"] == "box" else o["radius"]) + 2.0
        near = np.abs(p[:, 0] - cx) + np.abs(p[:, 1] - cy) < 2 * reach
        if not near.any():
            continue
        q = p[near]
        dx, dy = q[:, 0] - cx, q[:, 1] - cy
        h = o["height"]
        dz = np.abs(q[:, 2] - h / 2) - h / 2
        if o["shape"] == "box":
            s, c = np.sin(o["yaw"]), np.cos(o["yaw"])
            hx, hy = o["half_extents"]
            lx, ly = np.abs(c * dx + s * dy) - hx, np.abs(-s * dx + c * dy) - hy
            d = np.stack([lx, ly, dz], 1)
        else:
            d = np.stack([np.hypot(dx, dy) - o["radius"], dz], 1)
        outside = np.linalg.norm(np.maximum(d, 0), axis=1)
        inside = np.minimum(d.max(axis=1), 0)
        sdf[near] = np.minimum(sdf[near], outside + inside)
    return sdf


def key_set(points, res):
    return {tuple(k) for k in np.floor(points / res).astype(np.int64)}


def score(scene, occupied, free, hits, res):
    precision = float(np.mean(np.abs(signed_distance(scene, occupied)) <= res)) if len(occupied) else 0.0
    occupied_keys = key_set(occupied, res)
    hit_keys = key_set(hits, res)
    exact_recall = len(hit_keys & occupied_keys) / max(len(hit_keys), 1)
    near = [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)]
    recalled = sum(
        any((h[0] + i, h[1] + j, h[2] + k) in occupied_keys for i, j, k in near) for h in hit_keys
    )
    recall = recalled / max(len(hit_keys), 1)
    free_inside = float(np.mean(signed_distance(scene, free) < -res / 2)) if len(free) else 0.0
    return {
        "occupied": int(len(occupied)),
        "free": int(len(free)),
        "precision": precision,
        "recall": recall,
        "exact_recall": exact_recall,
        "free_inside": free_inside,
    }


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("seq")
    parser.add_argument("bt")
    parser.add_argument("--scans", type=int, required=True)
    parser.add_argument("--max-range", type=float, default=40.0)
    parser.add_argument("--octomap", action="store_true")
    args = parser.parse_args()
    seq = Path(args.seq)
    scene = json.load(open(seq / "truth" / "scene.json"))
    ours = pyoctomap.OcTree(0.1)
    if not ours.readBinary(args.bt):
        raise SystemExit(f"pyoctomap could not read {args.bt}")
    res = ours.getResolution()
    poses = np.loadtxt(seq / "truth" / "world_from_lidar.txt").reshape(-1, 3, 4)
    scans, hits = [], []
    for frame in range(args.scans):
        world = np.fromfile(seq / "truth" / f"{frame:06d}.bin", dtype=np.float32).reshape(-1, 4)[:, :3]
        world = np.ascontiguousarray(world, dtype=np.float64)
        origin = poses[frame][:, 3].copy()
        scans.append((world, origin))
        # A negative range is no limit, as OctoMap's -1.
        within = np.linalg.norm(world - origin, axis=1) <= args.max_range if args.max_range >= 0 else slice(None)
        hits.append(world[within])
    hits = np.concatenate(hits)
    occupied, free = voxels_of(ours)
    out = {"resolution": res, "ours": score(scene, occupied, free, hits, res)}
    if args.octomap:
        theirs = pyoctomap.OcTree(res)
        seconds = []
        for world, origin in scans:
            start = time.perf_counter()
            theirs.insertPointCloud(world, origin, max_range=args.max_range)
            seconds.append(time.perf_counter() - start)
        theirs_occupied, theirs_free = voxels_of(theirs)
        out["octomap"] = score(scene, theirs_occupied, theirs_free, hits, res)
        out["octomap"]["seconds_per_scan"] = float(np.mean(seconds))
        a_occ, a_free = key_set(occupied, res), key_set(free, res)
        b_occ, b_free = key_set(theirs_occupied, res), key_set(theirs_free, res)
        both = (a_occ | a_free) & (b_occ | b_free)
        agree = len(both & ((a_occ & b_occ) | (a_free & b_free)))
        out["agreement"] = agree / max(len(both), 1)
        out["known_by_both"] = len(both)
        out["known_by_ours_only"] = len((a_occ | a_free) - (b_occ | b_free))
        out["known_by_octomap_only"] = len((b_occ | b_free) - (a_occ | a_free))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
