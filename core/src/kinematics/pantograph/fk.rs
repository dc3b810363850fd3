//! Forward kinematics of the twin pantograph (3.1–3.10), keeping the intermediate
//! frames the Jacobian chain needs.

use super::{Leg, PantographError, PantographGeometry};
use crate::kinematics::trig::sin_cos;
use crate::kinematics::{Pose, dh_transform};
use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};

/// 2-D cross product a × b (the z component), kᵀ(a × b) in the five-bar plane.
#[inline]
pub(super) fn cross2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// √(x² + y²) without the overflow guards of `f64::hypot`, which cost more than the
/// rest of a five-bar closure; lengths here are centimetres, far from overflow.
#[inline]
pub(super) fn len2(x: f64, y: f64) -> f64 {
    (x * x + y * y).sqrt()
}

/// One five-bar as its pseudo-serial arm (figure 3.3), in the base frame, with its
/// in-plane points (coordinates along x2, y2 from the pivot of l2, cm).
#[derive(Debug, Clone, Copy)]
pub(super) struct LegFrames {
    /// Axis of q1 (z1 = base y).
    pub k1: Vector3<f64>,
    /// Normal of the five-bar plane (z2 = z3 = z4 = z5), axis of θ2 and θ3.
    pub k4: Vector3<f64>,
    /// Pivot of l2 on the q1 axis (origin of frame 2).
    pub o1: Vector3<f64>,
    /// Elbow between l2 and l3 (origin of frame 3).
    pub elbow: Vector3<f64>,
    /// Tip O5bar (origin of the last frame of table 3.1).
    pub tip: Vector3<f64>,
    /// Orientation of the tip frame (x along l3, z = k4).
    pub rot5: Matrix3<f64>,
    /// In-plane O2 (end of l2).
    pub a: [f64; 2],
    /// In-plane O4 (end of l5).
    pub b: [f64; 2],
    /// In-plane tip.
    pub p: [f64; 2],
    /// In-plane pivot of l5, (0, −2l1).
    pub p5: [f64; 2],
    /// sin θ3.
    pub sin_t3: f64,
    /// Distance of the tip from the q1 axis (cm).
    pub r: f64,
}

/// Forward kinematics of one pantograph: θ1 = q1, θ2 = q3, θ3 = π − γ1 + γ2 from
/// (3.1)–(3.3), then the DH chain of table 3.1 (module docs for the layout).
/// `sign` is +1 for the top pantograph (+4.5 then −4.5), −1 for the bottom one.
pub(super) fn leg(
    g: &PantographGeometry,
    leg: Leg,
    q1: f64,
    q2: f64,
    q3: f64,
    height: f64,
    sign: f64,
) -> Result<LegFrames, PantographError> {
    let (s1, c1) = sin_cos(q1);
    let (s2, c2) = sin_cos(q2);
    let (s3, c3) = sin_cos(q3);
    let a = [g.l2 * c3, g.l2 * s3];
    let p5 = [0.0, -2.0 * g.l1];
    let b = [p5[0] + g.l5 * c2, p5[1] + g.l5 * s2];
    // O42 = O12 + (O1 − O4), from O4 to O2 (figure 3.4).
    let o42 = [a[0] - b[0], a[1] - b[1]];
    let d = len2(o42[0], o42[1]);
    let (min, max) = ((g.l3 - g.l4).abs(), g.l3 + g.l4);
    if !(d > min && d < max) {
        return Err(PantographError::FiveBarOpen {
            leg,
            distance: d,
            min,
            max,
            q2,
            q3,
        });
    }
    let o42h = [o42[0] / d, o42[1] / d];
    let o12h = [c3, s3];
    // γ1: signed angle from Ô42 to Ô12, kept as its cosine and sine: cos γ1 =
    // Ô42·Ô12 and sin γ1 = Ô42 × Ô12. Its magnitude is the half-angle form
    // 2·atan(‖Ô42 − Ô12‖/‖Ô42 + Ô12‖) of (3.1); its sign is that of the 2-D cross
    // product, which replaces the printed (3.2).
    let (cg1, sg1) = (o42h[0] * o12h[0] + o42h[1] * o12h[1], cross2(o42h, o12h));
    // γ2 ∈ [0, π] by the cosine rule (3.3), in the triangle O2, O4, tip.
    let cg2 = ((g.l3 * g.l3 + d * d - g.l4 * g.l4) / (2.0 * g.l3 * d)).clamp(-1.0, 1.0);
    let sg2 = (1.0 - cg2 * cg2).max(0.0).sqrt();
    // θ3 = π − γ1 + γ2: cos θ3 = −cos(γ1 − γ2), sin θ3 = sin(γ1 − γ2). Working with
    // the sines and cosines avoids atan2, acos and a further sin/cos per pantograph.
    let c3t = -(cg1 * cg2 + sg1 * sg2);
    let s3t = sg1 * cg2 - cg1 * sg2;

    // Table 3.1, rows 1–6.
    let a1 = dh_transform(0.0, 1.0, height, 0.0, -1.0, 0.0);
    let a2 = dh_transform(s1, c1, g.l1, 0.0, 1.0, 0.0);
    let a3 = dh_transform(s3, c3, 0.0, g.l2, 0.0, 1.0);
    let a4 = dh_transform(s3t, c3t, sign * g.stack_offset, g.l3, 0.0, 1.0);
    let a6 = dh_transform(0.0, 1.0, -sign * g.stack_offset, 0.0, 0.0, 1.0);
    let t2 = a1 * a2;
    let t3 = t2 * a3;
    let t5 = t3 * a4 * a6;

    // Link-3 direction in the plane: angle q3 + θ3.
    let e3 = [c3 * c3t - s3 * s3t, s3 * c3t + c3 * s3t];
    let p = [a[0] + g.l3 * e3[0], a[1] + g.l3 * e3[1]];
    let tip = t5.translation.vector;
    let k1 = a1.rotation.matrix().column(2).into_owned();
    let axis_point = a1.translation.vector;
    let rel = tip - axis_point;
    let r = (rel - k1 * k1.dot(&rel)).norm();
    Ok(LegFrames {
        k1,
        k4: t2.rotation.matrix().column(2).into_owned(),
        o1: t2.translation.vector,
        elbow: t3.translation.vector,
        tip,
        rot5: *t5.rotation.matrix(),
        a,
        b,
        p,
        p5,
        sin_t3: s3t,
        r,
    })
}

