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

use super::trig::{atan2, sin_cos, sin_cos_n};
use super::{Pose, wrap_angle};
use nalgebra::{Matrix3, Matrix6, Rotation3, Translation3, Vector3};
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
        let base = theta + TAU * super::trig::round_small((current - theta) / TAU);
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

/// The link twists α of table 2.1.
#[derive(Clone, Copy)]
enum Twist {
    Zero,
    PlusHalfPi,
    MinusHalfPi,
}

/// P·Rz(θ)·Rx(α) for α ∈ {0, ±π/2}, given sin θ and cos θ. With columns p0 p1 p2
/// of P: column 0 is c·p0 + s·p1; for α = 0 columns 1, 2 are −s·p0 + c·p1 and p2;
/// for α = ±π/2 they are ±p2 and ±(s·p0 − c·p1).
#[inline(always)]
fn twist_step(p: &Matrix3<f64>, s: f64, c: f64, alpha: Twist) -> Matrix3<f64> {
    let p0 = p.column(0);
    let p1 = p.column(1);
    let p2 = p.column(2);
    let x = p0 * c + p1 * s;
    let (y, z) = match alpha {
        Twist::Zero => (p1 * c - p0 * s, p2.into_owned()),
        Twist::PlusHalfPi => (p2.into_owned(), p0 * s - p1 * c),
        Twist::MinusHalfPi => (-p2, p1 * c - p0 * s),
    };
    Matrix3::from_columns(&[x, y, z])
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
        self.frames(q).tool
    }

    /// [`Crs::fk`] on untrusted joints: NaN/∞ is a typed error.
    pub fn try_fk(&self, q: &[f64; 6]) -> Result<Pose, CrsError> {
        check_joints(q)?;
        Ok(self.fk(q))
    }

    /// All joint frames and the tool pose for joints `q` (rad), in one pass.
    #[inline]
    pub fn frames(&self, q: &[f64; 6]) -> CrsFrames {
        let g = &self.geometry;
        let (s, c) = sin_cos_n(q);
        let (s1, c1) = (s[0], c[0]);
        // θ2 − π/2: sin = −cos q2, cos = sin q2.
        let (s2, c2) = (-c[1], s[1]);
        let (s3, c3) = (s[2], c[2]);
        let (s4, c4) = (s[3], c[3]);
        let (s5, c5) = (s[4], c[4]);
        let (s6, c6) = (s[5], c[5]);

        // R_{0,i} = R_{0,i−1}·Rot(A_i), with the sparsity of α ∈ {0, ±π/2} used
        // column by column (see `twist_step`): about a third of a full 3×3 product.
        let r1 = twist_step(&Matrix3::identity(), s1, c1, Twist::MinusHalfPi);
        let r02 = twist_step(&r1, s2, c2, Twist::Zero);
        let r03 = twist_step(&r02, s3, c3, Twist::MinusHalfPi);
        let r04 = twist_step(&r03, s4, c4, Twist::PlusHalfPi);
        let r05 = twist_step(&r04, s5, c5, Twist::MinusHalfPi);
        let r06 = twist_step(&r05, s6, c6, Twist::Zero);

        let z0 = Vector3::z();
        let o0 = Vector3::zeros();
        let o1 = Vector3::new(0.0, 0.0, g.d1);
        // A2 translates a2 along x₂ = R02's first column; A3 has d = a = 0.
        let o2 = o1 + r02.column(0) * g.a2;
        let o3 = o2;
        let o4 = o3 + r03.column(2) * g.d4;
        let o6 = o4 + r06.column(2) * g.d6;
        let flange = Pose::from_parts(
            Translation3::from(o6),
            Rotation3::from_matrix_unchecked(r06),
        );
        CrsFrames {
            axis: [
                z0,
                r1.column(2).into(),
                r02.column(2).into(),
                r03.column(2).into(),
                r04.column(2).into(),
                r05.column(2).into(),
            ],
            origin: [o0, o1, o2, o3, o4, o4],
            tool: flange * g.tool,
        }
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

    /// Tool pose and geometric Jacobian (2.4, 2.5) for joints `q` (rad).
    #[inline]
    pub fn fk_jacobian(&self, q: &[f64; 6]) -> (Pose, Matrix6<f64>) {
        let f = self.frames(q);
        (f.tool, Self::jacobian_from_frames(&f))
    }

    /// Geometric Jacobian in the base frame for joints `q` (rad); see
    /// [`Crs::jacobian_from_frames`].
    pub fn jacobian(&self, q: &[f64; 6]) -> Matrix6<f64> {
        Self::jacobian_from_frames(&self.frames(q))
    }

    /// Wrist centre (cm) of a flange pose: the flange origin moved back d6 along z₆.
    fn wrist_centre(&self, flange: &Pose) -> Vector3<f64> {
        flange.translation.vector - flange.rotation.matrix().column(2) * self.geometry.d6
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
        let zero = [0.0; 6];
        let cur = q_current.unwrap_or(&zero);
        check_joints(cur)?;
        let g = &self.geometry;
        let flange = target * g.tool.inverse();
        let pc = self.wrist_centre(&flange);
        let rd = flange.rotation.matrix();

        let r = (pc.x * pc.x + pc.y * pc.y).sqrt();
        let h = pc.z - g.d1;
        let dist2 = r * r + h * h;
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
        let extended = dd.abs() > 1.0 - EXT_EPS;
        // At full extension (or fold) snap ρ to 0 (or π): acos loses half the digits
        // near ±1, while the snapped pose is within ~1e-12 cm of the target.
        let (acos_d, sin_acos_d) = if extended {
            (if dd > 0.0 { 0.0 } else { PI }, 0.0)
        } else {
            (dd.acos(), (1.0 - dd * dd).sqrt())
        };
        let cos_rho = if extended { dd.signum() } else { dd };

        // Waist: on the axis (r ≈ 0) keep the current θ1. Sines and cosines of the
        // branch angles come from the geometry itself, not from trigonometry.
        let (theta1_front, s1_front, c1_front) = if r < 1e-9 {
            let (s, c) = sin_cos(cur[0]);
            (cur[0], s, c)
        } else {
            (atan2(pc.y, pc.x), pc.y / r, pc.x / r)
        };
        let reach = dist2.sqrt();

        let mut out = IkSolutions {
            solutions: [IkSolution {
                q: [0.0; 6],
                waist: Waist::Front,
                elbow: Elbow::Up,
                wrist: Wrist::NoFlip,
                violation: None,
            }; 8],
            len: 0,
            best: None,
        };

        for waist in [Waist::Front, Waist::Back] {
            let (theta1, x1, s1, c1) = match waist {
                Waist::Front => (theta1_front, r, s1_front, c1_front),
                Waist::Back => (theta1_front + PI, -r, -s1_front, -c1_front),
            };
            // Planar arm in the plane of frame 1 (derived from table 2.1):
            //   X1 = a2 sin q2 + d4 cos(q2+q3),  h = a2 cos q2 − d4 sin(q2+q3).
            // As a standard two-link arm with absolute angles β2 = π/2 − q2,
            // β3 = −(q2+q3) and relative angle ρ = β3 − β2 = −q3 − π/2, cos ρ = D.
            let branches: &[f64] = if extended { &[1.0] } else { &[1.0, -1.0] };
            for &sign in branches {
                let rho = sign * acos_d;
                let (srho, crho) = (sign * sin_acos_d, cos_rho);
                // β2 = atan2(h, X1) − atan2(d4 sin ρ, a2 + d4 cos ρ), as the rotation
                // of the unit vector towards the wrist centre by minus the elbow's angle.
                let (vx, vy) = (a2 + d4 * crho, d4 * srho);
                let lv = (vx * vx + vy * vy).sqrt();
                let cb2 = (x1 * vx + h * vy) / (reach * lv);
                let sb2 = (h * vx - x1 * vy) / (reach * lv);
                // θ2 = π/2 − β2: sin θ2 = cos β2, cos θ2 = sin β2.
                let (sq2, cq2) = (cb2, sb2);
                let theta2 = atan2(sq2, cq2);
                let theta3 = -rho - FRAC_PI_2;
                // Elbow label: elbow above the shoulder→wrist line, in the vertical
                // plane with the horizontal axis pointing towards the wrist centre.
                let (ex, eh) = (a2 * sq2, a2 * cq2);
                let toward = if waist == Waist::Front { ex } else { -ex };
                let elbow = if extended || r * eh - h * toward >= 0.0 {
                    Elbow::Up
                } else {
                    Elbow::Down
                };

                // R03 from θ1…θ3, then U = R03ᵀ·Rd = R36 = Rz(q4)·Ry(−q5)·Rz(q6)
                // for this DH table (α4 = π/2, α5 = −π/2).
                // θ3 = −ρ − π/2: sin θ3 = −cos ρ, cos θ3 = −sin ρ.
                let (s3, c3) = (-crho, -srho);
                let (s2, c2) = (-cq2, sq2);
                let r1 = twist_step(&Matrix3::identity(), s1, c1, Twist::MinusHalfPi);
                let r02 = twist_step(&r1, s2, c2, Twist::Zero);
                let r03 = twist_step(&r02, s3, c3, Twist::MinusHalfPi);
                let u = r03.transpose() * rd;
                let c5 = u[(2, 2)].clamp(-1.0, 1.0);
                // |s5| from the third column (exact near θ5 = 0, unlike √(1 − c5²)).
                let s5 = u[(0, 2)].hypot(u[(1, 2)]);
                let arm = [theta1, theta2, theta3];
                if s5 < 1e-12 {
                    // θ5 = 0: R36 = Rz(q4+q6). θ5 = π: R36 = Rz(q4−q6)·Ry(−π).
                    let (q4, q5, q6) = if c5 > 0.0 {
                        let sum = atan2(u[(1, 0)], u[(0, 0)]);
                        (sum / 2.0, 0.0, sum / 2.0)
                    } else {
                        let diff = atan2(-u[(1, 0)], -u[(0, 0)]);
                        (diff / 2.0, PI, -diff / 2.0)
                    };
                    self.push(
                        &mut out,
                        arm,
                        [q4, q5, q6],
                        waist,
                        elbow,
                        Wrist::Singular,
                        cur,
                    );
                } else {
                    // q5 > 0: c4 s5 = −U02, s4 s5 = −U12, s5 c6 = U20, s5 s6 = −U21.
                    let q5 = atan2(s5, c5);
                    let q4 = atan2(-u[(1, 2)], -u[(0, 2)]);
                    // θ6 from Rz(θ6) = Ry(−θ5)ᵀ·Rz(θ4)ᵀ·U rather than from the third
                    // row alone, so that near θ5 = 0 the error of θ4 is compensated
                    // and the composite rotation stays exact.
                    let (s4, c4) = (-u[(1, 2)] / s5, -u[(0, 2)] / s5);
                    let m00 = c5 * (c4 * u[(0, 0)] + s4 * u[(1, 0)]) + s5 * u[(2, 0)];
                    let m10 = -s4 * u[(0, 0)] + c4 * u[(1, 0)];
                    let q6 = atan2(m10, m00);
                    self.push(
                        &mut out,
                        arm,
                        [q4, q5, q6],
                        waist,
                        elbow,
                        Wrist::NoFlip,
                        cur,
                    );
                    self.push(
                        &mut out,
                        arm,
                        [q4 + PI, -q5, q6 + PI],
                        waist,
                        elbow,
                        Wrist::Flip,
                        cur,
                    );
                }
            }
        }

        // Least motion (4.2.1): smallest Σ|Δq| among feasible solutions.
        let mut best: Option<(usize, f64)> = None;
        for (i, s) in out.as_slice().iter().enumerate() {
            if s.feasible() {
                let cost: f64 = (0..6).map(|j| (s.q[j] - cur[j]).abs()).sum();
                if best.is_none_or(|(_, c)| cost < c) {
                    best = Some((i, cost));
                }
            }
        }
        out.best = best.map(|(i, _)| i);
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn push(
        &self,
        out: &mut IkSolutions,
        arm: [f64; 3],
        wrist: [f64; 3],
        waist: Waist,
        elbow: Elbow,
        wrist_branch: Wrist,
        cur: &[f64; 6],
    ) {
        let raw = [arm[0], arm[1], arm[2], wrist[0], wrist[1], wrist[2]];
        let mut q = [0.0; 6];
        let mut violation = None;
        for j in 0..6 {
            match self.limits.fit(j, raw[j], cur[j]) {
                Some(v) => q[j] = v,
                None => {
                    let angle = wrap_angle(raw[j]);
                    if violation.is_none() {
                        violation = Some(LimitViolation {
                            joint: j + 1,
                            angle,
                            lower: self.limits.lower[j],
                            upper: self.limits.upper[j],
                        });
                    }
                    q[j] = angle;
                }
            }
        }
        if violation.is_some() {
            q = raw.map(wrap_angle);
        }
        out.solutions[out.len] = IkSolution {
            q,
            waist,
            elbow,
            wrist: wrist_branch,
            violation,
        };
        out.len += 1;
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
}
