//! The felt stiffness: a quasi-static model of every scheme that renders contact,
//! written from the scenario's parameters, and its measurement from the holds of a
//! press-and-hold staircase (`docs/felt-stiffness.md` gives the derivation in full).
//!
//! # Model
//! In a hold everything settles: velocities are zero, every filter sits at its DC
//! gain (1), the hand's spring is saturated at the press's push limit (a force
//! source), the slave's joint friction τ_f = b q̇ + F_c tanh(q̇/v_s) is zero at rest
//! and gravity is compensated. What is left is a chain of springs between the
//! master's position x_m and the surface, per Cartesian DOF (SI: N/m, N·m/rad):
//!
//! - **the environment** K_e = diag(k_stick, k_stick, k, 0, 0, 0): the surface's
//!   normal stiffness k and, since the tool sticks while the normal force grows,
//!   its tangential stick stiffness;
//! - **the slave's servo** K_x: KFB's joint PD (4.1) seen at the tool,
//!   K_x = J⁻ᵀ K_p J⁻¹ (J the tool Jacobian at the start pose, linear rows in m);
//!   PEB, waves and TDPA's Cartesian PI (4.3), whose integral is the position error
//!   x_sd − x_s, K_x = diag(K_i). Servo and surface in series give the slave-side
//!   stiffness K_s = K_e (K_x + K_e)⁻¹ K_x (the force for a commanded displacement);
//! - **the wave line** (waves only): from (4.4) and (4.5), for slow signals, the
//!   slave's command lags the master's position by the force integrated over the
//!   line's round trip, x_sd = m x_m − C F with C = diag(T_eff,i / b_i) and
//!   T_eff = (T_→ + T_←)/2, each direction's DC group delay: the link's whole ticks
//!   (d forward, d + 1 back, the sampled loop's latency), the outgoing-wave
//!   low-passes' 1/ω_c (master's on the way forward, slave's on the way back; a
//!   first-order Tustin low-pass delays DC by exactly 1/ω_c) and the channel's own
//!   latency (CSM: the FIFO's target fill; wave integral: τ_f). Derivation: with
//!   F_md(t) = F_s(t − T) + b (ẋ_m(t) − ẋ_sd(t − T)) the final value of
//!   x_sd − x_m is −(T_→ + T_←) F / (2b).
//!
//! The felt stiffness along the normal n is then
//!
//! ```text
//! K_felt = m · [ K_s (I + C K_s)⁻¹ ]_nn        (C = 0 without waves)
//! ```
//!
//! with m the motion scaling; in one DOF, 1/K_felt = 1/m (1/k + 1/K_i + T_eff/b).
//!
//! **The master's velocity estimator adds nothing at DC.** The line's offset
//! comes from the master's velocity only through its integral: with ẋ_m replaced by
//! any estimate v̂, the same final-value argument gives x_sd(t) + x_sd(t − 2T) =
//! 2 X̂(t − T) − (1/b) ∫ F_s over the round trip, X̂ = Σ T·v̂. The filtered
//! derivative s/(τ_c s + 1) has DC gain 1, so X̂ is the reading. The
//! [`VelocityObserver`](teleop_core::filter::VelocityObserver) (triple pole at
//! ω_o = 2π·`master_observer_hz`, known input the motor's own force) outputs
//! v̂ + (p̂ − X̂ − T v̂)/τ_s, so X̂ follows p̂ with the first-order lag
//! τ_s = `master_observer_settle_s`, and in a hold (F constant, so the model's
//! ẇ = 0 is exact) its error e(k+1) = (I − LC)Φ e(k) decays to p̂ = y: neither ω_o
//! nor τ_s leaves a DC lag, T_eff keeps no observer term. What the observer does
//! change is the hold's dither. Its dead band leaves p̂ anywhere within ±q/2 of the
//! reading y (q one count) and, unlike the filtered derivative, it no longer
//! chatters across the count (issue 11 §3), so a hold's mean position is the count
//! itself, not a dithered average: each hold's x_m (recorded from the encoders)
//! and x_sd carry an error of up to half a count that the fit does not average
//! out. Measured on `staircase-wave-50ms-fs0.25` (b = 100 N·s/m, model
//! T_eff/b = 1.0050·10⁻³ m/N): the line's compliance 1.1047·10⁻³ with the
//! observer (+10 ms of lag), 1.0270·10⁻³ filtered (+2.2 ms), 1.0004·10⁻³ with the
//! observer's dead band shrunk a hundredfold (−0.5 ms); the observer's ω_o at
//! 2.5 / 5 / 10 Hz gives −11 / +10 / +6 ms and τ_s at 0.15 / 0.3 / 0.6 s +12 /
//! +10 / +7 ms: a scatter that changes sign with the parameters, not a lag. So
//! where the observer runs ([`StiffnessModel::master_observer`]) the model asks
//! for more travel before it claims 5 % ([`MIN_TRAVEL_OBSERVER_M`]).
//!
//! The force scaling s multiplies what the hand feels (s·K_felt) but not K_felt
//! itself: the wave loop's force F_s = F_md is in the slave's units, and the
//! handle's s·F_md never enters the line. It bounds where the model holds: s·F
//! must stay below the device's limit (table 5.1: 2.6 N along z), or the display
//! clips. The hand's impedance, the master's mass and damping and its velocity
//! filter τ_c change only how the hold is reached, not where it settles.
//!
//! Not modelled (so the model does not claim to hold there, [`Staircase::why_not`]):
//! a loop that oscillates, a display that reaches the device's force limit, a
//! travel too short for the master's 1000-CPR encoders (≈ 1.26 mm a count along z
//! at the handle, measured; the slave follows the encoders, so a hold's mean is
//! only as good as the chatter dithers it, and with the observer it is not
//! dithered at all), a wave matrix other than the diagonal
//! form, TDPA while its passivity controller bends the slave's command (drift
//! compensation pays it back only from surplus energy), and KFB on a surface with
//! friction: its servo couples the press into a tangential force, which KFB
//! displays and the hand, soft across its push, yields to sideways (the master
//! drifts 2.8 mm along x over the shipped staircase while the tool sticks), a
//! master-side tangential DOF the model leaves out. On a frictionless surface the
//! same staircase measures 666 N/m against the model's 678 (−1.8 %).
//!
//! # Measurement
//! The staircase's holds are the operator script's Hold segments that follow a
//! Press; over the last half of each hold the lab averages the displayed force
//! along the normal (÷ s) and the master's and slave's positions by forward
//! kinematics. The felt stiffness per hold level is the secant from the previous
//! level, −ΔF/Δx_m; the fit is the least-squares slope over all levels.

