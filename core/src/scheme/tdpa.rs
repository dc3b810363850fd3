//! Time-domain passivity approach for the delayed channel (Ryu, Artigas, Preusche;
//! passivity notes §4), as a fourth scheme on top of PEB.
//!
//! Velocity goes forward and force comes back, as in PEB; each side also sends its
//! cumulative input energy (`Sample::energy`, J). Each port splits the power through
//! it into a monotone input part and a monotone output part; the passivity observer
//! checks that the energy leaving at this side never exceeds the energy that
//! entered at the other side (as last received), and the passivity controller
//! dissipates any excess in the same tick:
//!
//! ```text
//! master: P = F_md·v_m; P > 0: E_in += T P, else E_out −= T P
//!         W = E_in^S,remote − E_out; W < 0: α = gain(W, min(P, 0), |v_m|²)
//!         F_m = F_md + α v_m;  E_out −= α |v_m|² T
//! slave:  P = F_s·v_md; P > 0: E_out += T P, else E_in −= T P
//!         W = E_in^M,remote − E_out; W < 0: β = gain(W, −max(P, 0), |F_s|²)
//!         v_sd = v_md − β F_s;  E_out −= β |F_s|² T
//! gain(W, p_out, n²) = max( min(−W / (T max(n², ε)), g_max),  min(−W / (T n²), −p_out / n²) )
//! ```
//!
//! Powers and squared norms use the SI weights of [`crate::energy`] (so energies are
//! in joules); α and β are scalars acting on all six DOFs. Guards: the floors ε_v, ε_F
//! before dividing and the caps α_max, β_max; but a cap never removes the gain that
//! stops this tick's outflow at the port (the second term, whose correction is no
//! larger than the other port variable). Without that term the cap let the 6-DOF
//! ports keep emitting whenever |F|/|v| exceeded it (tens of N·m of orientation
//! force against mrad/s at the master) and E(k) ran to −962 J at 200 ms on the stiff
//! wall. With it the observed energy never carries a deficit from one tick to the
//! next, so E(k) = E_in^M − E_out^S + E_in^S − E_out^M ≥ 0. Energies received are cumulative, so
//! a missing sample keeps the last value (conservative: it can only be smaller than
//! the truth).
//!
//! At the slave the PI force of (4.3) is computed with v_md, the controller turns
//! v_md into v_sd, and the PI integrates v_sd: the port is (F_s, v_sd), whose power
//! is exactly what the observer counted.
//!
//! Drift compensation (passivity notes §4, after Coelho 2019: "compensate with
//! surplus energy"; [`PassivitySlave`] gives the equations). Every −βF_s the slave
//! controller takes off v_md moves the slave's command x_sd = ∫v_sd away from the
//! master's delayed position x_md = ∫v_md for good. The slave integrates both, so it
//! knows the drift d = x_md − x_sd without anything more on the wire (the sample
//! still carries v_m and one energy). While the budget has a surplus it adds
//! k_dc·d to its command, scaled so that the correction's own energy is at most a
//! share ρ of the surplus; that energy is part of the port power the observer
//! books, so the channel stays passive by construction. Over budget, the
//! orientation rows' outflow is cut first (`rotation_first`), so that the
//! orientation PI, driven by the master's quantized orientation rates, does not
//! take the budget the translation needs. The received velocity is low-passed
//! first ([`TdpaConfig::velocity_tau_s`]): against a stiff wall the controller
//! otherwise ratchets the slave off it on the master's velocity noise. Parameters:
//! [`TdpaConfig::drift_gain`], [`TdpaConfig::drift_fraction`],
//! [`TdpaConfig::rotation_first`], [`TdpaConfig::velocity_tau_s`].

use nalgebra::Vector6;
use serde::{Deserialize, Serialize};

