//! A spinning multi-beam LiDAR, cast into a [`Scene`]: one ray per beam and azimuth step,
//! the nearest surface wins, ranges get Gaussian noise.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::scene::{Kind, Scene};
use crate::math::{Isometry, Point3, Vector3};

/// The sensor model. Defaults: an HDL-64E-like LiDAR as KITTI mounts it.
#[derive(Debug, Clone)]
pub struct LidarParams {
    /// Number of beams, spread evenly over the elevation range. Default 64.
    pub beams: usize,
    /// Highest beam elevation in degrees. Default +2.
    pub max_elevation_deg: f64,
    /// Lowest beam elevation in degrees. Default −24.8.
    pub min_elevation_deg: f64,
    /// Rays per beam per turn. Default 2000.
    pub azimuth_steps: usize,
    /// Returns beyond this range are dropped, in metres. Default 100.
    pub max_range: f64,
    /// Returns closer than this (the own vehicle) are dropped, in metres. Default 2.5.
    pub min_range: f64,
    /// Standard deviation of range noise in metres. Default 0.01.
    pub range_noise: f64,
}

impl Default for LidarParams {
    fn default() -> Self {
        LidarParams {
            beams: 64,
            max_elevation_deg: 2.0,
            min_elevation_deg: -24.8,
            azimuth_steps: 2000,
            max_range: 100.0,
            min_range: 2.5,
            range_noise: 0.01,
        }
    }
}

/// One simulated scan.
#[derive(Debug, Clone, Default)]
pub struct SimulatedScan {
    /// `[x, y, z, reflectance]` in the LiDAR frame, as stored in a KITTI `.bin`.
    pub points: Vec<[f32; 4]>,
    /// The id of the object each return hit; 0 is the ground.
    pub labels: Vec<u32>,
    /// Each return in the world, `world_from_lidar` applied in f64 to the stored f32 point.
    pub world: Vec<[f64; 3]>,
    /// Each return's capture time as a share of the sweep, 0 at its start (the first column)
    /// to 1 at its end.
    pub sweep: Vec<f32>,
}

fn reflectance(kind: Option<Kind>) -> f32 {
    match kind {
        None => 0.25,
        Some(Kind::Building) => 0.45,
        Some(Kind::Car) => 0.8,
        Some(Kind::Pole) => 0.6,
    }
}

/// Casts every ray of one turn of the LiDAR at `world_from_lidar` into `scene`. The same
/// `seed` gives the same noise.
pub fn simulate(
    scene: &Scene,
    world_from_lidar: &Isometry,
    params: &LidarParams,
    seed: u64,
) -> SimulatedScan {
    simulate_moving(scene, &|_| *world_from_lidar, params, seed)
}