use crate::record::Row;
use crate::scenario::{ChannelKind, Scenario};
use nalgebra::{Matrix6, Vector6};
use serde::Serialize;
use teleop_core::kinematics::crs::Crs;
use teleop_core::scheme::SchemeConfig;
use teleop_core::scheme::supervisor::VelocityEstimator;
use teleop_core::sim::{EnvironmentConfig, Segment};

/// Travel of the master between the first and the last hold below which the
/// measurement cannot resolve the felt stiffness to 5 % (m): six counts of the
/// master's 1000-CPR encoders at the handle (1.26 mm each along z near home). A
/// hold's mean position is only as fine as the loop's chatter dithers the count;
/// on the shipped staircases the fits over 4–5 mm of travel scattered by up to
/// 6 % about the model, those over 8 mm and more by at most 3.3 %.
pub const MIN_TRAVEL_M: f64 = 7.5e-3;

/// The same travel where the master's velocity comes from the observer (m): ten
/// counts. Its holds are not dithered, so each hold's position and command sit
/// up to half a count (±0.63 mm along z) off the dithered mean; for four evenly
/// spaced holds an error of standard deviation q/√12 per hold scatters the
/// least-squares slope by 0.39·q/travel (3.9 % at ten counts). Measured on the
/// shipped wave staircases with the observer: 8.4–8.7 mm of travel −5.2 % to
/// −7.1 %, 14.0 mm +2.1 %, 17.1 mm −0.1 %.
pub const MIN_TRAVEL_OBSERVER_M: f64 = 12.6e-3;

/// Share of a hold's rows at the master's force limit above which the display is
/// counted as clipped (the mean would be biased low).
pub const MAX_CLIPPED_SHARE: f64 = 0.01;

