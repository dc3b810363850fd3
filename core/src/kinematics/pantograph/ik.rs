//! Closed-form inverse kinematics of the twin pantograph: pose of O8 → the seven
//! active joints. Both tips follow from the pose, each five-bar is two planar
//! two-link problems (elbows out), and the roll q4 from the handle orientation.

use super::fk::{WRIST_EPS, cross2, len2};
use super::{Leg, PantographError, PantographGeometry};
use crate::kinematics::{Pose, ROTATION_TOLERANCE, dh_transform, trig};
use nalgebra::{Matrix3, Vector3};

/// Smallest margin (cm, or cm² for the assembly cross product) kept from the
/// boundary of a two-link reach and from the tilt axis.
const REACH_EPS: f64 = 1e-9;

/// One pantograph's inverse kinematics: its joints and the sines and cosines the
/// roll of the handle needs.
struct LegSolution {
    /// (q1, q2, q3) (rad).
    q: [f64; 3],
    /// (sin q1, cos q1).
    tilt: (f64, f64),
    /// In-plane direction of link l3 (elbow → tip), (cos, sin) of q3 + θ3.
    e3: [f64; 2],
}

/// Joints (q1, q2, q3) of one pantograph whose tip is at `tip` (base frame, cm).
///
/// Each angle is one arctangent of the (cos, sin) pair it is built from: the
/// elbow angle q3 = atan2(v, u) + α with cos α by the cosine rule becomes
/// atan2 of (cos φ cos α − sin φ sin α, sin φ cos α + cos φ sin α), likewise
/// q2 = atan2(w_y, w_x) − β, so neither `acos` nor a wrap nor a sine and cosine of
/// the result is needed (the arctangents are [`trig::atan2`]'s, within 1e-15 of
/// the platform's).
fn leg_ik(
    g: &PantographGeometry,
    leg: Leg,
    tip: &Vector3<f64>,
    height: f64,
) -> Result<LegSolution, PantographError> {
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
    let q1 = trig::atan2(-pz, px);
    // In-plane tip from the pivot of l2.
    let (u, v) = (r, tip.y - g.l1);
    // Links l2, l3 from (0, 0): elbow on the outer (+y, counter-clockwise) side.
    let d = len2(u, v);
    if !(d > (g.l2 - g.l3).abs() + REACH_EPS && d < g.l2 + g.l3 - REACH_EPS) {
        return Err(out("beyond the reach of links l2, l3"));
    }
    let ca = ((g.l2 * g.l2 + d * d - g.l3 * g.l3) / (2.0 * g.l2 * d)).clamp(-1.0, 1.0);
    let sa = (1.0 - ca * ca).max(0.0).sqrt();
    let (cf, sf) = (u / d, v / d);
    let (c3, s3) = (cf * ca - sf * sa, sf * ca + cf * sa);
    let q3 = trig::atan2(s3, c3);
    // Links l5, l4 from (0, −2 l1): elbow on the outer (−y, clockwise) side.
    let (wx, wy) = (u, v + 2.0 * g.l1);
    let dw = len2(wx, wy);
    if !(dw > (g.l5 - g.l4).abs() + REACH_EPS && dw < g.l5 + g.l4 - REACH_EPS) {
        return Err(out("beyond the reach of links l5, l4"));
    }
    let cb = ((g.l5 * g.l5 + dw * dw - g.l4 * g.l4) / (2.0 * g.l5 * dw)).clamp(-1.0, 1.0);
    let sb = (1.0 - cb * cb).max(0.0).sqrt();
    let (cw, sw) = (wx / dw, wy / dw);
    let (c2, s2) = (cw * cb + sw * sb, sw * cb - cw * sb);
    let q2 = trig::atan2(s2, c2);
    // The forward kinematics assembles the tip on the forward side of O2 → O4;
    // refuse tips where the elbows-out configuration has it on the other side.
    let a = [g.l2 * c3, g.l2 * s3];
    let b = [g.l5 * c2, -2.0 * g.l1 + g.l5 * s2];
    let side = cross2([b[0] - a[0], b[1] - a[1]], [u - a[0], v - a[1]]);
    if side <= REACH_EPS {
        return Err(out(
            "five-bar would close on the other branch (tip behind the elbows)",
        ));
    }
    Ok(LegSolution {
        q: [q1, q2, q3],
        tilt: (-pz / r, px / r),
        e3: [(u - a[0]) / g.l3, (v - a[1]) / g.l3],
    })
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
    let top = leg_ik(g, Leg::Top, &top_tip, g.top_height)?;
    let [q1b, q2b, q3b] = leg_ik(g, Leg::Bottom, &bottom_tip, g.bottom_height)?.q;
    let [q1, q2, q3] = top.q;
    // The top tip frame R5 = R2·Rz(q3 + θ3) (table 3.1: rows 1–2 give R2 from q1,
    // rows 3–4 turn about z2 by the direction of link l3, row 6 is a translation),
    // as the forward kinematics forms it, from the sines and cosines at hand.
    let (s1, c1) = top.tilt;
    let r2 = dh_transform(0.0, 1.0, 0.0, 0.0, -1.0, 0.0).rotation
        * dh_transform(s1, c1, 0.0, 0.0, 1.0, 0.0).rotation;
    let (x2, y2) = (r2.matrix().column(0), r2.matrix().column(1));
    let [ce, se] = top.e3;
    let x5 = x2 * ce + y2 * se;
    let y5 = y2 * ce - x2 * se;
    // Roll: R5ᵀ·R8 = Rz(q4)·Rx(q5 − π/2)·Rz(q6). Row 0 of Rz(q4)ᵀ·R5ᵀ·R8 is
    // (c6, −s6, 0): (c4, s4) ∥ (M12, −M02), the sign chosen for c6 > 0 (the branch
    // the forward kinematics takes); |M02, M12| = |cos q5|. Only rows 0 and 1 of
    // M = R5ᵀ·R8 are needed: Mᵢⱼ = (column i of R5)·(column j of R8).
    let (m0, m2) = (m.column(0), m.column(2));
    let (m00, m10) = (x5.dot(&m0), y5.dot(&m0));
    let (m02, m12) = (x5.dot(&m2), y5.dot(&m2));
    let n = len2(m02, m12);
    if n < WRIST_EPS {
        return Err(PantographError::WristSingular {
            what: "|cos q5|",
            value: n,
        });
    }
    let (mut c4, mut s4) = (m12 / n, -m02 / n);
    let mut c6 = c4 * m00 + s4 * m10;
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
    let q4 = trig::atan2(s4, c4);
    Ok([q1, q2, q3, q1b, q2b, q3b, q4])
}
