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
//! **Saturation** ([`WaveConfig::saturation_payback`]). The master's port books
//! ½(u_m² − v_m²) into the channel (its F·ẋ), but the device renders only the
//! clipped force (table 5.1's 2.25 / 0.5 / 2.6 N, the handle's 0.1 N·m), so while
//! the operator moves against a clipped force the channel is credited with energy
//! nobody supplied. The moments sit at their limit (the rotational b ω_m is far
//! above what 0.1 N·m renders), and over the wave integral at force scale 1 that
//! credit, passed on to the slave, made it swing in free space and strike the
//! surface at up to 185 N (README, "Recording and replay"). The master books, per
//! DOF, T·(½(u_m² − v_m²) − F_r·ẋ_m), what its port booked minus the operator's
//! work against the rendered force F_r (banking at most [`SATURATION_BANK_J`] of
//! the opposite sign), and pays a positive balance back out of its next outgoing
//! waves: |u_m| shrinks until ½T·u_m² has given it up. Shrinking an outgoing wave
//! only removes energy; a balance stays owed only while the outgoing wave has
//! less energy than it. On by default for φ θ ψ only: on x y z the limits bite
//! in glides, and paying them back there costs the slave its track (FK RMSE
//! 0.86 → 1.54 cm over the wave integral, 1.19 → 1.77 cm over CSM in those links,
//! measured with a 10 mJ bank).
//!
//! [`WaveMatrixMaster`]/[`WaveMatrixSlave`] are the n-DOF form of table 1.3 with
//! the power-conserving D = ½Q(I−S)A⁻ᵀ ([`crate::wave::WaveMatrix`]).
//!
//! **Drift compensation** ([`WaveConfig::drift_gain`] > 0; [`DriftCompensator`]).
//! Waves carry velocity, so the slave's command x_sd = ∫ẋ_sd keeps whatever the
//! force term −F_s/b, the filters' lag and the link took from it. The wave
//! integral carries position (thesis (1.11)): the master sends U_m = √(2b) x_m +
//! V_m with V_m = ∫v_m, and v_m is the slave's own u_s one round trip t_r later,
//! so the slave estimates the master's delayed position from what it already has,
//! nothing more on the wire:
//!
//! ```text
//! x̂_md(k) = ( V_s(k) + τ_m v_s(k) − U_s(k − t_r/T) ) / √(2b),   d = x̂_md − x_sd
//! ```
//!
//! V_s = T Σ v_s as received, U_s = T Σ u_s as sent (a ring of t_r/T ticks), τ_m v_s
//! the master low-pass's integral lag (for the Tustin filter T Σ (x − y) = y/ω_c
//! exactly, on the trapezoid sum). The slave then delivers the corrected wave
//! v_s' = v_s + √(b/2) k_d d (a velocity k_d d in ẋ_sd), within an energy budget: it
//! never delivers more wave energy than it received, B(k) = T/2 Σ (v_s² − v_s'²) ≥ 0
//! at every tick (the wave-integral filter's rule E_o ≤ E_d, passivity notes §2), and
//! one tick spends at most a share ρ of B. A correction that shrinks |v_s'| banks
//! energy, one that grows it spends it. The port booked for E(k) is (v_s', u_s), the
//! waves actually delivered and sent, so E(k) = S(k) as before and
//! S(k) ≥ T/2 Σ (u_m² − v_s²) + B(k) ≥ B(k) ≥ 0 on any passive channel. The wave-
//! integral channel keeps V_s and V_m exact under loss (the integral is only
//! delayed), which is where the estimate holds; over the plain lossy stream lost
//! samples are lost integral and the estimate drifts with them.

use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

