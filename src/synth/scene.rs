//! A street scene of known geometry: a ground plane at z = 0, buildings and cars as yawed boxes
//! standing on it, poles as vertical cylinders, laid along a route ([`Route`]).

use rand::{Rng, RngExt};

use super::route::Route;
use crate::math::{Point3, Vector3};

/// What an object is; decides its size and reflectance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// A box 5–14 m tall, set back 12 m or more from the road.
    Building,
    /// A box 1.4–1.6 m tall parked along the kerb.
    Car,
    /// A cylinder 5–8 m tall on the pavement.
    Pole,
}

/// A solid standing on the ground, from z = 0 to z = `height`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase")]
pub enum Shape {
    /// A box with half extents along its own x and y axes, turned by `yaw` about z.
    Box {
        /// Centre of the footprint, world x and y in metres.
        center: [f64; 2],
        /// Half length and half width, metres.
        half_extents: [f64; 2],
        /// Turn about z, radians.
        yaw: f64,
        /// Top, metres above the ground.
        height: f64,
    },
    /// A vertical cylinder.
    Cylinder {
        /// Axis position, world x and y in metres.
        center: [f64; 2],
        /// Radius in metres.
        radius: f64,
        /// Top, metres above the ground.
        height: f64,
    },
}

/// One object of the scene. Ids start at 1; 0 labels the ground.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Object {
    /// The label of its returns in the truth files.
    pub id: u32,
    /// What it is.
    pub kind: Kind,
    /// Where it stands and how big it is.
    #[serde(flatten)]
    pub shape: Shape,
}

/// The scene: objects over the ground plane z = 0.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scene {
    /// Everything standing on the ground.
    pub objects: Vec<Object>,
}

impl Object {
    /// How far from `xy` the object reaches at most, for culling.
    pub fn bounding_radius(&self) -> f64 {
        match &self.shape {
            Shape::Box { half_extents, .. } => half_extents[0].hypot(half_extents[1]),
            Shape::Cylinder { radius, .. } => *radius,
        }
    }

    /// The object's centre on the ground.
    pub fn centre(&self) -> [f64; 2] {
        match &self.shape {
            Shape::Box { center, .. } | Shape::Cylinder { center, .. } => *center,
        }
    }

    /// Distance along the ray `origin + t·dir` (|dir| = 1) to where it enters the object.
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        match &self.shape {
            Shape::Box {
                center,
                half_extents,
                yaw,
                height,
            } => {
                let (s, c) = yaw.sin_cos();
                let (ox, oy) = (origin.x - center[0], origin.y - center[1]);
                let local_o = [c * ox + s * oy, -s * ox + c * oy, origin.z];
                let local_d = [c * dir.x + s * dir.y, -s * dir.x + c * dir.y, dir.z];
                let lo = [-half_extents[0], -half_extents[1], 0.0];
                let hi = [half_extents[0], half_extents[1], *height];
                slab_entry(&local_o, &local_d, &lo, &hi)
            }
            Shape::Cylinder {
                center,
                radius,
                height,
            } => {
                let (ox, oy) = (origin.x - center[0], origin.y - center[1]);
                let a = dir.x * dir.x + dir.y * dir.y;
                if a < 1e-12 {
                    return None;
                }
                let b = 2.0 * (ox * dir.x + oy * dir.y);
                let c = ox * ox + oy * oy - radius * radius;
                let disc = b * b - 4.0 * a * c;
                if disc < 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / (2.0 * a);
                let z = origin.z + t * dir.z;
                (t > 0.0 && (0.0..=*height).contains(&z)).then_some(t)
            }
        }
    }

    /// Whether the ground point `(x, y)` lies inside the object's footprint.
    pub fn footprint_contains(&self, x: f64, y: f64) -> bool {
        match &self.shape {
            Shape::Box {
                center,
                half_extents,
                yaw,
                ..
            } => {
                let (s, c) = yaw.sin_cos();
                let (dx, dy) = (x - center[0], y - center[1]);
                (c * dx + s * dy).abs() <= half_extents[0]
                    && (-s * dx + c * dy).abs() <= half_extents[1]
            }
            Shape::Cylinder { center, radius, .. } => {
                (x - center[0]).hypot(y - center[1]) <= *radius
            }
        }
    }
}

/// Entry distance of a ray into an axis-aligned box, by the slab method.
fn slab_entry(o: &[f64; 3], d: &[f64; 3], lo: &[f64; 3], hi: &[f64; 3]) -> Option<f64> {
    let mut near = f64::NEG_INFINITY;
    let mut far = f64::INFINITY;
    for axis in 0..3 {
        if d[axis].abs() < 1e-12 {
            if o[axis] < lo[axis] || o[axis] > hi[axis] {
                return None;
            }
            continue;
        }
        let t1 = (lo[axis] - o[axis]) / d[axis];
        let t2 = (hi[axis] - o[axis]) / d[axis];
        near = near.max(t1.min(t2));
        far = far.min(t1.max(t2));
    }
    (near <= far && near > 0.0).then_some(near)
}

/// Lays out a scene along the curving street from `x_min` to `x_max`.
pub fn street(rng: &mut impl Rng, x_min: f64, x_max: f64) -> Scene {
    along(rng, Route::Street, x_min, x_max, false)
}

