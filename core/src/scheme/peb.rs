//! Position error-based scheme (thesis 4.3, figure 4.3, tables 4.2 and 4.3).
//!
//! Master: ẋ_m = (J_m⁻¹)⁺ q̇_m with q̇_m the filtered derivative (τc = 25 ms) goes
//! forward; the slave's force F_s comes back and F_md = −F_s is displayed.
//!
//! Slave: the Cartesian PI on the velocity error (4.3)
//! F_s = K_i ∫(ẋ_sd − ẋ_s) + K_pi (ẋ_sd − ẋ_s), integral by the backward rectangle
//! rule I(k) = I(k−1) + T e(k) and reset on the first tick of following (no jump
//! after start-up or a clutch); τ_s = J_sᵀ F_s with the table 4.3 joint-limit
//! safety applied by the supervisor. Gains (table 4.2) are per Cartesian DOF with
//! velocities in cm/s and rad/s: K_i in N/cm and N·m/rad, K_pi in N·s/cm and
//! N·m·s/rad. Nothing received this tick: ẋ_sd = 0 (passive; repeating is not).
//!
//! Ports (for E(k)): master (F_s received, ẋ_m sent), slave (F_s, ẋ_sd).

use nalgebra::Vector6;
use serde::{Deserialize, Serialize};

use super::supervisor::{
    MasterContext, MasterLaw, MasterOut, SlaveContext, SlaveLaw, SlaveOut, slave_torque,
};
use super::{Port, SchemeError, check_all, nonneg};
use crate::channel::Sample;

/// Table 4.2 integral gains K_i per DOF x y z φ θ ψ (N/cm, N·m/rad).
///
/// Table 4.2 prints 30 30 30 5000 2500 2500 and says only that velocities are in
/// cm/s and rad/s. With lengths in cm the thesis's moments are read here in N·cm
/// (as its forces per cm are), so the rotational entries are 5000 and 2500
/// N·cm/rad = 50 and 25 N·m/rad. That reading is the physical one: 50 N·m/rad is the
/// linear 30 N/cm = 3000 N/m acting at a 13 cm lever (3000 × 0.13² ≈ 50), about the
/// A465's wrist-to-tool distance, while 5000 N·m/rad would turn one encoder count of
/// orientation error into newton-metres, beyond the wrist's torque limits, and made
/// PEB without delay oscillate with growing force on the compliant box lid (5.1),
/// where the thesis saw it stable but drifting.
pub const TABLE_4_2_KI: [f64; 6] = [30.0, 30.0, 30.0, 50.0, 25.0, 25.0];
/// Table 4.2 proportional gains K_pi per DOF (N·s/cm, N·m·s/rad): the printed
/// 200 100 100 read in N·cm·s/rad as for [`TABLE_4_2_KI`].
pub const TABLE_4_2_KPI: [f64; 6] = [0.3, 0.3, 0.3, 2.0, 1.0, 1.0];

/// PEB parameters. Defaults: table 4.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PebConfig {
    /// Integral gains K_i (N/cm, N·m/rad) (4.3).
    pub ki: [f64; 6],
    /// Proportional gains K_pi (N·s/cm, N·m·s/rad) (4.3).
    pub kpi: [f64; 6],
}

impl Default for PebConfig {
    fn default() -> Self {
        PebConfig {
            ki: TABLE_4_2_KI,
            kpi: TABLE_4_2_KPI,
        }
    }
}

impl PebConfig {
    /// Checks the gains (finite, ≥ 0).
    pub fn validate(&self) -> Result<(), SchemeError> {
        check_all("peb.ki", &self.ki, nonneg, "finite and ≥ 0")?;
        check_all("peb.kpi", &self.kpi, nonneg, "finite and ≥ 0")
    }
}

/// The Cartesian PI on the velocity error of (4.3), per DOF, backward-rectangle
/// integral. Pure: used by the PEB, wave and TDPA slaves and by 1-DOF tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityPi {
    /// K_i per DOF.
    pub ki: Vector6<f64>,
    /// K_pi per DOF.
    pub kpi: Vector6<f64>,
    /// ∫(ẋ_sd − ẋ_s) (cm, rad): the controller's own position error (figure 5.4).
    pub integral: Vector6<f64>,
    dt: f64,
}

