//! Wave-variable schemes (thesis 4.4, 4.5, figure 4.6, table 4.4; table 1.3).
//!
//! The wave scheme is PEB with the channel replaced by wave transforms
//! ([`crate::wave`]): the master encodes ẋ_m and decodes F_md (4.4), the slave
//! encodes F_s and decodes ẋ_sd (4.5); each outgoing wave passes a first-order
//! low-pass (Tustin, gain ≤ 1, so passive on waves; [`crate::filter::LowPass`]).
//! Table 4.4 calls τ_m, τ_s "cut-off frequencies" (20 and 8): they are taken as
//! cut-offs in **rad/s** (so 20 rad/s ≈ 3.2 Hz, 8 rad/s ≈ 1.3 Hz); 0 here means no
//! filter (the table's "n/a").
//!
//! Slave: F_s is the PI of (4.3) on ẋ_sd − ẋ_s, and ẋ_sd depends on F_s through
//! (4.5); the loop is algebraic per DOF and solved exactly each tick
//! (F_s = c0 + g ẋ_sd with ẋ_sd = √(2/b) v_s − F_s/b), so there is no extra delay.
//!
//! Nothing received (`None`): the incoming wave reads 0 (passive; holding is not).
//! Not following: the outgoing wave is 0 (a matched termination that absorbs what
//! arrives), the master displays nothing and the slave holds.
//!
//! Ports (for E(k)): the (F, ẋ) whose waves are exactly those sent and received at
//! the channel ([`crate::wave::port_from_waves`]), so E(k) = S(k); without filters
//! these are (F_md, ẋ_m) and (F_s, ẋ_sd).
//!
//! [`WaveMatrixMaster`]/[`WaveMatrixSlave`] are the n-DOF form of table 1.3 with
//! the power-conserving D = ½Q(I−S)A⁻ᵀ ([`crate::wave::WaveMatrix`]).

use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

use super::peb::{TABLE_4_2_KI, TABLE_4_2_KPI, VelocityPi};
use super::supervisor::{
    MasterContext, MasterLaw, MasterOut, SlaveContext, SlaveLaw, SlaveOut, slave_torque,
};
use super::{Port, SchemeError, check_all, nonneg};
use crate::channel::Sample;
use crate::filter::LowPass;
use crate::wave::{
    WaveError, WaveMatrix, master_transform, port_from_waves, slave_transform, validate_impedances,
};

/// Table 4.4 wave impedances b per DOF x y z φ θ ψ (N·s/cm, N·m·s/rad).
///
/// Table 4.4 prints 1 1 1 2000 2000 2000. As for table 4.2 (see
/// [`TABLE_4_2_KI`](super::peb::TABLE_4_2_KI)), the thesis's rotational figures are
/// read in N·cm: 2000 N·cm·s/rad = 20 N·m·s/rad, so the two tables of the same
/// controller (the wave scheme wraps PEB's PI) share one unit system.
pub const TABLE_4_4_B: [f64; 6] = [1.0, 1.0, 1.0, 20.0, 20.0, 20.0];
/// Table 4.4 master outgoing-wave cut-offs (rad/s).
pub const TABLE_4_4_MASTER_CUTOFF: [f64; 6] = [20.0, 20.0, 20.0, 8.0, 8.0, 8.0];
/// Table 4.4 slave outgoing-wave cut-offs (rad/s; 0 = n/a, no filter).
pub const TABLE_4_4_SLAVE_CUTOFF: [f64; 6] = [20.0, 20.0, 20.0, 0.0, 0.0, 0.0];

fn cutoffs(c: &[f64; 6]) -> [Option<f64>; 6] {
    c.map(|w| if w > 0.0 { Some(w) } else { None })
}

fn rx_vec(rx: Option<&Sample>) -> Vector6<f64> {
    rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value))
}

