//! CRS A465 slave arm (thesis chapter 2): forward kinematics (2.1), geometric
//! Jacobian (2.4, 2.5), closed-form inverse kinematics by kinematic decoupling (2.4)
//! with all eight branches, singular cases as 2.4.4, joint limits and the
//! least-motion feasible solution (4.2.1).
//!
//! # Frames and joints
//! Standard DH (A_i = Rz(θ)·Tz(d)·Tx(a)·Rx(α)) with table 2.1, lengths in cm:
//!
//! | link | d     | a     | α     | θ        |
//! |------|-------|-------|-------|----------|
//! | 1    | 33.02 | 0     | −π/2  | q1       |
//! | 2    | 0     | 30.48 | 0     | q2 − π/2 |
//! | 3    | 0     | 0     | −π/2  | q3       |
//! | 4    | 33.02 | 0     | π/2   | q4       |
//! | 5    | 0     | 0     | −π/2  | q5       |
//! | 6    | 12.7  | 0     | 0     | q6       |
//!
//! The joint vector `q` is the thesis's θ1…θ6 in radians. At q = 0 the upper arm
//! points straight up (+z) and the forearm straight forward (+x): the wrist centre
//! (origin of frames 4 and 5) is at (d4, 0, d1 + a2) = (33.02, 0, 63.5) cm and the
//! flange d6 = 12.7 cm further along z₆, which then points forward, at
//! (45.72, 0, 63.5) (test `zero_pose_matches_the_dh_table`). An optional tool
//! transform (flange → tool point) is applied after ⁰T₆.
//!
//! # Joint limits
//! Defaults are the CRS A465's published joint ranges, ±175°, ±90°, ±110°, ±180°,
//! ±105°, ±180° (CRS Robotics A465 arm specifications; the same figures stand in the
//! CRS A465 model of the ReaK library). The mapping used here takes those ranges
//! symmetric about the thesis's DH zeros (q = 0 is the arm's upright "ready" pose,
//! upper arm vertical and forearm horizontal), i.e. the identity mapping; a site
//! whose controller counts from other zeros sets `JointLimits` accordingly.
//!
//! # How it is computed
//! FK does not multiply six DH transforms. With φ = (q2 − π/2) + q3, table 2.1 gives
//! ⁰R₃ = Rz(θ1)·A with A = [[s23, 0, c23], [0, −1, 0], [c23, 0, −s23]] (s23, c23 the
//! sine and cosine of q2 + q3) and ³R₆ = Rz(q4)·Ry(−q5)·Rz(q6); the two are formed
//! side by side and multiplied once, and the wrist centre comes straight from
//! X1 = a2 sin q2 + d4 cos(q2+q3), Z = d1 + a2 cos q2 − d4 sin(q2+q3). The seven
//! sines and cosines needed (θ1, q2, q2 + q3, q4, q5, q6) are evaluated together in
//! SIMD lanes ([`super::trig`]). The Jacobian uses the same quantities and the known
//! zeros of z₀ = ẑ, z₁ = z₂ = (−s1, c1, 0). IK shares the wrist-centre geometry and
//! W = Rz(θ1)ᵀ·R between the four arm branches (the back waist negates two rows of
//! W), takes ³R₆ = A·W per branch, derives each flipped wrist (θ4 + π, −θ5, θ6 + π)
//! from its unflipped twin, evaluates all arctangents of the eight branches as one
//! batch of lanes, and fits the joint limits lane by lane (θ1…θ3 once per arm
//! branch, θ4…θ6 once per solution).
//!
//! On x86-64 hosts with AVX2 and FMA (detected once at run time; the standard
//! library caches the answer) the same code runs as an instantiation compiled with
//! `#[target_feature(enable = "avx2,fma")]`: four lanes per vector and a·b + c with
//! one rounding. Elsewhere, and on other architectures, the portable instantiation
//! runs. The two agree to rounding (test `portable_and_dispatched_instantiations_agree`);
//! results can therefore differ in the last bits between hosts with and without FMA,
//! never by more than ~1e-13 cm or rad. The binary itself stays portable (no
//! `target-cpu` setting).

use super::trig::{self, madd, sin_cos, sin_cos_lanes, sin_cos_n};
use super::{Pose, wrap_angle};
use nalgebra::{ArrayStorage, Matrix3, Matrix6, Rotation3, Translation3, Vector3};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Link lengths of the CRS A465 (cm), table 2.1, and an optional tool transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrsGeometry {
    /// Shoulder height d1 (cm).
    pub d1: f64,
    /// Upper-arm length a2 (cm).
    pub a2: f64,
    /// Forearm length d4, elbow to wrist centre (cm).
    pub d4: f64,
    /// Wrist centre to flange d6 (cm).
    pub d6: f64,
    /// Flange → tool point; identity means the tool point is the flange (frame 6).
    pub tool: Pose,
}

impl Default for CrsGeometry {
    fn default() -> Self {
        CrsGeometry {
            d1: 33.02,
            a2: 30.48,
            d4: 33.02,
            d6: 12.7,
            tool: Pose::identity(),
        }
    }
}

/// 1/(2π), exact: 1/π halved.
const INV_TAU: f64 = std::f64::consts::FRAC_1_PI / 2.0;

/// Joint limits (rad), inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower bound of each joint (rad).
    pub lower: [f64; 6],
    /// Upper bound of each joint (rad).
    pub upper: [f64; 6],
}

impl Default for JointLimits {
    /// The A465's published ranges ±175°, ±90°, ±110°, ±180°, ±105°, ±180°.
    fn default() -> Self {
        let deg = [175.0_f64, 90.0, 110.0, 180.0, 105.0, 180.0].map(f64::to_radians);
        JointLimits {
            lower: deg.map(|d| -d),
            upper: deg,
        }
    }
}

impl JointLimits {
    /// Checks the limits themselves: finite, lower < upper, span at most 4π (a joint
    /// may turn more than once; the representative closest to the current angle is
    /// then chosen).
    pub fn validate(&self) -> Result<(), CrsError> {
        for j in 0..6 {
            let (lo, hi) = (self.lower[j], self.upper[j]);
            if !lo.is_finite() || !hi.is_finite() || lo >= hi || hi - lo > 2.0 * TAU {
                return Err(CrsError::BadLimits {
                    joint: j + 1,
                    lower: lo,
                    upper: hi,
                });
            }
        }
        Ok(())
    }

    /// True if every joint lies within its limits.
    pub fn contains(&self, q: &[f64; 6]) -> bool {
        (0..6).all(|j| q[j] >= self.lower[j] && q[j] <= self.upper[j])
    }

