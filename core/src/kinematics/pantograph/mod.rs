//! Twin-pantograph haptic master (thesis chapter 3): forward kinematics (3.1–3.10),
//! the inverse Jacobian chain J⁻¹ = T6·T4·T2·T1 (3.13–3.39), the force Jacobian
//! Jᵀ = (J⁻¹)⁺ᵀ by a damped Moore–Penrose inverse (3.41), and a closed-form inverse
//! kinematics (pose → the seven active joints) for the device simulator.
//!
//! # Joints
//! `q = [q1 q2 q3 q1b q2b q3b q4]` as (3.11): tilt q1, the two five-bar motors q2, q3
//! of the top pantograph, the same three of the bottom pantograph, and the handle
//! roll q4. The passive joints q5, q6 are computed (3.6–3.9).
//!
//! # Frames (shared base frame of the CRS A465, z up, x forward)
//! Each pantograph is the pseudo-serial arm of figure 3.3 described by table 3.1 in
//! standard DH (A = Rz(θ)·Tz(d)·Tx(a)·Rx(α), [`dh_transform`](super::dh_transform)):
//!
//! | row | d            | a  | α     | θ      |
//! |-----|--------------|----|-------|--------|
//! | 1   | 30.75/14.75  | 0  | −π/2  | 0      |
//! | 2   | l1           | 0  | π/2   | θ1 = q1|
//! | 3   | 0            | l2 | 0     | θ2 = q3|
//! | 4   | ±4.5         | l3 | 0     | θ3     |
//! | 5   | 0            | 0  | 0     | 0      |
//! | 6   | ∓4.5         | 0  | 0     | 0      |
//!
//! Assumption (the thesis's figure 3.7 is not available): the printed table lists
//! θ1, θ2, θ3 on rows 3–5, but with rows 1–2 constant every joint axis would then be
//! vertical and the tip could not leave a horizontal plane; the joint angles are
//! therefore taken one row up, so that θ1 = q1 turns the five-bar plane about the
//! axis z1 = base y through both base pivots (the row-2 offset d = l1 runs along
//! that axis to the pivot of link l2, as (3.20) places it), θ2 = q3 is the angle of
//! link l2 and θ3 the angle between links l2 and l3. At q1 = 0 the five-bar planes
//! are horizontal, frame 2 is the base orientation moved to (0, l1, h), and q2, q3
//! are measured from the base x axis (forward) counter-clockwise about z2, so the
//! tips lie in front of the tilt axes. The ±4.5 cm stack offsets cancel at the tip.
//!
//! The five-bar is closed in its plane (figure 3.4): O2 = l2·(cos q3, sin q3) from
//! the pivot at y = +l1, O4 = (0, −2l1) + l5·(cos q2, sin q2), O42 = O2 − O4,
//! γ1 the signed angle from Ô42 to Ô12 (magnitude (3.1), sign from the 2-D cross
//! product instead of (3.2)), γ2 by the cosine rule (3.3), and the tip is taken on
//! the forward side of the line O2–O4 (the assembly with both elbows out), which in
//! this counter-clockwise layout gives θ3 = π − γ1 + γ2 (the thesis's figure is the
//! mirror image, hence its −γ2).
//!
//! The handle (figure 3.8): A7 = Rz(q4) at the top tip, A8 = Rx(−π/2) so the handle
//! axis points down (−z5) when the passive joints are zero, A9 = Rx(q5) about
//! k6 = x6, A10 = Rz(q6)·Ty(l8) about k7 = z7 (the A10 of the thesis). O8 is l8 along
//! j8 = (O5bar,b − O5bar)/‖…‖ from the top tip, and the handle frame at the home pose
//! has j8 down, i8 along the base x axis and k8 = i8 × j8, as the thesis chooses it.
//!
//! # Workspace
//! The home pose is O8 = (20, 0, 22.75) cm with rotation Rx(−π/2) (handle vertical).
//! The tests sample O8 within ±5 cm in x and y and ±4 cm in z of it with the handle
//! tilted and rolled by up to ±0.3 rad about each axis; that box lies inside the
//! dexterous workspace of the default geometry.

mod fk;
mod geometry;
mod ik;
mod jacobian;

pub use geometry::PantographGeometry;

use super::Pose;
use nalgebra::SMatrix;
use std::fmt;