/// The quasi-static model of one run's felt stiffness, from its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StiffnessModel {
    /// The felt stiffness along the normal, K_felt (N/m).
    pub n_per_m: f64,
    /// The environment's normal stiffness k (N/m).
    pub environment_n_per_m: f64,
    /// The slave servo's stiffness along the normal, [K_x]_nn (N/m).
    pub servo_n_per_m: f64,
    /// The slave side, servo and surface in series, [K_s]_nn (N/m).
    pub slave_side_n_per_m: f64,
    /// The wave line's effective lag T_eff along the normal (s); 0 without waves.
    pub line_lag_s: f64,
    /// The wave line's compliance T_eff/b along the normal (m/N); 0 without waves.
    pub line_compliance_m_per_n: f64,
    /// Motion scaling m.
    pub motion_scale: f64,
    /// The tool slides on the surface as it is pressed (the stuck tangential force
    /// would exceed μ F_n), see [`slave_side`].
    pub sliding: bool,
    /// The surface's friction coefficient μ.
    pub friction: f64,
    /// The servo's coupling of the tangent into the normal: |[K_x]_tn| / [K_x]_nn
    /// (0 for the diagonal PI; KFB's J⁻ᵀ K_p J⁻¹ at the start pose: 0.11).
    pub servo_coupling: f64,
    /// The master's velocity comes from the observer
    /// (`supervisor.master_velocity`: `observer`, or `auto` on the wave schemes),
    /// whose holds are not dithered (module docs); it adds no DC lag.
    pub master_observer: bool,
    /// The master's travel over the holds the model needs to claim 5 % (m):
    /// [`MIN_TRAVEL_M`], or [`MIN_TRAVEL_OBSERVER_M`] with the observer.
    pub min_travel_m: f64,
}

fn diag_si(v: &[f64; 6]) -> Vector6<f64> {
    // Linear rows per cm → per m (N/cm → N/m, N·s/cm → N·s/m).
    Vector6::from_fn(|i, _| if i < 3 { v[i] * 100.0 } else { v[i] })
}

fn lag(cutoff: f64) -> f64 {
    if cutoff > 0.0 { 1.0 / cutoff } else { 0.0 }
}

/// One direction's latency added by the channel (s): the CSM FIFO's target fill,
/// the wave integral's smoothing τ_f.
fn channel_lag(s: &Scenario) -> f64 {
    match s.channel.kind {
        ChannelKind::Csm => {
            let c = s.channel.csm.unwrap_or_default();
            if matches!(c.mode, teleop_net::csm::CsmMode::Fifo) {
                0.0
            } else {
                (c.target * c.buffer_len as f64).round() * s.period()
            }
        }
        ChannelKind::WaveIntegral => s.channel.wave_integral.unwrap_or_default().tau_f,
        _ => 0.0,
    }
}

