//! Conversions between scanmap's geometry types and ROS 2 messages.

use crate::math::{Isometry, Quaternion as NaQuaternion, Translation3, UnitQuaternion};
use crate::ros2::msgs::{Point, Pose, Quaternion, Transform, Vector3};

impl From<&Isometry> for Transform {
    fn from(iso: &Isometry) -> Self {
        let t = iso.translation.vector;
        Transform {
            translation: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: quaternion(&iso.rotation),
        }
    }
}

impl From<&Isometry> for Pose {
    fn from(iso: &Isometry) -> Self {
        let t = iso.translation.vector;
        Pose {
            position: Point {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: quaternion(&iso.rotation),
        }
    }
}

impl Pose {
    /// The rigid transform; the rotation is normalised.
    pub fn to_isometry(&self) -> Isometry {
        let p = self.position;
        Transform {
            translation: Vector3 {
                x: p.x,
                y: p.y,
                z: p.z,
            },
            rotation: self.orientation,
        }
        .to_isometry()
    }
}

impl Transform {
    /// The rigid transform; the rotation is normalised (ROS quaternions are only nearly unit).
    pub fn to_isometry(&self) -> Isometry {
        let t = self.translation;
        let q = self.rotation;
        Isometry::from_parts(
            Translation3::new(t.x, t.y, t.z),
            UnitQuaternion::from_quaternion(NaQuaternion::new(q.w, q.x, q.y, q.z)),
        )
    }
}

fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}