/// Which five-bar linkage of the twin pantograph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leg {
    /// The top pantograph (joints q1 q2 q3, axis at `top_height`).
    Top,
    /// The bottom pantograph (joints q1b q2b q3b, axis at `bottom_height`).
    Bottom,
}

impl fmt::Display for Leg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Leg::Top => "top",
            Leg::Bottom => "bottom",
        })
    }
}

/// Why a pantograph computation was refused. Every variant names the fault and
/// the values that caused it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PantographError {
    /// A joint angle is NaN or infinite (index 0…6 in the order of (3.11)).
    #[error("joint q[{index}] is not finite ({value})")]
    NonFiniteJoint {
        /// Index into `[q1 q2 q3 q1b q2b q3b q4]`.
        index: usize,
        /// The offending value (rad).
        value: f64,
    },
    /// The five-bar cannot close: the distance between the two elbows is not
    /// strictly between |l3 − l4| and l3 + l4.
    #[error(
        "{leg} five-bar cannot close: elbow distance ‖O42‖ = {distance:.4} cm not in \
         ({min:.4}, {max:.4}) cm at q2 = {q2:.5} rad, q3 = {q3:.5} rad"
    )]
    FiveBarOpen {
        /// Which pantograph.
        leg: Leg,
        /// ‖O42‖ (cm).
        distance: f64,
        /// |l3 − l4| (cm).
        min: f64,
        /// l3 + l4 (cm).
        max: f64,
        /// The q2 of that pantograph (rad).
        q2: f64,
        /// The q3 of that pantograph (rad).
        q3: f64,
    },
    /// The safety check of section 3.2: the two computed tips are not the physical
    /// separation apart within the tolerance (14.4 < d < 17.6 cm by default).
    #[error("tip distance ‖O5bar − O5bar,b‖ = {distance:.4} cm outside ({min:.2}, {max:.2}) cm")]
    TipDistance {
        /// The computed distance (cm).
        distance: f64,
        /// Lower bound (cm).
        min: f64,
        /// Upper bound (cm).
        max: f64,
    },
    /// The passive two-axis joint is at a singularity: the handle axis along k6
    /// (|cos q6| ≈ 0) or k7 along the roll axis k5 (|cos q5| ≈ 0).
    #[error("passive handle joint singular: {what} = {value:.3e}")]
    WristSingular {
        /// Which measure vanished ("|cos q5|" or "|cos q6|").
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A pose given to [`Pantograph::ik`] has a NaN or infinite entry.
    #[error("pose entry ({row},{col}) is not finite ({value})")]
    NonFinitePose {
        /// Row of the homogeneous matrix.
        row: usize,
        /// Column of the homogeneous matrix.
        col: usize,
        /// The value.
        value: f64,
    },
    /// A pose given to [`Pantograph::ik`] has a rotation that is not orthonormal.
    #[error(
        "pose rotation is not orthonormal (‖RᵀR − I‖ = {orthogonality_error:.3e}, det = {det:.6})"
    )]
    NotARotation {
        /// Frobenius norm of RᵀR − I.
        orthogonality_error: f64,
        /// Determinant of R.
        det: f64,
    },
    /// The pose is outside the workspace: a tip cannot be reached by its five-bar.
    #[error("pose outside the workspace: {leg} tip ({x:.3}, {y:.3}, {z:.3}) cm: {reason}")]
    OutsideWorkspace {
        /// Which pantograph cannot reach its tip.
        leg: Leg,
        /// Tip x (cm, base frame).
        x: f64,
        /// Tip y (cm).
        y: f64,
        /// Tip z (cm).
        z: f64,
        /// What failed.
        reason: &'static str,
    },
    /// The Jacobian does not exist at this configuration (exactly singular).
    #[error("Jacobian singular: {what} (measure {value:.3e})")]
    Singular {
        /// Which part of the chain is singular.
        what: &'static str,
        /// The vanishing determinant or pivot.
        value: f64,
    },
    /// A geometry field is invalid.
    #[error("invalid pantograph geometry: {field} = {value}: {reason}")]
    InvalidGeometry {
        /// The field name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        reason: &'static str,
    },
}

/// The twin-pantograph master's kinematics for one geometry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pantograph {
    /// Link lengths and table-3.1 numbers (cm).
    pub geometry: PantographGeometry,
}

