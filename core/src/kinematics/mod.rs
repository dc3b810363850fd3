//! Kinematics of both manipulators in the shared base frame of the CRS A465
//! (thesis 3.2): the slave arm ([`crs`], chapter 2) and the twin-pantograph haptic
//! master ([`pantograph`], chapter 3).
//!
//! Conventions used by both:
//! - lengths in centimetres, angles in radians;
//! - a pose is an [`IsometryMatrix3`] (rotation matrix + translation, cm), the
//!   homogeneous transform from the tool frame to the base frame, ⁰T₆ of (2.1);
//! - Cartesian velocity and wrench vectors are ordered `[x y z ωx ωy ωz]`
//!   (cm/s, rad/s) and `[Fx Fy Fz τx τy τz]` (N, N·m), both in the base frame;
//! - yaw/pitch/roll (3.10) are Z–Y–X angles: R = Rz(yaw)·Ry(pitch)·Rx(roll).

pub mod crs;
pub mod pantograph;
pub mod trig;

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};

/// A rigid pose: rotation matrix and translation (cm), tool frame → base frame.
pub type Pose = IsometryMatrix3<f64>;

/// One standard Denavit–Hartenberg transform A_i = Rz(θ)·Tz(d)·Tx(a)·Rx(α)
/// (thesis chapter 2, the A_i before (2.1)), built from the precomputed sines and
/// cosines of θ and α. `d`, `a` in cm.
#[inline]
pub fn dh_transform(st: f64, ct: f64, d: f64, a: f64, sa: f64, ca: f64) -> Pose {
    let r = Matrix3::new(
        ct,
        -st * ca,
        st * sa, //
        st,
        ct * ca,
        -ct * sa, //
        0.0,
        sa,
        ca,
    );
    Pose::from_parts(
        Translation3::new(a * ct, a * st, d),
        Rotation3::from_matrix_unchecked(r),
    )
}

/// Yaw, pitch, roll (rad) of a rotation, Z–Y–X convention R = Rz(yaw)·Ry(pitch)·Rx(roll),
/// as (3.10) extracts them. Pitch lies in [−π/2, π/2]; at pitch = ±π/2 (gimbal lock)
/// roll is reported as 0 and yaw carries the whole rotation about z.
pub fn yaw_pitch_roll(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let sp = (-m[(2, 0)]).clamp(-1.0, 1.0);
    let pitch = sp.asin();
    if sp.abs() > 1.0 - 1e-12 {
        let yaw = (-m[(0, 1)]).atan2(m[(1, 1)]);
        Vector3::new(yaw, pitch, 0.0)
    } else {
        let yaw = m[(1, 0)].atan2(m[(0, 0)]);
        let roll = m[(2, 1)].atan2(m[(2, 2)]);
        Vector3::new(yaw, pitch, roll)
    }
}

/// Rotation from yaw, pitch, roll (rad), Z–Y–X: Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rotation_from_ypr(yaw: f64, pitch: f64, roll: f64) -> Rotation3<f64> {
    Rotation3::from_euler_angles(roll, pitch, yaw)
}

/// Why a 4×4 matrix given as a pose was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// An entry is NaN or infinite.
    #[error("pose entry ({row},{col}) is not finite ({value})")]
    NonFinite { row: usize, col: usize, value: f64 },
    /// The last row is not [0 0 0 1].
    #[error("pose last row must be [0 0 0 1], got [{0} {1} {2} {3}]")]
    BadLastRow(f64, f64, f64, f64),
    /// The rotation block is not orthonormal with determinant +1.
    #[error(
        "pose rotation is not orthonormal (‖RᵀR − I‖ = {orthogonality_error:.3e}, det = {det:.6})"
    )]
    NotARotation { orthogonality_error: f64, det: f64 },
}

/// Tolerance on ‖RᵀR − I‖ (Frobenius) when accepting a rotation from outside.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// Checks a row-major homogeneous 4×4 matrix (translation in cm) and converts it
/// into a [`Pose`]. Refuses non-finite entries, a wrong last row and rotation
/// blocks that are not orthonormal right-handed within [`ROTATION_TOLERANCE`].
pub fn pose_from_rows(t: &[[f64; 4]; 4]) -> Result<Pose, PoseError> {
    for (row, r) in t.iter().enumerate() {
        for (col, &value) in r.iter().enumerate() {
            if !value.is_finite() {
                return Err(PoseError::NonFinite { row, col, value });
            }
        }
    }
    let last = t[3];
    if last != [0.0, 0.0, 0.0, 1.0] {
        return Err(PoseError::BadLastRow(last[0], last[1], last[2], last[3]));
    }
    let r = Matrix3::new(
        t[0][0], t[0][1], t[0][2], t[1][0], t[1][1], t[1][2], t[2][0], t[2][1], t[2][2],
    );
    let orthogonality_error = (r.transpose() * r - Matrix3::identity()).norm();
    let det = r.determinant();
    if orthogonality_error > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(PoseError::NotARotation {
            orthogonality_error,
            det,
        });
    }
    Ok(Pose::from_parts(
        Translation3::new(t[0][3], t[1][3], t[2][3]),
        Rotation3::from_matrix_unchecked(r),
    ))
}

/// A pose as a row-major homogeneous 4×4 matrix (translation in cm).
pub fn pose_to_rows(p: &Pose) -> [[f64; 4]; 4] {
    let r = p.rotation.matrix();
    let t = &p.translation.vector;
    [
        [r[(0, 0)], r[(0, 1)], r[(0, 2)], t[0]],
        [r[(1, 0)], r[(1, 1)], r[(1, 2)], t[1]],
        [r[(2, 0)], r[(2, 1)], r[(2, 2)], t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// Wraps an angle (rad) into (−π, π]. Non-finite input gives NaN.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if !a.is_finite() {
        return f64::NAN;
    }
    let mut x = if a.abs() < 1e12 {
        a - TAU * trig::round_small(a / TAU)
    } else {
        a % TAU
    };
    if x <= -PI {
        x += TAU;
    } else if x > PI {
        x -= TAU;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ypr_round_trips_away_from_gimbal_lock() {
        for &(y, p, r) in &[(0.3, -0.4, 1.2), (-2.9, 1.1, -0.2), (1.0, 0.0, 3.0)] {
            let rot = rotation_from_ypr(y, p, r);
            let v = yaw_pitch_roll(&rot);
            assert!((v - Vector3::new(y, p, r)).norm() < 1e-12, "{v:?}");
        }
    }

    #[test]
    fn pose_rows_reject_bad_rotations_and_nan() {
        let mut t = pose_to_rows(&Pose::identity());
        t[0][0] = 2.0;
        assert!(matches!(
            pose_from_rows(&t),
            Err(PoseError::NotARotation { .. })
        ));
        t[0][0] = f64::NAN;
        assert!(matches!(
            pose_from_rows(&t),
            Err(PoseError::NonFinite { row: 0, col: 0, .. })
        ));
        let mut t = pose_to_rows(&Pose::identity());
        t[3][0] = 1.0;
        assert!(matches!(pose_from_rows(&t), Err(PoseError::BadLastRow(..))));
    }

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        use std::f64::consts::PI;
        for k in -5..=5 {
            let a = 0.7 + k as f64 * 2.0 * PI;
            assert!((wrap_angle(a) - 0.7).abs() < 1e-12);
        }
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
    }
}