/// The model for a scenario, or why there is none (a scheme or environment it does
/// not cover, a link without a constant delay).
pub fn model(s: &Scenario) -> Result<StiffnessModel, String> {
    let EnvironmentConfig::StiffSurface(env) = &s.environment else {
        return Err("the environment is not a plane spring (stiff surface)".into());
    };
    let n = Vector6::from_fn(|i, _| if i < 3 { env.normal[i] } else { 0.0 });
    if (n.norm() - n[2].abs()).abs() > 1e-12 {
        return Err("the surface's normal is not along z".into());
    }
    if s.link.profile.is_some() || s.link.emulator.is_some() {
        return Err("the link has no constant delay".into());
    }
    let k_e = Matrix6::from_diagonal(&Vector6::new(
        env.stick_stiffness_n_per_m,
        env.stick_stiffness_n_per_m,
        env.stiffness_n_per_m,
        0.0,
        0.0,
        0.0,
    ));
    let dt = s.period();
    let d = s.delay_ticks() as f64 * dt;
    // Round trip's mean whole-tick latency: d forward, d + 1 back.
    let link = d + 0.5 * dt;
    let chan = channel_lag(s);
    let line = |b: &[f64; 6], mc: &[f64; 6], sc: &[f64; 6]| -> (Vector6<f64>, Vector6<f64>) {
        let b = diag_si(b);
        let t = Vector6::from_fn(|i, _| link + chan + 0.5 * (lag(mc[i]) + lag(sc[i])));
        (t, t.component_div(&b))
    };
    let (k_x, t_eff, c) = match &s.scheme {
        SchemeConfig::Kfb(k) => {
            let q0 = s
                .devices
                .arm
                .q0
                .unwrap_or_else(crate::pieces::default_arm_q0);
            let j = Crs::default().jacobian(&q0);
            let w = Matrix6::from_diagonal(&Vector6::new(0.01, 0.01, 0.01, 1.0, 1.0, 1.0));
            let j_inv = (w * j)
                .try_inverse()
                .ok_or("the arm is singular at its start pose")?;
            let kp = Matrix6::from_diagonal(&Vector6::from_column_slice(&k.kp));
            (
                j_inv.transpose() * kp * j_inv,
                Vector6::zeros(),
                Vector6::zeros(),
            )
        }
        SchemeConfig::Peb(p) => (
            Matrix6::from_diagonal(&diag_si(&p.ki)),
            Vector6::zeros(),
            Vector6::zeros(),
        ),
        SchemeConfig::Tdpa(p) => (
            Matrix6::from_diagonal(&diag_si(&p.ki)),
            Vector6::zeros(),
            Vector6::zeros(),
        ),
        SchemeConfig::Wave(w) => {
            let (t, c) = line(&w.b, &w.master_cutoff, &w.slave_cutoff);
            (Matrix6::from_diagonal(&diag_si(&w.ki)), t, c)
        }
        SchemeConfig::WaveMatrix(w) => {
            let a = Matrix6::from_fn(|i, j| w.a[i][j]);
            let off = (a - Matrix6::from_diagonal(&a.diagonal())).norm();
            let s_norm = Matrix6::from_fn(|i, j| w.s[i][j]).norm();
            let q_off = (Matrix6::from_fn(|i, j| w.q[i][j]) - Matrix6::identity()).norm();
            if off > 0.0 || s_norm > 0.0 || q_off > 0.0 {
                return Err(
                    "the wave matrix is not the diagonal form (A diagonal, S = 0, Q = I)".into(),
                );
            }
            // A = diag(1/√(2b)) ⇒ b = 1/(2a²).
            let b: [f64; 6] = std::array::from_fn(|i| 1.0 / (2.0 * a[(i, i)] * a[(i, i)]));
            let (t, c) = line(&b, &w.master_cutoff, &w.slave_cutoff);
            (Matrix6::from_diagonal(&diag_si(&w.ki)), t, c)
        }
    };
    let master_observer = match s.supervisor.master_velocity {
        VelocityEstimator::Observer => true,
        VelocityEstimator::Filtered => false,
        // The wave masters feed b·v̂ back into their own force. With
        // `observer-damping` their wave carries the rate of the observer's p̂,
        // which sums to p̂ (no DC lag either) and, dead-banded, does not dither
        // the hold: the same model.
        VelocityEstimator::Auto | VelocityEstimator::ObserverDamping => {
            matches!(
                s.scheme,
                SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_)
            )
        }
    };
    let m = s.supervisor.motion_scale;
    let (k_s, sliding) = slave_side(&k_x, &k_e, env.friction)?;
    let chain = Matrix6::identity() + Matrix6::from_diagonal(&c) * k_s;
    let k_felt = k_s * chain.try_inverse().ok_or("the line leaves a free DOF")?;
    Ok(StiffnessModel {
        n_per_m: m * k_felt[(2, 2)],
        environment_n_per_m: env.stiffness_n_per_m,
        servo_n_per_m: k_x[(2, 2)],
        slave_side_n_per_m: k_s[(2, 2)],
        line_lag_s: t_eff[2],
        line_compliance_m_per_n: c[2],
        motion_scale: m,
        sliding,
        friction: env.friction,
        servo_coupling: (k_x[(0, 2)].powi(2) + k_x[(1, 2)].powi(2)).sqrt() / k_x[(2, 2)],
        master_observer,
        min_travel_m: if master_observer {
            MIN_TRAVEL_OBSERVER_M
        } else {
            MIN_TRAVEL_M
        },
    })
}