use super::peb::{TABLE_4_2_KI, TABLE_4_2_KPI, VelocityPi};
use super::supervisor::{
    MasterContext, MasterLaw, MasterOut, SlaveContext, SlaveLaw, SlaveOut, slave_torque,
};
use super::{Port, SchemeError, check_all, nonneg};
use crate::channel::Sample;
use crate::energy::SI_POWER_WEIGHTS;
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
    /// Drift compensation gain k_d (1/s): the slave adds k_d·d to ẋ_sd through its
    /// incoming wave, d the estimated master's delayed position minus x_sd (module
    /// docs); 0 turns the compensation off [0].
    pub drift_gain: f64,
    /// Round trip t_r (s) the drift estimate assumes: master-to-slave delay plus
    /// slave-to-master delay plus one tick; used as a whole number of ticks, at
    /// least 1, at most 10 s [0: must be set when `drift_gain` > 0].
    pub drift_round_trip_s: f64,
    /// Share ρ of the banked wave energy B one tick's correction may spend, in
    /// (0, 1] [0.1].
    pub drift_fraction: f64,
    /// Per DOF, whether the master pays back the energy its port books beyond
    /// what the device renders (module docs, "Saturation") [false ×3 on x y z,
    /// true ×3 on φ θ ψ].
    pub saturation_payback: [bool; 6],
}

impl Default for WaveConfig {
    fn default() -> Self {
        WaveConfig {
            b: TABLE_4_4_B,
            master_cutoff: TABLE_4_4_MASTER_CUTOFF,
            slave_cutoff: TABLE_4_4_SLAVE_CUTOFF,
            ki: TABLE_4_2_KI,
            kpi: TABLE_4_2_KPI,
            drift_gain: 0.0,
            drift_round_trip_s: 0.0,
            drift_fraction: 0.1,
            saturation_payback: [false, false, false, true, true, true],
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
        check_all("wave.kpi", &self.kpi, nonneg, "finite and ≥ 0")?;
        check_all(
            "wave.drift_gain",
            &[self.drift_gain],
            nonneg,
            "finite and ≥ 0 (0 = off)",
        )?;
        check_all(
            "wave.drift_fraction",
            &[self.drift_fraction],
            |v| v.is_finite() && v > 0.0 && v <= 1.0,
            "in (0, 1]",
        )?;
        let rt_ok = |v: f64| {
            if self.drift_gain > 0.0 {
                v.is_finite() && v > 0.0 && v <= 10.0
            } else {
                v.is_finite() && (0.0..=10.0).contains(&v)
            }
        };
        check_all(
            "wave.drift_round_trip_s",
            &[self.drift_round_trip_s],
            rt_ok,
            "in (0, 10] s when drift_gain > 0 (the link's round trip), else in [0, 10] s",
        )
    }
}

/// The slave's drift compensator of the one-wave-per-DOF scheme (module docs):
/// estimates the master's delayed position from the wave integrals and corrects the
/// incoming wave within the banked wave energy. Allocates its ring once.
#[derive(Debug, Clone)]
pub struct DriftCompensator {
    dt: f64,
    gain: f64,
    share: f64,
    /// √(2b) per DOF.
    r2b: [f64; 6],
    /// 1/ω_c of the master's outgoing-wave filter (s; 0 without one).
    tau_m: [f64; 6],
    /// V_s = T Σ v_s as received.
    v_int: [f64; 6],
    /// U_s = T Σ u_s as sent, the last t_r/T ticks.
    ring: Vec<[f64; 6]>,
    head: usize,
    u_int: [f64; 6],
    /// x_sd = T Σ ẋ_sd as commanded (cm, rad).
    x_sd: [f64; 6],
    /// B = T/2 Σ (v_s² − v_s'²) per DOF: received and not delivered (≥ 0).
    budget: [f64; 6],
    /// The last drift estimate d per DOF.
    drift: [f64; 6],
}

impl DriftCompensator {
    /// From `cfg` (drift fields) at period `dt` (s); `None` when `drift_gain` is 0.
    pub fn new(cfg: &WaveConfig, dt: f64) -> Option<Self> {
        if cfg.drift_gain <= 0.0 {
            return None;
        }
        let n = ((cfg.drift_round_trip_s / dt).round() as usize).max(1);
        Some(DriftCompensator {
            dt,
            gain: cfg.drift_gain,
            share: cfg.drift_fraction,
            r2b: cfg.b.map(|b| (2.0 * b).sqrt()),
            tau_m: cfg
                .master_cutoff
                .map(|w| if w > 0.0 { 1.0 / w } else { 0.0 }),
            v_int: [0.0; 6],
            ring: vec![[0.0; 6]; n],
            head: 0,
            u_int: [0.0; 6],
            x_sd: [0.0; 6],
            budget: [0.0; 6],
            drift: [0.0; 6],
        })
    }

