//! The frequency-response experiment (Lawrence's transparency): the displayed
//! impedance Z_d(jω) against the environment's Z_e(jω), measured and modelled.
//!
//! # Excitation
//! A scenario with `[frequency_response]` gets its operator script from that
//! section (no `preset`/`script` of its own): the start-up of the shipped presets
//! (button held 0–1.5 s, still until 2 s), then from t₀ = 2 s a multisine
//! ([`teleop_core::sim::Segment::Multisine`]) of lines fᵢ = nᵢ f₀ along the
//! analysed axis, played through the hand's spring–damper: a *position drive
//! through the operator's hand* (the set-point moves, the hand's impedance turns
//! it into force, the master moves as the displayed impedance lets it). Its
//! minimum-jerk fade-in lasts half a period; the first `settle_periods` periods
//! (≥ 1) are dropped and the next `periods` analysed. Every tick of the analysed
//! periods is recorded (not the decimated rows).
//!
//! # Estimator (H1 on exact multisine lines)
//! With N_p = rate/f₀ samples per period (a whole number, checked), for each line
//! nᵢ and each analysed period p the DFT bins X_p = Σₙ x[n] e^{−j2π nᵢ n/N_p} of the
//! force F and the velocity v are formed, and
//!
//! ```text
//! Z(jωᵢ) = −Σ_p F_p V_p* / Σ_p |V_p|²          (H1: cross- over auto-spectrum)
//! γ²(ωᵢ) = |Σ_p F_p V_p*|² / (Σ_p |F_p|² Σ_p |V_p|²)   (coherence over periods)
//! ```
//!
//! The lines fall exactly on DFT bins and the record holds whole periods, so there
//! is no leakage and no window; everything is deterministic. The minus sign makes a
//! passive load positive-real: the displayed force F_display is the motors' force
//! on the handle, which opposes the motion into a spring, so Z_d = −F_display/ẋ_m;
//! likewise Z_e = −F_env/ẋ_tool from the environment's force on the tool. Units:
//! forces N, velocities m/s (the true simulated velocities, not encoder estimates),
//! impedances N·s/m. γ² < 1 flags what is not periodic with the excitation
//! (transients, instability, noise); a deterministic nonlinearity (saturation,
//! friction, quantization) repeats every period and leaves γ² at 1, so the report
//! also gives the *distortion*: the power of F_display at the bins 1…max nᵢ that
//! are not excited, over the power at the excited ones (0 for a linear response).
//!
//! # Models (all linear, continuous-time forms of the discrete filters)
//! Each scheme's master side and channel form a two-port; [`line_model`] gives the
//! Z_d it makes of the impedance Z_p = F/ẋ at the slave side's channel port
//! ([`crate::pieces::TeleopRig::slave_port`]), with round trip τ = 2 T_d + T (the
//! sampled loop's one tick of return latency, see [`crate::pieces::TeleopRig`]),
//! force and motion scales s_f s_m outside every loop (the supervisor scales the
//! velocity going in and the force going out). The law renders an impedance Z_w
//! to the velocity estimate v̂ it is given, F_d = −Z_w v̂ (F_d the motors' force on
//! the handle, scales included):
//!
//! - **wave, wave_matrix** (a lossless two-port with delay T_d and impedance b,
//!   thesis 4.4/4.5): the slave port reflects ρ_p = (Z_p − b)/(Z_p + b); the
//!   master's outgoing wave passes the low-pass H_m, so the master's incoming wave
//!   is v_m = ρ u_m with ρ = ρ_p H_m e^{−jωτ}, and F_md = b ẋ + √(2b) v_m gives
//!   Z_w = s_f s_m b (1 + ρ)/(1 − ρ). Without filters and with Z_p the
//!   termination Z_t this is the textbook Z_d = b (Z_t + b tanh(jωT_d))/(b + Z_t
//!   tanh(jωT_d)) (τ = 2T_d; checked in the tests). wave_matrix: only for a
//!   diagonal A (b = 1/(2A²), S = 0, Q = I), else no model.
//! - **peb, tdpa**: force comes back, velocity goes forward:
//!   Z_w = s_f s_m e^{−jωτ} Z_p (tdpa: while its passivity controller is idle).
//! - **kfb**: the pose goes forward, the sensed force comes back, no velocity
//!   estimate enters; the slave is taken to follow the pose exactly:
//!   Z_d = s_f s_m e^{−jωτ} Z_p, Z_p = Z_e.
//!
//! # The master's velocity estimate
//! Linearized, the estimate is v̂ = H ẋ_m + K F_d (ẋ_m the handle's true
//! velocity), so F_d = −Z_w v̂ gives
//!
//! ```text
//! Z_d = −F_d/ẋ_m = H Z_w / (1 + K Z_w)
//! ```
//!
//! - `master_velocity = "filtered"` (and `auto` for PEB, TDPA, KFB): the filtered
//!   derivative of 4.3, H = H_v = 1/(1 + jωτ_c) (τ_c = `supervisor.master_tau_c`),
//!   K = 0: Z_d = H_v Z_w.
//! - `"observer"` (and `auto` for the wave schemes, [`master_uses_observer`]): the
//!   core's `VelocityObserver` (ṗ = v, v̇ = (F_d + w)/m, ẇ = 0; m =
//!   `master_mass_kg`, triple pole at ω_o = 2π `master_observer_hz`, payback τ_s
//!   = `master_observer_settle_s`). In continuous time its gains are
//!   (3ω_o, 3ω_o², ω_o³ m) and, with x = jω/ω_o, its position and velocity
//!   estimates are p̂ = P_y ẋ_m/(jω) + (1 − P_y) F_d/(m (jω)²) and
//!   v̂ = G_o ẋ_m + (1 − G_o) F_d/(jω m) — complementary filters: the motion the
//!   model predicts from the observer's own force passes exactly, what the hand,
//!   friction and the arm's mass cause passes through
//!
//!   ```text
//!   G_o = (1 + 3x)/(1 + x)³,   P_y = (1 + 3x + 3x²)/(1 + x)³.
//!   ```
//!
//!   The output pays the gap p̂ − ∫out back over τ_s, out = (jωτ_s v̂ + jω p̂)/
//!   (jωτ_s + 1), so H = (jωτ_s G_o + P_y)/(jωτ_s + 1) and K = (1 − H)/(jω m)
//!   ([`observer_response`]; the 1 kHz observer matches it within 0.9 % to 3 Hz,
//!   2.5 % at 8 Hz, a unit test). At 0.25 Hz |1 − H| is only 0.0033, but the
//!   force path divides it by jωm: on the wave line at 0 ms (Z_w ≈ 99∠−60°)
//!   K Z_w = 0.83∠88°, so Z_d = 75∠−98° where the filtered derivative
//!   (H_v = 0.999∠−2°) gives Z_w itself: measured on `freq-wave-0ms`
//!   73.0 N·s/m ∠−102°, and 91.5 ∠−56° with `master_velocity = "filtered"`.
//!
//! - `"observer-damping"` (wave schemes): the observer's velocity v̂_o (H, K
//!   above) in the handle's damping, the rate of its position estimate
//!   v̂_p = jω p̂ = P_y ẋ_m + (1 − P_y) F_d/(jω m) (H_p = P_y, K_p = (1 − P_y)/(jω m),
//!   [`observer_position_rate`]) in the wave. The wave master's force is
//!   F_d = −(b v̂_o + √(2b) v_m) and its wave u = √(2b) v̂_p + v_m; with the line's
//!   reflection v_m = ρ u (ρ as below), F_d = −(b v̂_o + (Z_w − b) v̂_p) (scales
//!   in b and Z_w), so
//!
//!   ```text
//!   Z_d = (b H + (Z_w − b) H_p) / (1 + b K + (Z_w − b) K_p),
//!   ```
//!
//!   which is H Z_w/(1 + K Z_w) when both estimates are one.
//!
//!   The observer takes the innovation beyond a dead band of ± half an encoder
//!   count (± 3.1 mrad per joint at 1000 CPR). That nonlinearity is left out of
//!   the model: the linear model's innovation at these lines is far inside the
//!   band (the reading's quantization error is larger), so with the band the
//!   observer corrects only when its prediction leaves the reading's cell and
//!   coasts on its model in between, as if its bandwidth were lower, and Z_d
//!   lags the linear model. Measured on the shipped wave runs the model holds
//!   within 20 % to 0.75 Hz (10–12 %) and misses by up to 24 % at 1–2 Hz; with the
//!   dead band removed (same encoder) it holds within 9 % to 3 Hz, and on an
//!   unquantized encoder within 2.5 % (tests).
//!
//! Two curves are drawn from it: the **analytic model** ([`model`]), terminated by
//! [`port_model`] — the slave's velocity PI of (4.3), C(jω) = K_pi + K_i/(jω), in
//! series with the arm and the environment on the tool, behind the slave's
//! outgoing-wave filter H_s for waves — and the **model on the measured port**,
//! terminated by the Z_p the run measured. The second isolates the two-port
//! (delay, b, filters, scaling) from the slave arm.
//!
//! # The slave arm (the analytic termination)
//! The PI's force F_s = C (ẋ_sd − ẋ) drives the tool, which the arm's inertia and
//! friction and the environment load: along the analysed axis a,
//! F_s = Z_a ẋ + Z_e ẋ, so the port the channel sees (F_s, ẋ_sd) is
//!
//! ```text
//! Z_t = C (Z_a + Z_e) / (C + Z_a + Z_e),     Z_a = jω m_a + B_v + B_c
//! ```
//!
//! ([`ArmTermination`], [`arm_termination`]), linearised at the operating pose q
//! (the arm moved by inverse kinematics to the spring's anchor) with the servo
//! holding the other five Cartesian directions, so the tool moving at ẋ along a
//! means joint rates q̇ = u ẋ, u = J(q)⁻¹ e_a (J the geometric Jacobian, linear rows
//! in metres). Then, from `core::sim::arm`'s model (M(q) q̈ + … = τ − b q̇ − F_c
//! tanh(q̇/v_s)):
//!
//! - **mass** m_a = uᵀ M(q) u (kinetic energy ½ m_a ẋ²; reflected rotor inertia
//!   included): 8.33 kg on the shipped runs' z axis (with the other directions
//!   free instead, 1/(J_a M⁻¹ J_aᵀ) = 7.39 kg, which fits the frictionless PEB run
//!   worse: 85 % against 37 % at 1.5–2 Hz);
//! - **viscous friction** exactly: B_v = Σ_j b_j u_j² (power b q̇² per joint),
//!   22.1 N·s/m;
//! - **Coulomb friction** by its equivalent gain for a Gaussian joint rate
//!   (Bussgang: the gain that best fits f(q̇) in the mean square is E[f′(q̇)]),
//!   g_j = (F_c,j/v_s) E[sech²(q̇/v_s)] at σ_j = |u_j| σ_v ([`coulomb_gain`]),
//!   σ_v the tool's RMS velocity over the analysed periods (measured: the
//!   multisine's ten Schroeder-phased lines add to a nearly Gaussian rate):
//!   B_c = Σ_j g_j u_j², 455–465 N·s/m on PEB and TDPA, 556–561 N·s/m on the
//!   wave runs. One gain for all lines: the equivalent gain of the sum of
//!   sines, not a describing function per line. The joint rates (σ_j of the
//!   order of v_s = 0.02 rad/s) sit on the tanh's knee: the relay's gain
//!   √(2/π) F_c/σ_j, the smoothing ignored, gave 864 N·s/m for PEB and errors to
//!   43 %.
//!
//! Measured (`cargo test --release -p teleop-lab --test frequency`,
//! `the_analytic_termination_with_the_arms_mass_and_friction_holds_on_the_shipped_runs`),
//! largest |Z_d − Z_model|/|Z_model|: PEB 0 ms 16 % on every line (was 6.4 without
//! the arm), TDPA 0 ms 31 %, the wave runs 10–16 % to 0.75 Hz and 19–26 % to 3 Hz
//! (the observer's dead band above 0.75 Hz, see above); the frictionless runs
//! 3.2 % (PEB) and 9.3 % (waves) at 0.25 Hz, but up to 37 % near the arm's
//! resonance with the 500 N/m spring (√(k/m_a)/2π = 1.2 Hz), where the lightly
//! damped minimum of |Z_t| is sensitive to m_a. Both claim to hold in the linear
//! regime (coherence near 1, the master's motors unsaturated) and at low
//! frequency, where the multisine's lines stand well above the master's 1000-CPR
//! velocity noise (to 3 Hz here: the tests hold the wave schemes' measured Z_d to
//! the model on the measured port within 20 % there with the filtered derivative
//! or the observer without its dead band, to 0.75 Hz with the dead band; the
//! figures are in the README).
//!
//! The transmitted-impedance error is Z_d/(s_f s_m Z_e) − 1, written as a gain in
//! dB and a phase in degrees: 0 dB and 0° for a transparent link (Lawrence 1993).
//!
//! # Output
//! `frequency.csv` and `frequency.json` (one row per line) and `frequency.svg`
//! (magnitude and phase against frequency: measured Z_d and Z_e, the model, the
//! ideal s_f s_m Z_e).