use super::peb::{TABLE_4_2_KI, TABLE_4_2_KPI, VelocityPi};
use super::supervisor::{
    MasterContext, MasterLaw, MasterOut, SlaveContext, SlaveLaw, SlaveOut, slave_torque,
};
use super::{Port, SchemeError, check_all, nonneg, positive};
use crate::channel::Sample;
use crate::energy::SI_POWER_WEIGHTS;

/// TDPA parameters. Defaults: PI gains of table 4.2; guards in brackets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TdpaConfig {
    /// Slave PI integral gains K_i (4.3).
    pub ki: [f64; 6],
    /// Slave PI proportional gains K_pi (4.3).
    pub kpi: [f64; 6],
    /// Floor ε_v on the weighted |v|² before dividing (W per N·s/cm, i.e. 0.01·(cm/s)²) [1e-6].
    pub v2_floor: f64,
    /// Floor ε_F on the weighted |F|² before dividing (0.01·N²) [1e-6].
    pub f2_floor: f64,
    /// Cap on the master damping α (N·s/cm) [100].
    pub alpha_max: f64,
    /// Cap on the slave admittance β (cm/(N·s)) [100].
    pub beta_max: f64,
    /// Drift compensation gain k_dc (1/s): the slave's correction velocity is
    /// k_dc·d, d = ∫(v_md − v_sd) the drift of its command from the master's delayed
    /// position; 0 turns the compensation off; used as min(k_dc, 1/T) [3].
    pub drift_gain: f64,
    /// Share ρ of the surplus energy the drift correction may spend in one tick, in
    /// (0, 1] [0.1].
    pub drift_fraction: f64,
    /// When the slave port would emit more than its budget, cut the orientation
    /// rows' outflow first (down to zero at most) before the admittance β bends all
    /// six rows [false: it lets the translation act, and the plain PEB-like loop
    /// under delay then shakes the light handle in free motion unless the received
    /// velocity is low-passed too; the lab's TDPA scenarios set both].
    pub rotation_first: bool,
    /// Time constant τ_v (s) of a first-order low-pass on the velocity the slave
    /// receives, v̄ += T/(τ_v + T)·(v_md − v̄) (backward Euler, unit DC gain, so the
    /// position it integrates to is kept), before the PI and the passivity
    /// controller; 0 turns it off; at most 1 s [0: off, as it delays every command;
    /// the lab's TDPA scenarios set 0.2]. The master's velocity from its
    /// 1000-CPR encoders is noisy; the admittance controller blocks the emitting
    /// half of that noise and lets the other half through, which ratchets the
    /// slave off a stiff wall it presses (at 200 ms: contact lost and regained
    /// every ≈ 0.5 s). The filter sits on the slave's side of its port, whose power
    /// the observer books as it is, so passivity does not depend on it.
    pub velocity_tau_s: f64,
}

impl Default for TdpaConfig {
    fn default() -> Self {
        TdpaConfig {
            ki: TABLE_4_2_KI,
            kpi: TABLE_4_2_KPI,
            v2_floor: 1e-6,
            f2_floor: 1e-6,
            alpha_max: 100.0,
            beta_max: 100.0,
            drift_gain: 3.0,
            drift_fraction: 0.1,
            rotation_first: false,
            velocity_tau_s: 0.0,
        }
    }
}

impl TdpaConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SchemeError> {
        check_all("tdpa.ki", &self.ki, nonneg, "finite and ≥ 0")?;
        check_all("tdpa.kpi", &self.kpi, nonneg, "finite and ≥ 0")?;
        check_all("tdpa.v2_floor", &[self.v2_floor], positive, "positive")?;
        check_all("tdpa.f2_floor", &[self.f2_floor], positive, "positive")?;
        check_all("tdpa.alpha_max", &[self.alpha_max], positive, "positive")?;
        check_all("tdpa.beta_max", &[self.beta_max], positive, "positive")?;
        check_all(
            "tdpa.drift_gain",
            &[self.drift_gain],
            nonneg,
            "finite and ≥ 0",
        )?;
        check_all(
            "tdpa.drift_fraction",
            &[self.drift_fraction],
            |v| v.is_finite() && v > 0.0 && v <= 1.0,
            "in (0, 1]",
        )?;
        check_all(
            "tdpa.velocity_tau_s",
            &[self.velocity_tau_s],
            |v| v.is_finite() && (0.0..=1.0).contains(&v),
            "in [0, 1] s",
        )
    }
}