/// The slave side's stiffness matrix K_s (force on the surface per commanded
/// displacement, SI) for the servo `k_x` against the surface `k_e` (normal along
/// z, tangential stick stiffness on x and y) with Coulomb friction `mu`.
///
/// Sticking, K_s = K_e (K_x + K_e)⁻¹ K_x. A servo whose stiffness couples the
/// normal with the tangent (KFB's J⁻ᵀ K_p J⁻¹) pushes the tool sideways as it
/// presses; where that stuck tangential force exceeds μ times the normal force the
/// tool slides instead, and the surface's force is W = F_n (n + μ t̂) with t̂ the
/// stuck force's tangential direction. Then x_s = x_d + K_x⁻¹ W and
/// F_n = k (δ − (K_x⁻¹ W)_z), so the normal row of K_s is
/// 1 / (1/k + nᵀ K_x⁻¹ (n + μ t̂)) (the other rows are not needed).
pub fn slave_side(
    k_x: &Matrix6<f64>,
    k_e: &Matrix6<f64>,
    mu: f64,
) -> Result<(Matrix6<f64>, bool), String> {
    let sum = k_x + k_e;
    let stuck = k_e
        * sum
            .try_inverse()
            .ok_or("servo and surface leave a free DOF")?
        * k_x;
    let col = stuck.column(2);
    let (fn_, ft) = (col[2], (col[0] * col[0] + col[1] * col[1]).sqrt());
    if fn_ <= 0.0 || ft <= mu * fn_ {
        return Ok((stuck, false));
    }
    let c = k_x.try_inverse().ok_or("the servo leaves a free DOF")?;
    let w = Vector6::new(mu * col[0] / ft, mu * col[1] / ft, 1.0, 0.0, 0.0, 0.0);
    let k = k_e[(2, 2)];
    let kn = 1.0 / (1.0 / k + (c * w)[2]);
    let mut sliding = stuck;
    sliding.set_column(2, &(w * kn));
    Ok((sliding, true))
}

/// One hold of the staircase: the averages over its last half.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoldLevel {
    /// Start of the averaging window (s).
    pub from_s: f64,
    /// End of the averaging window (s).
    pub to_s: f64,
    /// The press's push limit (N at the handle).
    pub push_limit_n: f64,
    /// Mean displayed force along the normal ÷ force scale (N, slave units).
    pub force_n: f64,
    /// Mean master position along the normal by FK, mapped into the slave's
    /// workspace as the rows record it (anchor + m·x_m; cm).
    pub master_cm: f64,
    /// Mean slave position along the normal by FK (cm).
    pub slave_cm: f64,
    /// Mean of the slave's command along the normal (cm): the slave's position plus
    /// the controller's own error (PI schemes: x_sd = x_s + ∫(ẋ_sd − ẋ_s); KFB: the
    /// target pose).
    pub command_cm: f64,
    /// Secant −ΔF/Δx_m from the previous hold (N/m); `None` on the first.
    pub secant_n_per_m: Option<f64>,
    /// (secant − model)/model.
    pub secant_error: Option<f64>,
}

/// The felt stiffness measured from a staircase's holds beside the model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Staircase {
    /// The holds, in order.
    pub levels: Vec<HoldLevel>,
    /// Least-squares slope of F against x_m over the holds (N/m).
    pub fit_n_per_m: f64,
    /// The model.
    pub model: StiffnessModel,
    /// (fit − model)/model.
    pub fit_error: f64,
    /// The master's travel from the first to the last hold (mm, as recorded: × m).
    pub travel_mm: f64,
    /// The springs in series, each measured from the holds.
    pub measured_springs: Springs,
    /// Whether the model claims to hold for this run (none of [`Staircase::why_not`]).
    pub model_claims_to_hold: bool,
    /// Why the model does not claim to hold, when it does not.
    pub why_not: Vec<String>,
}

/// The chain's pieces measured from the holds (least-squares slopes over the
/// levels), to set beside the model's [`StiffnessModel`] fields.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Springs {
    /// The surface: −dF/dx_s (N/m), beside [`StiffnessModel::environment_n_per_m`].
    pub environment_n_per_m: f64,
    /// Servo and surface: −dF/dx_cmd (N/m), beside
    /// [`StiffnessModel::slave_side_n_per_m`].
    pub slave_side_n_per_m: f64,
    /// The line: d(x_cmd − m·x_m)/dF (m/N), beside
    /// [`StiffnessModel::line_compliance_m_per_n`].
    pub line_compliance_m_per_n: f64,
}

/// Least-squares slope dy/dx; 0 when x does not vary.
fn slope(pts: impl Iterator<Item = (f64, f64)> + Clone) -> f64 {
    let n = pts.clone().count() as f64;
    let mx = pts.clone().map(|p| p.0).sum::<f64>() / n;
    let my = pts.clone().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.clone().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx > 0.0 { sxy / sxx } else { 0.0 }
}