use crate::error::LabError;
use crate::output::summary::RunInfo;
use crate::pieces::TeleopRig;
use crate::runner::{Rig, TickOut};
use crate::scenario::Scenario;
use nalgebra::Complex;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::path::Path;
use teleop_core::scheme::SchemeConfig;
use teleop_core::scheme::supervisor::VelocityEstimator;
use teleop_core::sim::{EnvironmentConfig, OperatorScript, Segment};

type C64 = Complex<f64>;

/// When the multisine starts (s): after the shipped presets' 2 s start-up.
pub const START_S: f64 = 2.0;

/// `[frequency_response]`: the excitation and the analysis.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrequencySection {
    /// Analysed axis, 0 = x, 1 = y, 2 = z (translations only). Default 2.
    pub axis: usize,
    /// Set-point amplitude of each line (cm). Default 0.1.
    pub amplitude_cm: f64,
    /// Base frequency f₀ (Hz); rate_hz/f₀ must be whole. Default 0.25 (4 s period).
    pub base_frequency_hz: f64,
    /// Harmonic numbers of the lines. Default 1 2 3 4 6 8 12 16 24 32 (0.25–8 Hz).
    pub harmonics: Vec<u32>,
    /// Periods dropped before the analysis (the fade-in is half of the first). Default 1.
    pub settle_periods: u32,
    /// Periods analysed. Default 2.
    pub periods: u32,
}

impl Default for FrequencySection {
    fn default() -> Self {
        FrequencySection {
            axis: 2,
            amplitude_cm: 0.1,
            base_frequency_hz: 0.25,
            harmonics: vec![1, 2, 3, 4, 6, 8, 12, 16, 24, 32],
            settle_periods: 1,
            periods: 2,
        }
    }
}

impl FrequencySection {
    /// Period of the multisine (s).
    pub fn period_s(&self) -> f64 {
        1.0 / self.base_frequency_hz
    }

    /// Simulated time the experiment needs (s): start-up, settling, analysis.
    pub fn needed_duration_s(&self) -> f64 {
        START_S + f64::from(self.settle_periods + self.periods) * self.period_s()
    }