    /// Back to zero state (start-up: positions are counted from the anchors).
    pub fn reset(&mut self) {
        self.v_int = [0.0; 6];
        self.ring.iter_mut().for_each(|r| *r = [0.0; 6]);
        self.head = 0;
        self.u_int = [0.0; 6];
        self.x_sd = [0.0; 6];
        self.budget = [0.0; 6];
        self.drift = [0.0; 6];
    }

    /// The corrected wave v_s' for the received `v` (wave units), within the budget.
    pub fn correct(&mut self, v: &Vector6<f64>) -> Vector6<f64> {
        let past = self.ring[self.head];
        let mut out = *v;
        for i in 0..6 {
            self.v_int[i] += self.dt * v[i];
            let x_md = (self.v_int[i] + self.tau_m[i] * v[i] - past[i]) / self.r2b[i];
            let d = x_md - self.x_sd[i];
            self.drift[i] = d;
            // √(b/2) = √(2b)/2: a velocity k_d·d in ẋ_sd = √(2/b) v_s' − F_s/b.
            let c = 0.5 * self.r2b[i] * self.gain * d;
            out[i] = limit_energy(v[i], c, self.share * self.budget[i] * 2.0 / self.dt);
            self.budget[i] += 0.5 * self.dt * (v[i] * v[i] - out[i] * out[i]);
            self.budget[i] = self.budget[i].max(0.0);
        }
        out
    }

    /// Books the tick's commanded velocity ẋ_sd and the wave u_s sent.
    pub fn commit(&mut self, xd_sd: &Vector6<f64>, u: &[f64; 6]) {
        for i in 0..6 {
            self.x_sd[i] += self.dt * xd_sd[i];
            self.u_int[i] += self.dt * u[i];
        }
        self.ring[self.head] = self.u_int;
        self.head = (self.head + 1) % self.ring.len();
    }

    /// The banked wave energy B per DOF (wave units² × s, N·cm on x y z).
    pub fn budget(&self) -> [f64; 6] {
        self.budget
    }

    /// The last drift estimate d = x̂_md − x_sd per DOF (cm, rad).
    pub fn drift(&self) -> [f64; 6] {
        self.drift
    }
}

/// v + s·c with the largest s in [0, 1] such that (v + s c)² ≤ v² + `extra`
/// (`extra` ≥ 0): the correction `c` of the wave `v` cut to the energy it may add.
/// A correction that shrinks |v| is never cut.
fn limit_energy(v: f64, c: f64, extra: f64) -> f64 {
    let w = v + c;
    if w * w <= v * v + extra || c == 0.0 {
        return w;
    }
    // c² s² + 2 v c s − extra = 0, the positive root (its discriminant is ≥ 0).
    let s = (-v * c + (v * v * c * c + c * c * extra).sqrt()) / (c * c);
    let out = v + s.clamp(0.0, 1.0) * c;
    // Rounding must never let the delivered energy pass the bound.
    if out * out > v * v + extra {
        out.signum() * (v * v + extra).sqrt().min(out.abs())
    } else {
        out
    }
}

/// Wave master law, one wave per DOF (4.4).
#[derive(Debug, Clone)]
pub struct WaveMaster {
    b: [f64; 6],
    lpf: LowPass<6>,
    dt: f64,
    /// Energy the channel was credited with and the operator never supplied,
    /// per DOF (J): the saturated part of F_md·ẋ_m, paid back by shrinking |u_m|.
    deficit: [f64; 6],
    /// Energy paid back so far (J).
    paid: f64,
    /// [`WaveConfig::saturation_payback`].
    payback: [bool; 6],
    /// ½(u_m² − v_m²) per DOF this tick, the power the port books (raw units).
    booked: [f64; 6],
}

impl WaveMaster {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &WaveConfig, dt: f64) -> Result<Self, SchemeError> {
        cfg.validate()?;
        Ok(WaveMaster {
            b: cfg.b,
            lpf: LowPass::new(&cutoffs(&cfg.master_cutoff), dt)?,
            dt,
            deficit: [0.0; 6],
            paid: 0.0,
            payback: cfg.saturation_payback,
            booked: [0.0; 6],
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
                // The handle's force from `xdot`, the wave from `xdot_line`
                // (the same estimate unless `master_velocity = "observer-damping"`).
                f_md[i] = master_transform(self.b[i], ctx.xdot[i], v[i]).0;
                raw[i] = master_transform(self.b[i], ctx.xdot_line[i], v[i]).1;
            }
            u = self.lpf.update(&raw);
            self.paid += pay_back(&mut self.deficit, &mut u, self.dt);
        } else {
            self.lpf.reset();
            self.deficit = [0.0; 6];
        }
        let mut port = Port::default();
        for i in 0..6 {
            let (f, x) = port_from_waves(self.b[i], u[i], v[i]);
            port.force[i] = f;
            port.velocity[i] = x;
            self.booked[i] = 0.5 * (u[i] * u[i] - v[i] * v[i]);
        }
        MasterOut {
            handle: -f_md,
            value: u,
            energy: 0.0,
            port,
            dissipated: self.paid,
        }
    }