/// The passivity controller's gain (α at the master, β at the slave) for a deficit
/// `w` < 0 (J), this tick's port outflow as a power `p_out` ≤ 0 (W, the part of the
/// observed power that left the channel), the weighted squared norm `n2` of the
/// signal the gain multiplies (|v|² or |F|²) and period `dt` (s):
///
/// ```text
/// g = max( min(−W / (T max(n2, ε)), g_max),  min(−W / (T n2), −p_out / n2) )
/// ```
///
/// The first term is the guarded rule (floor ε, cap g_max). The second is what the
/// cap must never remove: the gain that makes this tick's port power zero
/// (−p_out/n2), itself never more than what clears the deficit (−W/(T n2)). Its
/// correction is bounded by the other port variable (|g v| ≤ |F_md| at the master by
/// Cauchy–Schwarz, |g F| ≤ |v_md| at the slave), so it needs no cap; with it the
/// deficit can never carry over from one tick to the next (the observed energy
/// before this tick's outflow was ≥ 0, so −W ≤ −p_out T). A fixed cap alone lets
/// the port keep emitting whenever |F|/|v| exceeds it, as the 6-DOF rows do (tens
/// of N·m against a few mrad/s at the master).
fn gain(w: f64, p_out: f64, n2: f64, dt: f64, floor: f64, cap: f64) -> f64 {
    let guarded = (-w / (dt * n2.max(floor))).min(cap);
    if n2 > 0.0 {
        let exact = -w / (dt * n2);
        let stop = -p_out / n2;
        let g = exact.min(stop);
        if g.is_finite() {
            return guarded.max(g);
        }
    }
    guarded
}

fn wdot(a: &Vector6<f64>, b: &Vector6<f64>) -> f64 {
    wdot_rows(a, b, 0..6)
}

/// The weighted product over the rows `rows` only (0..3 translation, 3..6 orientation).
fn wdot_rows(a: &Vector6<f64>, b: &Vector6<f64>, rows: std::ops::Range<usize>) -> f64 {
    rows.map(|i| SI_POWER_WEIGHTS[i] * a[i] * b[i]).sum()
}

/// Passivity observer and controller at the master port (impedance type: adds
/// damping α v_m to the force). Pure; energies in J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassivityMaster {
    dt: f64,
    floor: f64,
    cap: f64,
    /// Energy that entered the channel here (J, non-decreasing).
    pub e_in: f64,
    /// Energy that left the channel here (J, net of what the controller dissipated).
    pub e_out: f64,
    /// The slave's input energy as last received (J).
    pub remote_in: f64,
    /// Total dissipated by the controller (J).
    pub dissipated: f64,
}

impl PassivityMaster {
    /// At period `dt` (s) with floor ε_v and cap α_max.
    pub fn new(dt: f64, v2_floor: f64, alpha_max: f64) -> Self {
        PassivityMaster {
            dt,
            floor: v2_floor,
            cap: alpha_max,
            e_in: 0.0,
            e_out: 0.0,
            remote_in: 0.0,
            dissipated: 0.0,
        }
    }