    /// The line frequencies (Hz).
    pub fn lines_hz(&self) -> Vec<f64> {
        self.harmonics
            .iter()
            .map(|&h| f64::from(h) * self.base_frequency_hz)
            .collect()
    }

    /// The operator's script: start-up, then the multisine to the end.
    pub fn script(&self) -> OperatorScript {
        let mut direction = [0.0; 3];
        direction[self.axis.min(2)] = 1.0;
        OperatorScript {
            segments: vec![
                Segment::Hold {
                    duration_s: START_S,
                },
                Segment::Multisine {
                    duration_s: f64::from(self.settle_periods + self.periods) * self.period_s(),
                    direction,
                    amplitude_cm: self.amplitude_cm,
                    base_frequency_hz: self.base_frequency_hz,
                    harmonics: self.harmonics.clone(),
                    ramp_s: 0.5 * self.period_s(),
                },
            ],
            button_held_s: vec![[0.0, 1.5]],
        }
    }

    /// Samples per period at `rate_hz`.
    pub fn samples_per_period(&self, rate_hz: f64) -> usize {
        (rate_hz / self.base_frequency_hz).round() as usize
    }

    /// First tick of the analysed periods.
    pub fn analysis_start_tick(&self, rate_hz: f64) -> usize {
        (START_S * rate_hz).round() as usize
            + self.settle_periods as usize * self.samples_per_period(rate_hz)
    }
}

/// Checks `[frequency_response]` against the rest of the scenario; the error names
/// the key.
pub fn validate(s: &Scenario) -> Result<(), (String, String)> {
    let Some(f) = &s.frequency_response else {
        return Ok(());
    };
    let key = |k: &str| format!("frequency_response.{k}");
    if f.axis > 2 {
        return Err((
            key("axis"),
            format!("axis must be 0, 1 or 2, got {}", f.axis),
        ));
    }
    if !(f.base_frequency_hz.is_finite() && f.base_frequency_hz > 0.0) {
        return Err((
            key("base_frequency_hz"),
            format!("base_frequency_hz must be > 0, got {}", f.base_frequency_hz),
        ));
    }
    let np = s.rate_hz / f.base_frequency_hz;
    if (np - np.round()).abs() > 1e-6 {
        return Err((
            key("base_frequency_hz"),
            format!(
                "rate_hz / base_frequency_hz = {np} must be a whole number of samples per period"
            ),
        ));
    }
    if f.settle_periods < 1 || f.periods < 1 {
        return Err((
            key("periods"),
            "settle_periods and periods must be ≥ 1".to_string(),
        ));
    }
    if let Some(h) = f
        .harmonics
        .iter()
        .find(|&&h| f64::from(h) * f.base_frequency_hz >= 0.5 * s.rate_hz)
    {
        return Err((
            key("harmonics"),
            format!("line {h} × f₀ is at or above the Nyquist frequency"),
        ));
    }
    if s.operator.preset.is_some() || s.operator.script.is_some() {
        return Err((
            "operator".to_string(),
            "[frequency_response] writes the operator's script: give no operator.preset or operator.script".to_string(),
        ));
    }
    if !matches!(
        s.environment,
        EnvironmentConfig::SpringDamper(_) | EnvironmentConfig::StiffSurface(_)
    ) {
        return Err((
            "environment.kind".to_string(),
            "[frequency_response] needs a known impedance: environment kind spring_damper or stiff_surface".to_string(),
        ));
    }
    let need = f.needed_duration_s();
    if s.duration_s + 1e-9 < need {
        return Err((
            "duration_s".to_string(),
            format!(
                "[frequency_response] needs duration_s ≥ {need} s, got {}",
                s.duration_s
            ),
        ));
    }
    f.script()
        .validate()
        .map_err(|e| (key("harmonics"), e.to_string()))
}

/// What the probe records at every tick (the true simulated velocities).
#[derive(Debug, Clone, Default)]
pub struct ProbeData {
    /// Force displayed at the master along the axis (N).
    pub f_display: Vec<f64>,
    /// Handle velocity along the axis (m/s).
    pub v_master: Vec<f64>,
    /// Force of the environment on the tool along the axis (N).
    pub f_env: Vec<f64>,
    /// Tool velocity along the axis (m/s).
    pub v_tool: Vec<f64>,
    /// Force at the slave side's channel port along the axis (N).
    pub f_port: Vec<f64>,
    /// Velocity at the slave side's channel port along the axis (m/s).
    pub v_port: Vec<f64>,
}

/// A [`Rig`] that records, for a `[frequency_response]` scenario, the displayed and
/// environment forces and the true handle and tool velocities at every tick
/// (capacity reserved up front: nothing allocates per tick); otherwise it only
/// passes the ticks through.
pub struct Probe<'a> {
    rig: &'a mut TeleopRig,
    axis: usize,
    data: Option<ProbeData>,
}

impl<'a> Probe<'a> {
    /// Wraps `rig` for scenario `s`.
    pub fn new(rig: &'a mut TeleopRig, s: &Scenario) -> Self {
        let data = s.frequency_response.as_ref().map(|_| {
            let n = s.ticks() as usize;
            ProbeData {
                f_display: Vec::with_capacity(n),
                v_master: Vec::with_capacity(n),
                f_env: Vec::with_capacity(n),
                v_tool: Vec::with_capacity(n),
                f_port: Vec::with_capacity(n),
                v_port: Vec::with_capacity(n),
            }
        });
        let axis = s.frequency_response.as_ref().map_or(2, |f| f.axis);
        Probe { rig, axis, data }
    }

    /// The recorded data (for a `[frequency_response]` scenario).
    pub fn finish(self) -> Option<ProbeData> {
        self.data
    }
}

impl Rig for Probe<'_> {
    fn step(&mut self, tick: u64, out: &mut TickOut) {
        let Some(d) = self.data.as_mut() else {
            self.rig.step(tick, out);
            return;
        };
        let (vm, vt) = self.rig.true_twists();
        self.rig.step(tick, out);
        {
            let a = self.axis;
            d.f_display.push(out.f_display[a]);
            d.v_master.push(vm[a] * 0.01);
            d.f_env.push(out.f_env[a]);
            d.v_tool.push(vt[a] * 0.01);
            let port = self.rig.slave_port();
            d.f_port.push(port.force[a]);
            d.v_port.push(port.velocity[a] * 0.01);
        }
    }
    fn fk_poses(&self) -> ([f64; 6], [f64; 6]) {
        self.rig.fk_poses()
    }
}

/// One line of an H1 estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineEstimate {
    /// −F/v at the line (N·s/m when F is N and v m/s).
    pub z: C64,
    /// Coherence γ² over the periods, in [0, 1].
    pub coherence: f64,
}

/// The H1 estimate of −F/v on exact multisine lines (see the module docs):
/// `force` and `velocity` start at the first analysed sample and hold at least
/// `periods` × `samples_per_period` samples.
pub fn estimate_lines(
    force: &[f64],
    velocity: &[f64],
    samples_per_period: usize,
    periods: usize,
    harmonics: &[u32],
) -> Vec<LineEstimate> {
    let np = samples_per_period;
    harmonics
        .iter()
        .map(|&h| {
            let (mut sfv, mut sff, mut svv) = (C64::new(0.0, 0.0), 0.0, 0.0);
            for p in 0..periods {
                let (mut fp, mut vp) = (C64::new(0.0, 0.0), C64::new(0.0, 0.0));
                for n in 0..np {
                    // Reduce h·n mod N_p first: the angle stays exact over long records.
                    let k = (u64::from(h) * n as u64) % np as u64;
                    let e = C64::from_polar(1.0, -TAU * k as f64 / np as f64);
                    fp += e * force[p * np + n];
                    vp += e * velocity[p * np + n];
                }
                sfv += fp * vp.conj();
                sff += fp.norm_sqr();
                svv += vp.norm_sqr();
            }
            let z = if svv > 0.0 {
                -sfv / svv
            } else {
                C64::new(f64::NAN, f64::NAN)
            };
            let coherence = if sff > 0.0 && svv > 0.0 {
                sfv.norm_sqr() / (sff * svv)
            } else {
                0.0
            };
            LineEstimate { z, coherence }
        })
        .collect()
}