/// Lays out a scene along `route` from `s_min` to `s_max` metres: buildings 12 m or more from
/// the centre line on both sides, cars along the kerbs, poles on the pavements. With `within`,
/// nothing reaches past `s_max` (so that the scene can be repeated, or closes on itself), and
/// no building stands on the inside of a bend.
pub fn along(rng: &mut impl Rng, route: Route, s_min: f64, s_max: f64, within: bool) -> Scene {
    let mut objects = Vec::new();
    let mut add = |kind, shape| {
        let id = objects.len() as u32 + 1;
        objects.push(Object { id, kind, shape });
    };
    let on_bend = |s: f64| route.at(s).curvature != 0.0;
    for side in [-1.0f64, 1.0] {
        // Buildings, 12 m or more from the centre line, with gaps between them.
        let mut x = s_min;
        while x < s_max {
            let length = rng.random_range(8.0..16.0);
            let depth = rng.random_range(6.0..10.0);
            let setback = rng.random_range(12.0..15.0);
            let (center, heading) = route.beside(x + length / 2.0, side * (setback + depth / 2.0));
            let (yaw, height) = (rng.random_range(-0.08..0.08), rng.random_range(5.0..14.0));
            let inside_bend = side > 0.0 && (on_bend(x) || on_bend(x + length));
            if !within || (x + length <= s_max && !inside_bend) {
                add(
                    Kind::Building,
                    Shape::Box {
                        center,
                        half_extents: [length / 2.0, depth / 2.0],
                        yaw: heading + yaw,
                        height,
                    },
                );
            }
            x += length + rng.random_range(3.0..10.0);
        }
        // Parked cars along the kerb.
        let mut x = s_min;
        while x < s_max {
            if rng.random_range(0.0..1.0) < 0.6 {
                let (center, heading) = route.beside(x, side * rng.random_range(4.2..4.8));
                let (yaw, height) = (rng.random_range(-0.05..0.05), rng.random_range(1.4..1.6));
                if !within || x + 2.2 <= s_max {
                    add(
                        Kind::Car,
                        Shape::Box {
                            center,
                            half_extents: [2.2, 0.9],
                            yaw: heading + yaw,
                            height,
                        },
                    );
                }
            }
            x += rng.random_range(7.0..14.0);
        }
        // Poles on the pavement.
        let mut x = s_min + rng.random_range(0.0..20.0);
        while x < s_max {
            let (center, _) = route.beside(x, side * 7.0);
            add(
                Kind::Pole,
                Shape::Cylinder {
                    center,
                    radius: rng.random_range(0.12..0.2),
                    height: rng.random_range(5.0..8.0),
                },
            );
            x += rng.random_range(18.0..30.0);
        }
    }
    Scene { objects }
}

impl Scene {
    /// The scene repeated every `period` metres along x, from `from` to `to`: copies of its
    /// objects shifted by whole periods, numbered anew.
    pub fn repeated(&self, period: f64, from: f64, to: f64) -> Scene {
        let mut objects = Vec::new();
        let first = (from / period).floor() as i64;
        let last = (to / period).ceil() as i64;
        for k in first..last {
            for object in &self.objects {
                let mut copy = object.clone();
                copy.id = objects.len() as u32 + 1;
                match &mut copy.shape {
                    Shape::Box { center, .. } | Shape::Cylinder { center, .. } => {
                        center[0] += k as f64 * period;
                    }
                }
                objects.push(copy);
            }
        }
        Scene { objects }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z).normalize()
    }

    #[test]
    fn a_ray_enters_a_box_at_its_near_face() {
        let object = Object {
            id: 1,
            kind: Kind::Car,
            shape: Shape::Box {
                center: [10.0, 0.0],
                half_extents: [2.0, 1.0],
                yaw: 0.0,
                height: 1.5,
            },
        };
        let t = object
            .intersect(&Point3::new(0.0, 0.0, 1.0), &unit(1.0, 0.0, 0.0))
            .unwrap();
        assert!((t - 8.0).abs() < 1e-9, "{t}");
        assert!(
            object
                .intersect(&Point3::new(0.0, 0.0, 2.0), &unit(1.0, 0.0, 0.0))
                .is_none()
        );
    }

    #[test]
    fn a_turned_box_is_hit_where_its_rotated_face_is() {
        let object = Object {
            id: 1,
            kind: Kind::Building,
            shape: Shape::Box {
                center: [10.0, 0.0],
                half_extents: [2.0, 1.0],
                yaw: std::f64::consts::FRAC_PI_2,
                height: 3.0,
            },
        };
        // Turned a quarter, the box is 2 m wide along x and 4 m along y.
        let t = object
            .intersect(&Point3::new(0.0, 0.0, 1.0), &unit(1.0, 0.0, 0.0))
            .unwrap();
        assert!((t - 9.0).abs() < 1e-9, "{t}");
        assert!(object.footprint_contains(10.0, 1.9));
        assert!(!object.footprint_contains(11.5, 0.0));
    }

    #[test]
    fn a_ray_meets_a_pole_at_its_radius_and_passes_above_it() {
        let pole = Object {
            id: 1,
            kind: Kind::Pole,
            shape: Shape::Cylinder {
                center: [5.0, 0.0],
                radius: 0.5,
                height: 4.0,
            },
        };
        let t = pole
            .intersect(&Point3::new(0.0, 0.0, 1.0), &unit(1.0, 0.0, 0.0))
            .unwrap();
        assert!((t - 4.5).abs() < 1e-9, "{t}");
        assert!(
            pole.intersect(&Point3::new(0.0, 0.0, 5.0), &unit(1.0, 0.0, 0.0))
                .is_none()
        );
    }
}