/// One-wave-per-DOF parameters. Defaults: tables 4.2 and 4.4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WaveConfig {
    /// Wave impedance b per DOF (N·s/cm, N·m·s/rad).
    pub b: [f64; 6],
    /// Cut-off of the LPF on the master's outgoing wave per DOF (rad/s; 0 = none).
    pub master_cutoff: [f64; 6],
    /// Cut-off of the LPF on the slave's outgoing wave per DOF (rad/s; 0 = none).
    pub slave_cutoff: [f64; 6],
    /// Slave PI integral gains K_i (4.3).
    pub ki: [f64; 6],
    /// Slave PI proportional gains K_pi (4.3).
    pub kpi: [f64; 6],
}

impl Default for WaveConfig {
    fn default() -> Self {
        WaveConfig {
            b: TABLE_4_4_B,
            master_cutoff: TABLE_4_4_MASTER_CUTOFF,
            slave_cutoff: TABLE_4_4_SLAVE_CUTOFF,
            ki: TABLE_4_2_KI,
            kpi: TABLE_4_2_KPI,
        }
    }
}

impl WaveConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SchemeError> {
        validate_impedances(&self.b)?;
        check_all(
            "wave.master_cutoff",
            &self.master_cutoff,
            nonneg,
            "finite and ≥ 0 (0 = none)",
        )?;
        check_all(
            "wave.slave_cutoff",
            &self.slave_cutoff,
            nonneg,
            "finite and ≥ 0 (0 = none)",
        )?;
        check_all("wave.ki", &self.ki, nonneg, "finite and ≥ 0")?;
        check_all("wave.kpi", &self.kpi, nonneg, "finite and ≥ 0")
    }
}

/// Wave master law, one wave per DOF (4.4).
#[derive(Debug, Clone)]
pub struct WaveMaster {
    b: [f64; 6],
    lpf: LowPass<6>,
}

impl WaveMaster {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &WaveConfig, dt: f64) -> Result<Self, SchemeError> {
        cfg.validate()?;
        Ok(WaveMaster {
            b: cfg.b,
            lpf: LowPass::new(&cutoffs(&cfg.master_cutoff), dt)?,
        })
    }
}

impl MasterLaw for WaveMaster {
    /// F_md = b ẋ_m + √(2b) v_m (4.4): a damping b on the handle.
    fn feeds_back_velocity(&self) -> bool {
        true
    }

    fn step(&mut self, ctx: &MasterContext<'_>, rx: Option<&Sample>, following: bool) -> MasterOut {
        let v = rx_vec(rx);
        let mut f_md = Vector6::zeros();
        let mut u = [0.0; 6];
        if following {
            let mut raw = [0.0; 6];
            for i in 0..6 {
                let (f, ui) = master_transform(self.b[i], ctx.xdot[i], v[i]);
                f_md[i] = f;
                raw[i] = ui;
            }
            u = self.lpf.update(&raw);
        } else {
            self.lpf.reset();
        }
        let mut port = Port::default();
        for i in 0..6 {
            let (f, x) = port_from_waves(self.b[i], u[i], v[i]);
            port.force[i] = f;
            port.velocity[i] = x;
        }
        MasterOut {
            handle: -f_md,
            value: u,
            energy: 0.0,
            port,
            dissipated: 0.0,
        }
    }
}

/// Wave slave law, one wave per DOF (4.5), PI force of (4.3).
#[derive(Debug, Clone)]
pub struct WaveSlave {
    b: [f64; 6],
    lpf: LowPass<6>,
    pi: VelocityPi,
}

impl WaveSlave {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &WaveConfig, dt: f64) -> Result<Self, SchemeError> {
        cfg.validate()?;
        Ok(WaveSlave {
            b: cfg.b,
            lpf: LowPass::new(&cutoffs(&cfg.slave_cutoff), dt)?,
            pi: VelocityPi::new(&cfg.ki, &cfg.kpi, dt),
        })
    }
}

