//! The twin-pantograph master device: light handle dynamics, weak motors (table
//! 5.1) and coarse 1000 CPR encoders.
//!
//! # Model
//! The device is modelled in Cartesian space at the handle (frame O8): a 6-DOF
//! mass–damper with light inertia (the handle and the reflected inertia of the
//! linkage; no gears),
//!
//!   m ẍ = F_motor + F_hand − d ẋ,    I ω̇ = M_motor + M_hand − d_r ω,
//!
//! integrated by semi-implicit Euler with the damping implicit. The seven motor
//! torques τ act on the handle as the wrench W = (J⁻¹)ᵀ τ, with J⁻¹ (7×6) the
//! pantograph's inverse Jacobian q̇ = J⁻¹ ẋ (3.39): this is the power-consistent
//! map (τᵀ q̇ = τᵀ J⁻¹ ẋ = Wᵀ ẋ), and a controller's τ = Jᵀ F (3.41) with Jᵀ the
//! pseudo-inverse transpose gives back exactly W = F. The encoder angles are the
//! pantograph's inverse kinematics of the handle pose quantized to
//! [`MasterParams::encoder_counts_per_rev`] (1000 CPR as in the thesis), so a
//! velocity by finite differences is as noisy as 4.3 says (one count is 6.3 mrad;
//! at 1 kHz a difference is quantized to 6.3 rad/s steps).
//!
//! # Motor limits (table 5.1)
//! Table 5.1 gives the *actual* twin pantograph's continuous (= peak, the drive
//! electronics limiting) force capability along the force axes i, j, k — the base
//! frame's x, y, z: 2.25 N, 0.5 N and 2.6 N. The motors' joint-torque limits are
//! derived from these through the geometry at the initial (home) pose:
//! τ_max,j = Σ_k |Jᵀ_jk| F_max,k (linear columns in N·m per N, i.e. Jᵀ/100 for the
//! cm Jacobian) plus the same sum over the handle moments with
//! [`MasterParams::moment_limit_nm`] (not in the thesis; assumed). A pure force at
//! the table's value along one axis then needs at most the derived torques, and
//! commands are clamped per joint to them.
//!
//! # Workspace
//! The handle is kept within a box of ±[`MasterParams::workspace_half_extent_cm`]
//! about the home position and a tilt of at most [`MasterParams::max_tilt_rad`]
//! from the home orientation (mechanical stops: inelastic, they only remove
//! energy), and where the inverse kinematics fails the handle stops at the last
//! reachable pose.