    /// The representative θ + 2πk of joint `j` within its limits that is closest to
    /// `current`, or `None` if no representative fits.
    pub fn fit(&self, j: usize, theta: f64, current: f64) -> Option<f64> {
        let (lo, hi) = (self.lower[j], self.upper[j]);
        const SLACK: f64 = 1e-12;
        // The representative nearest to `current`; if it is outside the range, the
        // nearest one inside lies one or two turns towards the range.
        let base = theta + TAU * super::trig::round_small((current - theta) * INV_TAU);
        if base >= lo - SLACK && base <= hi + SLACK {
            return Some(base.clamp(lo, hi));
        }
        let step = if base < lo { TAU } else { -TAU };
        let mut best: Option<f64> = None;
        for k in 1..=2 {
            let c = base + step * k as f64;
            if c >= lo - SLACK && c <= hi + SLACK {
                let c = c.clamp(lo, hi);
                if best.is_none_or(|b| (c - current).abs() < (b - current).abs()) {
                    best = Some(c);
                }
            }
        }
        best
    }
}

/// Waist branch of an IK solution (2.4.2, figure 2.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Waist {
    /// Facing the wrist centre: θ1 = atan2(Py, Px).
    Front,
    /// Backed to it: θ1 = atan2(Py, Px) + π, reaching over the shoulder.
    Back,
}

/// Elbow branch: whether the elbow lies above or below the shoulder–wrist line.
/// At full extension both coincide and the one solution is labelled `Up`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elbow {
    /// Elbow above the line from shoulder to wrist centre.
    Up,
    /// Elbow below it.
    Down,
}

/// Wrist branch (2.4.3, figure 2.10).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wrist {
    /// θ5 > 0 (the branch (2.33, 2.34) picks).
    NoFlip,
    /// θ5 < 0, θ4 and θ6 turned by π.
    Flip,
    /// θ5 = 0 (or ±π): only θ4 ± θ6 is determined and it is split equally (2.37).
    Singular,
}

impl Waist {
    /// Name used by `teleop kin`.
    pub fn as_str(self) -> &'static str {
        match self {
            Waist::Front => "front",
            Waist::Back => "back",
        }
    }
}
impl Elbow {
    /// Name used by `teleop kin`.
    pub fn as_str(self) -> &'static str {
        match self {
            Elbow::Up => "up",
            Elbow::Down => "down",
        }
    }
}
impl Wrist {
    /// Name used by `teleop kin`.
    pub fn as_str(self) -> &'static str {
        match self {
            Wrist::NoFlip => "noflip",
            Wrist::Flip => "flip",
            Wrist::Singular => "singular",
        }
    }
}

/// A joint outside its limits: which joint, the angle wanted, and the range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitViolation {
    /// Joint number 1…6.
    pub joint: usize,
    /// The angle the solution needs (rad), in (−π, π].
    pub angle: f64,
    /// Lower limit (rad).
    pub lower: f64,
    /// Upper limit (rad).
    pub upper: f64,
}

/// One closed-form IK solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint angles (rad). When feasible, each is the representative within its
    /// limits closest to the current joints; otherwise wrapped into (−π, π].
    pub q: [f64; 6],
    /// Waist branch.
    pub waist: Waist,
    /// Elbow branch.
    pub elbow: Elbow,
    /// Wrist branch.
    pub wrist: Wrist,
    /// `None` if within the joint limits, else the first joint that is not.
    pub violation: Option<LimitViolation>,
}

impl IkSolution {
    /// Within the joint limits.
    pub fn feasible(&self) -> bool {
        self.violation.is_none()
    }
}

/// All closed-form solutions for one pose (at most 8, no heap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolutions {
    solutions: [IkSolution; 8],
    len: usize,
    /// Index of the feasible solution of least joint motion from the current joints.
    pub best: Option<usize>,
}

impl IkSolutions {
    /// The solutions found.
    pub fn as_slice(&self) -> &[IkSolution] {
        &self.solutions[..self.len]
    }
    /// Number of solutions.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True if there are none (never returned by [`Crs::ik`], which errors instead).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The least-motion feasible solution, if any.
    pub fn best_solution(&self) -> Option<&IkSolution> {
        self.best.map(|i| &self.solutions[i])
    }
}

/// Errors of the CRS kinematics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CrsError {
    /// A joint angle given is NaN or infinite.
    #[error("joint {joint} angle is not finite ({value})")]
    NonFiniteJoint { joint: usize, value: f64 },
    /// The wrist centre of the requested pose is out of the arm's reach.
    #[error(
        "pose unreachable: wrist centre is {distance:.3} cm from the shoulder, reach is {min_reach:.3}…{max_reach:.3} cm"
    )]
    Unreachable {
        distance: f64,
        min_reach: f64,
        max_reach: f64,
    },
    /// Solutions exist but none is within the joint limits.
    #[error("no IK solution within the joint limits ({count} solutions; first: joint {} at {:.4} rad outside [{:.4}, {:.4}])", first.joint, first.angle, first.lower, first.upper)]
    NoFeasibleSolution { count: usize, first: LimitViolation },
    /// The current joints given to the IK lie outside the joint limits by more than
    /// [`CURRENT_LIMIT_SLACK_RAD`]: a faulty reading (the arm cannot be there), so
    /// no least-motion choice is made from it.
    #[error(
        "current joint {joint} at {value:.4} rad is outside its limits [{lower:.4}, {upper:.4}]"
    )]
    CurrentOutsideLimits {
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    /// Joint limits are malformed.
    #[error(
        "joint {joint} limits [{lower}, {upper}] are invalid (finite, lower < upper, span ≤ 4π)"
    )]
    BadLimits {
        joint: usize,
        lower: f64,
        upper: f64,
    },
}

/// How far (rad) the current joints given to [`Crs::ik`] may lie outside the
/// joint limits and still count as a reading at the limit (0.01 rad ≈ 160 counts
/// of the 100 000-count encoders): an overshoot at a hard stop, not a fault.
pub const CURRENT_LIMIT_SLACK_RAD: f64 = 0.01;

/// The CRS A465 model: geometry plus joint limits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Crs {
    /// Link lengths and tool.
    pub geometry: CrsGeometry,
    /// Joint limits.
    pub limits: JointLimits,
}

/// Joint axes z_{i−1} and origins O_{i−1} (cm) of the six joints, base frame, and
/// the tool pose: what the Jacobian (2.4, 2.5) needs.
#[derive(Debug, Clone, Copy)]
pub struct CrsFrames {
    /// z_{i−1}, the axis of joint i (unit, base frame).
    pub axis: [Vector3<f64>; 6],
    /// O_{i−1}, a point on the axis of joint i (cm).
    pub origin: [Vector3<f64>; 6],
    /// Tool pose, ⁰T₆ · tool.
    pub tool: Pose,
}

fn check_joints(q: &[f64; 6]) -> Result<(), CrsError> {
    for (j, &value) in q.iter().enumerate() {
        if !value.is_finite() {
            return Err(CrsError::NonFiniteJoint {
                joint: j + 1,
                value,
            });
        }
    }
    Ok(())
}

/// Sines and cosines of θ1, q2, q2 + q3, q4, q5, q6: all the closed-form chain
/// needs (q3 enters only through the sum q2 + q3).
#[derive(Clone, Copy)]
struct JointTrig {
    s: [f64; 6],
    c: [f64; 6],
}