/// Like [`simulate`], for a LiDAR that moves during the sweep: `world_from_lidar_at(s)` is its
/// pose at the share `s` of the sweep (0 at the first column, 1 after the last). Each column
/// is cast from its own pose, and its points are stored in the LiDAR frame of that moment.
pub fn simulate_moving(
    scene: &Scene,
    world_from_lidar_at: &(dyn Fn(f64) -> Isometry + Sync),
    params: &LidarParams,
    seed: u64,
) -> SimulatedScan {
    let middle = world_from_lidar_at(0.5);
    let origin = Point3::from(middle.translation.vector);
    let reach = params.max_range;
    let nearby: Vec<_> = scene
        .objects
        .iter()
        .filter(|o| {
            let [x, y] = o.centre();
            // The sensor moves little in a sweep: 5 m of slack covers 180 km/h at 10 Hz.
            (x - origin.x).hypot(y - origin.y) <= reach + o.bounding_radius() + 5.0
        })
        .collect();
    let elevations: Vec<f64> = (0..params.beams)
        .map(|b| {
            let f = if params.beams > 1 {
                b as f64 / (params.beams - 1) as f64
            } else {
                0.0
            };
            (params.max_elevation_deg + f * (params.min_elevation_deg - params.max_elevation_deg))
                .to_radians()
        })
        .collect();

    let columns: Vec<SimulatedScan> = (0..params.azimuth_steps)
        .into_par_iter()
        .map(|step| {
            let mut rng =
                ChaCha8Rng::seed_from_u64(seed ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let share = step as f64 / params.azimuth_steps as f64;
            let world_from_lidar = world_from_lidar_at(share);
            let origin = Point3::from(world_from_lidar.translation.vector);
            let azimuth = std::f64::consts::PI - std::f64::consts::TAU * share;
            let mut column = SimulatedScan::default();
            for &elevation in &elevations {
                let dir_lidar = Vector3::new(
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    elevation.sin(),
                );
                let dir = world_from_lidar.rotation * dir_lidar;
                let mut best = (f64::INFINITY, None);
                if dir.z < -1e-9 {
                    best = (-origin.z / dir.z, None);
                }
                for object in &nearby {
                    if let Some(t) = object.intersect(&origin, &dir)
                        && t < best.0
                    {
                        best = (t, Some(object));
                    }
                }
                let (range, hit) = best;
                if !(params.min_range..=params.max_range).contains(&range) {
                    continue;
                }
                let noisy = range + params.range_noise * gaussian(&mut rng);
                let p = dir_lidar * noisy;
                let stored = [p.x as f32, p.y as f32, p.z as f32];
                let kind = hit.map(|o| o.kind);
                // KITTI stores reflectance in steps of 0.01.
                let reflect = reflectance(kind) + 0.05 * rng.random_range(-1.0f32..1.0);
                let intensity = (reflect.clamp(0.0, 1.0) * 100.0).round() / 100.0;
                let world = world_from_lidar
                    * Point3::new(stored[0] as f64, stored[1] as f64, stored[2] as f64);
                column
                    .points
                    .push([stored[0], stored[1], stored[2], intensity]);
                column.labels.push(hit.map_or(0, |o| o.id));
                column.world.push([world.x, world.y, world.z]);
                column.sweep.push(share as f32);
            }
            column
        })
        .collect();

    let mut scan = SimulatedScan::default();
    for column in columns {
        scan.points.extend(column.points);
        scan.labels.extend(column.labels);
        scan.world.extend(column.world);
        scan.sweep.extend(column.sweep);
    }
    scan
}

/// A standard normal sample (Box–Muller).
fn gaussian(rng: &mut impl RngExt) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::scene::{Object, Shape};

    #[test]
    fn over_an_empty_plane_every_return_lies_on_the_ground() {
        let scene = Scene { objects: vec![] };
        let pose = Isometry::translation(3.0, -2.0, 1.73);
        let params = LidarParams {
            beams: 8,
            azimuth_steps: 90,
            range_noise: 0.0,
            ..Default::default()
        };
        let scan = simulate(&scene, &pose, &params, 1);
        assert!(!scan.points.is_empty());
        for (w, label) in scan.world.iter().zip(&scan.labels) {
            assert!(w[2].abs() < 1e-4, "{w:?}");
            assert_eq!(*label, 0);
        }
    }

    #[test]
    fn a_wall_ahead_is_hit_at_its_distance() {
        let wall = Object {
            id: 7,
            kind: Kind::Building,
            shape: Shape::Box {
                center: [20.0, 0.0],
                half_extents: [1.0, 30.0],
                yaw: 0.0,
                height: 10.0,
            },
        };
        let scene = Scene {
            objects: vec![wall],
        };
        let params = LidarParams {
            range_noise: 0.0,
            beams: 4,
            azimuth_steps: 360,
            ..Default::default()
        };
        let scan = simulate(&scene, &Isometry::translation(0.0, 0.0, 1.73), &params, 1);
        let on_wall: Vec<_> = scan
            .world
            .iter()
            .zip(&scan.labels)
            .filter(|(_, l)| **l == 7)
            .collect();
        assert!(!on_wall.is_empty());
        for (w, _) in on_wall {
            assert!((w[0] - 19.0).abs() < 1e-4, "{w:?}");
        }
    }
}