/// Pose and Jacobians of the master at one joint configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PantographState {
    /// O8 frame in the base frame (cm), (3.10).
    pub pose: Pose,
    /// q̇ = J⁻¹ ẋ (3.39), J⁻¹ = T6·T4·T2·T1; rows q̇ in the order of (3.11) (rad/s),
    /// columns ẋ = [vx vy vz (cm/s) ωx ωy ωz (rad/s)] in the base frame.
    pub j_inv: SMatrix<f64, 7, 6>,
    /// τ = Jᵀ F (3.41): Jᵀ = (J⁻¹)⁺ᵀ = J⁻¹·(J⁻¹ᵀJ⁻¹ + μ·diag)⁻¹, F = [Fx Fy Fz (N)
    /// τx τy τz (N·cm)], τ in N·cm; μ = 0 inside the dexterous workspace.
    pub jt: SMatrix<f64, 7, 6>,
    /// Inside the dexterous workspace: `dexterity ≥ geometry.dexterity_threshold`.
    pub dexterous: bool,
    /// Dexterity index in [0, 1]: the smallest of the sines that vanish at the
    /// singularities of the chain, for each pantograph |sin θ3| (links l2, l3
    /// aligned: T3 singular), |sin∠(l5, l4)| (V1 = 0 in T7), |sin∠(l3, l4)| (distal
    /// links aligned: the five-bar's own singularity, where J⁻¹ loses rank and Jᵀ
    /// blows up) and r/(l2 + l3) (tip near the tilt axis: T3 singular), and for the
    /// handle |cos q5| (T8 singular) and |cos q6| (handle along k6).
    pub dexterity: f64,
    /// Tikhonov damping μ applied in Jᵀ (0 when dexterous).
    pub damping: f64,
}

impl Pantograph {
    /// A pantograph with the given geometry, validated.
    pub fn new(geometry: PantographGeometry) -> Result<Self, PantographError> {
        geometry.validate()?;
        Ok(Pantograph { geometry })
    }

    /// Forward kinematics (3.1–3.10): the O8 frame in the base frame (cm) from the
    /// seven active joints (rad). Faults: non-finite joint, five-bar that cannot
    /// close, tip distance outside the check band, passive joint singular.
    pub fn fk(&self, q: &[f64; 7]) -> Result<Pose, PantographError> {
        Ok(fk::forward(&self.geometry, q)?.pose)
    }

    /// Forward kinematics with the inverse Jacobian J⁻¹ (3.39) and the damped
    /// force Jacobian Jᵀ (3.41); see [`PantographState`].
    pub fn fk_jacobian(&self, q: &[f64; 7]) -> Result<PantographState, PantographError> {
        let f = fk::forward(&self.geometry, q)?;
        jacobian::state(&self.geometry, &f)
    }

    /// Forward kinematics with the inverse Jacobian J⁻¹ (3.39) alone, without the
    /// force Jacobian of [`Pantograph::fk_jacobian`] (its normal matrix, Cholesky
    /// and solve): for a device model that maps motor torques to the handle. Faults
    /// as [`Pantograph::fk`], and a chain that is singular or not finite.
    pub fn inverse_jacobian(&self, q: &[f64; 7]) -> Result<SMatrix<f64, 7, 6>, PantographError> {
        let f = fk::forward(&self.geometry, q)?;
        let j_inv = jacobian::inverse_jacobian(&self.geometry, &f)?;
        if !j_inv.iter().all(|v| v.is_finite()) {
            return Err(PantographError::Singular {
                what: "inverse Jacobian not finite",
                value: f64::NAN,
            });
        }
        Ok(j_inv)
    }

    /// Inverse kinematics: the seven active joints (rad) that put O8 at `pose`, in
    /// closed form (both elbows out, passive |q6| < π/2). q4 is wrapped into (−π, π].
    pub fn ik(&self, pose: &Pose) -> Result<[f64; 7], PantographError> {
        ik::inverse(&self.geometry, pose)
    }

    /// The home pose: O8 = (20, 0, (top_height + bottom_height)/2) cm, handle
    /// vertical (j8 = −z, i8 = x), rotation Rx(−π/2).
    pub fn home_pose(&self) -> Pose {
        let g = &self.geometry;
        let z = 0.5 * (g.top_height + g.bottom_height);
        Pose::from_parts(
            nalgebra::Translation3::new(20.0, 0.0, z),
            nalgebra::Rotation3::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                -std::f64::consts::FRAC_PI_2,
            ),
        )
    }
}