    /// One tick: the force `f_md` arriving from the channel, the master velocity `v`
    /// and the remote input energy (if a sample arrived). Returns F_m, the port force.
    pub fn step(
        &mut self,
        f_md: &Vector6<f64>,
        v: &Vector6<f64>,
        remote_in: Option<f64>,
    ) -> Vector6<f64> {
        if let Some(e) = remote_in.filter(|e| e.is_finite()) {
            self.remote_in = self.remote_in.max(e);
        }
        let p = wdot(f_md, v);
        if p > 0.0 {
            self.e_in += self.dt * p;
        } else {
            self.e_out -= self.dt * p;
        }
        let w = self.remote_in - self.e_out;
        if w < 0.0 {
            let v2 = wdot(v, v);
            let alpha = gain(w, p.min(0.0), v2, self.dt, self.floor, self.cap);
            let d = alpha * v2 * self.dt;
            self.e_out -= d;
            self.dissipated += d;
            return f_md + v * alpha;
        }
        *f_md
    }
}

/// Passivity observer and controller at the slave port (admittance type: bends
/// the velocity command by −β F_s), with the drift compensation. Pure; energies in J.
///
/// Drift compensation (passivity notes §4: "compensate with surplus energy"). The
/// slave integrates what it received and what it commanded, so it knows the drift
/// of its command x_sd = ∫v_sd from the master's delayed position x_md = ∫v_md:
/// d = ∫(v_md − v_sd) (cm, rad), exactly what the controller's −βF_s (and lost
/// samples read as zero) took away. Per tick, with budget B = E_in^M,remote − E_out
/// (J, before this tick) and the flow claimed ahead of the correction
/// p_0 = F_s·v_md (the translation rows only when `rotation_first`):
///
/// ```text
/// W = B − T max(p_0, 0)                          surplus left for the correction
/// W > 0:  c = k_dc d;  p_c = F_s·c
///         s = min(1, ρ W / (T p_c)) if p_c > 0, else 1
///         v = v_md + s c                         (T s p_c ≤ ρ W: at most a share ρ)
/// rotation_first and T F_s·v > B: cut the orientation rows by γ F_r,
///         γ = min(F_s·v − B/T, F_r·v_r) / |F_r|²  (only while F_r·v_r > 0)
/// book P = F_s·v (P > 0: E_out += T P, else E_in −= T P); W = E_in^M,remote − E_out
/// W < 0:  β as before on all rows:  v_sd = v − β F_s,  E_out −= β |F_s|² T
/// d += T (v_md − v_sd)
/// ```
///
/// The correction's energy is part of the port power F_s·v_sd that the observer
/// books, so E_out ≤ E_in^M,remote holds at every tick by the same argument as
/// without it. The orientation cut moves each orientation row by no more than its
/// velocity (|γ F_r| ≤ F_r·v_r/|F_r| ≤ |v_r|), so it needs no cap. Without the cut
/// the master's encoder-quantized orientation rates, amplified by the orientation
/// PI, claim the whole budget every tick and β bends the translation too: the drift
/// then never finds a surplus to be corrected with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassivitySlave {
    dt: f64,
    floor: f64,
    cap: f64,
    drift_gain: f64,
    drift_fraction: f64,
    rotation_first: bool,
    /// Energy that entered the channel here (J, non-decreasing).
    pub e_in: f64,
    /// Energy that left the channel here (J, net of what the controller dissipated).
    pub e_out: f64,
    /// The master's input energy as last received (J).
    pub remote_in: f64,
    /// Total dissipated by the controller (J), the orientation cut included.
    pub dissipated: f64,
    /// Drift d = ∫(v_md − v_sd) of the slave's command from the master's delayed
    /// position since the last reset (cm, rad).
    pub drift: Vector6<f64>,
    /// Net energy the drift correction let out of the channel so far (J; negative
    /// when its corrections absorbed more than they emitted).
    pub correction_energy: f64,
}

impl PassivitySlave {
    /// At period `dt` (s) with floor ε_F and cap β_max; no drift compensation and no
    /// orientation cut (the plain controller of passivity notes §4).
    pub fn new(dt: f64, f2_floor: f64, beta_max: f64) -> Self {
        PassivitySlave {
            dt,
            floor: f2_floor,
            cap: beta_max,
            drift_gain: 0.0,
            drift_fraction: 1.0,
            rotation_first: false,
            e_in: 0.0,
            e_out: 0.0,
            remote_in: 0.0,
            dissipated: 0.0,
            drift: Vector6::zeros(),
            correction_energy: 0.0,
        }
    }