/// Everything the forward kinematics computes.
#[derive(Debug, Clone, Copy)]
pub(super) struct Forward {
    pub top: LegFrames,
    pub bottom: LegFrames,
    /// Handle axis j8 (unit, top tip → bottom tip).
    pub j8: Vector3<f64>,
    /// Roll axis k5 (= z5 of the top tip frame).
    pub k5: Vector3<f64>,
    /// First passive axis k6 (= x6).
    pub k6: Vector3<f64>,
    /// Second passive axis k7 (= z7).
    pub k7: Vector3<f64>,
    /// cos q5 and cos q6 (≥ 0).
    pub cos_q5: f64,
    pub cos_q6: f64,
    /// O8 frame.
    pub pose: Pose,
}

/// Smallest |cos q6| (handle not along k6) for which q5 is still defined.
pub(super) const WRIST_EPS: f64 = 1e-9;

/// Forward kinematics (3.1–3.10).
pub(super) fn forward(g: &PantographGeometry, q: &[f64; 7]) -> Result<Forward, PantographError> {
    for (index, &value) in q.iter().enumerate() {
        if !value.is_finite() {
            return Err(PantographError::NonFiniteJoint { index, value });
        }
    }
    let top = leg(g, Leg::Top, q[0], q[1], q[2], g.top_height, 1.0)?;
    let bottom = leg(g, Leg::Bottom, q[3], q[4], q[5], g.bottom_height, -1.0)?;
    // Tip-distance safety check (section 3.2).
    let dv = bottom.tip - top.tip;
    let distance = dv.norm();
    let (min, max) = g.tip_distance_bounds();
    if !(distance > min && distance < max) {
        return Err(PantographError::TipDistance { distance, min, max });
    }
    let j8 = dv / distance;

    // A7 = Rz(q4) about k5, then A8 = Rx(−π/2): x6 = x', y6 = −z5, z6 = y'.
    let (s4, c4) = sin_cos(q[6]);
    let x5 = top.rot5.column(0).into_owned();
    let y5 = top.rot5.column(1).into_owned();
    let k5 = top.rot5.column(2).into_owned();
    let x6 = x5 * c4 + y5 * s4;
    let z6 = y5 * c4 - x5 * s4;
    let y6 = -k5;
    // j8 in frame 6 is Rx(q5)·Rz(q6)·e_y = (−s6, c5 c6, s5 c6): q5, q6 by atan2, the
    // same angles as the half-angle forms (3.6), (3.8) with the signs (3.7), (3.9),
    // well conditioned near 0 and π.
    let (vx, vy, vz) = (j8.dot(&x6), j8.dot(&y6), j8.dot(&z6));
    let c6 = len2(vy, vz);
    if c6 < WRIST_EPS {
        return Err(PantographError::WristSingular {
            what: "|cos q6|",
            value: c6,
        });
    }
    let s6 = -vx;
    let (c5, s5) = (vy / c6, vz / c6);
    let k7 = z6 * c5 - y6 * s5;
    // Rotation of O8: R6·Rx(q5)·Rz(q6); columns x8, y8 = j8, z8 = x8 × y8.
    let x8 = x6 * c6 + (y6 * c5 + z6 * s5) * s6;
    let z8 = x8.cross(&j8);
    let rot = Matrix3::from_columns(&[x8, j8, z8]);
    let o8 = top.tip + j8 * g.l8;
    let pose = Pose::from_parts(
        Translation3::from(o8),
        Rotation3::from_matrix_unchecked(rot),
    );
    Ok(Forward {
        top,
        bottom,
        j8,
        k5,
        k6: x6,
        k7,
        cos_q5: c5,
        cos_q6: c6,
        pose,
    })
}