/// Power of `x` at the DFT bins 1…max(`harmonics`) that are not excited, over the
/// power at the excited ones, summed over the periods: 0 for a linear response to
/// the multisine (nonlinear distortion lands on other bins).
pub fn distortion(x: &[f64], samples_per_period: usize, periods: usize, harmonics: &[u32]) -> f64 {
    let np = samples_per_period;
    let top = harmonics.iter().copied().max().unwrap_or(0);
    let (mut on, mut off) = (0.0, 0.0);
    for h in 1..=top {
        let mut power = 0.0;
        for p in 0..periods {
            let mut b = C64::new(0.0, 0.0);
            for n in 0..np {
                let k = (u64::from(h) * n as u64) % np as u64;
                b += C64::from_polar(1.0, -TAU * k as f64 / np as f64) * x[p * np + n];
            }
            power += b.norm_sqr();
        }
        if harmonics.contains(&h) {
            on += power;
        } else {
            off += power;
        }
    }
    if on > 0.0 { off / on } else { f64::NAN }
}

/// The environment's impedance c + k/(jω) (N·s/m) and its (k, c), where it is linear.
pub fn environment_kc(env: &EnvironmentConfig) -> Option<(f64, f64)> {
    match env {
        EnvironmentConfig::SpringDamper(c) => Some((c.stiffness_n_per_m, c.damping_ns_per_m)),
        EnvironmentConfig::StiffSurface(c) => Some((c.stiffness_n_per_m, c.damping_ns_per_m)),
        _ => None,
    }
}

fn spring_damper(k: f64, c: f64, w: f64) -> C64 {
    C64::new(c, -k / w)
}

fn first_order(tau: f64, w: f64) -> C64 {
    C64::new(1.0, 0.0) / C64::new(1.0, w * tau)
}

fn low_pass(cutoff: f64, w: f64) -> C64 {
    if cutoff > 0.0 {
        first_order(1.0 / cutoff, w)
    } else {
        C64::new(1.0, 0.0)
    }
}

/// The wave impedance b (N·s/m) of a wave scheme on `axis`; `None` for the other
/// schemes and for a wave matrix that is not diagonal (S = 0, Q = I, A diagonal).
fn wave_b(s: &Scenario, axis: usize) -> Option<f64> {
    match &s.scheme {
        SchemeConfig::Wave(p) => Some(p.b[axis] * 100.0),
        SchemeConfig::WaveMatrix(p) => {
            let diagonal = (0..6).all(|i| {
                (0..6).all(|j| {
                    (i == j || p.a[i][j] == 0.0)
                        && p.s[i][j] == 0.0
                        && p.q[i][j] == if i == j { 1.0 } else { 0.0 }
                })
            });
            (diagonal && p.a[axis][axis] != 0.0).then(|| 100.0 / (2.0 * p.a[axis][axis].powi(2)))
        }
        _ => None,
    }
}

fn wave_cutoffs(s: &Scenario, axis: usize) -> (f64, f64) {
    match &s.scheme {
        SchemeConfig::Wave(p) => (p.master_cutoff[axis], p.slave_cutoff[axis]),
        SchemeConfig::WaveMatrix(p) => (p.master_cutoff[axis], p.slave_cutoff[axis]),
        _ => (0.0, 0.0),
    }
}

/// The displayed impedance at ω (rad/s, N·s/m) the scheme's master side and the
/// channel make of the impedance `z_port` = F/ẋ at the slave side's channel port
/// ([`crate::pieces::TeleopRig::slave_port`]: (F_s, ẋ_sd) for PEB and TDPA, the
/// waves' (F, ẋ) for the wave schemes, (−F_env, ẋ_s) for KFB):
///
/// - waves: ρ_p = (Z_p − b)/(Z_p + b) (the slave's reflection, its filter
///   included), ρ = ρ_p H_m e^{−jωτ}, Z_w = s_f s_m b (1 + ρ)/(1 − ρ);
/// - PEB, TDPA: Z_w = s_f s_m e^{−jωτ} Z_p;
/// - KFB: Z_d = s_f s_m e^{−jωτ} Z_p (the slave taken to follow the pose exactly).
pub fn line_model(s: &Scenario, delay_s: f64, w: f64, z_port: C64) -> Option<C64> {
    let axis = s.frequency_response.as_ref().map_or(2, |f| f.axis);
    let scale = s.supervisor.force_scale * s.supervisor.motion_scale;
    let delay = C64::from_polar(1.0, -w * (2.0 * delay_s + s.period()));
    let one = C64::new(1.0, 0.0);
    // What the law makes of its velocity input: F_d = −Z_w v̂ (scales included).
    let z_w = scale
        * match &s.scheme {
            SchemeConfig::Kfb(_) => return Some(scale * delay * z_port),
            SchemeConfig::Peb(_) | SchemeConfig::Tdpa(_) => delay * z_port,
            SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_) => {
                let b = wave_b(s, axis)?;
                let rho =
                    (z_port - b) / (z_port + b) * low_pass(wave_cutoffs(s, axis).0, w) * delay;
                b * (one + rho) / (one - rho)
            }
        };
    let v = master_velocity(s, w);
    if observer_damping(s) {
        // The handle's damping b v̂ from the observer's velocity, the wave from
        // the rate of its position estimate (module docs):
        // F_d = −(s_f s_m b v̂_o + (Z_w − s_f s_m b) v̂_p).
        let b = scale * wave_b(s, axis)?;
        let p = observer_position_rate(
            TAU * s.supervisor.master_observer_hz,
            s.supervisor.master_mass_kg,
            w,
        );
        return Some((b * v.h + (z_w - b) * p.h) / (one + v.k * b + (z_w - b) * p.k));
    }
    Some(v.h * z_w / (one + v.k * z_w))
}

/// The scenario's wave master takes its damping b v̂ from the observer and its
/// wave from the filtered derivative (`master_velocity = "observer-damping"`).
pub fn observer_damping(s: &Scenario) -> bool {
    s.supervisor.master_velocity == VelocityEstimator::ObserverDamping
        && matches!(
            s.scheme,
            SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_)
        )
}

/// The master's velocity estimate v̂ at ω, linearized (module docs,
/// "The master's velocity estimate"): v̂ = H ẋ_m + K F_d, ẋ_m the handle's true
/// velocity, F_d the motors' force on the handle (N), K in m/s per N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MasterVelocity {
    /// Estimate over true velocity.
    pub h: C64,
    /// Estimate per unit of the master's own force (0 for the filtered derivative).
    pub k: C64,
}

/// Whether the scenario's master estimates its velocity with the observer: the
/// supervisor's rule (`master_velocity`; `auto` = the observer for the laws that
/// feed the velocity back, [`teleop_core::scheme::supervisor::MasterLaw::feeds_back_velocity`]:
/// the wave schemes).
pub fn master_uses_observer(s: &Scenario) -> bool {
    match s.supervisor.master_velocity {
        VelocityEstimator::Filtered => false,
        VelocityEstimator::Observer => true,
        VelocityEstimator::ObserverDamping => observer_damping(s),
        VelocityEstimator::Auto => matches!(
            s.scheme,
            SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_)
        ),
    }
}