    /// With drift compensation of gain `gain` (1/s, used as min(gain, 1/T); 0 or a
    /// non-finite value turns it off) spending at most the share `fraction` (clamped
    /// to [0, 1]) of the surplus per tick.
    pub fn with_drift_compensation(mut self, gain: f64, fraction: f64) -> Self {
        let gain = if gain.is_finite() { gain.max(0.0) } else { 0.0 };
        self.drift_gain = gain.min(1.0 / self.dt);
        self.drift_fraction = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
        self
    }

    /// With (or without) the orientation rows' outflow cut first.
    pub fn with_rotation_first(mut self, on: bool) -> Self {
        self.rotation_first = on;
        self
    }

    /// Zeroes the drift (start of following: the command is re-anchored).
    pub fn reset_drift(&mut self) {
        self.drift = Vector6::zeros();
    }

    /// One tick: the slave force `f_s`, the velocity `v_md` arriving from the
    /// channel and the remote input energy. Returns v_sd, the port velocity.
    pub fn step(
        &mut self,
        f_s: &Vector6<f64>,
        v_md: &Vector6<f64>,
        remote_in: Option<f64>,
    ) -> Vector6<f64> {
        if let Some(e) = remote_in.filter(|e| e.is_finite()) {
            self.remote_in = self.remote_in.max(e);
        }
        let budget = self.remote_in - self.e_out;
        let mut v = *v_md;
        let mut correction = 0.0;
        if self.drift_gain > 0.0 && budget > 0.0 {
            let p0 = if self.rotation_first {
                wdot_rows(f_s, v_md, 0..3)
            } else {
                wdot(f_s, v_md)
            };
            let surplus = budget - self.dt * p0.max(0.0);
            if surplus > 0.0 {
                let c = self.drift * self.drift_gain;
                let p_c = wdot(f_s, &c);
                let s = if p_c > 0.0 {
                    (self.drift_fraction * surplus / (self.dt * p_c)).min(1.0)
                } else {
                    1.0
                };
                if s.is_finite() && c.iter().all(|x| x.is_finite()) {
                    v += c * s;
                    correction = self.dt * s * p_c;
                }
            }
        }
        if self.rotation_first {
            let excess = wdot(f_s, &v) - budget / self.dt;
            let p_r = wdot_rows(f_s, &v, 3..6);
            let f2_r = wdot_rows(f_s, f_s, 3..6);
            if excess > 0.0 && p_r > 0.0 && f2_r > 0.0 {
                let g = excess.min(p_r) / f2_r;
                if g.is_finite() {
                    for i in 3..6 {
                        v[i] -= g * f_s[i];
                    }
                    self.dissipated += self.dt * g * f2_r;
                }
            }
        }
        let p = wdot(f_s, &v);
        if p > 0.0 {
            self.e_out += self.dt * p;
        } else {
            self.e_in -= self.dt * p;
        }
        self.correction_energy += correction;
        let w = self.remote_in - self.e_out;
        if w < 0.0 {
            let f2 = wdot(f_s, f_s);
            let beta = gain(w, -p.max(0.0), f2, self.dt, self.floor, self.cap);
            let d = beta * f2 * self.dt;
            self.e_out -= d;
            self.dissipated += d;
            v -= f_s * beta;
        }
        self.drift += (v_md - v) * self.dt;
        if !self.drift.iter().all(|x| x.is_finite()) {
            // Non-finite input must not poison the correction of later ticks.
            self.drift = Vector6::zeros();
        }
        v
    }
}

/// TDPA master law.
#[derive(Debug, Clone)]
pub struct TdpaMaster {
    pc: PassivityMaster,
}