#[inline(always)]
fn joint_trig<const F: bool>(q: &[f64; 6]) -> JointTrig {
    // Eight lanes (two AVX2 vectors, four SSE2 ones) vectorize cleanly: q as it
    // lies in memory, then q2 + q3 and one lane of padding (q3 alone is not needed,
    // but computing it costs nothing and keeps the first vector a plain load).
    let x = [q[0], q[1], q[2], q[3], q[4], q[5], q[1] + q[2], 0.0];
    if !trig::in_fast_range(&x) {
        return joint_trig_slow(q);
    }
    let (s, c) = sin_cos_lanes::<8, F>(&x);
    JointTrig {
        s: [s[0], s[1], s[6], s[3], s[4], s[5]],
        c: [c[0], c[1], c[6], c[3], c[4], c[5]],
    }
}

/// Joints beyond the fast range (|q| ≥ 2²⁰ rad) or NaN: the standard library per
/// angle, and q2 + q3 by the sum formulas.
#[cold]
#[inline(never)]
fn joint_trig_slow(q: &[f64; 6]) -> JointTrig {
    let (s, c) = sin_cos_n(q);
    let s23 = s[1] * c[2] + c[1] * s[2];
    let c23 = c[1] * c[2] - s[1] * s[2];
    JointTrig {
        s: [s[0], s[1], s23, s[3], s[4], s[5]],
        c: [c[0], c[1], c23, c[3], c[4], c[5]],
    }
}

/// ⁰R₃·v. With φ = (q2 − π/2) + q3, table 2.1 gives
/// ⁰R₃ = Rz(θ1)·Rx(−π/2)·Rz(φ)·Rx(−π/2) = Rz(θ1)·A, where
/// A = [[s23, 0, c23], [0, −1, 0], [c23, 0, −s23]] (sin φ = −c23, cos φ = s23),
/// so ⁰R₃ = [[c1·s23, s1, c1·c23], [s1·s23, −c1, s1·c23], [c23, 0, −s23]].
#[inline(always)]
fn r03_times<const F: bool>(t: &JointTrig, v: [f64; 3]) -> [f64; 3] {
    let (s1, c1, s23, c23) = (t.s[0], t.c[0], t.s[2], t.c[2]);
    let w = madd::<F>(s23, v[0], c23 * v[2]);
    [
        madd::<F>(c1, w, s1 * v[1]),
        madd::<F>(s1, w, -(c1 * v[1])),
        madd::<F>(c23, v[0], -(s23 * v[2])),
    ]
}

#[inline(always)]
fn cross<const F: bool>(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        madd::<F>(a[1], b[2], -(a[2] * b[1])),
        madd::<F>(a[2], b[0], -(a[0] * b[2])),
        madd::<F>(a[0], b[1], -(a[1] * b[0])),
    ]
}

#[inline(always)]
fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The closed-form chain of table 2.1: ⁰R₆ = ⁰R₃·³R₆ with ⁰R₃ from θ1 and q2 + q3
/// ([`r03_times`]) and ³R₆ = Rz(q4)·Ry(−q5)·Rz(q6) (α4 = π/2, α5 = −π/2) from the
/// wrist angles, both computed side by side; positions straight from the sines.
#[derive(Clone, Copy)]
struct Chain {
    t: JointTrig,
    /// ⁰R₆ by columns.
    r06: [[f64; 3]; 3],
    /// Wrist centre O₄ = O₅ (cm).
    wrist: [f64; 3],
    /// Flange origin O₆ (cm).
    flange: [f64; 3],
}

impl Chain {
    #[inline(always)]
    fn new<const F: bool>(g: &CrsGeometry, q: &[f64; 6]) -> Chain {
        let t = joint_trig::<F>(q);
        let [s1, s2, s23, s4, s5, s6] = t.s;
        let [c1, c2, c23, c4, c5, c6] = t.c;
        // Columns of ³R₆ = [[c4c5c6 − s4s6, −c4c5s6 − s4c6, −c4s5],
        //                   [s4c5c6 + c4s6, −s4c5s6 + c4c6, −s4s5],
        //                   [s5c6,          −s5s6,          c5   ]].
        let a = c4 * c5;
        let b = s4 * c5;
        let v0 = [
            madd::<F>(a, c6, -(s4 * s6)),
            madd::<F>(b, c6, c4 * s6),
            s5 * c6,
        ];
        let v1 = [
            -madd::<F>(a, s6, s4 * c6),
            madd::<F>(c4, c6, -(b * s6)),
            -(s5 * s6),
        ];
        let v2 = [-(c4 * s5), -(s4 * s5), c5];
        let r06 = [
            r03_times::<F>(&t, v0),
            r03_times::<F>(&t, v1),
            r03_times::<F>(&t, v2),
        ];
        // O₄ = O₁ + a2·x₂ + d4·z₃: in the arm plane X1 = a2 sin q2 + d4 cos(q2+q3),
        // height d1 + a2 cos q2 − d4 sin(q2+q3).
        let x1 = madd::<F>(g.a2, s2, g.d4 * c23);
        let wrist = [c1 * x1, s1 * x1, g.d1 + madd::<F>(g.a2, c2, -(g.d4 * s23))];
        let z6 = r06[2];
        let flange = [
            madd::<F>(g.d6, z6[0], wrist[0]),
            madd::<F>(g.d6, z6[1], wrist[1]),
            madd::<F>(g.d6, z6[2], wrist[2]),
        ];
        Chain {
            t,
            r06,
            wrist,
            flange,
        }
    }

    /// O₂ = O₃, the elbow (cm).
    #[inline(always)]
    fn elbow(&self, g: &CrsGeometry) -> [f64; 3] {
        let e = g.a2 * self.t.s[1];
        [self.t.c[0] * e, self.t.s[0] * e, g.d1 + g.a2 * self.t.c[1]]
    }

    /// Joint axes z₀…z₅ (base frame): z₀ = ẑ, z₁ = z₂ = (−s1, c1, 0), z₃ = ⁰R₃ ẑ,
    /// z₄ = ⁰R₃·(s4, −c4, 0), z₅ = z₆.
    #[inline(always)]
    fn axes<const F: bool>(&self) -> [[f64; 3]; 6] {
        let [s1, _, s23, s4, _, _] = self.t.s;
        let [c1, _, c23, c4, _, _] = self.t.c;
        let z1 = [-s1, c1, 0.0];
        let z3 = [c1 * c23, s1 * c23, -s23];
        let w = s23 * s4;
        let z4 = [
            madd::<F>(c1, w, -(s1 * c4)),
            madd::<F>(s1, w, c1 * c4),
            c23 * s4,
        ];
        [[0.0, 0.0, 1.0], z1, z1, z3, z4, self.r06[2]]
    }
}

/// True for the identity transform (the default tool: none).
#[inline(always)]
fn is_identity(p: &Pose) -> bool {
    p.translation.vector == Vector3::zeros() && *p.rotation.matrix() == Matrix3::identity()
}