/// The master's velocity estimate at ω (rad/s) along a translation: the filtered
/// derivative's H_v = 1/(1 + jωτ_c), K = 0; or the observer's complementary pair
/// H = (jωτ_s G_o + P_y)/(jωτ_s + 1), K = (1 − H)/(jω m) (module docs).
pub fn master_velocity(s: &Scenario, w: f64) -> MasterVelocity {
    let sup = &s.supervisor;
    if !master_uses_observer(s) {
        return MasterVelocity {
            h: first_order(sup.master_tau_c, w),
            k: C64::new(0.0, 0.0),
        };
    }
    observer_response(
        TAU * sup.master_observer_hz,
        sup.master_observer_settle_s,
        sup.master_mass_kg,
        w,
    )
}

/// The velocity observer's linear response at ω (rad/s) for bandwidth `omega_o`
/// (rad/s), payback `settle_s` (s) and model mass `mass_kg`, its dead band left
/// out (module docs).
pub fn observer_response(omega_o: f64, settle_s: f64, mass_kg: f64, w: f64) -> MasterVelocity {
    let one = C64::new(1.0, 0.0);
    let jw = C64::new(0.0, w);
    let x = jw / omega_o;
    let cube = (one + x).powi(3);
    let g_o = (one + 3.0 * x) / cube;
    let p_y = (one + 3.0 * x + 3.0 * x * x) / cube;
    let st = jw * settle_s;
    let h = (st * g_o + p_y) / (st + one);
    MasterVelocity {
        h,
        k: (one - h) / (jw * mass_kg),
    }
}

/// The rate of the velocity observer's position estimate, jω p̂, at ω (rad/s)
/// for bandwidth `omega_o` (rad/s) and model mass `mass_kg`, linearized: H = P_y,
/// K = (1 − P_y)/(jω m) (module docs).
pub fn observer_position_rate(omega_o: f64, mass_kg: f64, w: f64) -> MasterVelocity {
    let one = C64::new(1.0, 0.0);
    let jw = C64::new(0.0, w);
    let x = jw / omega_o;
    let p_y = (one + 3.0 * x + 3.0 * x * x) / (one + x).powi(3);
    MasterVelocity {
        h: p_y,
        k: (one - p_y) / (jw * mass_kg),
    }
}

/// The slave arm along the analysed axis, linearised at the operating pose (the
/// arm moved to the spring's anchor, [`crate::zwidth`]'s contact pose) with the
/// servo holding the other five Cartesian directions: u = J⁻¹ e_a (joint rates per
/// m/s of tool velocity along axis a, J the geometric Jacobian in metres) and
/// Z_a = jω m_a + B_v + B_c (module docs, "The slave arm").
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmTermination {
    /// Effective Cartesian mass m_a = uᵀ M(q) u (kg).
    pub mass_kg: f64,
    /// Viscous friction B_v = Σ b_j u_j² (N·s/m).
    pub viscous_ns_per_m: f64,
    /// Coulomb friction's equivalent viscous term B_c = Σ g_j u_j², g_j the
    /// Gaussian-input gain of F_c,j tanh(q̇/v_s) at the joint rate σ_j = |u_j| σ_v
    /// ([`coulomb_gain`]), σ_v the tool's measured RMS velocity (N·s/m).
    pub coulomb_ns_per_m: f64,
}

impl ArmTermination {
    /// Z_a(jω) = jω m_a + B_v + B_c (N·s/m).
    pub fn impedance(&self, w: f64) -> C64 {
        C64::new(
            self.viscous_ns_per_m + self.coulomb_ns_per_m,
            w * self.mass_kg,
        )
    }
}

/// The equivalent viscous gain (N·m·s/rad) of the joint friction F_c tanh(q̇/v_s)
/// for a zero-mean Gaussian joint rate of standard deviation σ (rad/s), by
/// Bussgang's theorem: E[q̇ f(q̇)]/σ² = E[f′(q̇)] = (F_c/v_s) E[sech²(q̇/v_s)]
/// (trapezoid, both scales resolved). It tends to F_c/v_s for σ ≪ v_s (the
/// smoothing's linear part) and to √(2/π) F_c/σ for σ ≫ v_s (a relay).
pub fn coulomb_gain(f_c: f64, v_s: f64, sigma: f64) -> f64 {
    if f_c == 0.0 {
        return 0.0;
    }
    if sigma.is_nan() || sigma <= 0.0 {
        return f_c / v_s;
    }
    // Over |q̇| ≤ R, R = min(8σ, 20 v_s) (beyond, the Gaussian or sech² is
    // below 10⁻¹⁴), in steps of min(σ, v_s)/50: both scales resolved.
    let r = (8.0 * sigma).min(20.0 * v_s);
    let h = sigma.min(v_s) / 50.0;
    let n = (2.0 * r / h).ceil() as usize;
    let h = 2.0 * r / n as f64;
    let mut acc = 0.0;
    for i in 0..=n {
        let x = -r + h * i as f64;
        let wgt = if i == 0 || i == n { 0.5 } else { 1.0 };
        let sech = 1.0 / (x / v_s).cosh();
        acc += wgt * (-0.5 * (x / sigma).powi(2)).exp() * sech * sech;
    }
    f_c / v_s * acc * h / (sigma * std::f64::consts::TAU.sqrt())
}

/// The arm's termination of scenario `s` along its analysed axis, Coulomb friction
/// linearised at the tool's RMS velocity `v_rms` (m/s); `None` off a frequency
/// scenario, at a singular pose or without motion.
pub fn arm_termination(s: &Scenario, v_rms: f64) -> Option<ArmTermination> {
    let axis = s.frequency_response.as_ref()?.axis;
    let arm = crate::zwidth::arm_at_contact(s).ok()?;
    let q = arm.q();
    let mut j = arm.kinematics().jacobian(&q);
    for r in 0..3 {
        for c in 0..6 {
            j[(r, c)] *= 0.01;
        }
    }
    let u = j.try_inverse()?.column(axis).into_owned();
    let m = arm.mass_matrix(&q);
    let p = arm.params();
    let viscous = (0..6).map(|i| p.viscous_nms_per_rad[i] * u[i] * u[i]).sum();
    if v_rms.is_nan() || v_rms <= 0.0 {
        return None;
    }
    let coulomb = (0..6)
        .map(|i| {
            u[i] * u[i]
                * coulomb_gain(
                    p.coulomb_nm[i],
                    p.coulomb_smoothing_rad_s,
                    u[i].abs() * v_rms,
                )
        })
        .sum();
    Some(ArmTermination {
        mass_kg: (u.transpose() * m * u)[(0, 0)],
        viscous_ns_per_m: viscous,
        coulomb_ns_per_m: coulomb,
    })
}

