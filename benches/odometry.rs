//! The odometry stage alone, for `tools/bench`: scan matching over a folder of KITTI `.bin`
//! scans at 10 Hz, as `kiss_icp_pipeline` takes them, with nothing else of `process` around
//! it. Prints a JSON line (scans, seconds, scans/s) and writes the poses, KITTI 3×4 a line.
//!
//! ```sh
//! cargo bench --bench odometry -- DIR/velodyne OUT.txt
//! ```
//!
//! Without arguments (as `cargo test --all-targets` runs it), it matches a small synthetic
//! drive instead and fails unless the poses follow the truth.

use std::io::Write;
use std::time::Instant;

use scanmap::kitti;
use scanmap::math::Isometry;
use scanmap::odometry::{Odometry, OdometryParams};
use scanmap::trajectory::{self, TrajectoryFormat};

fn main() {
    let args: Vec<String> = std::env::args().filter(|a| a != "--bench").collect();
    let (Some(dir), Some(out)) = (args.get(1), args.get(2)) else {
        return check_on_a_synthetic_drive();
    };
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .expect("a folder of .bin scans")
        .map(|e| e.expect("a listable folder").path())
        .filter(|p| p.extension().is_some_and(|e| e == "bin"))
        .collect();
    files.sort();
    let scans: Vec<Vec<[f32; 4]>> = files
        .iter()
        .map(|f| kitti::scan_points(&std::fs::read(f).expect("a readable scan")).collect())
        .collect();
    let mut odometry = Odometry::new(OdometryParams::default());
    let mut poses = Vec::with_capacity(scans.len());
    let started = Instant::now();
    for (i, mut points) in scans.into_iter().enumerate() {
        let stamp = i as u64 * 100_000_000;
        let pose = odometry
            .register(&mut points, &[], stamp, &Isometry::identity(), None)
            .map_or(Isometry::identity(), |e| e.pose);
        poses.push((stamp, pose));
    }
    let seconds = started.elapsed().as_secs_f64();
    let mut file = std::io::BufWriter::new(std::fs::File::create(out).expect("a writable output"));
    trajectory::write(&mut file, TrajectoryFormat::Kitti, &poses).expect("writing poses");
    file.flush().expect("writing poses");
    println!(
        "{{\"scans\": {}, \"seconds\": {seconds}, \"scans_per_s\": {}}}",
        poses.len(),
        poses.len() as f64 / seconds
    );
}

/// Eight scans of a 16-beam synthetic drive: the last pose within 5 cm of the truth.
fn check_on_a_synthetic_drive() {
    use scanmap::synth::{self, LidarParams, SynthParams};
    let params = SynthParams {
        scans: 8,
        lidar: LidarParams {
            beams: 16,
            azimuth_steps: 1000,
            ..LidarParams::default()
        },
        ..SynthParams::default()
    };
    let world = synth::world(&params);
    let mut odometry = Odometry::new(OdometryParams::default());
    let mut last = Isometry::identity();
    for (i, pose) in world.world_from_lidar.iter().enumerate() {
        let mut points = synth::simulate(&world.scene, pose, &params.lidar, i as u64).points;
        let stamp = (world.times[i] * 1e9) as u64;
        last = odometry
            .register(&mut points, &[], stamp, &Isometry::identity(), None)
            .expect("a synthetic scan has points")
            .pose;
    }
    let truth = world.world_from_lidar[0].inverse() * world.world_from_lidar[7];
    let off = (last.translation.vector - truth.translation.vector).norm();
    assert!(off < 0.05, "the last pose is {off} m from the truth");
    println!("odometry bench check: the last of 8 poses {off:.3} m from the truth");
}