/// (R, p)·tool, with the product skipped for the identity tool.
#[inline(always)]
fn with_tool<const F: bool>(r: &[[f64; 3]; 3], p: &[f64; 3], tool: &Pose) -> Pose {
    if is_identity(tool) {
        return pose_of(r, p);
    }
    let rv = |v: &[f64; 3], o: [f64; 3]| -> [f64; 3] {
        let mut out = o;
        for (i, x) in out.iter_mut().enumerate() {
            *x = madd::<F>(
                r[0][i],
                v[0],
                madd::<F>(r[1][i], v[1], madd::<F>(r[2][i], v[2], *x)),
            );
        }
        out
    };
    let m = tool.rotation.matrix();
    let col = |j: usize| [m[(0, j)], m[(1, j)], m[(2, j)]];
    let t = &tool.translation.vector;
    let rot = [
        rv(&col(0), [0.0; 3]),
        rv(&col(1), [0.0; 3]),
        rv(&col(2), [0.0; 3]),
    ];
    let pos = rv(&[t[0], t[1], t[2]], *p);
    pose_of(&rot, &pos)
}

#[inline(always)]
fn pose_of(r: &[[f64; 3]; 3], p: &[f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        Rotation3::from_matrix_unchecked(Matrix3::from_data(ArrayStorage(*r))),
    )
}

#[inline(always)]
fn fk_body<const F: bool>(g: &CrsGeometry, q: &[f64; 6]) -> Pose {
    let ch = Chain::new::<F>(g, q);
    with_tool::<F>(&ch.r06, &ch.flange, &g.tool)
}

#[inline(always)]
fn frames_body<const F: bool>(g: &CrsGeometry, q: &[f64; 6]) -> CrsFrames {
    let ch = Chain::new::<F>(g, q);
    let tool = with_tool::<F>(&ch.r06, &ch.flange, &g.tool);
    let o1 = [0.0, 0.0, g.d1];
    let o2 = ch.elbow(g);
    let v = Vector3::from;
    CrsFrames {
        axis: ch.axes::<F>().map(v),
        origin: [
            Vector3::zeros(),
            v(o1),
            v(o2),
            v(o2),
            v(ch.wrist),
            v(ch.wrist),
        ],
        tool,
    }
}

/// Tool pose and the geometric Jacobian (2.4, 2.5), column i = [z_{i−1} × (Oₙ −
/// O_{i−1}); z_{i−1}], with the zeros of z₀, z₁ = z₂ and O₀, O₁ used.
#[inline(always)]
fn fk_jacobian_body<const F: bool>(g: &CrsGeometry, q: &[f64; 6]) -> (Pose, Matrix6<f64>) {
    let ch = Chain::new::<F>(g, q);
    let tool = with_tool::<F>(&ch.r06, &ch.flange, &g.tool);
    let on = {
        let t = &tool.translation.vector;
        [t[0], t[1], t[2]]
    };
    let z = ch.axes::<F>();
    let (s1, c1) = (ch.t.s[0], ch.t.c[0]);
    // Joints 2 and 3: z = (−s1, c1, 0) through O₁ and O₂.
    let planar = |o: [f64; 3]| -> [f64; 6] {
        let d = sub(&on, &o);
        [
            c1 * d[2],
            s1 * d[2],
            -madd::<F>(s1, d[1], c1 * d[0]),
            -s1,
            c1,
            0.0,
        ]
    };
    let spatial = |z: &[f64; 3], d: &[f64; 3]| -> [f64; 6] {
        let v = cross::<F>(z, d);
        [v[0], v[1], v[2], z[0], z[1], z[2]]
    };
    let dw = sub(&on, &ch.wrist);
    let cols = [
        [-on[1], on[0], 0.0, 0.0, 0.0, 1.0],
        planar([0.0, 0.0, g.d1]),
        planar(ch.elbow(g)),
        spatial(&z[3], &dw),
        spatial(&z[4], &dw),
        spatial(&z[5], &dw),
    ];
    (tool, Matrix6::from_data(ArrayStorage(cols)))
}

/// [`JointLimits::fit`] without branches on the data: the first of base, base ± 2π,
/// base ± 4π (towards the range) that fits is the closest to `current`, because
/// base is within π of it and each further candidate lies a full turn farther.
/// Returns the clamped value and whether it fits.
#[inline(always)]
fn fit_lane(lo: f64, hi: f64, theta: f64, current: f64) -> (f64, bool) {
    const SLACK: f64 = 1e-12;
    let base = theta + TAU * trig::round_small((current - theta) * INV_TAU);
    let step = if base < lo { TAU } else { -TAU };
    let c1 = base + step;
    let c2 = base + step * 2.0;
    let (lo_s, hi_s) = (lo - SLACK, hi + SLACK);
    let fits = |c: f64| (c >= lo_s) & (c <= hi_s);
    let (f0, f1, f2) = (fits(base), fits(c1), fits(c2));
    let v = if f0 {
        base
    } else if f1 {
        c1
    } else {
        c2
    };
    (v.max(lo).min(hi), f0 | f1 | f2)
}

/// [`wrap_angle`] for |a| < 10¹² (the second value says whether that holds).
#[inline(always)]
fn wrap_lane(a: f64) -> (f64, bool) {
    let x = a - TAU * trig::round_small(a * INV_TAU);
    let x = if x <= -PI {
        x + TAU
    } else if x > PI {
        x - TAU
    } else {
        x
    };
    (x, a.abs() < 1e12)
}

/// Elbow sign of ρ per arm branch (slot b = 2·waist + elbow): +acos D, −acos D.
const ELBOW_SIGN: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
/// Waist sign per arm branch: front (+1), back (−1, θ1 + π).
const WAIST_SIGN: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