/// The analytic impedance at the slave side's channel port at ω (N·s/m): the
/// environment Z_e for KFB; for PEB and TDPA the servo C = K_pi + K_i/(jω) in
/// series with the arm and the environment in parallel on the tool,
/// Z_t = C (Z_a + Z_e)/(C + Z_a + Z_e) (Z_a = 0 without `arm`); for waves the port
/// of the slave's reflection Γ = (Z_t − b)/(Z_t + b) behind its filter,
/// b (1 + Γ H_s)/(1 − Γ H_s).
pub fn port_model(s: &Scenario, arm: Option<&ArmTermination>, w: f64) -> Option<C64> {
    let axis = s.frequency_response.as_ref().map_or(2, |f| f.axis);
    let (k, c) = environment_kc(&s.environment)?;
    let z_load = spring_damper(k, c, w) + arm.map_or(C64::new(0.0, 0.0), |a| a.impedance(w));
    let z_e = spring_damper(k, c, w);
    let servo = |ki: &[f64; 6], kpi: &[f64; 6]| {
        let cs = spring_damper(ki[axis] * 100.0, kpi[axis] * 100.0, w);
        cs * z_load / (cs + z_load)
    };
    let one = C64::new(1.0, 0.0);
    Some(match &s.scheme {
        SchemeConfig::Kfb(_) => z_e,
        SchemeConfig::Peb(p) => servo(&p.ki, &p.kpi),
        SchemeConfig::Tdpa(p) => servo(&p.ki, &p.kpi),
        SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_) => {
            let (ki, kpi) = match &s.scheme {
                SchemeConfig::Wave(p) => (p.ki, p.kpi),
                SchemeConfig::WaveMatrix(p) => (p.ki, p.kpi),
                _ => unreachable!(),
            };
            let b = wave_b(s, axis)?;
            let z_t = servo(&ki, &kpi);
            let g = (z_t - b) / (z_t + b) * low_pass(wave_cutoffs(s, axis).1, w);
            b * (one + g) / (one - g)
        }
    })
}

/// The fully analytic displayed impedance of the scenario's scheme at ω (rad/s),
/// N·s/m: [`line_model`] terminated by [`port_model`]; `None` where there is no model.
pub fn model(s: &Scenario, arm: Option<&ArmTermination>, delay_s: f64, w: f64) -> Option<C64> {
    line_model(s, delay_s, w, port_model(s, arm, w)?)
}

/// What the model of [`model`] is, for the JSON.
pub fn model_name(s: &Scenario) -> String {
    let (law, port) = match &s.scheme {
        SchemeConfig::Kfb(_) => {
            return "s_f s_m e^{-jωτ} Z_p; Z_p = Z_e (ideal position servo)".to_string();
        }
        SchemeConfig::Peb(_) | SchemeConfig::Tdpa(_) => (
            "Z_w = s_f s_m e^{-jωτ} Z_p",
            "Z_p = Z_t = C (Z_a + Z_e)/(C + Z_a + Z_e), C = K_pi + K_i/(jω), Z_a = jω m_a + B_v + B_c",
        ),
        SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_) => (
            "Z_w = s_f s_m b (1+ρ)/(1−ρ), ρ = ρ_p H_m e^{-jωτ}, ρ_p = (Z_p − b)/(Z_p + b)",
            "Z_p = b (1+Γ H_s)/(1−Γ H_s), Γ = (Z_t − b)/(Z_t + b), Z_t = C (Z_a + Z_e)/(C + Z_a + Z_e)",
        ),
    };
    let velocity = if observer_damping(s) {
        "Z_d = (b' H + (Z_w − b') H_p)/(1 + b' K + (Z_w − b') K_p), b' = s_f s_m b (the observer's velocity in the damping, its position's rate in the wave)"
    } else if master_uses_observer(s) {
        "Z_d = H Z_w/(1 + K Z_w), v̂ = H ẋ_m + K F_d (the master's velocity observer)"
    } else {
        "Z_d = H_v Z_w, H_v = 1/(1 + jωτ_c)"
    };
    format!("{velocity}; {law}; {port}")
}

/// One analysed line (polar forms: magnitudes N·s/m, phases degrees).
#[derive(Debug, Clone, Serialize)]
pub struct Line {
    /// Frequency (Hz).
    pub frequency_hz: f64,
    /// Measured displayed impedance −F_display/ẋ_m.
    pub z_display_mag: f64,
    /// Its phase.
    pub z_display_phase_deg: f64,
    /// Coherence of the Z_d estimate over the analysed periods.
    pub z_display_coherence: f64,
    /// The scheme's model, where there is one.
    pub model_mag: Option<f64>,
    /// Its phase.
    pub model_phase_deg: Option<f64>,
    /// |Z_d − Z_model| / |Z_model|.
    pub model_error: Option<f64>,
    /// Impedance measured at the slave side's channel port, Z_p = F/ẋ.
    pub z_port_mag: f64,
    /// Its phase.
    pub z_port_phase_deg: f64,
    /// The master side and channel's model terminated by the measured Z_p
    /// ([`line_model`]): what the two-port makes of what the slave presents.
    pub line_model_mag: Option<f64>,
    /// Its phase.
    pub line_model_phase_deg: Option<f64>,
    /// |Z_d − Z_line| / |Z_line|.
    pub line_model_error: Option<f64>,
    /// The environment's impedance c + k/(jω) (configured).
    pub z_env_mag: f64,
    /// Its phase.
    pub z_env_phase_deg: f64,
    /// The environment's impedance measured at the tool, −F_env/ẋ_tool.
    pub z_env_measured_mag: f64,
    /// Its phase.
    pub z_env_measured_phase_deg: f64,
    /// Transmitted-impedance error 20 log₁₀|Z_d/(s_f s_m Z_e)| (dB).
    pub transmission_error_db: f64,
    /// Its phase, ∠Z_d − ∠Z_e (degrees, wrapped to (−180, 180]).
    pub transmission_error_deg: f64,
}

/// `frequency.json`.
#[derive(Debug, Clone, Serialize)]
pub struct FrequencyReport {
    /// Scenario.
    pub scenario: String,
    /// Scheme.
    pub scheme: String,
    /// Nominal one-way delay (s).
    pub delay_s: f64,
    /// Axis (0 = x, 1 = y, 2 = z).
    pub axis: usize,
    /// Environment stiffness (N/m) and damping (N·s/m).
    pub environment_k_n_per_m: f64,
    /// Environment damping (N·s/m).
    pub environment_c_ns_per_m: f64,
    /// s_f s_m.
    pub scale: f64,
    /// The model's form.
    pub model: String,
    /// The slave arm's linearised termination in the analytic model ([`arm_termination`]).
    pub arm: Option<ArmTermination>,
    /// Largest model error over the lines.
    pub max_model_error: Option<f64>,
    /// Largest line-model error over the lines.
    pub max_line_model_error: Option<f64>,
    /// Smallest coherence of Z_d over the lines.
    pub min_coherence: f64,
    /// Distortion of the displayed force ([`distortion`]).
    pub distortion_force: f64,
    /// The lines.
    pub lines: Vec<Line>,
    /// The model on a fine log grid between the lines (Hz, Z), for the plot.
    #[serde(skip)]
    pub model_curve: Vec<(f64, C64)>,
}

fn deg(z: C64) -> f64 {
    z.arg().to_degrees()
}

fn wrap_deg(d: f64) -> f64 {
    let mut d = d % 360.0;
    if d > 180.0 {
        d -= 360.0;
    }
    if d <= -180.0 {
        d += 360.0;
    }
    d
}