use super::{SimError, check_range, finite_or_zero};
use crate::kinematics::Pose;
use crate::kinematics::pantograph::Pantograph;
use nalgebra::{Rotation3, SMatrix, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Inverse Jacobian q̇ = J⁻¹ ẋ of the master (7×6; ẋ in cm/s and rad/s).
pub type InverseJacobian = SMatrix<f64, 7, 6>;

/// What the device model needs of the master's kinematics.
pub trait HandleKinematics {
    /// The 7 active joint angles (rad) of a handle pose (cm), or `None` if the pose
    /// is out of reach.
    fn joints(&self, pose: &Pose) -> Option<[f64; 7]>;
    /// The inverse Jacobian J⁻¹ (3.39) and the force map Jᵀ (3.41) at joints `q`,
    /// or `None` if `q` is not a valid configuration.
    fn jacobians(&self, q: &[f64; 7]) -> Option<(InverseJacobian, InverseJacobian)>;
    /// The inverse Jacobian J⁻¹ alone (what the motor map needs), or `None` if `q`
    /// is not a valid configuration. By default the first part of
    /// [`HandleKinematics::jacobians`]; implementations may skip the force map.
    fn inverse_jacobian(&self, q: &[f64; 7]) -> Option<InverseJacobian> {
        self.jacobians(q).map(|(j_inv, _)| j_inv)
    }
}

impl HandleKinematics for Pantograph {
    fn joints(&self, pose: &Pose) -> Option<[f64; 7]> {
        self.ik(pose).ok()
    }
    fn jacobians(&self, q: &[f64; 7]) -> Option<(InverseJacobian, InverseJacobian)> {
        self.fk_jacobian(q).ok().map(|s| (s.j_inv, s.jt))
    }
    fn inverse_jacobian(&self, q: &[f64; 7]) -> Option<InverseJacobian> {
        Pantograph::inverse_jacobian(self, q).ok()
    }
}

/// Master device parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MasterParams {
    /// Translational mass at the handle (kg). Default 0.25.
    pub mass_kg: f64,
    /// Rotational inertia at the handle (kg·m², isotropic). Default 2·10⁻⁴.
    pub rot_inertia_kg_m2: f64,
    /// Translational damping (N·s/m): bearing friction and motor back-EMF. Default 2.
    pub damping_ns_per_m: f64,
    /// Rotational damping (N·m·s/rad). Default 0.005.
    pub rot_damping_nms_per_rad: f64,
    /// Force capability along base x, y, z (N): table 5.1, actual continuous.
    /// Default (2.25, 0.5, 2.6).
    pub force_limit_n: [f64; 3],
    /// Moment capability about base x, y, z (N·m): assumed. Default 0.1 each.
    pub moment_limit_nm: [f64; 3],
    /// Encoder counts per joint revolution. Default 1000 (the thesis's 1000 CPR).
    pub encoder_counts_per_rev: f64,
    /// Half extent of the reachable box about the home position (cm). Default
    /// (6, 6, 5): inside the pantograph's dexterous workspace about its home pose.
    pub workspace_half_extent_cm: [f64; 3],
    /// Largest tilt of the handle from its home orientation (rad). Default 0.4.
    pub max_tilt_rad: f64,
    /// Rate (Hz) at which the motor map J⁻¹ is recomputed, 1…100 000, whatever the
    /// step: default 200 Hz, the slow loop of 4.1.1 (every 5th step at 1 kHz,
    /// every 50th at 10 kHz). Over 5 ms the map changes by well under 1 % at hand
    /// speeds; the inverse kinematics (the encoders) still runs every step.
    pub jacobian_rate_hz: f64,
}

impl Default for MasterParams {
    fn default() -> Self {
        MasterParams {
            mass_kg: 0.25,
            rot_inertia_kg_m2: 2e-4,
            damping_ns_per_m: 2.0,
            rot_damping_nms_per_rad: 0.005,
            force_limit_n: [2.25, 0.5, 2.6],
            moment_limit_nm: [0.1; 3],
            encoder_counts_per_rev: 1000.0,
            workspace_half_extent_cm: [6.0, 6.0, 5.0],
            max_tilt_rad: 0.4,
            jacobian_rate_hz: 200.0,
        }
    }
}

impl MasterParams {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        check_range("mass_kg", self.mass_kg, 1e-4, 1e3, "a mass is positive")?;
        check_range(
            "rot_inertia_kg_m2",
            self.rot_inertia_kg_m2,
            1e-9,
            1e2,
            "an inertia is positive",
        )?;
        check_range(
            "damping_ns_per_m",
            self.damping_ns_per_m,
            0.0,
            1e5,
            "a damping is finite and ≥ 0",
        )?;
        check_range(
            "rot_damping_nms_per_rad",
            self.rot_damping_nms_per_rad,
            0.0,
            1e3,
            "a damping is finite and ≥ 0",
        )?;
        for k in 0..3 {
            check_range(
                &format!("force_limit_n[{k}]"),
                self.force_limit_n[k],
                0.0,
                1e4,
                "a force limit is finite and ≥ 0",
            )?;
            check_range(
                &format!("moment_limit_nm[{k}]"),
                self.moment_limit_nm[k],
                0.0,
                1e3,
                "a moment limit is finite and ≥ 0",
            )?;
            check_range(
                &format!("workspace_half_extent_cm[{k}]"),
                self.workspace_half_extent_cm[k],
                0.01,
                1e3,
                "a half extent is positive",
            )?;
        }
        check_range(
            "encoder_counts_per_rev",
            self.encoder_counts_per_rev,
            1.0,
            1e12,
            "counts per revolution are ≥ 1",
        )?;
        check_range(
            "jacobian_rate_hz",
            self.jacobian_rate_hz,
            1.0,
            1e5,
            "the Jacobian rate is 1…100 000 Hz",
        )?;
        check_range(
            "max_tilt_rad",
            self.max_tilt_rad,
            0.0,
            std::f64::consts::PI,
            "a tilt is in [0, π]",
        )
    }
}

