//! Closed-form inverse kinematics of the twin pantograph: pose of O8 → the seven
//! active joints. Both tips follow from the pose, each five-bar is two planar
//! two-link problems (elbows out), and the roll q4 from the handle orientation.

use super::fk::{WRIST_EPS, cross2, leg, len2};
use super::{Leg, PantographError, PantographGeometry};
use crate::kinematics::{Pose, ROTATION_TOLERANCE, wrap_angle};
use nalgebra::{Matrix3, Vector3};

/// Smallest margin (cm, or cm² for the assembly cross product) kept from the
/// boundary of a two-link reach and from the tilt axis.
const REACH_EPS: f64 = 1e-9;

/// Joints (q1, q2, q3) of one pantograph whose tip is at `tip` (base frame, cm).
fn leg_ik(
    g: &PantographGeometry,
    leg: Leg,
    tip: &Vector3<f64>,
    height: f64,
) -> Result<[f64; 3], PantographError> {
    let out = |reason: &'static str| PantographError::OutsideWorkspace {
        leg,
        x: tip.x,
        y: tip.y,
        z: tip.z,
        reason,
    };
    // The tip lies in the plane of frame 2 = Ry(q1) through the tilt axis: its z2
    // component s1·px + c1·pz vanishes, with the tip in front (x2 component r > 0).
    let (px, pz) = (tip.x, tip.z - height);
    let r = len2(px, pz);
    if r < REACH_EPS {
        return Err(out("tip on the tilt axis"));
    }
    let q1 = (-pz).atan2(px);
    // In-plane tip from the pivot of l2.
    let (u, v) = (r, tip.y - g.l1);
    // Links l2, l3 from (0, 0): elbow on the outer (+y, counter-clockwise) side.
    let d = len2(u, v);
    if !(d > (g.l2 - g.l3).abs() + REACH_EPS && d < g.l2 + g.l3 - REACH_EPS) {
        return Err(out("beyond the reach of links l2, l3"));
    }
    let alpha = ((g.l2 * g.l2 + d * d - g.l3 * g.l3) / (2.0 * g.l2 * d))
        .clamp(-1.0, 1.0)
        .acos();
    let q3 = wrap_angle(v.atan2(u) + alpha);
    // Links l5, l4 from (0, −2 l1): elbow on the outer (−y, clockwise) side.
    let (wx, wy) = (u, v + 2.0 * g.l1);
    let dw = len2(wx, wy);
    if !(dw > (g.l5 - g.l4).abs() + REACH_EPS && dw < g.l5 + g.l4 - REACH_EPS) {
        return Err(out("beyond the reach of links l5, l4"));
    }
    let beta = ((g.l5 * g.l5 + dw * dw - g.l4 * g.l4) / (2.0 * g.l5 * dw))
        .clamp(-1.0, 1.0)
        .acos();
    let q2 = wrap_angle(wy.atan2(wx) - beta);
    // The forward kinematics assembles the tip on the forward side of O2 → O4;
    // refuse tips where the elbows-out configuration has it on the other side.
    let (s3, c3) = q3.sin_cos();
    let (s2, c2) = q2.sin_cos();
    let a = [g.l2 * c3, g.l2 * s3];
    let b = [g.l5 * c2, -2.0 * g.l1 + g.l5 * s2];
    let side = cross2([b[0] - a[0], b[1] - a[1]], [u - a[0], v - a[1]]);
    if side <= REACH_EPS {
        return Err(out(
            "five-bar would close on the other branch (tip behind the elbows)",
        ));
    }
    Ok([q1, q2, q3])
}

/// Inverse kinematics (see [`Pantograph::ik`](super::Pantograph::ik)).
pub(super) fn inverse(g: &PantographGeometry, pose: &Pose) -> Result<[f64; 7], PantographError> {
    let m = pose.rotation.matrix();
    let o8 = pose.translation.vector;
    for row in 0..3 {
        for col in 0..3 {
            let value = m[(row, col)];
            if !value.is_finite() {
                return Err(PantographError::NonFinitePose { row, col, value });
            }
        }
        if !o8[row].is_finite() {
            return Err(PantographError::NonFinitePose {
                row,
                col: 3,
                value: o8[row],
            });
        }
    }
    let orthogonality_error = (m.transpose() * m - Matrix3::identity()).norm();
    let det = m.determinant();
    if orthogonality_error > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(PantographError::NotARotation {
            orthogonality_error,
            det,
        });
    }
    let j8 = m.column(1).into_owned();
    let top_tip = o8 - j8 * g.l8;
    let bottom_tip = o8 + j8 * (g.tip_separation - g.l8);
    let [q1, q2, q3] = leg_ik(g, Leg::Top, &top_tip, g.top_height)?;
    let [q1b, q2b, q3b] = leg_ik(g, Leg::Bottom, &bottom_tip, g.bottom_height)?;
    // Roll: R5ᵀ·R8 = Rz(q4)·Rx(q5 − π/2)·Rz(q6). Row 0 of Rz(q4)ᵀ·R5ᵀ·R8 is
    // (c6, −s6, 0): (c4, s4) ∥ (M12, −M02), the sign chosen for c6 > 0 (the branch
    // the forward kinematics takes); |M02, M12| = |cos q5|.
    let top = leg(g, Leg::Top, q1, q2, q3, g.top_height, 1.0)?;
    let mm = top.rot5.transpose() * m;
    let n = len2(mm[(0, 2)], mm[(1, 2)]);
    if n < WRIST_EPS {
        return Err(PantographError::WristSingular {
            what: "|cos q5|",
            value: n,
        });
    }
    let (mut c4, mut s4) = (mm[(1, 2)] / n, -mm[(0, 2)] / n);
    let mut c6 = c4 * mm[(0, 0)] + s4 * mm[(1, 0)];
    if c6 < 0.0 {
        c4 = -c4;
        s4 = -s4;
        c6 = -c6;
    }
    if c6 < WRIST_EPS {
        return Err(PantographError::WristSingular {
            what: "|cos q6|",
            value: c6,
        });
    }
    let q4 = s4.atan2(c4);
    Ok([q1, q2, q3, q1b, q2b, q3b, q4])
}
