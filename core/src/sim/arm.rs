//! CRS A465 slave arm: rigid-body joint dynamics on the DH frames of table 2.1.
//!
//! # Model
//! M(q) q̈ + C(q, q̇) q̇ + (1 − c_g) g(q) = τ_m + Jᵀ W − τ_f(q̇)
//!
//! - **M(q)** = Σᵢ (mᵢ J_vᵢᵀ J_vᵢ + J_ωᵢᵀ Iᵢ J_ωᵢ) + diag(n² J_rotor): the link
//!   mass matrix at each link's centre of mass, plus the rotor inertia reflected
//!   through the 1:100 gears (the rotors' gyroscopic coupling is neglected, as usual
//!   for n = 100 where n² J dominates). The sum is evaluated by the
//!   composite-rigid-body algorithm (the same matrix regrouped by subtree, O(n²)).
//! - **C q̇ + g** from one recursive Newton–Euler pass with q̈ = 0 (velocities and
//!   accelerations propagated outward, forces and moments inward, all in the base
//!   frame).
//! - **c_g** ([`ArmParams::gravity_compensation`]): the fraction of the model's
//!   gravity torque the drive cancels (see below).
//! - **τ_f** = b q̇ + F_c tanh(q̇ / v_s): viscous plus smooth Coulomb gear friction.
//! - **W**: the external wrench on the tool point (base frame, N, N·m), mapped by
//!   the geometric Jacobian of [`Crs`] (linear rows converted cm → m).
//! - Motor torques are clamped to [`ArmParams::torque_limit_nm`]; joint speeds to
//!   the arm's speed limits (the amplifiers' velocity limit: it only ever removes
//!   kinetic energy); the joints stop inelastically at the [`JointLimits`].
//!
//! The DH chain of table 2.1 (joint axes, origins, centres of mass, link inertias
//! in the base frame) is computed once per sub-step and shared by the mass matrix,
//! the bias forces, Jᵀ W and the tool pose and twist.
//!
//! # Integrator
//! Semi-implicit (symplectic) Euler with [`ArmParams::substeps`] sub-steps per call
//! of [`SlaveArm::step`]: the velocity is updated first from the forces at the
//! current state, then the position from the new velocity. Friction is treated
//! *linearly implicitly*: its Jacobian D = ∂τ_f/∂q̇ (diagonal) enters the velocity
//! solve as (M + h D) Δq̇ = h (τ − C q̇ − g − τ_f(q̇)), so the steep tanh near zero
//! speed and large viscous terms never destabilize the step (passivity notes §1:
//! explicit damping diverges once h·d/m ≥ 2). In [`SlaveArm::step`] the contact
//! wrench is held over the step (zero-order hold, as the 1 kHz loop delivers it);
//! with the default plant the tool's effective mass keeps ω·T ≪ 2 up to 10⁵ N/m
//! (test `arm_on_stiff_surface_settles_to_force_over_stiffness`), and a held
//! penalty spring on the tool's effective mass m diverges beyond 4 m/T².
//! [`SlaveArm::step_against`] evaluates the environment at every sub-step
//! instead, so with n sub-steps the contact integrates at h = T/n and that limit
//! moves to 4 m n²/T².
//!
//! # Parameters (defaults) and how they were estimated
//! Only the CRS A465's published figures are known: 31 kg arm, 2 kg rated payload,
//! joint speeds ≈ 180 °/s (joints 1–3) and ≈ 172 °/s (4–6), accelerations ≈ 4π rad/s²
//! and 25 rad/s² (the ReaK A465 model, whose inertias are placeholders). The 31 kg
//! are split as: 10 kg fixed base (never moves), link 1 (shoulder turret) 7 kg,
//! link 2 (upper arm, 30.48 cm) 6 kg, link 3 (elbow and forearm housing with the
//! wrist motors) 5 kg, link 4 (forearm roll) 1.5 kg, link 5 (wrist pitch) 1 kg,
//! link 6 (flange) 0.5 kg — plus the F/T sensor and tool, 1 kg (half the payload
//! rating), lumped into link 6 (1.5 kg in all). Each link's inertia is that of a
//! solid cylinder of the link's length and a plausible radius (10, 6, 5, 4, 3, 3 cm)
//! about its centre of mass. Rotor inertias 3·10⁻⁵ kg·m² (joints 1–3) and
//! 1·10⁻⁵ kg·m² (4–6) reflect as 0.3 and 0.1 kg·m² through 1:100 gears, the same
//! order as the links themselves, as is typical of a 1:100 geared arm. Torque limits
//! (20, 35, 20, 4, 4, 3 N·m) over the joint inertias at the ready pose (1.03, 1.94,
//! 0.99, 0.11, 0.14, 0.10 kg·m²) give 18–20 rad/s² on joints 1–3 and 28–36 rad/s²
//! on 4–6: about 1.5× the published 4π and 25 rad/s², a margin for the torque that
//! contact and friction take (test `torque_limits_give_about_the_published_accelerations`).
//!
//! **Gravity compensation.** At the upright ready pose the forearm and wrist load
//! joints 2 and 3 with ≈ 19.5 N·m; the thesis's plain PD (4.1) with Kp = 143 N·m/rad
//! (table 4.1) would sag ≈ 0.14 rad (8°) under it. The default `gravity_compensation
//! = 1` therefore assumes the drive cancels the model's gravity torque (a
//! counterbalance or the controller's feed-forward); set it to 0 for the bare arm.
//! With it, the table 4.1 gains hold and track poses stably at 1 kHz (test
//! `pd_hold_at_thesis_gains_is_stable_and_converges`), and so does the PEB
//! Cartesian PI of table 4.2 through τ = Jᵀ F when its rotational gains are read
//! with moments in N·cm (test `peb_cartesian_pi_at_table_4_2_gains_holds_a_pose_after_a_push`;
//! read as N·m, K_pi = 200 N·m·s/rad on a ≈ 0.1 kg·m² wrist would be at the edge of
//! explicit stability at 1 kHz).

use super::{Environment, SimError, check_range, finite_or_zero};
use crate::kinematics::Pose;
use crate::kinematics::crs::{Crs, CrsGeometry, JointLimits};
use crate::kinematics::trig::sin_cos_n;
use crate::linalg;
use nalgebra::{Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, TAU};