/// Estimates and models every line of a `[frequency_response]` run.
pub fn analyse(s: &Scenario, info: &RunInfo, data: &ProbeData) -> Option<FrequencyReport> {
    let f = s.frequency_response.as_ref()?;
    let (k, c) = environment_kc(&s.environment)?;
    let np = f.samples_per_period(s.rate_hz);
    let periods = f.periods as usize;
    let start = f.analysis_start_tick(s.rate_hz);
    let end = start + periods * np;
    if data.f_display.len() < end {
        return None;
    }
    let zd = estimate_lines(
        &data.f_display[start..end],
        &data.v_master[start..end],
        np,
        periods,
        &f.harmonics,
    );
    let ze_meas = estimate_lines(
        &data.f_env[start..end],
        &data.v_tool[start..end],
        np,
        periods,
        &f.harmonics,
    );
    let zp = estimate_lines(
        &data.f_port[start..end],
        &data.v_port[start..end],
        np,
        periods,
        &f.harmonics,
    );
    let scale = s.supervisor.force_scale * s.supervisor.motion_scale;
    let v = &data.v_tool[start..end];
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let v_rms = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
    let arm = arm_termination(s, v_rms);
    let lines: Vec<Line> = f
        .lines_hz()
        .iter()
        .zip(zd.iter().zip(ze_meas.iter().zip(&zp)))
        .map(|(&hz, (d, (e, p)))| {
            let w = TAU * hz;
            let z_e = spring_damper(k, c, w);
            let m = model(s, arm.as_ref(), info.delay_s, w);
            // The port's F/ẋ is not negated: F is the force the port exerts.
            let z_p = -p.z;
            let lm = line_model(s, info.delay_s, w, z_p);
            let tr = d.z / (z_e * scale);
            Line {
                frequency_hz: hz,
                z_display_mag: d.z.norm(),
                z_display_phase_deg: deg(d.z),
                z_display_coherence: d.coherence,
                model_mag: m.map(|m| m.norm()),
                model_phase_deg: m.map(deg),
                model_error: m.map(|m| (d.z - m).norm() / m.norm()),
                z_port_mag: z_p.norm(),
                z_port_phase_deg: deg(z_p),
                line_model_mag: lm.map(|m| m.norm()),
                line_model_phase_deg: lm.map(deg),
                line_model_error: lm.map(|m| (d.z - m).norm() / m.norm()),
                z_env_mag: z_e.norm(),
                z_env_phase_deg: deg(z_e),
                z_env_measured_mag: e.z.norm(),
                z_env_measured_phase_deg: deg(e.z),
                transmission_error_db: 20.0 * tr.norm().log10(),
                transmission_error_deg: wrap_deg(deg(tr)),
            }
        })
        .collect();
    let max_model_error = lines
        .iter()
        .map(|l| l.model_error)
        .try_fold(0.0_f64, |acc, e| e.map(|e| acc.max(e)));
    let max_line_model_error = lines
        .iter()
        .map(|l| l.line_model_error)
        .try_fold(0.0_f64, |acc, e| e.map(|e| acc.max(e)));
    Some(FrequencyReport {
        scenario: s.name.clone(),
        scheme: info.scheme.clone(),
        delay_s: info.delay_s,
        axis: f.axis,
        environment_k_n_per_m: k,
        environment_c_ns_per_m: c,
        scale,
        model: model_name(s),
        arm,
        max_model_error,
        max_line_model_error,
        distortion_force: distortion(&data.f_display[start..end], np, periods, &f.harmonics),
        min_coherence: lines
            .iter()
            .map(|l| l.z_display_coherence)
            .fold(1.0, f64::min),
        model_curve: {
            let (lo, hi) = (
                f.lines_hz()[0].min(f.base_frequency_hz),
                f.lines_hz().iter().fold(0.0, |a: f64, &b| a.max(b)),
            );
            (0..=MODEL_POINTS)
                .filter_map(|i| {
                    let hz = lo * (hi / lo).powf(i as f64 / MODEL_POINTS as f64);
                    model(s, arm.as_ref(), info.delay_s, TAU * hz).map(|z| (hz, z))
                })
                .collect()
        },
        lines,
    })
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:.6}"))
}

/// Writes `frequency.json`, `frequency.csv` and (when `plots`) `frequency.svg` into `dir`.
pub fn write(dir: &Path, report: &FrequencyReport, plots: bool) -> Result<(), LabError> {
    let werr = |p: &Path, source: std::io::Error| LabError::Write {
        path: p.to_path_buf(),
        source,
    };
    let path = dir.join("frequency.json");
    let mut text =
        serde_json::to_string_pretty(report).map_err(|e| werr(&path, std::io::Error::other(e)))?;
    text.push('\n');
    std::fs::write(&path, text).map_err(|e| werr(&path, e))?;
    let mut csv = String::from(
        "frequency_hz,z_display_mag,z_display_phase_deg,z_display_coherence,model_mag,model_phase_deg,model_error,z_port_mag,z_port_phase_deg,line_model_mag,line_model_phase_deg,line_model_error,z_env_mag,z_env_phase_deg,z_env_measured_mag,z_env_measured_phase_deg,transmission_error_db,transmission_error_deg\n",
    );
    for l in &report.lines {
        csv.push_str(&format!(
            "{:.4},{:.6},{:.4},{:.6},{},{},{},{:.6},{:.4},{},{},{},{:.6},{:.4},{:.6},{:.4},{:.4},{:.4}\n",
            l.frequency_hz,
            l.z_display_mag,
            l.z_display_phase_deg,
            l.z_display_coherence,
            opt(l.model_mag),
            opt(l.model_phase_deg),
            opt(l.model_error),
            l.z_port_mag,
            l.z_port_phase_deg,
            opt(l.line_model_mag),
            opt(l.line_model_phase_deg),
            opt(l.line_model_error),
            l.z_env_mag,
            l.z_env_phase_deg,
            l.z_env_measured_mag,
            l.z_env_measured_phase_deg,
            l.transmission_error_db,
            l.transmission_error_deg,
        ));
    }
    let path = dir.join("frequency.csv");
    std::fs::write(&path, csv).map_err(|e| werr(&path, e))?;
    if plots {
        plot(&dir.join("frequency.svg"), report)?;
    }
    Ok(())
}

/// Points of the model drawn between the lines.
const MODEL_POINTS: usize = 200;