#[inline(always)]
fn ik_body<const F: bool>(
    crs: &Crs,
    target: &Pose,
    cur: &[f64; 6],
) -> Result<IkSolutions, CrsError> {
    check_joints(cur)?;
    let g = &crs.geometry;
    // Flange pose target·tool⁻¹; rd by columns.
    let flange = if is_identity(&g.tool) {
        *target
    } else {
        target * g.tool.inverse()
    };
    let m = flange.rotation.matrix();
    let rd = [
        [m[(0, 0)], m[(1, 0)], m[(2, 0)]],
        [m[(0, 2)], m[(1, 2)], m[(2, 2)]],
    ];
    let t = &flange.translation.vector;
    // Wrist centre: the flange origin moved back d6 along z₆.
    let pc = [
        madd::<F>(-g.d6, rd[1][0], t[0]),
        madd::<F>(-g.d6, rd[1][1], t[1]),
        madd::<F>(-g.d6, rd[1][2], t[2]),
    ];

    let r = madd::<F>(pc[0], pc[0], pc[1] * pc[1]).sqrt();
    let h = pc[2] - g.d1;
    let dist2 = madd::<F>(r, r, h * h);
    let (a2, d4) = (g.a2, g.d4);
    let dd = (dist2 - a2 * a2 - d4 * d4) / (2.0 * a2 * d4);
    const EXT_EPS: f64 = 1e-12;
    if !dd.is_finite() || dd.abs() > 1.0 + EXT_EPS {
        return Err(CrsError::Unreachable {
            distance: dist2.sqrt(),
            min_reach: (a2 - d4).abs(),
            max_reach: a2 + d4,
        });
    }
    let dd = dd.clamp(-1.0, 1.0);
    // Elbow angle ρ with cos ρ = D. At full extension (or fold) snap ρ to 0 (or π):
    // the snapped pose is within ~1e-12 cm of the target.
    let extended = dd.abs() > 1.0 - EXT_EPS;
    let (sin_rho, cos_rho) = if extended {
        (0.0, dd.signum())
    } else {
        (((1.0 - dd) * (1.0 + dd)).sqrt(), dd)
    };

    // Waist: on the axis (r ≈ 0) keep the current θ1. Sines and cosines of the
    // branch angles come from the geometry itself, not from trigonometry.
    let on_axis = r < 1e-9;
    let (s1, c1) = if on_axis {
        sin_cos(cur[0])
    } else {
        (pc[1] / r, pc[0] / r)
    };
    let reach = dist2.sqrt();
    // W = Rz(θ1)ᵀ·Rd for the front waist, columns 0 and 2; the back waist
    // (θ1 + π) negates its rows 0 and 1.
    let wcol = |v: &[f64; 3]| {
        [
            madd::<F>(c1, v[0], s1 * v[1]),
            madd::<F>(c1, v[1], -(s1 * v[0])),
            v[2],
        ]
    };
    let w0 = wcol(&rd[0]);
    let w2 = wcol(&rd[1]);

    // The four arm branches side by side; the arctangents they need are gathered
    // into one batch: lanes 0–3 θ2, 4–7 θ5, 8–11 θ4, 12–15 θ6, 16 θ1, 17 ρ.
    let mut ys = [0.0; 20];
    let mut xs = [1.0; 20];
    let mut singular = [false; 4];
    let mut c5s = [0.0; 4];
    let mut up = [false; 4];
    for b in 0..4 {
        let ws = WAIST_SIGN[b];
        let x1 = ws * r;
        // Planar arm in the plane of frame 1 (derived from table 2.1):
        //   X1 = a2 sin q2 + d4 cos(q2+q3),  h = a2 cos q2 − d4 sin(q2+q3).
        // As a standard two-link arm with absolute angles β2 = π/2 − q2,
        // β3 = −(q2+q3) and relative angle ρ = β3 − β2 = −q3 − π/2, cos ρ = D.
        let (srho, crho) = (ELBOW_SIGN[b] * sin_rho, cos_rho);
        // β2 = atan2(h, X1) − atan2(d4 sin ρ, a2 + d4 cos ρ), as the rotation of the
        // unit vector towards the wrist centre by minus the elbow's angle;
        // θ2 = π/2 − β2: sin θ2 = cos β2, cos θ2 = sin β2.
        let (vx, vy) = (madd::<F>(d4, crho, a2), d4 * srho);
        let den = reach * madd::<F>(vx, vx, vy * vy).sqrt();
        let sq2 = madd::<F>(x1, vx, h * vy) / den;
        let cq2 = madd::<F>(h, vx, -(x1 * vy)) / den;
        // θ3 = −ρ − π/2: sin θ3 = −cos ρ, cos θ3 = −sin ρ; then q2 + q3.
        let (s3, c3) = (-crho, -srho);
        let s23 = madd::<F>(sq2, c3, cq2 * s3);
        let c23 = madd::<F>(cq2, c3, -(sq2 * s3));
        // U = ⁰R₃ᵀ·Rd = A·W (A of `r03_times` is symmetric) = R36 = Rz(q4)·Ry(−q5)·Rz(q6);
        // only its columns 0 and 2 are needed.
        let (w00, w02) = (ws * w0[0], ws * w2[0]);
        let u00 = madd::<F>(s23, w00, c23 * w0[2]);
        let u02 = madd::<F>(s23, w02, c23 * w2[2]);
        let u10 = -(ws * w0[1]);
        let u12 = -(ws * w2[1]);
        let u20 = madd::<F>(c23, w00, -(s23 * w0[2]));
        let u22 = madd::<F>(c23, w02, -(s23 * w2[2]));
        let c5 = u22.clamp(-1.0, 1.0);
        // |s5| from the third column (exact near θ5 = 0, unlike √(1 − c5²)).
        let s5 = madd::<F>(u02, u02, u12 * u12).sqrt();
        let s5 = if s5.is_finite() { s5 } else { u02.hypot(u12) };
        let sing = s5 < 1e-12;
        // q5 > 0: c4 s5 = −U02, s4 s5 = −U12, s5 c6 = U20, s5 s6 = −U21. θ6 from
        // Rz(θ6) = Ry(−θ5)ᵀ·Rz(θ4)ᵀ·U rather than from the third row alone, so that
        // near θ5 = 0 the error of θ4 is compensated and the rotation stays exact.
        let (s4, c4) = (-u12 / s5, -u02 / s5);
        let m00 = madd::<F>(c5, madd::<F>(c4, u00, s4 * u10), s5 * u20);
        let m10 = madd::<F>(-s4, u00, c4 * u10);
        (ys[b], xs[b]) = (sq2, cq2);
        (ys[4 + b], xs[4 + b]) = (s5, c5);
        // θ5 = 0: R36 = Rz(q4+q6), the sum from column 0. θ5 = π:
        // R36 = Rz(q4−q6)·Ry(−π), the difference.
        (ys[8 + b], xs[8 + b]) = if !sing {
            (-u12, -u02)
        } else if c5 > 0.0 {
            (u10, u00)
        } else {
            (-u10, -u00)
        };
        (ys[12 + b], xs[12 + b]) = if sing { (0.0, 1.0) } else { (m10, m00) };
        singular[b] = sing;
        c5s[b] = c5;
        // Elbow label: elbow above the shoulder→wrist line, in the vertical plane
        // with the horizontal axis pointing towards the wrist centre.
        let (ex, eh) = (a2 * sq2, a2 * cq2);
        let toward = ws * ex;
        up[b] = extended || r * eh - h * toward >= 0.0;
    }
    if !on_axis {
        (ys[16], xs[16]) = (pc[1], pc[0]);
    }
    (ys[17], xs[17]) = (sin_rho, cos_rho);
    let ang = trig::atan2_lanes::<20, F>(&ys, &xs);
    let theta1 = if on_axis { cur[0] } else { ang[16] };
    let rho = ang[17];

    // Arm joints θ1…θ3 per arm branch b, wrist joints θ4…θ6 per slot 2b + flip;
    // joint-major so that the limit loops below run over lanes.
    let mut arm = [[0.0; 4]; 3];
    let mut wrist = [[0.0; 8]; 3];
    let mut valid = [false; 8];
    for b in 0..4 {
        arm[0][b] = if b < 2 { theta1 } else { theta1 + PI };
        arm[1][b] = ang[b];
        arm[2][b] = -(ELBOW_SIGN[b] * rho) - FRAC_PI_2;
        let (q4, q5, q6) = if !singular[b] {
            (ang[8 + b], ang[4 + b], ang[12 + b])
        } else if c5s[b] > 0.0 {
            let sum = ang[8 + b];
            (sum / 2.0, 0.0, sum / 2.0)
        } else {
            let diff = ang[8 + b];
            (diff / 2.0, PI, -diff / 2.0)
        };
        (wrist[0][2 * b], wrist[1][2 * b], wrist[2][2 * b]) = (q4, q5, q6);
        (
            wrist[0][2 * b + 1],
            wrist[1][2 * b + 1],
            wrist[2][2 * b + 1],
        ) = (q4 + PI, -q5, q6 + PI);
        let arm_ok = ELBOW_SIGN[b] > 0.0 || !extended;
        valid[2 * b] = arm_ok;
        valid[2 * b + 1] = arm_ok && !singular[b];
    }

    // Joint limits and wrap-around, all lanes at once. `fail` collects per slot a
    // bit per joint outside its limits.
    let lim = &crs.limits;
    let mut arm_fit = [[0.0; 4]; 3];
    let mut arm_wrap = [[0.0; 4]; 3];
    let mut arm_fail = [0u64; 4];
    let mut wrist_fit = [[0.0; 8]; 3];
    let mut wrist_wrap = [[0.0; 8]; 3];
    let mut fail = [0u64; 8];
    let mut tame = true;
    for j in 0..3 {
        let (lo, hi, cj) = (lim.lower[j], lim.upper[j], cur[j]);
        for b in 0..4 {
            let (v, ok) = fit_lane(lo, hi, arm[j][b], cj);
            arm_fit[j][b] = v;
            arm_fail[b] |= ((!ok) as u64) << j;
            let (w, t) = wrap_lane(arm[j][b]);
            arm_wrap[j][b] = w;
            tame &= t;
        }
    }
    for j in 0..3 {
        let (lo, hi, cj) = (lim.lower[3 + j], lim.upper[3 + j], cur[3 + j]);
        for k in 0..8 {
            let (v, ok) = fit_lane(lo, hi, wrist[j][k], cj);
            wrist_fit[j][k] = v;
            fail[k] |= ((!ok) as u64) << (3 + j);
            let (w, t) = wrap_lane(wrist[j][k]);
            wrist_wrap[j][k] = w;
            tame &= t;
        }
    }
    if !tame {
        for j in 0..3 {
            for b in 0..4 {
                arm_wrap[j][b] = wrap_angle(arm[j][b]);
            }
            for k in 0..8 {
                wrist_wrap[j][k] = wrap_angle(wrist[j][k]);
            }
        }
    }
    // Least motion (4.2.1): Σ|Δq| per slot, in the order of the joints.
    let mut cost = [0.0; 8];
    for (k, f) in fail.iter_mut().enumerate() {
        *f |= arm_fail[k / 2];
        let mut c = (arm_fit[0][k / 2] - cur[0]).abs();
        c += (arm_fit[1][k / 2] - cur[1]).abs();
        c += (arm_fit[2][k / 2] - cur[2]).abs();
        c += (wrist_fit[0][k] - cur[3]).abs();
        c += (wrist_fit[1][k] - cur[4]).abs();
        c += (wrist_fit[2][k] - cur[5]).abs();
        cost[k] = c;
    }

    // Built in place in the value returned (800 bytes not copied again).
    let mut res: Result<IkSolutions, CrsError> = Ok(IkSolutions {
        solutions: [IkSolution {
            q: [0.0; 6],
            waist: Waist::Front,
            elbow: Elbow::Up,
            wrist: Wrist::NoFlip,
            violation: None,
        }; 8],
        len: 0,
        best: None,
    });
    let Ok(out) = &mut res else {
        return res;
    };
    let mut best: Option<(usize, f64)> = None;
    for k in 0..8 {
        if !valid[k] {
            continue;
        }
        let b = k / 2;
        let feasible = fail[k] == 0;
        let (a, w) = if feasible {
            (&arm_fit, &wrist_fit)
        } else {
            (&arm_wrap, &wrist_wrap)
        };
        let q = [a[0][b], a[1][b], a[2][b], w[0][k], w[1][k], w[2][k]];
        let violation = if feasible {
            if best.is_none_or(|(_, c)| cost[k] < c) {
                best = Some((out.len, cost[k]));
            }
            None
        } else {
            let j = fail[k].trailing_zeros() as usize;
            Some(LimitViolation {
                joint: j + 1,
                angle: q[j],
                lower: lim.lower[j],
                upper: lim.upper[j],
            })
        };
        out.solutions[out.len] = IkSolution {
            q,
            waist: if b < 2 { Waist::Front } else { Waist::Back },
            elbow: if up[b] { Elbow::Up } else { Elbow::Down },
            wrist: if singular[b] {
                Wrist::Singular
            } else if k % 2 == 0 {
                Wrist::NoFlip
            } else {
                Wrist::Flip
            },
            violation,
        };
        out.len += 1;
    }
    out.best = best.map(|(i, _)| i);
    res
}