/// Mass properties of one link, in its own DH frame i (table 2.1, origin O_i).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkInertia {
    /// Link mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in DH frame i (cm).
    pub com_cm: [f64; 3],
    /// Principal moments of inertia about the centre of mass, along the axes of DH
    /// frame i (kg·m²).
    pub inertia_kg_m2: [f64; 3],
}

/// Dynamic parameters of the simulated CRS A465 (see the module docs for how the
/// defaults were estimated). Arrays are per joint 1…6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmParams {
    /// Link mass properties, links 1…6 (link 6 includes sensor and tool).
    pub links: [LinkInertia; 6],
    /// Gear ratio n (motor turns per joint turn). Default 100.
    pub gear_ratio: [f64; 6],
    /// Motor rotor inertia J_rotor (kg·m²), reflected as n² J_rotor.
    /// Default 3e-5 (joints 1–3), 1e-5 (4–6).
    pub rotor_inertia_kg_m2: [f64; 6],
    /// Viscous friction b at the joint (N·m·s/rad). Default 4, 4, 3, 0.5, 0.5, 0.3.
    pub viscous_nms_per_rad: [f64; 6],
    /// Coulomb friction F_c at the joint (N·m). Default 2, 2, 1.5, 0.3, 0.3, 0.2.
    pub coulomb_nm: [f64; 6],
    /// Speed v_s (rad/s) of the tanh smoothing of Coulomb friction. Default 0.02.
    pub coulomb_smoothing_rad_s: f64,
    /// Motor torque limits at the joint (N·m); commands are clamped to ±limit.
    /// Default 20, 35, 20, 4, 4, 3.
    pub torque_limit_nm: [f64; 6],
    /// Joint speed limits (rad/s). Default 180 °/s (joints 1–3), 172 °/s (4–6).
    pub speed_limit_rad_s: [f64; 6],
    /// Gravitational acceleration (m/s²), along −z of the base frame. Default 9.81.
    pub gravity_m_s2: f64,
    /// Fraction of the model's gravity torque the drive cancels, in [0, 1].
    /// Default 1 (see the module docs).
    pub gravity_compensation: f64,
    /// Effective encoder counts per joint revolution. Default 100 000.
    pub encoder_counts_per_rev: f64,
    /// Integrator sub-steps per call of [`SlaveArm::step`] (1…64). Default 1.
    pub substeps: u32,
    /// Tool point in the flange frame 6 (cm). Default (0, 0, 0): the flange, as the
    /// default [`Crs`] kinematics of the controllers.
    pub tool_offset_cm: [f64; 3],
    /// Inelastic mechanical stops at the joint limits of [`JointLimits::default`].
    /// Default true.
    pub hard_stops: bool,
}

impl Default for ArmParams {
    fn default() -> Self {
        // Solid cylinder about its centre: axial ½ m r², transverse m(3r² + L²)/12.
        fn cyl(m: f64, r: f64, l: f64) -> (f64, f64) {
            (0.5 * m * r * r, m * (3.0 * r * r + l * l) / 12.0)
        }
        let (a1, t1) = cyl(7.0, 0.10, 0.20); // axis along y1 (vertical)
        let (a2, t2) = cyl(6.0, 0.06, 0.3048); // axis along x2 (upper arm)
        let (a3, t3) = cyl(5.0, 0.05, 0.3302); // axis along z3 (forearm)
        let (a4, t4) = cyl(1.5, 0.04, 0.10); // axis along y4 (= forearm)
        let (a5, t5) = cyl(1.0, 0.03, 0.08); // axis along z5
        let (a6, t6) = cyl(1.5, 0.03, 0.10); // axis along z6
        let d172 = 172.0_f64.to_radians();
        let d180 = 180.0_f64.to_radians();
        ArmParams {
            links: [
                LinkInertia {
                    mass_kg: 7.0,
                    // 10 cm below the shoulder: +y1 points down at q = 0.
                    com_cm: [0.0, 10.0, 0.0],
                    inertia_kg_m2: [t1, a1, t1],
                },
                LinkInertia {
                    mass_kg: 6.0,
                    // Mid upper arm: x2 points from shoulder to elbow.
                    com_cm: [-15.24, 0.0, 0.0],
                    inertia_kg_m2: [a2, t2, t2],
                },
                LinkInertia {
                    mass_kg: 5.0,
                    // Forearm housing, its motors near the elbow: z3 along the forearm.
                    com_cm: [0.0, 0.0, 10.0],
                    inertia_kg_m2: [t3, t3, a3],
                },
                LinkInertia {
                    mass_kg: 1.5,
                    // 5 cm behind the wrist centre: y4 points along the forearm.
                    com_cm: [0.0, -5.0, 0.0],
                    inertia_kg_m2: [t4, a4, t4],
                },
                LinkInertia {
                    mass_kg: 1.0,
                    com_cm: [0.0, 0.0, 4.0],
                    inertia_kg_m2: [t5, t5, a5],
                },
                LinkInertia {
                    mass_kg: 1.5,
                    // Flange, F/T sensor and tool beyond the flange.
                    com_cm: [0.0, 0.0, 3.0],
                    inertia_kg_m2: [t6, t6, a6],
                },
            ],
            gear_ratio: [100.0; 6],
            rotor_inertia_kg_m2: [3e-5, 3e-5, 3e-5, 1e-5, 1e-5, 1e-5],
            viscous_nms_per_rad: [4.0, 4.0, 3.0, 0.5, 0.5, 0.3],
            coulomb_nm: [2.0, 2.0, 1.5, 0.3, 0.3, 0.2],
            coulomb_smoothing_rad_s: 0.02,
            torque_limit_nm: [20.0, 35.0, 20.0, 4.0, 4.0, 3.0],
            speed_limit_rad_s: [d180, d180, d180, d172, d172, d172],
            gravity_m_s2: 9.81,
            gravity_compensation: 1.0,
            encoder_counts_per_rev: 100_000.0,
            substeps: 1,
            tool_offset_cm: [0.0; 3],
            hard_stops: true,
        }
    }
}