fn plot(path: &Path, r: &FrequencyReport) -> Result<(), LabError> {
    let err = |e: &dyn std::fmt::Display| LabError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let f_lo = r
        .lines
        .iter()
        .map(|l| l.frequency_hz)
        .fold(f64::MAX, f64::min)
        * 0.8;
    let f_hi = r.lines.iter().map(|l| l.frequency_hz).fold(0.0, f64::max) * 1.25;
    let (f_lo, f_hi) = if f_lo < f_hi {
        (f_lo, f_hi)
    } else {
        (0.1, 10.0)
    };
    let mut mags: Vec<f64> = Vec::new();
    for l in &r.lines {
        mags.extend([l.z_display_mag, l.z_env_mag * r.scale, l.z_env_measured_mag]);
        mags.extend(l.model_mag);
    }
    let positive = mags.iter().copied().filter(|m| m.is_finite() && *m > 0.0);
    let m_lo = positive.clone().fold(f64::MAX, f64::min);
    let m_hi = positive.fold(0.0, f64::max);
    let (m_lo, m_hi) = if m_lo < m_hi {
        (m_lo / 2.0, m_hi * 2.0)
    } else {
        (1.0, 10.0)
    };
    let root = SVGBackend::new(path, (1000, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(
            &format!(
                "{}: displayed impedance Z_d = −F_display/ẋ_m ({}, {:.0} ms)",
                r.scenario,
                r.scheme,
                r.delay_s * 1e3
            ),
            ("sans-serif", 18),
        )
        .map_err(|e| err(&e))?;
    let (top, bottom) = root.split_vertically(380);
    const MEAS: RGBColor = RGBColor(31, 119, 180);
    const MODEL: RGBColor = RGBColor(214, 39, 40);
    const ENV: RGBColor = RGBColor(120, 120, 120);
    const ENV_M: RGBColor = RGBColor(44, 160, 44);
    let model_pts = |f: &dyn Fn(C64) -> f64| -> Vec<(f64, f64)> {
        r.model_curve.iter().map(|&(hz, z)| (hz, f(z))).collect()
    };
    {
        let mut chart = ChartBuilder::on(&top)
            .caption("|Z| (N·s/m)", ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d((f_lo..f_hi).log_scale(), (m_lo..m_hi).log_scale())
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("f (Hz)")
            .draw()
            .map_err(|e| err(&e))?;
        let env: Vec<(f64, f64)> = r
            .lines
            .iter()
            .map(|l| (l.frequency_hz, l.z_env_mag * r.scale))
            .collect();
        chart
            .draw_series(LineSeries::new(env, ENV.stroke_width(1)))
            .map_err(|e| err(&e))?
            .label("s_f s_m Z_e (ideal)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], ENV));
        chart
            .draw_series(LineSeries::new(
                model_pts(&|z| z.norm()),
                MODEL.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label("model (analytic)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], MODEL));
        chart
            .draw_series(r.lines.iter().filter_map(|l| {
                l.line_model_mag
                    .map(|m| Cross::new((l.frequency_hz, m), 5, MODEL.stroke_width(2)))
            }))
            .map_err(|e| err(&e))?
            .label("model on the measured slave port")
            .legend(|(x, y)| Cross::new((x + 8, y), 5, MODEL.stroke_width(2)));
        chart
            .draw_series(
                r.lines
                    .iter()
                    .map(|l| Circle::new((l.frequency_hz, l.z_display_mag), 4, MEAS.filled())),
            )
            .map_err(|e| err(&e))?
            .label("Z_d measured")
            .legend(|(x, y)| Circle::new((x + 8, y), 4, MEAS.filled()));
        chart
            .draw_series(r.lines.iter().map(|l| {
                TriangleMarker::new((l.frequency_hz, l.z_env_measured_mag), 4, ENV_M.filled())
            }))
            .map_err(|e| err(&e))?
            .label("Z_e measured at the tool")
            .legend(|(x, y)| TriangleMarker::new((x + 8, y), 4, ENV_M.filled()));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(&e))?;
    }
    {
        let mut chart = ChartBuilder::on(&bottom)
            .caption("∠Z (degrees)", ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d((f_lo..f_hi).log_scale(), -180.0..180.0)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("f (Hz)")
            .y_labels(9)
            .draw()
            .map_err(|e| err(&e))?;
        let env: Vec<(f64, f64)> = r
            .lines
            .iter()
            .map(|l| (l.frequency_hz, l.z_env_phase_deg))
            .collect();
        chart
            .draw_series(LineSeries::new(env, ENV.stroke_width(1)))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(LineSeries::new(model_pts(&deg), MODEL.stroke_width(2)))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(r.lines.iter().filter_map(|l| {
                l.line_model_phase_deg
                    .map(|m| Cross::new((l.frequency_hz, m), 5, MODEL.stroke_width(2)))
            }))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(
                r.lines.iter().map(|l| {
                    Circle::new((l.frequency_hz, l.z_display_phase_deg), 4, MEAS.filled())
                }),
            )
            .map_err(|e| err(&e))?;
        chart
            .draw_series(r.lines.iter().map(|l| {
                TriangleMarker::new(
                    (l.frequency_hz, l.z_env_measured_phase_deg),
                    4,
                    ENV_M.filled(),
                )
            }))
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Translation3};
    use teleop_core::kinematics::Pose;
    use teleop_core::sim::{Environment, SpringDamper, SpringDamperConfig, operator};

    /// The estimator on a known linear system with no teleoperation: a multisine
    /// motion of the tool through the bonded spring–damper (its own wrench code),
    /// position integrated from the analytic velocity at 1 kHz.
    #[test]
    fn estimator_recovers_a_spring_damper_within_a_tenth_of_a_percent_at_every_line() {
        let (k, c) = (800.0, 12.0);
        let mut env = SpringDamper::new(SpringDamperConfig {
            stiffness_n_per_m: k,
            damping_ns_per_m: c,
            anchor_cm: Some([0.0, 0.0, 50.0]),
        })
        .unwrap();
        let f = FrequencySection::default();
        let rate = 1000.0;
        let np = f.samples_per_period(rate);
        let (mut fz, mut vz) = (Vec::new(), Vec::new());
        for n in 0..3 * np {
            let t = n as f64 / rate;
            let (x, v) = operator::multisine(0.2, f.base_frequency_hz, &f.harmonics, t);
            let pose =
                Pose::from_parts(Translation3::new(0.0, 0.0, 50.0 + x), Rotation3::identity());
            let w = env.wrench(&pose, &[0.0, 0.0, v, 0.0, 0.0, 0.0], 1e-3);
            fz.push(w[2]);
            vz.push(v * 0.01);
        }
        let est = estimate_lines(&fz[np..], &vz[np..], np, 2, &f.harmonics);
        for (line, hz) in est.iter().zip(f.lines_hz()) {
            let want = spring_damper(k, c, TAU * hz);
            let e = (line.z - want).norm() / want.norm();
            assert!(e < 1e-3, "{hz} Hz: {} vs {want}, error {e}", line.z);
            assert!(
                line.coherence > 0.999_999,
                "{hz} Hz: γ² = {}",
                line.coherence
            );
        }
    }

    /// The core's observer (no dead band) driven at 1 kHz by a sine of position
    /// (the unknown input's motion) and, separately, by a sine of known input:
    /// its output's line over whole periods after 4 s against H V and K F (the
    /// continuous-time form of the 1 kHz estimator: measured within 0.9 % to
    /// 3 Hz and 2.5 % at 8 Hz for H, 1.6–1.9 % for K).
    #[test]
    fn observer_response_is_the_core_observers_within_3_percent_from_0_25_to_8_hz() {
        use teleop_core::filter::VelocityObserver;
        let (dt, hz_o, settle, m) = (1e-3, 5.0, 0.3, 0.25);
        for hz in [0.25, 1.0, 3.0, 8.0] {
            let w = TAU * hz;
            let want = observer_response(TAU * hz_o, settle, m, w);
            // Whole periods of 4 s (every line here is a multiple of 0.25 Hz).
            let np = 4000;
            let line = |position: bool| {
                let mut o =
                    VelocityObserver::<1>::new(1.0 / m, TAU * hz_o, 0.0, settle, dt).unwrap();
                let (mut out, mut drive) = (C64::new(0.0, 0.0), C64::new(0.0, 0.0));
                for k in 0..3 * np {
                    let t = k as f64 * dt;
                    let (y, f) = if position {
                        ((w * t).sin() / w, 0.0)
                    } else {
                        // The force held over the period that ends at this reading.
                        (0.0, (w * (t - 0.5 * dt)).cos())
                    };
                    let v = o.update(&[y], &[f])[0];
                    if k >= np {
                        let e = C64::from_polar(1.0, -w * t);
                        out += e * v;
                        // The true velocity cos ωt, or the force cos ωt.
                        drive += e * (w * t).cos();
                    }
                }
                out / drive
            };
            for (got, model) in [(line(true), want.h), (line(false), want.k)] {
                let e = (got - model).norm() / model.norm();
                assert!(e < 0.03, "{hz} Hz: observer {got} against {model} ({e:.4})");
            }
        }
    }

    #[test]
    fn wave_model_without_filters_is_the_tanh_form_of_the_lossless_line() {
        let b = 100.0;
        let td = 0.05;
        let z_t = C64::new(20.0, -300.0);
        for w in [0.5, 3.0, 20.0] {
            let rho = (z_t - b) / (z_t + b) * C64::from_polar(1.0, -2.0 * w * td);
            let ours = b * (1.0 + rho) / (1.0 - rho);
            let th = C64::new(0.0, w * td).tanh();
            let textbook = b * (z_t + b * th) / (b + z_t * th);
            assert!(
                (ours - textbook).norm() < 1e-9 * textbook.norm(),
                "{ours} {textbook}"
            );
        }
    }
}