/// The instantiations for hosts with AVX2 and FMA (see the module docs).
#[cfg(target_arch = "x86_64")]
mod fast {
    use super::*;

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn fk(g: &CrsGeometry, q: &[f64; 6]) -> Pose {
        fk_body::<true>(g, q)
    }
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn frames(g: &CrsGeometry, q: &[f64; 6]) -> CrsFrames {
        frames_body::<true>(g, q)
    }
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn fk_jacobian(g: &CrsGeometry, q: &[f64; 6]) -> (Pose, Matrix6<f64>) {
        fk_jacobian_body::<true>(g, q)
    }
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn ik(crs: &Crs, target: &Pose, cur: &[f64; 6]) -> Result<IkSolutions, CrsError> {
        ik_body::<true>(crs, target, cur)
    }
}

/// Calls `fast::$f` on hosts with AVX2 and FMA, else the portable `$body::<false>`.
macro_rules! dispatch {
    ($f:ident, $body:ident ( $($a:expr),* )) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if trig::has_avx2_fma() {
                // SAFETY: the host supports the features `fast::$f` is compiled with.
                return unsafe { fast::$f($($a),*) };
            }
        }
        $body::<false>($($a),*)
    }};
}

impl Crs {
    /// The A465 with the given geometry and default limits.
    pub fn new(geometry: CrsGeometry, limits: JointLimits) -> Result<Self, CrsError> {
        limits.validate()?;
        Ok(Crs { geometry, limits })
    }

    /// Forward kinematics (2.1): the tool pose ⁰T₆·tool for joints `q` (rad); cm.
    /// Joints must be finite (use [`Crs::try_fk`] on untrusted input).
    #[inline]
    pub fn fk(&self, q: &[f64; 6]) -> Pose {
        dispatch!(fk, fk_body(&self.geometry, q))
    }

    /// [`Crs::fk`] on untrusted joints: NaN/∞ is a typed error.
    pub fn try_fk(&self, q: &[f64; 6]) -> Result<Pose, CrsError> {
        check_joints(q)?;
        Ok(self.fk(q))
    }

    /// All joint frames and the tool pose for joints `q` (rad), in one pass.
    #[inline]
    pub fn frames(&self, q: &[f64; 6]) -> CrsFrames {
        dispatch!(frames, frames_body(&self.geometry, q))
    }