impl ArmParams {
    /// The default plant without friction, gravity, compensation, speed limits or
    /// joint stops: a conservative mechanical system, for energy checks.
    pub fn ideal() -> Self {
        ArmParams {
            speed_limit_rad_s: [1e3; 6],
            hard_stops: false,
            viscous_nms_per_rad: [0.0; 6],
            coulomb_nm: [0.0; 6],
            gravity_m_s2: 0.0,
            gravity_compensation: 0.0,
            ..ArmParams::default()
        }
    }

    /// Checks every parameter is finite and physical; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        const BIG: f64 = 1e6;
        for (i, l) in self.links.iter().enumerate() {
            check_range(
                &format!("links[{i}].mass_kg"),
                l.mass_kg,
                0.0,
                1e3,
                "a link mass is finite, in [0, 1000] kg",
            )?;
            for k in 0..3 {
                check_range(
                    &format!("links[{i}].com_cm[{k}]"),
                    l.com_cm[k],
                    -200.0,
                    200.0,
                    "a centre of mass lies within 2 m of its frame",
                )?;
                check_range(
                    &format!("links[{i}].inertia_kg_m2[{k}]"),
                    l.inertia_kg_m2[k],
                    0.0,
                    1e3,
                    "a principal inertia is finite and ≥ 0",
                )?;
            }
        }
        for j in 0..6 {
            check_range(
                &format!("gear_ratio[{j}]"),
                self.gear_ratio[j],
                1e-3,
                1e5,
                "a gear ratio is positive",
            )?;
            check_range(
                &format!("rotor_inertia_kg_m2[{j}]"),
                self.rotor_inertia_kg_m2[j],
                0.0,
                1.0,
                "a rotor inertia is finite and ≥ 0",
            )?;
            check_range(
                &format!("viscous_nms_per_rad[{j}]"),
                self.viscous_nms_per_rad[j],
                0.0,
                BIG,
                "viscous friction is finite and ≥ 0",
            )?;
            check_range(
                &format!("coulomb_nm[{j}]"),
                self.coulomb_nm[j],
                0.0,
                BIG,
                "Coulomb friction is finite and ≥ 0",
            )?;
            check_range(
                &format!("torque_limit_nm[{j}]"),
                self.torque_limit_nm[j],
                0.0,
                BIG,
                "a torque limit is finite and ≥ 0",
            )?;
            check_range(
                &format!("speed_limit_rad_s[{j}]"),
                self.speed_limit_rad_s[j],
                1e-6,
                1e3,
                "a speed limit is positive",
            )?;
        }
        // The joint mass matrix must be positive definite at every pose; the rotor
        // inertia guarantees it on the diagonal.
        for j in 0..6 {
            let reflected = self.gear_ratio[j].powi(2) * self.rotor_inertia_kg_m2[j];
            check_range(
                &format!("rotor_inertia_kg_m2[{j}]"),
                reflected,
                1e-6,
                f64::INFINITY,
                "n² J_rotor must be > 1e-6 kg·m² so the mass matrix stays positive definite",
            )?;
        }
        check_range(
            "coulomb_smoothing_rad_s",
            self.coulomb_smoothing_rad_s,
            1e-6,
            10.0,
            "the tanh smoothing speed is positive",
        )?;
        check_range(
            "gravity_m_s2",
            self.gravity_m_s2,
            0.0,
            100.0,
            "gravity is finite and ≥ 0",
        )?;
        check_range(
            "gravity_compensation",
            self.gravity_compensation,
            0.0,
            1.0,
            "the compensated fraction is in [0, 1]",
        )?;
        check_range(
            "encoder_counts_per_rev",
            self.encoder_counts_per_rev,
            1.0,
            1e12,
            "counts per revolution are ≥ 1",
        )?;
        check_range(
            "substeps",
            self.substeps as f64,
            1.0,
            64.0,
            "sub-steps are in 1…64",
        )?;
        for k in 0..3 {
            check_range(
                &format!("tool_offset_cm[{k}]"),
                self.tool_offset_cm[k],
                -100.0,
                100.0,
                "a tool offset is within 1 m of the flange",
            )?;
        }
        Ok(())
    }
}

/// Kinematic quantities of one pose in SI units (m), base frame.
#[derive(Debug, Clone, Copy)]
struct Chain {
    /// z_{i−1}: axis of joint i.
    axis: [Vector3<f64>; 6],
    /// O_{i−1}: a point on the axis of joint i (m).
    origin: [Vector3<f64>; 6],
    /// O_i: end origin of link i (m).
    end: [Vector3<f64>; 6],
    /// Centre of mass of link i (m).
    com: [Vector3<f64>; 6],
    /// Lever O_{i−1} → centre of mass of link i (m).
    rc: [Vector3<f64>; 6],
    /// Lever O_{i−1} → O_i along link i (m).
    re: [Vector3<f64>; 6],
    /// Inertia of link i about its centre of mass, base frame (kg·m²).
    inertia: [Matrix3<f64>; 6],
    /// Tool point (m).
    tool: Vector3<f64>,
    /// Orientation ⁰R₆ of the flange (= tool) frame.
    rot: Matrix3<f64>,
}

impl Chain {
    const ZERO: Chain = Chain {
        axis: [Vector3::new(0.0, 0.0, 0.0); 6],
        origin: [Vector3::new(0.0, 0.0, 0.0); 6],
        end: [Vector3::new(0.0, 0.0, 0.0); 6],
        com: [Vector3::new(0.0, 0.0, 0.0); 6],
        rc: [Vector3::new(0.0, 0.0, 0.0); 6],
        re: [Vector3::new(0.0, 0.0, 0.0); 6],
        inertia: [Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0); 6],
        tool: Vector3::new(0.0, 0.0, 0.0),
        rot: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };
}

/// The constant part of the plant in SI units, precomputed from [`ArmParams`].
#[derive(Debug, Clone)]
struct Model {
    /// Link masses (kg).
    mass: [f64; 6],
    /// Centres of mass in their DH frames (m).
    com_local: [Vector3<f64>; 6],
    /// Principal inertias along the DH frame axes (kg·m²).
    inertia_local: [Vector3<f64>; 6],
    /// Reflected rotor inertia n² J_rotor (kg·m²).
    rotor: [f64; 6],
    /// Tool point in the flange frame (m).
    tool_local: Vector3<f64>,
    /// DH lengths (m).
    d1: f64,
    a2: f64,
    d4: f64,
    d6: f64,
}

