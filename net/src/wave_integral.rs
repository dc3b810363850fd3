//! Wave-integral transmission with an energy filter (Niemeyer & Slotine; thesis
//! 1.5.7, figure 1.8b, (1.11); passivity notes §2).
//!
//! Instead of the wave u, the sender transmits its integral U = ∫u (which carries
//! position, (1.11): U = (b x + p)/√(2b)) and its energy integral E = ∫u². Both are
//! cumulative, so a lost packet loses nothing but time. The receiver keeps only the
//! newest packet (U_d, E_d) and its own delivered totals (U_o, E_o), and each tick
//! outputs u_o = dU/τ with τ = max(T, τ_f, dU²/dE), dU = U_d − U_o, dE = E_d − E_o:
//! it tracks U_d while spending no more than the energy received, E_o ≤ E_d at every
//! tick. τ_f > 0 smooths the output.
//!
//! **Fixed point.** Both totals are [`FixedSum`]s of counts of 2⁻³²; the packet
//! carries Σu and Σu² over the samples (U = T·Σu, E = T·Σu²), which keeps the
//! 2⁻³² resolution on the wave itself rather than on T·u. Every square is rounded
//! *up* (⌈c²·2⁻³²⌉), so E never understates the energy sent and the receiver's E_o
//! never understates what it delivered: the bound E_o ≤ E_d holds exactly, in
//! integers. With in-order lossless delivery and τ_f = 0 the output is the input
//! (as rounded to 2⁻³² by the sender).
//!
//! On the wire the `WaveIntegral` payload's U and E fields carry
//! [`WaveIntegralSums::u_sum`] and [`WaveIntegralSums::e_sum`] as they are (counts of
//! Σu and Σu²); the sample period is part of the scheme's parameters.
//!
//! Units: u in wave units, T and τ_f in seconds, indices in ticks.

use crate::csm::PacketRejected;
use crate::csm::sender::admit;
use crate::fixed::{FixedSum, SCALE};
use serde::Deserialize;
use thiserror::Error;

/// Configuration of one wave-integral direction.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WaveIntegralConfig {
    /// Sample period T (s).
    pub sample_period: f64,
    /// Smoothing time constant τ_f (s) of the energy filter; 0 disables smoothing.
    pub tau_f: f64,
}

impl Default for WaveIntegralConfig {
    fn default() -> Self {
        WaveIntegralConfig {
            sample_period: 1e-3,
            tau_f: 0.0,
        }
    }
}

/// What is wrong with a [`WaveIntegralConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum WaveIntegralConfigError {
    /// The sample period is not a finite positive number of seconds.
    #[error("wave-integral sample_period must be finite and > 0 s, got {0}")]
    SamplePeriod(f64),
    /// The smoothing constant is negative, not finite, or absurdly long.
    #[error("wave-integral tau_f must be finite and in 0..=60 s, got {0}")]
    TauF(f64),
}

impl WaveIntegralConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), WaveIntegralConfigError> {
        if !(self.sample_period.is_finite() && self.sample_period > 0.0) {
            return Err(WaveIntegralConfigError::SamplePeriod(self.sample_period));
        }
        if !(self.tau_f.is_finite() && (0.0..=60.0).contains(&self.tau_f)) {
            return Err(WaveIntegralConfigError::TauF(self.tau_f));
        }
        Ok(())
    }
}

/// What a wave-integral packet carries: index k and, per DOF, Σu and Σu² (counts of
/// 2⁻³²; U = T·Σu, E = T·Σu²; wrapping, only differences are meaningful).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WaveIntegralSums<const N: usize = 6> {
    /// Sample index k ≥ 1 (samples integrated so far).
    pub index: u64,
    /// Σu per DOF.
    pub u_sum: [FixedSum; N],
    /// Σu² per DOF, each square rounded up.
    pub e_sum: [FixedSum; N],
}