/// The master device: handle state, motors and encoders over kinematics `K`.
#[derive(Debug, Clone)]
pub struct MasterDevice<K: HandleKinematics = Pantograph> {
    kin: K,
    params: MasterParams,
    home: Pose,
    pose: Pose,
    twist: [f64; 6],
    q: [f64; 7],
    j_inv: InverseJacobian,
    tau_limit: [f64; 7],
    steps: u64,
    /// Time since the motor map was last recomputed (s).
    since_jacobian: f64,
    /// cos of [`MasterParams::max_tilt_rad`].
    cos_max_tilt: f64,
}

impl MasterDevice<Pantograph> {
    /// The twin pantograph of the default geometry at rest at `pose0` (its home
    /// pose, e.g. [`Pantograph::home_pose`]); an error if `pose0` is out of reach.
    pub fn new(params: MasterParams, pose0: Pose) -> Result<Self, SimError> {
        Self::with_kinematics(Pantograph::default(), params, pose0)
    }
}

impl<K: HandleKinematics> MasterDevice<K> {
    /// A device at rest at `pose0` (its home pose) with kinematics `kin`.
    pub fn with_kinematics(kin: K, params: MasterParams, pose0: Pose) -> Result<Self, SimError> {
        params.validate()?;
        let q = kin
            .joints(&pose0)
            .ok_or_else(|| SimError::MasterPose(format!("no inverse kinematics at {pose0:?}")))?;
        let (j_inv, jt) = kin
            .jacobians(&q)
            .ok_or_else(|| SimError::MasterPose(format!("no Jacobian at joints {q:?}")))?;
        let mut tau_limit = [0.0; 7];
        for (j, lim) in tau_limit.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in 0..3 {
                s += (jt[(j, k)] * 0.01).abs() * params.force_limit_n[k];
                s += jt[(j, k + 3)].abs() * params.moment_limit_nm[k];
            }
            *lim = s;
        }
        let cos_max_tilt = params.max_tilt_rad.cos();
        Ok(MasterDevice {
            kin,
            params,
            home: pose0,
            pose: pose0,
            twist: [0.0; 6],
            q,
            j_inv,
            tau_limit,
            steps: 0,
            since_jacobian: 0.0,
            cos_max_tilt,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &MasterParams {
        &self.params
    }

    /// The kinematics.
    pub fn kinematics(&self) -> &K {
        &self.kin
    }

    /// The motors' joint-torque limits (N·m) derived from table 5.1 at the home pose.
    pub fn torque_limits(&self) -> [f64; 7] {
        self.tau_limit
    }

    /// Handle pose (cm), true.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Handle twist [vx vy vz] (cm/s), [ωx ωy ωz] (rad/s), true.
    pub fn twist(&self) -> [f64; 6] {
        self.twist
    }

    /// True joint angles (rad), order of (3.11).
    pub fn joints(&self) -> [f64; 7] {
        self.q
    }

    /// Encoder readings (rad): the joint angles quantized to
    /// [`MasterParams::encoder_counts_per_rev`].
    pub fn encoders(&self) -> [f64; 7] {
        let step = TAU / self.params.encoder_counts_per_rev;
        self.q.map(|x| (x / step).round() * step)
    }

    /// The wrench (N, N·m) motor torques `tau` (N·m) put on the handle: each torque
    /// clamped to its joint limit, W = (J⁻¹)ᵀ τ at the current configuration, then
    /// each component clamped to the force/moment capability of table 5.1.
    pub fn motor_wrench(&self, tau: &[f64; 7]) -> [f64; 6] {
        let mut t = [0.0; 7];
        for j in 0..7 {
            t[j] = finite_or_zero(tau[j]).clamp(-self.tau_limit[j], self.tau_limit[j]);
        }
        let mut w = [0.0; 6];
        for (k, wk) in w.iter_mut().enumerate() {
            let mut s = 0.0;
            for (j, tj) in t.iter().enumerate() {
                s += self.j_inv[(j, k)] * tj;
            }
            // Linear rows of J⁻¹ are rad per cm: N·m per cm = 100 N.
            *wk = if k < 3 {
                let lim = self.params.force_limit_n[k];
                (s * 100.0).clamp(-lim, lim)
            } else {
                let lim = self.params.moment_limit_nm[k - 3];
                s.clamp(-lim, lim)
            };
        }
        w
    }

    /// Advance `dt` (s) with motor torques `tau` (N·m, clamped to the motors'
    /// limits) and the hand's wrench on the handle (base frame, N, N·m). Non-finite
    /// inputs count as zero; `dt` outside (0, 1] s does nothing. Returns the motor
    /// wrench the step applied, [`MasterDevice::motor_wrench`] of `tau` at the state
    /// before the step (what the handle displays), so a caller need not compute it
    /// again.
    pub fn step(&mut self, dt: f64, tau: &[f64; 7], hand_wrench: &[f64; 6]) -> [f64; 6] {
        let wm = self.motor_wrench(tau);
        if !(dt > 0.0 && dt <= 1.0) {
            return wm;
        }
        let p = &self.params;
        let mut w = [0.0; 6];
        for k in 0..6 {
            w[k] = wm[k] + finite_or_zero(hand_wrench[k]);
        }
        let prev_pose = self.pose;
        // Translation: v in cm/s, F/m in m/s² → ×100; implicit damping.
        let lin_den = 1.0 + dt * p.damping_ns_per_m / p.mass_kg;
        let rot_den = 1.0 + dt * p.rot_damping_nms_per_rad / p.rot_inertia_kg_m2;
        let mut v = Vector3::zeros();
        let mut om = Vector3::zeros();
        for k in 0..3 {
            v[k] = (self.twist[k] + dt * 100.0 * w[k] / p.mass_kg) / lin_den;
            om[k] = (self.twist[k + 3] + dt * w[k + 3] / p.rot_inertia_kg_m2) / rot_den;
        }
        let mut t = self.pose.translation.vector + v * dt;
        let h = self.home.translation.vector;
        for k in 0..3 {
            let e = p.workspace_half_extent_cm[k];
            if t[k] > h[k] + e {
                t[k] = h[k] + e;
                v[k] = v[k].min(0.0);
            } else if t[k] < h[k] - e {
                t[k] = h[k] - e;
                v[k] = v[k].max(0.0);
            }
        }
        let mut r = Rotation3::new(om * dt) * self.pose.rotation;
        self.steps += 1;
        self.since_jacobian += dt;
        if self.steps.is_multiple_of(64) {
            r.renormalize();
        }
        let tilt = r * self.home.rotation.inverse();
        // cos of the tilt angle from the trace; well inside the limit (a margin
        // far above the rounding of cos and acos) the angle itself is not needed.
        let cos_tilt = (tilt.matrix().trace() - 1.0) * 0.5;
        let (axis_angle, angle) = if cos_tilt > self.cos_max_tilt + 1e-12 {
            (Vector3::zeros(), 0.0)
        } else {
            (tilt.scaled_axis(), tilt.angle())
        };
        if angle > p.max_tilt_rad {
            let scaled = axis_angle * (p.max_tilt_rad / angle);
            r = Rotation3::new(scaled) * self.home.rotation;
            // Remove the part of ω that drives further out.
            let dir = axis_angle / angle;
            let out = om.dot(&dir);
            if out > 0.0 {
                om -= dir * out;
            }
        }
        let candidate = Pose::from_parts(t.into(), r);
        let ok = candidate.translation.vector.iter().all(|x| x.is_finite())
            && r.matrix().iter().all(|x| x.is_finite());
        match ok.then(|| self.kin.joints(&candidate)).flatten() {
            Some(q) => {
                // A relative slack absorbs the rounding of the summed steps, so
                // that five 1 ms steps make one 5 ms period.
                let period = 1.0 / self.params.jacobian_rate_hz;
                if self.since_jacobian >= period * (1.0 - 1e-9) {
                    self.since_jacobian = 0.0;
                    if let Some(j_inv) = self.kin.inverse_jacobian(&q) {
                        self.j_inv = j_inv;
                    }
                }
                self.q = q;
                self.pose = candidate;
                self.twist = [v.x, v.y, v.z, om.x, om.y, om.z];
            }
            None => {
                // Out of reach: the linkage stops the handle.
                self.pose = prev_pose;
                self.twist = [0.0; 6];
            }
        }
        wm
    }
}