/// Joint-space matrix (row-major), the working form of the mass matrix in a step.
type Mat6 = [[f64; 6]; 6];

impl Model {
    /// The kinematic chain of `q` in metres, written into `c`.
    ///
    /// Each DH step is ⁰Rᵢ = ⁰Rᵢ₋₁·Rz(θᵢ)·Rx(αᵢ) with αᵢ ∈ {−π/2, 0, π/2} (table
    /// 2.1), applied as column operations: Rz(θ) mixes the x and y columns by (cos θ,
    /// sin θ), and Rx(±π/2) swaps y and z with one sign change, so no 3×3 product is
    /// formed.
    fn chain_into(&self, q: &[f64; 6], c: &mut Chain) {
        // (θ offset, d, a, α) of table 2.1 in metres; θ2 carries −π/2; α as its sine
        // (cos α = 0 for ±π/2, the only other value being α = 0).
        let th = [q[0], q[1] - FRAC_PI_2, q[2], q[3], q[4], q[5]];
        let d = [self.d1, 0.0, 0.0, self.d4, 0.0, self.d6];
        let a = [0.0, self.a2, 0.0, 0.0, 0.0, 0.0];
        const SA: [f64; 6] = [-1.0, 0.0, -1.0, 1.0, -1.0, 0.0];
        let (st, ct) = sin_cos_n(&th);
        let mut x = Vector3::x();
        let mut y = Vector3::y();
        let mut z = Vector3::z();
        let mut o = Vector3::zeros();
        for i in 0..6 {
            c.axis[i] = z;
            c.origin[i] = o;
            // Rz(θ): x' = c x + s y, y' = −s x + c y.
            let xr = x * ct[i] + y * st[i];
            let yr = y * ct[i] - x * st[i];
            // o += R·(a cos θ, a sin θ, d) = a·x' + d·z.
            let re = xr * a[i] + z * d[i];
            o += re;
            x = xr;
            if SA[i] < 0.0 {
                // Rx(−π/2): y'' = −z, z'' = y'.
                (y, z) = (-z, yr);
            } else if SA[i] > 0.0 {
                // Rx(π/2): y'' = z, z'' = −y'.
                (y, z) = (z, -yr);
            } else {
                y = yr;
            }
            c.end[i] = o;
            let cl = self.com_local[i];
            let rc = re + x * cl.x + y * cl.y + z * cl.z;
            c.re[i] = re;
            c.rc[i] = rc;
            c.com[i] = c.origin[i] + rc;
            // R diag(I) Rᵀ, symmetric.
            let il = self.inertia_local[i];
            let (u, v, w) = (x * il.x, y * il.y, z * il.z);
            let e = |r: usize, s: usize| u[r] * x[s] + v[r] * y[s] + w[r] * z[s];
            let (xx, yy, zz, xy, xz, yz) = (e(0, 0), e(1, 1), e(2, 2), e(0, 1), e(0, 2), e(1, 2));
            c.inertia[i] = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
        }
        let t = self.tool_local;
        c.tool = o + x * t.x + y * t.y + z * t.z;
        c.rot = Matrix3::from_columns(&[x, y, z]);
    }

    /// Joint-space mass matrix of the links, without rotors, by the
    /// composite-rigid-body algorithm (Featherstone's CRBA, in the base frame).
    ///
    /// Column i is the momentum of the composite body of links i…6 turning about
    /// axis zᵢ₋₁ through Oᵢ₋₁ at unit rate: mass M, centre C and inertia I_C about C
    /// accumulated from link 6 inwards (adding a link of mass m at c: C' = C +
    /// (c − C)·m/(M + m), I' = I_C + Iᵢ + (M m/(M + m))(|r|² E − r rᵀ), r = c − C);
    /// linear momentum p = M zᵢ × (C − Oᵢ₋₁), angular momentum about Oᵢ₋₁
    /// L = I_C zᵢ + (C − Oᵢ₋₁) × p, moved joint by joint inwards as L ← L + (Oⱼ −
    /// Oⱼ₋₁) × p; Mⱼᵢ = zⱼᵀ L for j ≤ i. This is the Jacobian method's
    /// Σₖ (mₖ J_vₖᵀ J_vₖ + J_ωₖᵀ Iₖ J_ωₖ) regrouped by subtree (test
    /// `composite_rigid_body_mass_matrix_equals_the_jacobian_method`), in O(n²)
    /// instead of O(n³) operations.
    fn link_mass_matrix(&self, c: &Chain) -> Mat6 {
        let mut m = [[0.0; 6]; 6];
        let mut mc = 0.0;
        let mut cc = Vector3::zeros();
        let mut ic = Matrix3::zeros();
        for i in (0..6).rev() {
            let mi = self.mass[i];
            let mt = mc + mi;
            ic += c.inertia[i];
            if mt > 0.0 {
                let r = c.com[i] - cc;
                let mu = mc * mi / mt;
                let rr = r.dot(&r);
                ic += (Matrix3::from_diagonal_element(rr) - r * r.transpose()) * mu;
                cc += r * (mi / mt);
            }
            mc = mt;
            let z = c.axis[i];
            let rc = cc - c.origin[i];
            let p = z.cross(&rc) * mc;
            let mut l = ic * z + rc.cross(&p);
            m[i][i] = z.dot(&l);
            for j in (0..i).rev() {
                l += (c.origin[j + 1] - c.origin[j]).cross(&p);
                let v = c.axis[j].dot(&l);
                m[j][i] = v;
                m[i][j] = v;
            }
        }
        m
    }