/// Sender: U += T·u, E += T·u² per tick (kept as Σu, Σu²).
#[derive(Debug, Clone)]
pub struct WaveIntegralSender<const N: usize = 6> {
    period: f64,
    state: WaveIntegralSums<N>,
    refused: u64,
}

impl<const N: usize> WaveIntegralSender<N> {
    /// A sender at index 0, all totals 0.
    pub fn new(cfg: WaveIntegralConfig) -> Result<Self, WaveIntegralConfigError> {
        cfg.validate()?;
        Ok(WaveIntegralSender {
            period: cfg.sample_period,
            state: WaveIntegralSums {
                index: 0,
                u_sum: [FixedSum::default(); N],
                e_sum: [FixedSum::default(); N],
            },
            refused: 0,
        })
    }

    /// Integrates this tick's wave u (wave units) and returns the packet to send.
    /// Non-finite samples count as 0 and samples beyond ±[`crate::csm::sender::MAX_WAVE`]
    /// are clamped (counted in [`WaveIntegralSender::refused`]); `entered`
    /// receives the samples as they entered the channel.
    pub fn push(&mut self, u: &[f64; N], entered: Option<&mut [f64; N]>) -> WaveIntegralSums<N> {
        let mut changed = false;
        let mut out = [0.0; N];
        for d in 0..N {
            let (c, bad) = admit(u[d]);
            changed |= bad;
            self.state.u_sum[d].add_counts(c);
            self.state.e_sum[d].add_counts(FixedSum::square_counts_ceil(c));
            out[d] = FixedSum::counts_to_value(c);
        }
        if changed {
            self.refused += 1;
        }
        if let Some(e) = entered {
            *e = out;
        }
        self.state.index += 1;
        self.state
    }

    /// The current totals (the last packet [`WaveIntegralSender::push`] returned).
    pub fn packet(&self) -> WaveIntegralSums<N> {
        self.state
    }

    /// E sent so far on DOF `d`, T·Σu² (squared wave units × s; valid within ±2³¹·T).
    pub fn energy(&self, d: usize) -> f64 {
        self.period * self.state.e_sum[d].since(FixedSum::default())
    }

    /// Ticks whose input had a non-finite or out-of-range sample.
    pub fn refused(&self) -> u64 {
        self.refused
    }
}

/// Receiver with the energy filter of passivity notes §2.
#[derive(Debug, Clone)]
pub struct WaveIntegralReceiver<const N: usize = 6> {
    period: f64,
    /// max(1, τ_f / T): the smallest τ in ticks.
    tau_min: f64,
    /// 1 / `tau_min`.
    inv_tau_min: f64,
    last_index: u64,
    u_d: [FixedSum; N],
    e_d: [FixedSum; N],
    u_o: [FixedSum; N],
    e_o: [FixedSum; N],
    accepted: u64,
    stale: u64,
    invalid: u64,
}

impl<const N: usize> WaveIntegralReceiver<N> {
    /// A receiver that has received and delivered nothing.
    pub fn new(cfg: WaveIntegralConfig) -> Result<Self, WaveIntegralConfigError> {
        cfg.validate()?;
        let z = [FixedSum::default(); N];
        Ok(WaveIntegralReceiver {
            period: cfg.sample_period,
            tau_min: (cfg.tau_f / cfg.sample_period).max(1.0),
            inv_tau_min: 1.0 / (cfg.tau_f / cfg.sample_period).max(1.0),
            last_index: 0,
            u_d: z,
            e_d: z,
            u_o: z,
            e_o: z,
            accepted: 0,
            stale: 0,
            invalid: 0,
        })
    }