    fn rendered(&mut self, rendered: &Vector6<f64>, xdot: &Vector6<f64>) {
        book_saturation(
            &mut self.deficit,
            &self.payback,
            &self.booked,
            rendered,
            xdot,
            self.dt,
        );
    }
}

/// How much of the opposite imbalance (the operator working more than the port
/// booked: the limit, the low-pass or the velocity estimate's noise withholding
/// energy) a DOF may bank against later credit (J): enough that what the
/// low-pass stores and later releases, and the velocity estimate's tick-to-tick
/// noise, cancel rather than being rectified into payback (with 10 mJ the
/// payback grew with the loop rate: the box press peaked 22 % higher at 10 kHz
/// than at 1 kHz, against 14 % without it), small beside the joules the credit
/// reached unpaid.
pub const SATURATION_BANK_J: f64 = 0.1;

/// Adds one tick's imbalance at the master's port to `deficit` (J per DOF):
/// T·w·(½(u_m² − v_m²) − F_r·ẋ_m), what the port booked into the channel minus
/// the work of the operator against the force the device rendered. Negative
/// imbalances bank down to −[`SATURATION_BANK_J`].
fn book_saturation(
    deficit: &mut [f64; 6],
    on: &[bool; 6],
    booked: &[f64; 6],
    rendered: &Vector6<f64>,
    xdot: &Vector6<f64>,
    dt: f64,
) {
    for i in 0..6 {
        let e = dt * SI_POWER_WEIGHTS[i] * (booked[i] - rendered[i] * xdot[i]);
        if on[i] && e.is_finite() {
            deficit[i] = (deficit[i] + e).max(-SATURATION_BANK_J);
        }
    }
}

/// Pays `deficit` back out of the outgoing waves `u`: |u_i| shrinks so that the
/// energy it carries, ½T·w·u², falls by up to the DOF's deficit (never grows, so
/// the change is dissipation at the port). Returns the energy paid (J).
fn pay_back(deficit: &mut [f64; 6], u: &mut [f64; 6], dt: f64) -> f64 {
    let mut paid = 0.0;
    for i in 0..6 {
        if deficit[i] <= 0.0 || u[i] == 0.0 {
            continue;
        }
        let e = 0.5 * dt * SI_POWER_WEIGHTS[i] * u[i] * u[i];
        let take = deficit[i].min(e);
        u[i] *= (1.0 - take / e).max(0.0).sqrt();
        deficit[i] -= take;
        paid += take;
    }
    paid
}

/// Wave slave law, one wave per DOF (4.5), PI force of (4.3).
#[derive(Debug, Clone)]
pub struct WaveSlave {
    b: [f64; 6],
    lpf: LowPass<6>,
    pi: VelocityPi,
    drift: Option<DriftCompensator>,
}