    /// Recursive Newton–Euler with q̈ = 0: C(q, q̇) q̇ + g(q) for gravity `g` (m/s²).
    fn bias(&self, c: &Chain, qd: &[f64; 6], g: f64) -> [f64; 6] {
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        // Acceleration of the joint origin O_{i−1}; gravity enters as an upward
        // acceleration of the base.
        let mut ao = Vector3::new(0.0, 0.0, g);
        let mut f_net = [Vector3::zeros(); 6];
        let mut n_net = [Vector3::zeros(); 6];
        for i in 0..6 {
            let wz = c.axis[i] * qd[i];
            wd += w.cross(&wz);
            w += wz;
            // Centripetal ω × (ω × r) = ω (ω·r) − r |ω|².
            let ww = w.dot(&w);
            let (rc, re) = (c.rc[i], c.re[i]);
            let ac = ao + wd.cross(&rc) + (w * w.dot(&rc) - rc * ww);
            ao += wd.cross(&re) + (w * w.dot(&re) - re * ww);
            f_net[i] = ac * self.mass[i];
            let iw = c.inertia[i] * w;
            n_net[i] = c.inertia[i] * wd + w.cross(&iw);
        }
        let mut tau = [0.0; 6];
        let mut f = Vector3::zeros(); // force of link i on link i+1, at O_i
        let mut n = Vector3::zeros(); // moment of link i on link i+1, about O_i
        for i in (0..6).rev() {
            let (rc, re) = (c.rc[i], c.re[i]);
            n = n + re.cross(&f) + rc.cross(&f_net[i]) + n_net[i];
            f += f_net[i];
            tau[i] = n.dot(&c.axis[i]);
        }
        tau
    }
}

/// The CRS A465 arm simulation: state (q, q̇) and the plant of [`ArmParams`].
#[derive(Debug, Clone)]
pub struct SlaveArm {
    params: ArmParams,
    crs: Crs,
    model: Model,
    q: [f64; 6],
    qd: [f64; 6],
    /// The chain of the current q (refreshed whenever q changes): shared by the
    /// next sub-step's mass matrix, bias forces and Jᵀ W, and the tool pose.
    chain: Chain,
    /// Tool pose (cm) and twist (cm/s, rad/s) of the current state, cached.
    tool: Pose,
    twist: [f64; 6],
}

impl SlaveArm {
    /// An arm at rest at joints `q0` (rad). Parameters that fail
    /// [`ArmParams::validate`] are replaced by the defaults (use
    /// [`SlaveArm::try_new`] to get the error); non-finite joints become 0.
    pub fn new(params: ArmParams, q0: [f64; 6]) -> Self {
        match Self::try_new(params, q0) {
            Ok(arm) => arm,
            Err(_) => Self::build(ArmParams::default(), q0),
        }
    }

    /// An arm at rest at joints `q0` (rad), or the parameter error.
    pub fn try_new(params: ArmParams, q0: [f64; 6]) -> Result<Self, SimError> {
        params.validate()?;
        for (j, &v) in q0.iter().enumerate() {
            check_range(
                &format!("q0[{j}]"),
                v,
                -2.0 * TAU,
                2.0 * TAU,
                "an initial joint angle is finite",
            )?;
        }
        Ok(Self::build(params, q0))
    }

    fn build(params: ArmParams, q0: [f64; 6]) -> Self {
        let t = params.tool_offset_cm;
        let geometry = CrsGeometry {
            tool: Pose::from_parts(
                Translation3::new(t[0], t[1], t[2]),
                nalgebra::Rotation3::identity(),
            ),
            ..CrsGeometry::default()
        };
        let crs = Crs {
            geometry,
            limits: JointLimits::default(),
        };
        let mut rotor = [0.0; 6];
        for (j, r) in rotor.iter_mut().enumerate() {
            *r = params.gear_ratio[j].powi(2) * params.rotor_inertia_kg_m2[j];
        }
        let model = Model {
            mass: params.links.map(|l| l.mass_kg),
            com_local: params
                .links
                .map(|l| Vector3::new(l.com_cm[0], l.com_cm[1], l.com_cm[2]) * 0.01),
            inertia_local: params.links.map(|l| Vector3::from(l.inertia_kg_m2)),
            rotor,
            tool_local: Vector3::new(t[0], t[1], t[2]) * 0.01,
            d1: geometry.d1 * 0.01,
            a2: geometry.a2 * 0.01,
            d4: geometry.d4 * 0.01,
            d6: geometry.d6 * 0.01,
        };
        let mut q = q0.map(finite_or_zero);
        if params.hard_stops {
            crs.limits.clamp_into(&mut q);
        }
        let mut arm = SlaveArm {
            tool: Pose::identity(),
            twist: [0.0; 6],
            params,
            crs,
            model,
            q,
            qd: [0.0; 6],
            chain: Chain::ZERO,
        };
        arm.update_tool();
        arm
    }

    /// Refreshes the cached chain, tool pose and twist from (q, q̇). The tool pose
    /// comes from the dynamics' DH chain, the same product of table 2.1 as the
    /// [`Crs`] model evaluates in closed form (they agree to rounding: test
    /// `dynamics_chain_matches_crs_frames`), and the twist is the geometric
    /// Jacobian (2.3)–(2.5) of that chain times q̇.
    fn update_tool(&mut self) {
        self.model.chain_into(&self.q, &mut self.chain);
        let c = &self.chain;
        let mut v = Vector3::zeros();
        let mut w = Vector3::zeros();
        for j in 0..6 {
            let z = c.axis[j] * self.qd[j];
            v += z.cross(&(c.tool - c.origin[j]));
            w += z;
        }
        self.tool = Pose::from_parts(
            Translation3::from(c.tool * 100.0),
            nalgebra::Rotation3::from_matrix_unchecked(c.rot),
        );
        self.twist = [v.x * 100.0, v.y * 100.0, v.z * 100.0, w.x, w.y, w.z];
    }

    /// The plant parameters.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// The kinematic model used for the tool pose and Jacobian (with the tool offset).
    pub fn kinematics(&self) -> &Crs {
        &self.crs
    }

    /// True joint angles (rad).
    pub fn q(&self) -> [f64; 6] {
        self.q
    }

    /// True joint velocities (rad/s).
    pub fn qd(&self) -> [f64; 6] {
        self.qd
    }

    /// Sets the state (rad, rad/s); non-finite entries become 0, angles are kept
    /// within the joint limits.
    pub fn set_state(&mut self, q: [f64; 6], qd: [f64; 6]) {
        self.q = q.map(finite_or_zero);
        if self.params.hard_stops {
            self.crs.limits.clamp_into(&mut self.q);
        }
        self.qd = qd.map(finite_or_zero);
        self.update_tool();
    }