/// The averaging windows (from, to, push limit) of the holds that follow a press
/// in the scenario's operator script (times from the start of the run).
pub fn hold_windows(s: &Scenario) -> Vec<(f64, f64, f64)> {
    let script = s.operator.script();
    let mut t = 0.0;
    let mut out = Vec::new();
    let mut limit = None;
    for seg in &script.segments {
        let d = seg.duration_s();
        match seg {
            Segment::Press { max_force_n, .. } => limit = Some(*max_force_n),
            Segment::Hold { .. } => {
                if let Some(l) = limit.take() {
                    out.push((t + 0.5 * d, t + d, l));
                }
            }
            _ => limit = None,
        }
        t += d;
    }
    out
}

/// Measures the staircase of a run (at least three press-and-hold levels) and sets
/// it beside the model; `oscillating` is the run's verdict. `None` without such a
/// staircase or without a model.
pub fn staircase(s: &Scenario, rows: &[Row], oscillating: bool) -> Option<Staircase> {
    let windows = hold_windows(s);
    if windows.len() < 3 {
        return None;
    }
    let model = model(s).ok()?;
    let fs = s.supervisor.force_scale;
    let axis = 2;
    let force_limit_n =
        s.supervisor.master_force_max[axis].min(s.devices.master.params.force_limit_n[axis]);
    let mut why_not = Vec::new();
    let mut levels: Vec<HoldLevel> = Vec::with_capacity(windows.len());
    let m = model.motion_scale;
    let mut clipped = 0.0f64;
    let mut lost = false;
    for &(a, b, l) in &windows {
        let w: Vec<&Row> = rows
            .iter()
            .filter(|r| r.t >= a && r.t < b && r.following)
            .collect();
        if w.is_empty() {
            return None;
        }
        let n = w.len() as f64;
        let mean = |f: &dyn Fn(&Row) -> f64| w.iter().map(|r| f(r)).sum::<f64>() / n;
        let at_limit = w
            .iter()
            .filter(|r| r.f_display[axis].abs() >= 0.99 * force_limit_n)
            .count();
        clipped = clipped.max(at_limit as f64 / n);
        lost |= w.iter().any(|r| !r.contact);
        let force_n = mean(&|r| r.f_display[axis]) / fs;
        let master_cm = mean(&|r| r.master[axis]);
        let slave_cm = mean(&|r| r.slave[axis]);
        let command_cm = mean(&|r| r.slave[axis] + r.err_ctrl[axis]);
        // Rows hold m·x_m: per metre of the master's own travel, × m.
        let secant = levels
            .last()
            .map(|p| -m * (force_n - p.force_n) / ((master_cm - p.master_cm) * 0.01));
        levels.push(HoldLevel {
            from_s: a,
            to_s: b,
            push_limit_n: l,
            force_n,
            master_cm,
            slave_cm,
            command_cm,
            secant_n_per_m: secant,
            secant_error: secant.map(|k| (k - model.n_per_m) / model.n_per_m),
        });
    }
    let fit = -m * slope(levels.iter().map(|h| (h.master_cm * 0.01, h.force_n)));
    let measured_springs = Springs {
        environment_n_per_m: -slope(levels.iter().map(|h| (h.slave_cm * 0.01, h.force_n))),
        slave_side_n_per_m: -slope(levels.iter().map(|h| (h.command_cm * 0.01, h.force_n))),
        line_compliance_m_per_n: slope(
            levels
                .iter()
                .map(|h| (h.force_n, (h.command_cm - h.master_cm) * 0.01)),
        ),
    };
    let travel_mm = (levels[levels.len() - 1].master_cm - levels[0].master_cm).abs() * 10.0;
    match s.scheme {
        SchemeConfig::Tdpa(_) => why_not.push(
            "TDPA: the model is PEB's, which holds only while the passivity controller is idle; \
             the lab does not record when it bends the slave's command"
                .to_string(),
        ),
        SchemeConfig::Kfb(_) if model.friction > 0.0 && model.servo_coupling > 1e-6 => why_not
            .push(
                "KFB on a surface with friction: J⁻ᵀK_pJ⁻¹ couples the press into a tangential \
                 force, KFB displays it, and the hand's saturated spring, soft across its push \
                 (push limit / deflection, tens of N/m), lets the master drift sideways until \
                 it is balanced; the model holds the command purely normal"
                    .to_string(),
            ),
        _ => {}
    }
    if oscillating {
        why_not.push("the loop oscillates".to_string());
    }
    if clipped > MAX_CLIPPED_SHARE {
        why_not.push(format!(
            "the display sat at the master's {force_limit_n} N limit in {:.0} % of a hold",
            clipped * 100.0
        ));
    }
    if lost {
        why_not.push("the tool left the surface in a hold".to_string());
    }
    if travel_mm < model.min_travel_m * 1e3 {
        why_not.push(if model.master_observer {
            format!(
                "the master travelled {travel_mm:.1} mm over the holds, under the {} mm the 1000-CPR \
                 encoders resolve to 5 % without the chatter's dither (the velocity observer's \
                 dead band leaves each hold up to half a count off)",
                model.min_travel_m * 1e3
            )
        } else {
            format!(
                "the master travelled {travel_mm:.1} mm over the holds, under the {} mm the 1000-CPR encoders resolve to 5 %",
                model.min_travel_m * 1e3
            )
        });
    }
    Some(Staircase {
        fit_error: (fit - model.n_per_m) / model.n_per_m,
        fit_n_per_m: fit,
        model,
        travel_mm,
        measured_springs,
        model_claims_to_hold: why_not.is_empty(),
        why_not,
        levels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::LoadedScenario;
    use std::path::Path;
    use teleop_core::filter::LowPass;

    fn shipped(name: &str) -> Scenario {
        let (file, text) = crate::shipped::CHAPTER5
            .iter()
            .find(|(f, _)| f.ends_with(&format!("/{name}.toml")))
            .expect("shipped");
        LoadedScenario::from_source(Path::new(file), text.to_string())
            .expect("valid")
            .scenario
    }

    #[test]
    fn wave_model_is_the_one_dof_chain_with_the_filters_lag() {
        let s = shipped("staircase-wave-50ms-fs0.25");
        let m = model(&s).unwrap();
        // 50 ms each way, one tick more on the way back, 1/20 s per low-pass.
        let t_eff = 0.05 + 0.0005 + 0.5 * (1.0 / 20.0 + 1.0 / 20.0);
        let k = 1.0 / (1.0 / 3e4 + 1.0 / 3000.0 + t_eff / 100.0);
        assert!((m.line_lag_s - t_eff).abs() < 1e-12, "{m:?}");
        assert!(rel_diff(m.n_per_m, k) < 1e-9, "{} vs {k}", m.n_per_m);
        assert!(!m.sliding);
    }

    fn rel_diff(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn motion_scaling_multiplies_the_felt_stiffness_and_force_scaling_does_not() {
        let (file, text) = crate::shipped::CHAPTER5
            .iter()
            .find(|(f, _)| f.ends_with("/staircase-wave-50ms-fs0.25.toml"))
            .expect("shipped");
        let base = model(&shipped("staircase-wave-50ms-fs0.25")).unwrap();
        let with = |extra: &str| {
            let t = text.replace(
                "force_scale = 0.25\n",
                &format!("force_scale = 0.25\n{extra}"),
            );
            model(
                &LoadedScenario::from_source(Path::new(file), t)
                    .unwrap()
                    .scenario,
            )
            .unwrap()
        };
        assert!(rel_diff(with("motion_scale = 2.0\n").n_per_m, 2.0 * base.n_per_m) < 1e-12);
        let unscaled = model(&shipped("staircase-wave-50ms-fs1")).unwrap();
        assert_eq!(unscaled.n_per_m, base.n_per_m);
    }

    #[test]
    fn the_master_velocity_estimator_sets_the_travel_asked_not_the_line() {
        let (file, text) = crate::shipped::CHAPTER5
            .iter()
            .find(|(f, _)| f.ends_with("/staircase-wave-50ms-fs0.25.toml"))
            .expect("shipped");
        let observer = model(&shipped("staircase-wave-50ms-fs0.25")).unwrap();
        let t = text.replace(
            "force_scale = 0.25\n",
            "force_scale = 0.25\nmaster_velocity = \"filtered\"\n",
        );
        let filtered = model(
            &LoadedScenario::from_source(Path::new(file), t)
                .unwrap()
                .scenario,
        )
        .unwrap();
        assert!(observer.master_observer && !filtered.master_observer);
        assert_eq!(observer.line_lag_s, filtered.line_lag_s);
        assert_eq!(observer.n_per_m, filtered.n_per_m);
        assert_eq!(observer.min_travel_m, MIN_TRAVEL_OBSERVER_M);
        assert_eq!(filtered.min_travel_m, MIN_TRAVEL_M);
        // `auto` keeps the filtered derivative where no velocity is fed back.
        assert!(
            !model(&shipped("staircase-peb-0ms-fs0.25"))
                .unwrap()
                .master_observer
        );
    }

    #[test]
    fn peb_model_is_servo_and_surface_in_series() {
        let m = model(&shipped("staircase-peb-0ms-fs0.25")).unwrap();
        assert!(rel_diff(m.n_per_m, 1.0 / (1.0 / 3e4 + 1.0 / 3000.0)) < 1e-9);
        assert_eq!(m.line_compliance_m_per_n, 0.0);
    }

    #[test]
    fn csm_adds_its_fifo_target_to_each_direction() {
        let m = model(&shipped("staircase-wave-csm-50ms-fs0.25")).unwrap();
        // Default FIFO 200 samples steered to half full: 100 ms each way.
        assert!((m.line_lag_s - (0.05 + 0.0005 + 0.05 + 0.1)).abs() < 1e-12);
    }

    #[test]
    fn a_first_order_low_pass_delays_a_ramp_by_one_over_its_cutoff() {
        let (w, dt) = (20.0, 1e-3);
        let mut f = LowPass::<1>::new(&[Some(w)], dt).unwrap();
        let mut y = [0.0];
        let n = 5000;
        for k in 0..=n {
            y = f.update(&[k as f64 * dt]);
        }
        let lag = n as f64 * dt - y[0];
        assert!((lag - 1.0 / w).abs() < 1e-6, "lag {lag} s");
    }

    #[test]
    fn a_servo_that_couples_the_tangent_slides_past_the_friction_cone() {
        // Diagonal servo: no tangential push, the tool sticks, the series spring.
        let ke = Matrix6::from_diagonal(&Vector6::new(1e4, 1e4, 3e4, 0.0, 0.0, 0.0));
        let kx = Matrix6::from_diagonal(&Vector6::new(3000.0, 3000.0, 3000.0, 50.0, 25.0, 25.0));
        let (ks, sliding) = slave_side(&kx, &ke, 0.3).unwrap();
        assert!(!sliding && rel_diff(ks[(2, 2)], 1.0 / (1.0 / 3e4 + 1.0 / 3000.0)) < 1e-9);
        // A strong x–z coupling: the stuck tangential force exceeds 0.3 F_n.
        let mut kc = kx;
        kc[(0, 2)] = 2000.0;
        kc[(2, 0)] = 2000.0;
        let (stuck, _) = slave_side(&kc, &ke, 10.0).unwrap();
        let ratio = stuck[(0, 2)].abs() / stuck[(2, 2)];
        assert!(ratio > 0.3, "{ratio}");
        let (ks, sliding) = slave_side(&kc, &ke, 0.3).unwrap();
        assert!(sliding);
        let c = kc.try_inverse().unwrap();
        let t = stuck[(0, 2)].signum();
        let want = 1.0 / (1.0 / 3e4 + c[(2, 2)] + 0.3 * t * c[(2, 0)]);
        assert!(
            rel_diff(ks[(2, 2)], want) < 1e-9,
            "{} vs {want}",
            ks[(2, 2)]
        );
        assert!(rel_diff(ks[(0, 2)].abs(), 0.3 * ks[(2, 2)]) < 1e-9);
    }

    #[test]
    fn holds_are_the_last_halves_of_holds_after_presses() {
        let w = hold_windows(&shipped("staircase-wave-50ms-fs0.25"));
        // Start-up glide and hold (2 s), then 1.5 s press + 3 s hold, 3 × (1 + 3) s.
        let want = [
            (5.0, 6.5, 0.5),
            (9.0, 10.5, 1.0),
            (13.0, 14.5, 1.5),
            (17.0, 18.5, 2.0),
        ];
        assert_eq!(w.len(), 4);
        for (g, e) in w.iter().zip(want) {
            assert!(
                (g.0 - e.0).abs() < 1e-9 && (g.1 - e.1).abs() < 1e-9 && g.2 == e.2,
                "{w:?}"
            );
        }
    }
}