    /// Geometric Jacobian in the base frame (2.3)–(2.5) at the tool point from
    /// precomputed frames: rows vx vy vz (cm/s per rad/s), ωx ωy ωz (rad/s per rad/s).
    #[inline]
    pub fn jacobian_from_frames(f: &CrsFrames) -> Matrix6<f64> {
        let on = f.tool.translation.vector;
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let z = f.axis[i];
            let v = z.cross(&(on - f.origin[i]));
            j[(0, i)] = v[0];
            j[(1, i)] = v[1];
            j[(2, i)] = v[2];
            j[(3, i)] = z[0];
            j[(4, i)] = z[1];
            j[(5, i)] = z[2];
        }
        j
    }

    /// Tool pose and geometric Jacobian (2.4, 2.5) for joints `q` (rad); the same
    /// as [`Crs::frames`] followed by [`Crs::jacobian_from_frames`], in one pass.
    #[inline]
    pub fn fk_jacobian(&self, q: &[f64; 6]) -> (Pose, Matrix6<f64>) {
        dispatch!(fk_jacobian, fk_jacobian_body(&self.geometry, q))
    }

    /// Geometric Jacobian in the base frame for joints `q` (rad); see
    /// [`Crs::jacobian_from_frames`].
    pub fn jacobian(&self, q: &[f64; 6]) -> Matrix6<f64> {
        self.fk_jacobian(q).1
    }

    /// Inverse kinematics by kinematic decoupling (2.4): every closed-form solution
    /// of the tool pose `target` (cm), labelled by branch, each marked feasible or
    /// not against the joint limits, and the least-motion feasible one (4.2.1) from
    /// `q_current` (rad; `None` = from the zero pose).
    ///
    /// Away from singularities there are 8 solutions (waist front/back × elbow up/down
    /// × wrist flip/noflip). Singular cases (2.4.4): the wrist centre on the waist
    /// axis keeps θ1 = current θ1; θ5 = 0 determines only θ4 + θ6, split equally (one
    /// wrist solution, labelled `Singular`); at full extension the two elbow branches
    /// coincide and one is returned. An unreachable pose is [`CrsError::Unreachable`].
    /// Feasible solutions report, per joint, the representative θ + 2πk within the
    /// limits closest to the current angle, so a ±180° joint never jumps by 2π.
    pub fn ik(&self, target: &Pose, q_current: Option<&[f64; 6]>) -> Result<IkSolutions, CrsError> {
        let mut cur = [0.0; 6];
        if let Some(q) = q_current {
            check_joints(q)?;
            // An encoder may read a hair past a limit; beyond the slack the reading
            // is wrong, and fitting the solutions' turns to it would mislabel them.
            let l = &self.limits;
            for j in 0..6 {
                let (lo, hi) = (l.lower[j], l.upper[j]);
                if q[j] < lo - CURRENT_LIMIT_SLACK_RAD || q[j] > hi + CURRENT_LIMIT_SLACK_RAD {
                    return Err(CrsError::CurrentOutsideLimits {
                        joint: j + 1,
                        value: q[j],
                        lower: lo,
                        upper: hi,
                    });
                }
                cur[j] = q[j].clamp(lo, hi);
            }
        }
        dispatch!(ik, ik_body(self, target, &cur))
    }

    /// The least-motion feasible joint solution for `target` from `q_current`
    /// (4.2.1). No feasible solution is an error that says why; the caller then
    /// commands no motion.
    pub fn ik_least_motion(
        &self,
        target: &Pose,
        q_current: &[f64; 6],
    ) -> Result<[f64; 6], CrsError> {
        let sols = self.ik(target, Some(q_current))?;
        match sols.best_solution() {
            Some(s) => Ok(s.q),
            None => {
                // Every solution is infeasible, so each records its violation.
                let first =
                    sols.as_slice()
                        .iter()
                        .find_map(|s| s.violation)
                        .unwrap_or(LimitViolation {
                            joint: 0,
                            angle: f64::NAN,
                            lower: f64::NAN,
                            upper: f64::NAN,
                        });
                Err(CrsError::NoFeasibleSolution {
                    count: sols.len(),
                    first,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_pose_matches_the_dh_table() {
        let crs = Crs::default();
        let f = crs.frames(&[0.0; 6]);
        assert!((f.origin[4] - Vector3::new(33.02, 0.0, 63.5)).norm() < 1e-12);
        let p = f.tool.translation.vector;
        assert!((p - Vector3::new(45.72, 0.0, 63.5)).norm() < 1e-12, "{p}");
        let z6 = f.tool.rotation.matrix().column(2).into_owned();
        assert!((z6 - Vector3::x()).norm() < 1e-12, "{z6}");
    }

    #[test]
    fn fk_agrees_with_a_product_of_generic_dh_transforms() {
        use super::super::dh_transform;
        let crs = Crs::default();
        let table = [
            (33.02, 0.0, -FRAC_PI_2, 0.0),
            (0.0, 30.48, 0.0, -FRAC_PI_2),
            (0.0, 0.0, -FRAC_PI_2, 0.0),
            (33.02, 0.0, FRAC_PI_2, 0.0),
            (0.0, 0.0, -FRAC_PI_2, 0.0),
            (12.7, 0.0, 0.0, 0.0),
        ];
        let q = [0.3, -0.7, 1.1, -2.0, 0.9, 2.5];
        let mut t = Pose::identity();
        for (i, &(d, a, alpha, off)) in table.iter().enumerate() {
            let th: f64 = q[i] + off;
            t *= dh_transform(th.sin(), th.cos(), d, a, alpha.sin(), alpha.cos());
        }
        let ours = crs.fk(&q);
        assert!((ours.to_homogeneous() - t.to_homogeneous()).norm() < 1e-12);
    }

    #[test]
    fn unreachable_pose_is_a_typed_error() {
        let crs = Crs::default();
        let far = Pose::translation(200.0, 0.0, 50.0);
        assert!(matches!(
            crs.ik(&far, None),
            Err(CrsError::Unreachable { .. })
        ));
    }

    #[test]
    fn wrist_centre_on_the_waist_axis_keeps_current_theta1() {
        let crs = Crs::default();
        // Upper arm tilted, forearm bent so the wrist centre sits above the base.
        let q2: f64 = 0.5;
        // X1 = a2 sin q2 + d4 cos(q2+q3) = 0 → cos(q2+q3) = −a2 sin q2 / d4.
        let phi = (-(30.48 * q2.sin()) / 33.02).acos();
        let q = [0.0, q2, phi - q2, 0.4, 0.8, -0.3];
        let target = crs.fk(&q);
        let cur = [1.2, 0.4, 0.0, 0.0, 0.5, 0.0];
        let sols = crs.ik(&target, Some(&cur)).unwrap();
        let front: Vec<_> = sols
            .as_slice()
            .iter()
            .filter(|s| s.waist == Waist::Front)
            .collect();
        assert!(
            front.iter().all(|s| (s.q[0] - 1.2).abs() < 1e-9),
            "{front:?}"
        );
        for s in sols.as_slice() {
            let p = crs.fk(&s.q);
            assert!((p.to_homogeneous() - target.to_homogeneous()).norm() < 1e-9);
        }
    }

    #[test]
    fn wrist_singularity_splits_theta4_plus_theta6_equally() {
        let crs = Crs::default();
        let q = [0.2, 0.1, 0.3, 0.6, 0.0, 0.4];
        let target = crs.fk(&q);
        let sols = crs.ik(&target, None).unwrap();
        // Each arm configuration whose forearm lines up with the tool axis gives one
        // singular wrist solution instead of a flip/noflip pair.
        let singular = sols
            .as_slice()
            .iter()
            .filter(|s| s.wrist == Wrist::Singular)
            .count();
        assert!(singular >= 1);
        assert_eq!(sols.len(), 8 - singular);
        let own = sols
            .as_slice()
            .iter()
            .find(|s| (s.q[0] - 0.2).abs() < 1e-9 && (s.q[1] - 0.1).abs() < 1e-9)
            .unwrap();
        assert_eq!(own.wrist, Wrist::Singular);
        assert!(
            (own.q[3] - 0.5).abs() < 1e-9 && (own.q[5] - 0.5).abs() < 1e-9,
            "{own:?}"
        );
        for s in sols.as_slice() {
            if s.wrist == Wrist::Singular {
                assert!((s.q[3] - s.q[5]).abs() < 1e-9);
            }
            let p = crs.fk(&s.q);
            assert!((p.to_homogeneous() - target.to_homogeneous()).norm() < 1e-9);
        }
    }

    #[test]
    fn no_feasible_solution_reports_the_joint_and_limit() {
        let limits = JointLimits {
            lower: [-0.1, -0.1, -0.1, -0.1, -0.1, -0.1],
            upper: [0.1; 6],
        };
        let crs = Crs::new(CrsGeometry::default(), limits).unwrap();
        let target = Crs::default().fk(&[1.0, 0.5, 0.5, 0.5, 0.5, 0.5]);
        let err = crs.ik_least_motion(&target, &[0.0; 6]).unwrap_err();
        match err {
            CrsError::NoFeasibleSolution { count, first } => {
                assert_eq!(count, 8);
                assert!(first.joint >= 1 && first.joint <= 6);
            }
            e => panic!("unexpected {e}"),
        }
    }

    #[test]
    fn current_joints_beyond_the_limits_are_refused_and_a_hair_past_is_clamped() {
        let crs = Crs::default();
        let q = [0.3, -0.4, 0.5, 1.0, 0.8, -0.6];
        let target = crs.fk(&q);
        let mut far = q;
        far[0] = 20.0;
        match crs.ik(&target, Some(&far)).unwrap_err() {
            CrsError::CurrentOutsideLimits { joint, value, .. } => {
                assert_eq!((joint, value), (1, 20.0));
            }
            e => panic!("unexpected {e}"),
        }
        // A reading just past the upper limit of joint 4 counts as at the limit:
        // solutions are fitted to the range and the nearest one is chosen.
        let mut near = q;
        near[3] = crs.limits.upper[3] + 0.5 * CURRENT_LIMIT_SLACK_RAD;
        let sols = crs.ik(&target, Some(&near)).unwrap();
        assert_eq!(sols.len(), 8);
        let best = sols.best_solution().expect("a feasible solution");
        assert!(crs.limits.contains(&best.q), "{best:?}");
        assert!(sols.as_slice().iter().filter(|s| s.feasible()).count() >= 1);
    }

    #[test]
    fn bad_limits_and_nan_joints_are_refused() {
        let mut l = JointLimits::default();
        l.lower[2] = 1.0;
        l.upper[2] = 0.5;
        assert!(matches!(
            Crs::new(CrsGeometry::default(), l),
            Err(CrsError::BadLimits { joint: 3, .. })
        ));
        let crs = Crs::default();
        assert!(matches!(
            crs.try_fk(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]),
            Err(CrsError::NonFiniteJoint { joint: 2, .. })
        ));
    }

    #[test]
    fn least_motion_picks_the_wrap_nearest_representative() {
        let crs = Crs::default();
        // Joint 6 near +π: a small move across ±π must not jump by 2π.
        let cur = [0.1, 0.2, 0.3, 0.4, 0.5, 3.1];
        let target = crs.fk(&[0.1, 0.2, 0.3, 0.4, 0.5, 3.2 - TAU]);
        let q = crs.ik_least_motion(&target, &cur).unwrap();
        assert!((q[5] - (3.2 - TAU)).abs() < 1e-9 || (q[5] - 3.2).abs() < 1e-9);
        // 3.2 exceeds +π (the limit), so the representative is 3.2 − 2π.
        assert!((q[5] - (3.2 - TAU)).abs() < 1e-9, "{q:?}");
    }
    #[test]
    fn portable_and_dispatched_instantiations_agree() {
        // On a host with AVX2 and FMA the public methods run the fused instantiation;
        // the portable one (run elsewhere) must give the same poses, Jacobians and IK
        // solutions up to rounding.
        let crs = Crs::default();
        let g = &crs.geometry;
        let close = |a: &Pose, b: &Pose| (a.to_homogeneous() - b.to_homogeneous()).norm();
        for k in 0..300 {
            let t = k as f64 * 0.173;
            let q = [
                2.9 * t.sin(),
                1.4 * (1.7 * t).cos(),
                1.7 * (0.6 * t).sin(),
                3.0 * (0.9 * t).cos(),
                2.5 * (1.3 * t).sin(),
                3.0 * (0.4 * t).sin(),
            ];
            let p = fk_body::<false>(g, &q);
            assert!(close(&p, &crs.fk(&q)) < 1e-12, "fk at {q:?}");
            let (pj, j) = fk_jacobian_body::<false>(g, &q);
            let (pd, jd) = crs.fk_jacobian(&q);
            assert!(
                close(&pj, &pd) < 1e-12 && (j - jd).norm() < 1e-11,
                "jacobian at {q:?}"
            );
            let jf = Crs::jacobian_from_frames(&frames_body::<false>(g, &q));
            assert!((jf - j).norm() < 1e-11, "frames at {q:?}");
            let cur = [0.1, -0.2, 0.3, 0.0, 0.5, -0.1];
            let portable = ik_body::<false>(&crs, &p, &cur).unwrap();
            let dispatched = crs.ik(&p, Some(&cur)).unwrap();
            assert_eq!(portable.len(), dispatched.len());
            assert_eq!(portable.best, dispatched.best);
            for (a, b) in portable.as_slice().iter().zip(dispatched.as_slice()) {
                assert_eq!(
                    (a.waist, a.elbow, a.wrist, a.feasible()),
                    (b.waist, b.elbow, b.wrist, b.feasible())
                );
                assert!(
                    a.q.iter().zip(&b.q).all(|(x, y)| (x - y).abs() < 1e-9),
                    "{a:?} vs {b:?}"
                );
                assert!(close(&crs.fk(&a.q), &p) < 1e-9, "{a:?} misses {q:?}");
            }
        }
    }
}