    /// Encoder readings (rad): the joint angles quantized to
    /// [`ArmParams::encoder_counts_per_rev`] (100 000 by default).
    pub fn encoders(&self) -> [f64; 6] {
        let step = TAU / self.params.encoder_counts_per_rev;
        self.q.map(|x| (x / step).round() * step)
    }

    /// Tool pose ⁰T₆·tool (cm) of the kinematic chain (2.1).
    pub fn tool_pose(&self) -> Pose {
        self.tool
    }

    /// Tool twist J(q) q̇: [vx vy vz] (cm/s), [ωx ωy ωz] (rad/s), base frame.
    pub fn tool_twist(&self) -> [f64; 6] {
        self.twist
    }

    /// Kinematic chain of `q` in metres.
    fn chain(&self, q: &[f64; 6]) -> Chain {
        let mut c = Chain::ZERO;
        self.model.chain_into(q, &mut c);
        c
    }

    /// Gravity torque g(q) (N·m) of the model at joints `q`: the torque that holds
    /// the arm still against gravity, ∂V/∂q.
    pub fn gravity_torque(&self, q: &[f64; 6]) -> [f64; 6] {
        let c = self.chain(q);
        self.model.bias(&c, &[0.0; 6], self.params.gravity_m_s2)
    }

    /// Potential energy V(q) = Σ mᵢ g z_cᵢ (J) of the links at joints `q`.
    pub fn potential_energy(&self, q: &[f64; 6]) -> f64 {
        let c = self.chain(q);
        (0..6)
            .map(|i| self.model.mass[i] * self.params.gravity_m_s2 * c.com[i].z)
            .sum()
    }

    /// Joint-space mass matrix M(q) (kg·m²) including the reflected rotor inertia.
    pub fn mass_matrix(&self, q: &[f64; 6]) -> Matrix6<f64> {
        let c = self.chain(q);
        let m = self.model.link_mass_matrix(&c);
        Matrix6::from_fn(|a, b| m[a][b] + if a == b { self.model.rotor[a] } else { 0.0 })
    }

    /// Kinetic energy ½ q̇ᵀ M(q) q̇ (J) of links and rotors.
    pub fn kinetic_energy(&self) -> f64 {
        let v = Vector6::from(self.qd);
        0.5 * v.dot(&(self.mass_matrix(&self.q) * v))
    }

    /// Advance `dt` (s) with joint torques `tau` (N·m, clamped to the limits) and an
    /// external wrench on the tool point (base frame, N and N·m), held over `dt`.
    /// Non-finite inputs count as zero; `dt` outside (0, 1] s does nothing.
    pub fn step(&mut self, dt: f64, tau: &[f64; 6], tool_wrench: &[f64; 6]) {
        if !(dt > 0.0 && dt <= 1.0) {
            return;
        }
        let (tau_m, g_eff, n, h) = self.step_setup(dt, tau);
        let w = tool_wrench.map(finite_or_zero);
        for k in 0..n {
            if k > 0 {
                self.model.chain_into(&self.q, &mut self.chain);
            }
            self.substep(h, &tau_m, &w, g_eff);
        }
        self.update_tool();
    }

    /// Advance `dt` (s) with joint torques `tau` (as [`SlaveArm::step`]) against
    /// `env`, whose wrench is evaluated at the start of every sub-step
    /// ([`ArmParams::substeps`]) at the tool's pose and twist then, advancing its
    /// state by the sub-step h = dt/n each time. `first` is the wrench already
    /// evaluated at the start of the step, over h (the one a sensor read), and
    /// drives the first sub-step. With one sub-step this is [`SlaveArm::step`]
    /// with `first` held.
    pub fn step_against(
        &mut self,
        dt: f64,
        tau: &[f64; 6],
        first: &[f64; 6],
        env: &mut dyn Environment,
    ) {
        if !(dt > 0.0 && dt <= 1.0) {
            return;
        }
        let (tau_m, g_eff, n, h) = self.step_setup(dt, tau);
        for k in 0..n {
            let w = if k == 0 {
                first.map(finite_or_zero)
            } else {
                // The chain, the tool pose and the twist of the current state.
                self.update_tool();
                env.wrench(&self.tool, &self.twist, h).map(finite_or_zero)
            };
            self.substep(h, &tau_m, &w, g_eff);
        }
        self.update_tool();
    }

    /// What a step of `dt` needs: the motor torques (finite, clamped to the
    /// limits), the gravity the drive leaves, the sub-step count and length.
    fn step_setup(&self, dt: f64, tau: &[f64; 6]) -> ([f64; 6], f64, u32, f64) {
        let p = &self.params;
        let mut tau_m = [0.0; 6];
        for j in 0..6 {
            let lim = p.torque_limit_nm[j];
            tau_m[j] = finite_or_zero(tau[j]).clamp(-lim, lim);
        }
        let n = p.substeps.max(1);
        let g_eff = p.gravity_m_s2 * (1.0 - p.gravity_compensation);
        (tau_m, g_eff, n, dt / n as f64)
    }

    /// One sub-step from the state whose chain is `self.chain`.
    fn substep(&mut self, h: f64, tau_m: &[f64; 6], w: &[f64; 6], g_eff: f64) {
        let p = &self.params;
        let c = &self.chain;
        let mut m = self.model.link_mass_matrix(c);
        let bias = self.model.bias(c, &self.qd, g_eff);
        let f = Vector3::new(w[0], w[1], w[2]);
        let mo = Vector3::new(w[3], w[4], w[5]);
        let mut rhs = [0.0; 6];
        let vs = p.coulomb_smoothing_rad_s;
        for j in 0..6 {
            // Jᵀ W: linear part with the lever in metres.
            let lin = c.axis[j].cross(&(c.tool - c.origin[j]));
            let ext = lin.dot(&f) + c.axis[j].dot(&mo);
            let v = self.qd[j];
            let th = (v / vs).tanh();
            let fr = p.viscous_nms_per_rad[j] * v + p.coulomb_nm[j] * th;
            let dfr = p.viscous_nms_per_rad[j] + p.coulomb_nm[j] / vs * (1.0 - th * th);
            rhs[j] = h * (tau_m[j] + ext - bias[j] - fr);
            m[j][j] += self.model.rotor[j] + h * dfr;
        }
        if linalg::cholesky(&mut m) {
            linalg::cholesky_solve(&m, &mut rhs);
        } else {
            rhs = [0.0; 6];
        }
        for (j, dv) in rhs.iter().enumerate() {
            let mut v = self.qd[j] + dv;
            if !v.is_finite() {
                v = 0.0;
            }
            let lim = p.speed_limit_rad_s[j];
            v = v.clamp(-lim, lim);
            let mut q = self.q[j] + h * v;
            let (lo, hi) = (self.crs.limits.lower[j], self.crs.limits.upper[j]);
            // Inelastic mechanical stop.
            if p.hard_stops && q < lo {
                q = lo;
                v = v.max(0.0);
            } else if p.hard_stops && q > hi {
                q = hi;
                v = v.min(0.0);
            }
            self.qd[j] = v;
            self.q[j] = q;
        }
    }