impl VelocityPi {
    /// A PI with gains `ki`, `kpi` at period `dt` (s).
    pub fn new(ki: &[f64; 6], kpi: &[f64; 6], dt: f64) -> Self {
        VelocityPi {
            ki: Vector6::from_column_slice(ki),
            kpi: Vector6::from_column_slice(kpi),
            integral: Vector6::zeros(),
            dt,
        }
    }

    /// Zeroes the integral.
    pub fn reset(&mut self) {
        self.integral = Vector6::zeros();
    }

    /// F_s for this tick without committing: F = c0 + g∘ẋ_sd with
    /// c0 = K_i∘I − g∘ẋ_s and g = K_i T + K_pi. Returns (c0, g).
    pub fn affine(&self, xdot_s: &Vector6<f64>) -> (Vector6<f64>, Vector6<f64>) {
        let g = self.ki * self.dt + self.kpi;
        (
            self.ki.component_mul(&self.integral) - g.component_mul(xdot_s),
            g,
        )
    }

    /// The force F_s the PI would give for `xdot_sd`, `xdot_s`, without committing.
    pub fn peek(&self, xdot_sd: &Vector6<f64>, xdot_s: &Vector6<f64>) -> Vector6<f64> {
        let (c0, g) = self.affine(xdot_s);
        c0 + g.component_mul(xdot_sd)
    }

    /// Integrates the error of this tick: I += T (ẋ_sd − ẋ_s).
    pub fn commit(&mut self, xdot_sd: &Vector6<f64>, xdot_s: &Vector6<f64>) {
        self.integral += (xdot_sd - xdot_s) * self.dt;
    }

    /// One PI step (4.3): commits the error and returns F_s.
    pub fn step(&mut self, xdot_sd: &Vector6<f64>, xdot_s: &Vector6<f64>) -> Vector6<f64> {
        self.commit(xdot_sd, xdot_s);
        self.ki.component_mul(&self.integral) + self.kpi.component_mul(&(xdot_sd - xdot_s))
    }
}

/// PEB master law.
#[derive(Debug, Clone, Default)]
pub struct PebMaster;

impl PebMaster {
    /// A new master law.
    pub fn new() -> Self {
        PebMaster
    }
}

impl MasterLaw for PebMaster {
    fn step(&mut self, ctx: &MasterContext<'_>, rx: Option<&Sample>, following: bool) -> MasterOut {
        if !following {
            return MasterOut::default();
        }
        let f_s = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
        MasterOut {
            handle: -f_s,
            value: ctx.xdot.into(),
            energy: 0.0,
            port: Port {
                force: f_s.into(),
                velocity: ctx.xdot.into(),
            },
            dissipated: 0.0,
        }
    }
}

/// PEB slave law.
#[derive(Debug, Clone)]
pub struct PebSlave {
    pi: VelocityPi,
}

impl PebSlave {
    /// A slave law with the gains of `cfg` at period `dt` (s).
    pub fn new(cfg: &PebConfig, dt: f64) -> Self {
        PebSlave {
            pi: VelocityPi::new(&cfg.ki, &cfg.kpi, dt),
        }
    }
}

impl SlaveLaw for PebSlave {
    fn step(
        &mut self,
        ctx: &SlaveContext<'_>,
        rx: Option<&Sample>,
        following: bool,
        started: bool,
    ) -> SlaveOut {
        if !following {
            return SlaveOut {
                tracking_error: self.pi.integral.into(),
                ..SlaveOut::default()
            };
        }
        if started {
            self.pi.reset();
        }
        let xd_sd = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
        let f_s = self.pi.step(&xd_sd, &ctx.xdot);
        SlaveOut {
            tau: Some(slave_torque(ctx, &f_s)),
            value: f_s.into(),
            energy: 0.0,
            port: Port {
                force: f_s.into(),
                velocity: xd_sd.into(),
            },
            ik_infeasible: false,
            tracking_error: self.pi.integral.into(),
            dissipated: 0.0,
        }
    }
}