impl WaveSlave {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &WaveConfig, dt: f64) -> Result<Self, SchemeError> {
        cfg.validate()?;
        Ok(WaveSlave {
            b: cfg.b,
            lpf: LowPass::new(&cutoffs(&cfg.slave_cutoff), dt)?,
            pi: VelocityPi::new(&cfg.ki, &cfg.kpi, dt),
            drift: DriftCompensator::new(cfg, dt),
        })
    }

    /// The drift compensator, when `drift_gain` > 0.
    pub fn drift_compensator(&self) -> Option<&DriftCompensator> {
        self.drift.as_ref()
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
        let mut v = rx_vec(rx);
        let mut u = [0.0; 6];
        let mut tau = None;
        if following {
            if started {
                self.pi.reset();
                self.lpf.reset();
                if let Some(dc) = self.drift.as_mut() {
                    dc.reset();
                }
            }
            if let Some(dc) = self.drift.as_mut() {
                v = dc.correct(&v);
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
            if let Some(dc) = self.drift.as_mut() {
                dc.commit(&xd_sd, &u);
            }
            tau = Some(slave_torque(ctx, &f_s));
        } else {
            self.lpf.reset();
        }
        // With drift compensation v is the corrected wave v_s' actually delivered.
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
            // The handle's force from `xdot`, the wave from `xdot_line` (the same
            // estimate unless `master_velocity = "observer-damping"`).
            let f = self.w.master(&ctx.xdot, &v).0;
            let raw = self.w.master(&ctx.xdot_line, &v).1;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_payback_only_shrinks_waves_and_pays_exactly_the_credit() {
        let dt = 1e-3;
        // φ: the port booked ½(u² − v²) = 2 W while the operator worked 0.1 W
        // against the 0.1 N·m rendered: 1.9 mJ credited. x: the port booked 1
        // raw unit (0.01 W) while the operator worked 1.5 (0.015 W): banked.
        let booked = [1.0, 0.0, 0.0, 2.0, 0.0, 0.0];
        let rendered = Vector6::new(1.5, 0.0, 0.0, 0.1, 0.0, 0.0);
        let xdot = Vector6::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let mut deficit = [0.0; 6];
        let on = [true; 6];
        book_saturation(&mut deficit, &on, &booked, &rendered, &xdot, dt);
        assert!((deficit[3] - 1.9e-3).abs() < 1e-12, "{deficit:?}");
        assert!((deficit[0] + 5e-6).abs() < 1e-15, "{deficit:?}");
        // A wave of 1 carries ½T = 0.5 mJ a tick on φ: four ticks pay 1.9 mJ.
        let mut paid = 0.0;
        for k in 0..4 {
            let mut u = [0.0, 0.0, 0.0, 1.0, -2.0, 0.0];
            let before = u;
            paid += pay_back(&mut deficit, &mut u, dt);
            assert!(
                u[3].abs() <= before[3].abs() && u[3] >= 0.0,
                "tick {k}: {u:?}"
            );
            assert_eq!(u[4], before[4], "no credit on θ: untouched");
            if k < 3 {
                assert_eq!(u[3], 0.0, "tick {k}: the whole wave paid");
            } else {
                // 0.4 mJ of the 0.5 left: u = √(1 − 0.4/0.5).
                assert!((u[3] - 0.2f64.sqrt()).abs() < 1e-9, "{u:?}");
            }
        }
        assert!((paid - 1.9e-3).abs() < 1e-12, "paid {paid}");
        assert!(deficit[3].abs() < 1e-15, "{deficit:?}");
        // The bank is bounded: a long withholding stops at −SATURATION_BANK_J.
        for _ in 0..100_000 {
            book_saturation(&mut deficit, &on, &booked, &rendered, &xdot, dt);
        }
        assert_eq!(deficit[0], -SATURATION_BANK_J);
        // Off: nothing booked.
        let mut d = [0.0; 6];
        book_saturation(&mut d, &[false; 6], &booked, &rendered, &xdot, dt);
        assert_eq!(d, [0.0; 6]);
    }
}
