//! OctoMap's binary format against pyoctomap, both ways: trees scanmap writes read back in
//! pyoctomap with the same leaves, and trees pyoctomap writes read back here as the same tree,
//! byte for byte.

mod common;

use std::collections::BTreeSet;

use common::*;
use scanmap::octomap::{self, OcTree};

const RES: f64 = 0.2;

/// Voxel centres (as indices) and states of a scene: a wall of occupied voxels at x = 3 m, the
/// space in front of it free, a free block of 4³ that prunes to one leaf, and a lone
/// occupied voxel below the origin.
fn scene() -> Vec<([i32; 3], bool)> {
    let mut voxels = Vec::new();
    for y in -5..5 {
        for z in -2..3 {
            voxels.push(([15, y, z], true));
            for x in 0..15 {
                voxels.push(([x, y, z], false));
            }
        }
    }
    for x in 20..24 {
        for y in 8..12 {
            for z in 0..4 {
                voxels.push(([x, y, z], false));
            }
        }
    }
    voxels.push(([-3, -7, -9], true));
    voxels
}

fn centre(v: [i32; 3]) -> [f64; 3] {
    v.map(|i| (i as f64 + 0.5) * RES)
}

/// Leaves as (centre in mm, size in mm, occupied), so that float32 and float64 agree.
type LeafSet = BTreeSet<([i64; 3], i64, bool)>;

fn ours(tree: &OcTree) -> LeafSet {
    tree.leaves()
        .iter()
        .map(|l| {
            (
                l.centre.map(|c| (c * 1000.0).round() as i64),
                (l.size * 1000.0).round() as i64,
                l.occupied,
            )
        })
        .collect()
}

fn pyoctomaps(python: &std::path::Path, bt: &std::path::Path) -> (usize, LeafSet) {
    let out: serde_json::Value =
        serde_json::from_str(&run_python(python, "octomap_trees.py", &["read", s(bt)])).unwrap();
    assert!((out["resolution"].as_f64().unwrap() - RES).abs() < 1e-9);
    let leaves = out["leaves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            let f = |i: usize| (l[i].as_f64().unwrap() * 1000.0).round() as i64;
            ([f(0), f(1), f(2)], f(3), l[4].as_bool().unwrap())
        })
        .collect();
    (out["nodes"].as_u64().unwrap() as usize, leaves)
}

fn our_tree() -> OcTree {
    let mut tree = OcTree::new(RES);
    for (v, occupied) in scene() {
        tree.set(&tree.key_of(centre(v)).unwrap(), occupied);
    }
    tree.prune();
    tree
}

#[test]
fn pyoctomap_reads_the_tree_scanmap_writes() {
    let Some(python) = python() else { return };
    let dir = fixture_dir("octomap_ours");
    let bt = dir.join("scene.bt");
    let tree = our_tree();
    octomap::write_bt(&tree, &bt).unwrap();
    let (nodes, leaves) = pyoctomaps(&python, &bt);
    assert_eq!(nodes, tree.node_count());
    assert_eq!(leaves, ours(&tree));
    // The free 4³ block is one leaf of 0.8 m, the wall's voxels leaves of 0.2 m.
    assert!(
        leaves.contains(&([4400, 2000, 400], 800, false)),
        "{leaves:?}"
    );
    assert_eq!(leaves.iter().filter(|l| l.2).count(), 10 * 5 + 1);
}

#[test]
fn scanmap_reads_the_tree_pyoctomap_writes_byte_for_byte() {
    let Some(python) = python() else { return };
    let dir = fixture_dir("octomap_theirs");
    let voxels: Vec<(f64, f64, f64, bool)> = scene()
        .into_iter()
        .map(|(v, o)| {
            let c = centre(v);
            (c[0], c[1], c[2], o)
        })
        .collect();
    let json = dir.join("voxels.json");
    std::fs::write(&json, serde_json::to_string(&voxels).unwrap()).unwrap();
    let bt = dir.join("theirs.bt");
    run_python(
        &python,
        "octomap_trees.py",
        &["write", s(&bt), &RES.to_string(), s(&json)],
    );
    let theirs = octomap::read_bt(&bt).unwrap();
    let tree = our_tree();
    assert_eq!(theirs, tree);
    let bytes = std::fs::read(&bt).unwrap();
    let body = |b: &[u8]| b[b.windows(5).position(|w| w == b"data\n").unwrap() + 5..].to_vec();
    assert_eq!(body(&bytes), body(&octomap::to_bt(&tree)));
}

#[test]
fn damaged_files_are_errors_that_say_where() {
    let dir = fixture_dir("octomap_damaged");
    let good = octomap::to_bt(&our_tree());
    let cases: [(&str, Vec<u8>, &str); 4] = [
        (
            "truncated",
            good[..good.len() - 3].to_vec(),
            "ends inside a node",
        ),
        (
            "not_bt",
            b"# a text file\n".to_vec(),
            ":1: not an OctoMap binary file",
        ),
        (
            "no_res",
            String::from_utf8_lossy(&good)
                .replace("res 0.2\n", "")
                .into_bytes(),
            "no 'res' line",
        ),
        (
            "bad_size",
            String::from_utf8_lossy(&good[..200])
                .replace("size ", "size x")
                .into_bytes(),
            ":5: size 'x",
        ),
    ];
    for (name, bytes, expected) in cases {
        let path = dir.join(format!("{name}.bt"));
        std::fs::write(&path, bytes).unwrap();
        let err = octomap::read_bt(&path).unwrap_err().to_string();
        assert!(
            err.contains(s(&path)) && err.contains(expected),
            "{name}: {err}"
        );
    }
    let empty = OcTree::new(RES);
    let path = dir.join("empty.bt");
    octomap::write_bt(&empty, &path).unwrap();
    assert_eq!(octomap::read_bt(&path).unwrap(), empty);
    let missing = dir.join("no/such/folder/map.bt");
    let err = octomap::write_bt(&empty, &missing).unwrap_err().to_string();
    assert!(err.contains("does not exist"), "{err}");
}