    /// A received packet: kept only if newer than the newest so far and if no
    /// energy total decreased (a decrease can only be corruption).
    pub fn on_packet(
        &mut self,
        index: u64,
        u_sum: &[FixedSum; N],
        e_sum: &[FixedSum; N],
    ) -> Result<(), PacketRejected> {
        if index <= self.last_index {
            self.stale += 1;
            return Err(PacketRejected::Stale {
                index,
                last: self.last_index,
            });
        }
        for (d, (new, old)) in e_sum.iter().zip(&self.e_d).enumerate() {
            let inc = new.counts_since(*old);
            if inc < 0 {
                self.invalid += 1;
                return Err(PacketRejected::EnergyDecreased {
                    index,
                    dof: d,
                    decrease: inc.unsigned_abs().min(i64::MAX as u64) as i64,
                });
            }
        }
        self.last_index = index;
        self.u_d = *u_sum;
        self.e_d = *e_sum;
        self.accepted += 1;
        Ok(())
    }

    /// This tick's output u_o per DOF (wave units): the energy filter.
    pub fn tick(&mut self) -> [f64; N] {
        let mut out = [0.0; N];
        for (d, o) in out.iter_mut().enumerate() {
            let du = self.u_d[d].counts_since(self.u_o[d]);
            let de = self.e_d[d].counts_since(self.e_o[d]);
            if de <= 0 || du == 0 {
                continue;
            }
            let duf = FixedSum::counts_to_value(du);
            let def = FixedSum::counts_to_value(de);
            // τ in ticks: max(T, τ_f, dU²/dE) / T with dU, dE in per-tick units;
            // u_o = dU/τ, i.e. dE/dU when the energy term dominates, else dU/τ_min.
            let u_o = if duf * duf > def * self.tau_min {
                def / duf
            } else {
                duf * self.inv_tau_min
            };
            let mut c = FixedSum::quantize(u_o).unwrap_or(0);
            // Never overshoot dU, and never spend more than dE (exact, in counts).
            if c.unsigned_abs() > du.unsigned_abs() {
                c = du;
            }
            let mut e = FixedSum::square_counts_ceil(c);
            if e > de {
                // Only after rounding: the largest |c| with ⌈c²·2⁻³²⌉ ≤ dE, i.e.
                // |c| ≤ ⌊√(dE·2³²)⌋ (a float estimate, corrected exactly).
                let mut m = ((de as f64) * SCALE).sqrt() as i64;
                while m > 0 && FixedSum::square_counts_ceil(m) > de {
                    m -= 1;
                }
                while FixedSum::square_counts_ceil(m + 1) <= de {
                    m += 1;
                }
                c = c.signum() * m.min(c.abs());
                e = FixedSum::square_counts_ceil(c);
            }
            self.u_o[d].add_counts(c);
            self.e_o[d].add_counts(e);
            *o = FixedSum::counts_to_value(c);
        }
        out
    }

    /// E_d − E_o on DOF `d` in counts of 2⁻³² of Σu²: the energy received and not
    /// yet spent. Never negative (the filter's invariant).
    pub fn energy_margin_counts(&self, d: usize) -> i64 {
        self.e_d[d].counts_since(self.e_o[d])
    }

    /// U_d − U_o on DOF `d` (wave units × ticks): what is still to be delivered.
    pub fn integral_error(&self, d: usize) -> f64 {
        self.u_d[d].since(self.u_o[d])
    }

    /// E delivered so far on DOF `d`, T·Σu_o² (squared wave units × s).
    pub fn energy_out(&self, d: usize) -> f64 {
        self.period * self.e_o[d].since(FixedSum::default())
    }

    /// E received so far on DOF `d`, T·Σu² of the newest packet.
    pub fn energy_received(&self, d: usize) -> f64 {
        self.period * self.e_d[d].since(FixedSum::default())
    }

    /// Raw E_o totals (counts; compare with [`FixedSum::counts_since`]).
    pub fn e_out_sums(&self) -> &[FixedSum; N] {
        &self.e_o
    }

    /// Raw E_d totals of the newest packet (counts).
    pub fn e_received_sums(&self) -> &[FixedSum; N] {
        &self.e_d
    }

    /// Packets accepted.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// Packets dropped as stale or duplicate.
    pub fn stale(&self) -> u64 {
        self.stale
    }

    /// Packets dropped because an energy total decreased.
    pub fn invalid(&self) -> u64 {
        self.invalid
    }
}