impl SlaveLaw for WaveSlave {
    fn step(
        &mut self,
        ctx: &SlaveContext<'_>,
        rx: Option<&Sample>,
        following: bool,
        started: bool,
    ) -> SlaveOut {
        let v = rx_vec(rx);
        let mut u = [0.0; 6];
        let mut tau = None;
        if following {
            if started {
                self.pi.reset();
                self.lpf.reset();
            }
            let (c0, g) = self.pi.affine(&ctx.xdot);
            let mut f_s = Vector6::zeros();
            let mut xd_sd = Vector6::zeros();
            let mut raw = [0.0; 6];
            for i in 0..6 {
                let b = self.b[i];
                f_s[i] = (c0[i] + g[i] * (2.0 / b).sqrt() * v[i]) / (1.0 + g[i] / b);
                let (xd, ui) = slave_transform(b, f_s[i], v[i]);
                xd_sd[i] = xd;
                raw[i] = ui;
            }
            self.pi.commit(&xd_sd, &ctx.xdot);
            u = self.lpf.update(&raw);
            tau = Some(slave_torque(ctx, &f_s));
        } else {
            self.lpf.reset();
        }
        let mut port = Port::default();
        for i in 0..6 {
            let (f, x) = port_from_waves(self.b[i], v[i], u[i]);
            port.force[i] = f;
            port.velocity[i] = x;
        }
        SlaveOut {
            tau,
            value: u,
            energy: 0.0,
            port,
            ik_infeasible: false,
            tracking_error: self.pi.integral.into(),
            dissipated: 0.0,
        }
    }
}

/// n-DOF matrix wave parameters (table 1.3). Defaults: A = diag(1/√(2b)) with b of
/// table 4.4, S = 0, Q = I (equal to the one-wave-per-DOF scheme), filters and PI
/// gains of tables 4.4 and 4.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WaveMatrixConfig {
    /// A (nonsingular), rows.
    pub a: [[f64; 6]; 6],
    /// S (skew-symmetric), rows.
    pub s: [[f64; 6]; 6],
    /// Q (orthogonal), rows.
    pub q: [[f64; 6]; 6],
    /// Cut-off of the LPF on the master's outgoing wave per component (rad/s; 0 = none).
    pub master_cutoff: [f64; 6],
    /// Cut-off of the LPF on the slave's outgoing wave per component (rad/s; 0 = none).
    pub slave_cutoff: [f64; 6],
    /// Slave PI integral gains K_i (4.3).
    pub ki: [f64; 6],
    /// Slave PI proportional gains K_pi (4.3).
    pub kpi: [f64; 6],
}

fn rows(m: &Matrix6<f64>) -> [[f64; 6]; 6] {
    let mut r = [[0.0; 6]; 6];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = m[(i, j)];
        }
    }
    r
}

fn from_rows(r: &[[f64; 6]; 6]) -> Matrix6<f64> {
    Matrix6::from_fn(|i, j| r[i][j])
}

impl Default for WaveMatrixConfig {
    fn default() -> Self {
        let a = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| {
            1.0 / (2.0 * TABLE_4_4_B[i]).sqrt()
        }));
        WaveMatrixConfig {
            a: rows(&a),
            s: [[0.0; 6]; 6],
            q: rows(&Matrix6::identity()),
            master_cutoff: TABLE_4_4_MASTER_CUTOFF,
            slave_cutoff: TABLE_4_4_SLAVE_CUTOFF,
            ki: TABLE_4_2_KI,
            kpi: TABLE_4_2_KPI,
        }
    }
}

impl WaveMatrixConfig {
    /// The transform of table 1.3 for these A, S, Q.
    pub fn matrix(&self) -> Result<WaveMatrix, WaveError> {
        WaveMatrix::new(from_rows(&self.a), from_rows(&self.s), from_rows(&self.q))
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SchemeError> {
        self.matrix()?;
        check_all(
            "wave_matrix.master_cutoff",
            &self.master_cutoff,
            nonneg,
            "finite and ≥ 0 (0 = none)",
        )?;
        check_all(
            "wave_matrix.slave_cutoff",
            &self.slave_cutoff,
            nonneg,
            "finite and ≥ 0 (0 = none)",
        )?;
        check_all("wave_matrix.ki", &self.ki, nonneg, "finite and ≥ 0")?;
        check_all("wave_matrix.kpi", &self.kpi, nonneg, "finite and ≥ 0")
    }
}

/// Matrix-wave master law: (ẋ_m, v_m) → (F_md, u_m), table 1.3.
#[derive(Debug, Clone)]
pub struct WaveMatrixMaster {
    w: WaveMatrix,
    lpf: LowPass<6>,
}

impl WaveMatrixMaster {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &WaveMatrixConfig, dt: f64) -> Result<Self, SchemeError> {
        cfg.validate()?;
        Ok(WaveMatrixMaster {
            w: cfg.matrix()?,
            lpf: LowPass::new(&cutoffs(&cfg.master_cutoff), dt)?,
        })
    }
}