    /// Joint torques Jᵀ W (N·m) that a tool wrench `w` (N, N·m, base frame) exerts at
    /// joints `q`: the Jacobian of [`Crs`] (cm) with its linear rows converted to m.
    pub fn wrench_to_torque(&self, q: &[f64; 6], w: &[f64; 6]) -> [f64; 6] {
        let j = self.crs.jacobian(q);
        let mut out = [0.0; 6];
        for (i, o) in out.iter_mut().enumerate() {
            *o = 0.01 * (j[(0, i)] * w[0] + j[(1, i)] * w[1] + j[(2, i)] * w[2])
                + j[(3, i)] * w[3]
                + j[(4, i)] * w[4]
                + j[(5, i)] * w[5];
        }
        out
    }

    /// Tool orientation as a unit quaternion (for logging).
    pub fn tool_orientation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.tool_pose().rotation)
    }
}

/// Keeps joint angles within the limits (used for initial and set states).
trait ClampInto {
    fn clamp_into(&self, q: &mut [f64; 6]);
}

impl ClampInto for JointLimits {
    fn clamp_into(&self, q: &mut [f64; 6]) {
        for (j, x) in q.iter_mut().enumerate() {
            *x = x.clamp(self.lower[j], self.upper[j]);
        }
    }
}

/// The default start of the arm in the lab and the robot site: θ = (0, 0.2, 0.3,
/// 0, θ5, 0) with θ5 chosen so the tool points straight down (−z), found by a fine
/// scan; the tool is then at about (37, 0, 55) cm.
pub fn tool_down_q0() -> [f64; 6] {
    let crs = Crs::default();
    let mut best = [0.0, 0.2, 0.3, 0.0, 0.0, 0.0];
    let mut best_dot = 2.0;
    for k in 0..=3600 {
        let q5 = -std::f64::consts::PI + k as f64 * std::f64::consts::PI / 1800.0;
        let q = [0.0, 0.2, 0.3, 0.0, q5, 0.0];
        let z = crs.fk(&q).rotation.matrix().column(2).into_owned();
        let d = z[2];
        if d < best_dot {
            best_dot = d;
            best = q;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dynamics_chain_matches_crs_frames() {
        let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
        for q in [
            [0.0; 6],
            [0.3, -0.4, 0.7, 1.1, -0.6, 2.0],
            [-1.2, 0.8, -0.9, -2.0, 1.3, -0.5],
        ] {
            let c = arm.chain(&q);
            let f = arm.crs.frames(&q);
            for i in 0..6 {
                assert!((c.axis[i] - f.axis[i]).norm() < 1e-12, "axis {i}");
                assert!(
                    (c.origin[i] * 100.0 - f.origin[i]).norm() < 1e-9,
                    "origin {i}"
                );
            }
            assert!((c.tool * 100.0 - f.tool.translation.vector).norm() < 1e-9);
        }
    }

    /// The chain as it was formed before: one full 3×3 product Rᵢ₋₁·Rz(θ)·Rx(α) per
    /// DH row and R diag(I) Rᵀ as two products (the reference for the column form).
    fn chain_by_matrix_products(arm: &SlaveArm, q: &[f64; 6]) -> Chain {
        let md = &arm.model;
        let dh = [
            (q[0], md.d1, 0.0, -FRAC_PI_2),
            (q[1] - FRAC_PI_2, 0.0, md.a2, 0.0),
            (q[2], 0.0, 0.0, -FRAC_PI_2),
            (q[3], md.d4, 0.0, FRAC_PI_2),
            (q[4], 0.0, 0.0, -FRAC_PI_2),
            (q[5], md.d6, 0.0, 0.0),
        ];
        let mut r = Matrix3::identity();
        let mut o = Vector3::zeros();
        let mut c = Chain::ZERO;
        for (i, &(th, d, a, al)) in dh.iter().enumerate() {
            c.axis[i] = r.column(2).into();
            c.origin[i] = o;
            let (st, ct) = th.sin_cos();
            let (sa, ca) = al.sin_cos();
            let ri = Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
            o += r * Vector3::new(a * ct, a * st, d);
            r *= ri;
            c.end[i] = o;
            c.com[i] = o + r * md.com_local[i];
            c.rc[i] = c.com[i] - c.origin[i];
            c.re[i] = o - c.origin[i];
            c.inertia[i] = r * Matrix3::from_diagonal(&md.inertia_local[i]) * r.transpose();
        }
        c.tool = o + r * md.tool_local;
        c.rot = r;
        c
    }

    /// The Jacobian method M = Σᵢ (mᵢ J_vᵢᵀ J_vᵢ + J_ωᵢᵀ Iᵢ J_ωᵢ) at each link's
    /// centre of mass, as the arm computed it before the composite-rigid-body form.
    fn mass_matrix_by_jacobians(arm: &SlaveArm, c: &Chain) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        for i in 0..6 {
            let mass = arm.model.mass[i];
            let mut jv = [Vector3::zeros(); 6];
            let mut iz = [Vector3::zeros(); 6];
            for j in 0..=i {
                jv[j] = c.axis[j].cross(&(c.com[i] - c.origin[j]));
                iz[j] = c.inertia[i] * c.axis[j];
            }
            for a in 0..=i {
                for b in 0..=a {
                    m[(a, b)] += mass * jv[a].dot(&jv[b]) + c.axis[a].dot(&iz[b]);
                }
            }
        }
        for a in 0..6 {
            for b in 0..a {
                m[(b, a)] = m[(a, b)];
            }
        }
        for j in 0..6 {
            m[(j, j)] += arm.model.rotor[j];
        }
        m
    }

    fn sample_poses() -> Vec<[f64; 6]> {
        let mut rng = crate::rng::Rng::new(5);
        let mut qs = vec![[0.0; 6], tool_down_q0()];
        for _ in 0..200 {
            qs.push(std::array::from_fn(|_| (rng.uniform() * 2.0 - 1.0) * 3.0));
        }
        qs
    }

    #[test]
    fn column_form_chain_equals_the_matrix_product_chain() {
        let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
        for q in sample_poses() {
            let (a, b) = (arm.chain(&q), chain_by_matrix_products(&arm, &q));
            for i in 0..6 {
                assert!((a.axis[i] - b.axis[i]).norm() < 1e-14);
                assert!((a.origin[i] - b.origin[i]).norm() < 1e-14);
                assert!((a.end[i] - b.end[i]).norm() < 1e-14);
                assert!((a.com[i] - b.com[i]).norm() < 1e-14);
                assert!((a.inertia[i] - b.inertia[i]).norm() < 1e-14 * b.inertia[i].norm());
            }
            assert!((a.tool - b.tool).norm() < 1e-14);
            assert!((a.rot - b.rot).norm() < 1e-14);
        }
    }

    #[test]
    fn composite_rigid_body_mass_matrix_equals_the_jacobian_method() {
        // Default links, and one with a tool offset, unequal masses and a massless
        // link (the composite's centre is then carried unchanged).
        let mut other = ArmParams {
            tool_offset_cm: [1.0, -2.0, 8.0],
            ..ArmParams::default()
        };
        other.links[3].mass_kg = 0.0;
        other.links[5].mass_kg = 3.5;
        other.links[1].com_cm = [-12.0, 1.5, -0.5];
        let mut worst: f64 = 0.0;
        for params in [ArmParams::default(), other] {
            let arm = SlaveArm::new(params, [0.0; 6]);
            for q in sample_poses() {
                let c = chain_by_matrix_products(&arm, &q);
                let reference = mass_matrix_by_jacobians(&arm, &c);
                let m = arm.mass_matrix(&q);
                let rel = (m - reference).norm() / reference.norm();
                worst = worst.max(rel);
                assert!(rel < 1e-12, "q {q:?}: relative difference {rel:e}");
                assert_eq!(m, m.transpose());
            }
        }
        assert!(
            worst > 0.0,
            "the two formulations round differently somewhere"
        );
    }

    /// The Newton–Euler pass as the arm computed it before (levers from the
    /// points, ω × (ω × r) as two cross products), on the product chain.
    fn bias_as_before(arm: &SlaveArm, c: &Chain, qd: &[f64; 6], g: f64) -> [f64; 6] {
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut ao = Vector3::new(0.0, 0.0, g);
        let mut f_net = [Vector3::zeros(); 6];
        let mut n_net = [Vector3::zeros(); 6];
        for i in 0..6 {
            let wz = c.axis[i] * qd[i];
            wd += w.cross(&wz);
            w += wz;
            let rc = c.com[i] - c.origin[i];
            let ac = ao + wd.cross(&rc) + w.cross(&w.cross(&rc));
            let re = c.end[i] - c.origin[i];
            ao += wd.cross(&re) + w.cross(&w.cross(&re));
            f_net[i] = ac * arm.model.mass[i];
            let iw = c.inertia[i] * w;
            n_net[i] = c.inertia[i] * wd + w.cross(&iw);
        }
        let mut tau = [0.0; 6];
        let mut f = Vector3::zeros();
        let mut n = Vector3::zeros();
        for i in (0..6).rev() {
            let re = c.end[i] - c.origin[i];
            let rc = c.com[i] - c.origin[i];
            n = n + re.cross(&f) + rc.cross(&f_net[i]) + n_net[i];
            f += f_net[i];
            tau[i] = n.dot(&c.axis[i]);
        }
        tau
    }

    #[test]
    fn bias_forces_equal_the_previous_newton_euler_pass() {
        let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
        let mut rng = crate::rng::Rng::new(9);
        for q in sample_poses() {
            let qd: [f64; 6] = std::array::from_fn(|_| (rng.uniform() * 2.0 - 1.0) * 3.0);
            for g in [0.0, 9.81] {
                let a = arm.model.bias(&arm.chain(&q), &qd, g);
                let b = bias_as_before(&arm, &chain_by_matrix_products(&arm, &q), &qd, g);
                let (a, b) = (Vector6::from(a), Vector6::from(b));
                assert!((a - b).norm() <= 1e-12 * b.norm(), "{a} vs {b}");
            }
        }
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        let arm = SlaveArm::new(ArmParams::default(), [0.0; 6]);
        let m = arm.mass_matrix(&[0.4, -0.3, 0.5, 0.9, -1.0, 0.2]);
        assert!((m - m.transpose()).norm() < 1e-12);
        assert!(m.cholesky().is_some());
    }

    #[test]
    fn kinetic_energy_of_newton_euler_matches_mass_matrix_power() {
        // qdᵀ (C qd) = ½ qdᵀ Ṁ qd (skew-symmetry of Ṁ − 2C): check by finite difference.
        let arm = SlaveArm::new(ArmParams::ideal(), [0.0; 6]);
        let q = [0.4, -0.3, 0.5, 0.9, -1.0, 0.2];
        let qd = [0.7, -0.5, 0.9, 1.3, -0.8, 1.1];
        let c = arm.chain(&q);
        let cq = arm.model.bias(&c, &qd, 0.0);
        let v = Vector6::from(qd);
        let lhs: f64 = (0..6).map(|i| cq[i] * qd[i]).sum();
        let e = 1e-6;
        let mut qp = q;
        let mut qm = q;
        for j in 0..6 {
            qp[j] += e * qd[j];
            qm[j] -= e * qd[j];
        }
        let mdot = (arm.mass_matrix(&qp) - arm.mass_matrix(&qm)) / (2.0 * e);
        let rhs = 0.5 * v.dot(&(mdot * v));
        assert!(
            (lhs - rhs).abs() < 1e-6 * (1.0 + rhs.abs()),
            "{lhs} vs {rhs}"
        );
    }
}
