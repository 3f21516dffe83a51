//! Micro-benchmarks of `process`'s hot stages on simulated KITTI-size scans (125k points each):
//! on one scan, PointCloud2 decode, registration, grid binning (the report's height count), ray
//! casting, the map update and encoding the registered cloud; on ten consecutive scans, the
//! voxel map cloud.
//!
//!     cargo bench --bench stages [-- FILTER]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

use scanmap::grid::GridWindow;
use scanmap::grid::height_count;
use scanmap::grid::logodds::{LogOdds, LogOddsParams};
use scanmap::grid::map::TiledMap;
use scanmap::grid::raycast::{RaycastParams, scan_evidence};
use scanmap::math::Point3;
use scanmap::pointcloud::{Layout, xyzi_cloud};
use scanmap::process::ProcessParams;
use scanmap::register::register;
use scanmap::ros2::{self, PointCloud2, RosMessage, Time};
use scanmap::synth::{self, LidarParams, SynthParams};
use scanmap::voxel::VoxelMap;

fn stages(c: &mut Criterion) {
    let params = SynthParams {
        scans: 1,
        ..SynthParams::default()
    };
    let world = synth::world(&params);
    let pose = world.world_from_lidar[0];
    let scan = synth::simulate(&world.scene, &pose, &LidarParams::default(), 1);
    let n = scan.points.len() as u64;
    let encoded =
        ros2::cdr::encode(&xyzi_cloud(&scan.points, "velodyne", Time::default())).unwrap();
    let mut registered = scan.points.clone();
    register(&mut registered, &pose);
    let sensor = Point3::from(pose.translation.vector);
    let defaults = ProcessParams::default();
    let (extent, resolution) = (defaults.mapper.extent, defaults.mapper.resolution);
    let window = GridWindow::centred_on(&sensor, extent, resolution);
    let raycast = RaycastParams::default();
    let evidence = scan_evidence(&registered, &sensor, &window, &raycast);

    let mut group = c.benchmark_group("scan");
    group.throughput(Throughput::Elements(n));
    group.bench_function("decode PointCloud2", |b| {
        let mut out = Vec::new();
        b.iter(|| {
            let cloud: PointCloud2 =
                ros2::cdr::decode(black_box(&encoded), PointCloud2::TYPE_NAME).unwrap();
            Layout::of(&cloud)
                .unwrap()
                .points_into(cloud.data, &mut out);
            out.len()
        })
    });
    group.bench_function("register", |b| {
        let mut points = scan.points.clone();
        b.iter(|| register(black_box(&mut points), &pose))
    });
    group.bench_function("height-count binning", |b| {
        b.iter(|| height_count::voxels(black_box(&registered), resolution, resolution).len())
    });
    group.bench_function("ray casting", |b| {
        b.iter(|| scan_evidence(black_box(&registered), &sensor, &window, &raycast))
    });
    group.bench_function("map update", |b| {
        let logodds = LogOdds::from(LogOddsParams::default());
        let mut map = TiledMap::new(resolution, logodds);
        b.iter(|| map.update(black_box(&evidence)))
    });
    group.bench_function("encode registered cloud", |b| {
        let mut out = Vec::new();
        b.iter(|| {
            let cloud = xyzi_cloud(black_box(&registered), "world", Time::default());
            ros2::cdr::encode_into(&cloud, &mut out).unwrap();
            out.len()
        })
    });
    group.finish();

    // The voxel map takes scans in turn, and its cost is the random access to a table that
    // grows with them: ten consecutive scans of the drive into a fresh map, as `process` adds
    // them (its voxel size and range).
    let params = SynthParams {
        scans: 10,
        ..SynthParams::default()
    };
    let world = synth::world(&params);
    let scans: Vec<_> = world
        .world_from_lidar
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            let mut points =
                synth::simulate(&world.scene, pose, &LidarParams::default(), i as u64).points;
            register(&mut points, pose);
            (points, pose.translation.vector)
        })
        .collect();
    let mut group = c.benchmark_group("scans");
    group.throughput(Throughput::Elements(
        scans.iter().map(|(p, _)| p.len() as u64).sum(),
    ));
    group.bench_function("voxel map, 10 scans", |b| {
        b.iter(|| {
            let mut map = VoxelMap::new(defaults.voxel);
            for (points, at) in &scans {
                map.add_near(black_box(points), at.x, at.y, defaults.voxel_range());
            }
            map.len()
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = stages
}
criterion_main!(benches);