impl MasterLaw for WaveMatrixMaster {
    /// F_md = b ẋ_m + √(2b) v_m (4.4): a damping b on the handle.
    fn feeds_back_velocity(&self) -> bool {
        true
    }

    fn step(&mut self, ctx: &MasterContext<'_>, rx: Option<&Sample>, following: bool) -> MasterOut {
        let v = rx_vec(rx);
        let mut f_md = Vector6::zeros();
        let mut u = Vector6::zeros();
        if following {
            let (f, raw) = self.w.master(&ctx.xdot, &v);
            f_md = f;
            u = Vector6::from(self.lpf.update(&raw.into()));
        } else {
            self.lpf.reset();
        }
        let (pf, px) = self.w.decode(&u, &v);
        MasterOut {
            handle: -f_md,
            value: u.into(),
            energy: 0.0,
            port: Port {
                force: pf.into(),
                velocity: px.into(),
            },
            dissipated: 0.0,
        }
    }
}

/// Matrix-wave slave law: (F_s, v_s) → (ẋ_sd, u_s), table 1.3, PI force of (4.3)
/// solved with the transform exactly: ẋ_sd = (A G + B)⁻¹ (v_s − A c0).
#[derive(Debug, Clone)]
pub struct WaveMatrixSlave {
    w: WaveMatrix,
    lpf: LowPass<6>,
    pi: VelocityPi,
    solve: Matrix6<f64>,
}

impl WaveMatrixSlave {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &WaveMatrixConfig, dt: f64) -> Result<Self, SchemeError> {
        cfg.validate()?;
        let w = cfg.matrix()?;
        let pi = VelocityPi::new(&cfg.ki, &cfg.kpi, dt);
        let g = Matrix6::from_diagonal(&(pi.ki * dt + pi.kpi));
        let m = w.a * g + w.b;
        let solve = m.try_inverse().ok_or(SchemeError::BadValue {
            field: "wave_matrix.a".into(),
            value: m.determinant(),
            why: "A·G + B must be nonsingular for the slave's PI to be solvable",
        })?;
        Ok(WaveMatrixSlave {
            w,
            lpf: LowPass::new(&cutoffs(&cfg.slave_cutoff), dt)?,
            pi,
            solve,
        })
    }
}

impl SlaveLaw for WaveMatrixSlave {
    fn step(
        &mut self,
        ctx: &SlaveContext<'_>,
        rx: Option<&Sample>,
        following: bool,
        started: bool,
    ) -> SlaveOut {
        let v = rx_vec(rx);
        let mut u = Vector6::zeros();
        let mut tau = None;
        if following {
            if started {
                self.pi.reset();
                self.lpf.reset();
            }
            let (c0, g) = self.pi.affine(&ctx.xdot);
            let xd_sd = self.solve * (v - self.w.a * c0);
            let f_s = c0 + g.component_mul(&xd_sd);
            let raw = self.w.c * f_s - self.w.d * xd_sd;
            self.pi.commit(&xd_sd, &ctx.xdot);
            u = Vector6::from(self.lpf.update(&raw.into()));
            tau = Some(slave_torque(ctx, &f_s));
        } else {
            self.lpf.reset();
        }
        // The incoming wave plays u's role at the slave port: (v_s, u_s) → (F, ẋ).
        let (pf, px) = self.w.decode(&v, &u);
        SlaveOut {
            tau,
            value: u.into(),
            energy: 0.0,
            port: Port {
                force: pf.into(),
                velocity: px.into(),
            },
            ik_infeasible: false,
            tracking_error: self.pi.integral.into(),
            dissipated: 0.0,
        }
    }
}