impl TdpaMaster {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &TdpaConfig, dt: f64) -> Self {
        TdpaMaster {
            pc: PassivityMaster::new(dt, cfg.v2_floor, cfg.alpha_max),
        }
    }

    /// The observer/controller state.
    pub fn passivity(&self) -> &PassivityMaster {
        &self.pc
    }
}

impl MasterLaw for TdpaMaster {
    fn step(&mut self, ctx: &MasterContext<'_>, rx: Option<&Sample>, following: bool) -> MasterOut {
        let f_md = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
        let v = if following {
            ctx.xdot
        } else {
            Vector6::zeros()
        };
        let f = if following { f_md } else { Vector6::zeros() };
        let f_m = self.pc.step(&f, &v, rx.map(|s| s.energy));
        MasterOut {
            handle: if following { -f_m } else { Vector6::zeros() },
            value: v.into(),
            energy: self.pc.e_in,
            port: Port {
                force: f_m.into(),
                velocity: v.into(),
            },
            dissipated: self.pc.dissipated,
        }
    }
}

/// TDPA slave law: the received velocity low-passed (τ_v), the PI of (4.3) and the
/// slave passivity controller with drift compensation.
#[derive(Debug, Clone)]
pub struct TdpaSlave {
    pi: VelocityPi,
    pc: PassivitySlave,
    /// Low-pass coefficient T/(τ_v + T) (1: no filter).
    lp: f64,
    /// The filtered received velocity v̄ (cm/s, rad/s).
    v_lp: Vector6<f64>,
}

impl TdpaSlave {
    /// From `cfg` at period `dt` (s).
    pub fn new(cfg: &TdpaConfig, dt: f64) -> Self {
        TdpaSlave {
            pi: VelocityPi::new(&cfg.ki, &cfg.kpi, dt),
            pc: PassivitySlave::new(dt, cfg.f2_floor, cfg.beta_max)
                .with_drift_compensation(cfg.drift_gain, cfg.drift_fraction)
                .with_rotation_first(cfg.rotation_first),
            lp: dt / (cfg.velocity_tau_s.max(0.0) + dt),
            v_lp: Vector6::zeros(),
        }
    }

    /// The observer/controller state.
    pub fn passivity(&self) -> &PassivitySlave {
        &self.pc
    }
}

impl SlaveLaw for TdpaSlave {
    fn step(
        &mut self,
        ctx: &SlaveContext<'_>,
        rx: Option<&Sample>,
        following: bool,
        started: bool,
    ) -> SlaveOut {
        let v_rx = rx.map_or(Vector6::zeros(), |s| Vector6::from_column_slice(&s.value));
        let remote = rx.map(|s| s.energy);
        if !following {
            self.v_lp = Vector6::zeros();
            // Keep the observer's books (no power flows), send no force; the
            // command is re-anchored when following resumes, so is the drift.
            self.pc.reset_drift();
            self.pc.step(&Vector6::zeros(), &Vector6::zeros(), remote);
            return SlaveOut {
                energy: self.pc.e_in,
                tracking_error: self.pi.integral.into(),
                dissipated: self.pc.dissipated,
                ..SlaveOut::default()
            };
        }
        if started {
            self.pi.reset();
            self.pc.reset_drift();
        }
        self.v_lp += (v_rx - self.v_lp) * self.lp;
        if !self.v_lp.iter().all(|x| x.is_finite()) {
            self.v_lp = Vector6::zeros();
        }
        let v_md = self.v_lp;
        let f_s = self.pi.peek(&v_md, &ctx.xdot);
        let v_sd = self.pc.step(&f_s, &v_md, remote);
        self.pi.commit(&v_sd, &ctx.xdot);
        SlaveOut {
            tau: Some(slave_torque(ctx, &f_s)),
            value: f_s.into(),
            energy: self.pc.e_in,
            port: Port {
                force: f_s.into(),
                velocity: v_sd.into(),
            },
            ik_infeasible: false,
            tracking_error: self.pi.integral.into(),
            dissipated: self.pc.dissipated,
        }
    }
}
