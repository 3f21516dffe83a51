//! Geometry types in one place. Frames are named in variable names (`world_from_lidar`), so a
//! product `world_from_cam0 * cam0_from_lidar` reads left to right.

pub use nalgebra::{Matrix3, Matrix4, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A rigid transform in f64: rotation then translation.
pub type Isometry = nalgebra::Isometry3<f64>;

/// How far `RᵀR` may stray from the identity, entry by entry, before a 3×3 block is rejected as
/// not a rotation. KITTI prints poses with about 7 significant digits, which stays well under.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// The rigid transform of a row-major 3×4 `[R|t]`, or why it is not one.
///
/// The rotation block must be orthonormal within [`ROTATION_TOLERANCE`] with determinant +1; it
/// is then projected onto the nearest rotation, so printed precision does not leak into the
/// quaternion.
///
/// ```
/// let iso = scanmap::math::isometry_from_row_major_3x4(&[
///     0.0, -1.0, 0.0, 1.0,
///     1.0, 0.0, 0.0, 2.0,
///     0.0, 0.0, 1.0, 3.0,
/// ]).unwrap();
/// let p = iso * scanmap::math::Point3::new(1.0, 0.0, 0.0);
/// assert!((p - scanmap::math::Point3::new(1.0, 3.0, 3.0)).norm() < 1e-12);
/// ```
pub fn isometry_from_row_major_3x4(m: &[f64; 12]) -> Result<Isometry, String> {
    let rotation = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let translation = Vector3::new(m[3], m[7], m[11]);
    if !translation.iter().all(|v| v.is_finite()) || !rotation.iter().all(|v| v.is_finite()) {
        return Err("matrix has a non-finite entry".into());
    }
    let drift = (rotation.transpose() * rotation - Matrix3::identity()).amax();
    if drift > ROTATION_TOLERANCE {
        return Err(format!(
            "the 3x3 block is not a rotation (RᵀR differs from the identity by {drift:.3e})"
        ));
    }
    if rotation.determinant() < 0.0 {
        return Err("the 3x3 block is a reflection (determinant < 0), not a rotation".into());
    }
    let svd = rotation.svd(true, true);
    let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
    let nearest = nalgebra::Rotation3::from_matrix_unchecked(u * v_t);
    let unit = UnitQuaternion::from_rotation_matrix(&nearest).into_inner();
    Ok(Isometry::from_parts(
        Translation3::from(translation),
        UnitQuaternion::new_normalize(unit),
    ))
}

/// A row-major 3×4 `[R|t]` of `iso`, the layout of KITTI pose and calibration lines.
pub fn row_major_3x4(iso: &Isometry) -> [f64; 12] {
    let r = iso.rotation.to_rotation_matrix();
    let t = iso.translation.vector;
    let r = r.matrix();
    #[rustfmt::skip]
    let rows = [
        r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x,
        r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y,
        r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z,
    ];
    rows
}

/// A pure rotation from the rows of its matrix.
pub fn rotation_from_rows(rows: [[f64; 3]; 3]) -> Isometry {
    let m = Matrix3::from_row_slice(&rows.concat());
    Isometry::from_parts(Translation3::identity(), UnitQuaternion::from_matrix(&m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reflection_is_rejected() {
        let m = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0];
        let mut flipped = m;
        flipped[10] = 1.0;
        flipped[5] = -1.0;
        flipped[6] = 0.0;
        flipped[9] = 0.0;
        assert!(
            isometry_from_row_major_3x4(&flipped)
                .unwrap_err()
                .contains("reflection")
        );
    }

    #[test]
    fn a_scaled_matrix_is_not_a_rotation() {
        let m = [2.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0];
        assert!(
            isometry_from_row_major_3x4(&m)
                .unwrap_err()
                .contains("not a rotation")
        );
    }

    #[test]
    fn row_major_round_trip_keeps_the_numbers() {
        let m = [
            0.0, -1.0, 0.0, 0.5, 0.0, 0.0, -1.0, -0.25, 1.0, 0.0, 0.0, 2.0,
        ];
        let back = row_major_3x4(&isometry_from_row_major_3x4(&m).unwrap());
        for (a, b) in m.iter().zip(back) {
            assert!((a - b).abs() < 1e-12, "{m:?} vs {back:?}");
        }
    }
}
