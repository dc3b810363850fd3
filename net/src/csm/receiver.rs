//! The receiving half of figure 1.9: subtractor, interpolator, FIFO, compressor and
//! expander, and the report of what they did.

use super::buffer::SampleRing;
use super::compander::{compress, expand};
use super::interpolator::{Interpolated, interpolate};
use super::mode::{Action, ModeController};
use super::reservoir::Reservoir;
use super::subtractor::{PacketRejected, Subtractor};
use super::{CsmConfig, CsmConfigError, CsmMode};
use crate::fixed::FixedSum;

/// What a CSM receiver has done so far (for metrics and tests). Integrals are in
/// wave units × ticks and exact in fixed point while they stay within ±2³¹.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CsmReport<const N: usize = 6> {
    /// FIFO fill fraction (0..=1).
    pub fill: f64,
    /// Samples waiting: FIFO plus the rest of an expansion in progress.
    pub occupancy: usize,
    /// Added latency occupancy × T (s).
    pub added_latency: f64,
    /// Compressions (1.15) done by the output stage.
    pub compressions: u64,
    /// Expansions (1.16) done by the output stage.
    pub expansions: u64,
    /// Increments squeezed into fewer free slots than their length.
    pub squeezes: u64,
    /// Increments merged into the newest sample because the FIFO was full.
    pub merges: u64,
    /// Ticks that output 0 because nothing was waiting.
    pub empty_ticks: u64,
    /// Packets accepted.
    pub accepted: u64,
    /// Packets dropped as stale or duplicate.
    pub stale: u64,
    /// Σu received (what the accepted packets delivered), per DOF.
    pub integral_in: [f64; N],
    /// Σu output so far, per DOF.
    pub integral_out: [f64; N],
    /// Σ of the samples waiting, per DOF.
    pub buffered: [f64; N],
    /// Integral error Σu_in − Σu_out − buffered per DOF: the drift the compressor,
    /// expander and overflow handling caused (0 in [`super::CsmMode::Fifo`] mode
    /// without overflow).
    pub drift: [f64; N],
    /// Banked reservoir energy per DOF (squared wave units × ticks).
    pub reservoir: [f64; N],
    /// Ticks from the last pull that followed an accepted packet to the last pull:
    /// how stale the newest information is (ticks).
    pub ticks_since_packet: u64,
}

/// CSM receiver for `N` DOF: `on_packet` for every datagram, `pull` once a tick.
#[derive(Debug, Clone)]
pub struct CsmReceiver<const N: usize = 6> {
    cfg: CsmConfig,
    sub: Subtractor<N>,
    ring: SampleRing<N>,
    mode: ModeController,
    reservoir: Reservoir<N>,
    pending: [f64; N],
    pending_left: usize,
    out_sum: [FixedSum; N],
    compressions: u64,
    expansions: u64,
    squeezes: u64,
    merges: u64,
    empty_ticks: u64,
    fresh: bool,
    last_tick: u64,
    last_packet_tick: u64,
}

impl<const N: usize> CsmReceiver<N> {
    /// A receiver with an empty FIFO of `cfg.buffer_len` samples (the only allocation).
    pub fn new(cfg: CsmConfig) -> Result<Self, CsmConfigError> {
        cfg.validate()?;
        Ok(CsmReceiver {
            cfg,
            sub: Subtractor::new(),
            ring: SampleRing::new(cfg.buffer_len),
            mode: ModeController::new(&cfg),
            reservoir: Reservoir::default(),
            pending: [0.0; N],
            pending_left: 0,
            out_sum: [FixedSum::default(); N],
            compressions: 0,
            expansions: 0,
            squeezes: 0,
            merges: 0,
            empty_ticks: 0,
            fresh: false,
            last_tick: 0,
            last_packet_tick: 0,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &CsmConfig {
        &self.cfg
    }

    /// A received CsmSums packet {index k, Σu(k)}: subtractor (1.12, 1.13) then
    /// interpolator (1.14). Packets not newer than the last accepted are counted
    /// and refused, so nothing is delivered twice.
    pub fn on_packet(&mut self, index: u64, sums: &[FixedSum; N]) -> Result<(), PacketRejected> {
        let inc = self.sub.on_packet(index, sums)?;
        let res = self.cfg.reservoir.then_some(&mut self.reservoir);
        match interpolate(&inc, &mut self.ring, res) {
            Interpolated::Exact => {}
            Interpolated::Squeezed => self.squeezes += 1,
            Interpolated::Merged => self.merges += 1,
        }
        self.fresh = true;
        Ok(())
    }

    /// This tick's output wave u_out per DOF (wave units); call once per tick,
    /// after the tick's packets. `tick` is the receiver's own tick number, used only
    /// to report how stale the newest information is.
    pub fn pull(&mut self, tick: u64) -> [f64; N] {
        self.last_tick = tick;
        if std::mem::take(&mut self.fresh) {
            self.last_packet_tick = tick;
        }
        let out = self.next_output();
        for (s, &x) in self.out_sum.iter_mut().zip(&out) {
            s.add_counts(FixedSum::quantize(x).unwrap_or(0));
        }
        out
    }

    fn next_output(&mut self) -> [f64; N] {
        if self.pending_left > 0 {
            self.pending_left -= 1;
            return self.pending;
        }
        let m = self.cfg.factor;
        let res = self.cfg.reservoir;
        let action = if self.cfg.mode == CsmMode::Fifo {
            Action::Pass
        } else {
            self.mode.decide(self.ring.fill())
        };
        match action {
            Action::Compress if self.ring.len() >= 2 => {
                let k = m.min(self.ring.len());
                let mut sum = [0.0; N];
                let mut energy = [0.0; N];
                for _ in 0..k {
                    if let Some(x) = self.ring.pop_front() {
                        for d in 0..N {
                            sum[d] += x[d];
                            energy[d] += x[d] * x[d];
                        }
                    }
                }
                self.compressions += 1;
                compress(&sum, &energy, res.then_some(&mut self.reservoir))
            }
            Action::Expand if !self.ring.is_empty() => {
                let u = self.ring.pop_front().unwrap_or([0.0; N]);
                let piece = expand(&u, m, res.then_some(&mut self.reservoir));
                self.pending = piece;
                self.pending_left = m - 1;
                self.expansions += 1;
                piece
            }
            _ => match self.ring.pop_front() {
                Some(x) => x,
                None => {
                    self.empty_ticks += 1;
                    [0.0; N]
                }
            },
        }
    }

    /// FIFO fill fraction (0..=1).
    pub fn fill(&self) -> f64 {
        self.ring.fill()
    }

    /// Samples waiting (FIFO plus the rest of an expansion in progress).
    pub fn occupancy(&self) -> usize {
        self.ring.len() + self.pending_left
    }

    /// Packets accepted.
    pub fn accepted(&self) -> u64 {
        self.sub.accepted()
    }

    /// Packets dropped as stale or duplicate.
    pub fn stale(&self) -> u64 {
        self.sub.stale()
    }

    /// Compress and expand events so far (thesis (1.20)–(1.21)), without the
    /// buffer scan of [`CsmReceiver::report`]: cheap enough for every tick.
    pub fn compand_events(&self) -> (u64, u64) {
        (self.compressions, self.expansions)
    }

    /// Everything measured so far; O(buffer length), for reporting rather than
    /// every tick.
    pub fn report(&self) -> CsmReport<N> {
        let mut buffered = [FixedSum::default(); N];
        for x in self.ring.iter() {
            for (b, &v) in buffered.iter_mut().zip(x) {
                b.add_counts(FixedSum::quantize(v).unwrap_or(0));
            }
        }
        for _ in 0..self.pending_left {
            for (b, &v) in buffered.iter_mut().zip(&self.pending) {
                b.add_counts(FixedSum::quantize(v).unwrap_or(0));
            }
        }
        let zero = FixedSum::default();
        let mut r = CsmReport {
            fill: self.fill(),
            occupancy: self.occupancy(),
            added_latency: self.occupancy() as f64 * self.cfg.sample_period,
            compressions: self.compressions,
            expansions: self.expansions,
            squeezes: self.squeezes,
            merges: self.merges,
            empty_ticks: self.empty_ticks,
            accepted: self.sub.accepted(),
            stale: self.sub.stale(),
            integral_in: [0.0; N],
            integral_out: [0.0; N],
            buffered: [0.0; N],
            drift: [0.0; N],
            reservoir: *self.reservoir.levels(),
            ticks_since_packet: self.last_tick.saturating_sub(self.last_packet_tick),
        };
        let sums_in = self.sub.last_sums();
        for d in 0..N {
            r.integral_in[d] = sums_in[d].since(zero);
            r.integral_out[d] = self.out_sum[d].since(zero);
            r.buffered[d] = buffered[d].since(zero);
            let drift = sums_in[d]
                .0
                .wrapping_sub(self.out_sum[d].0)
                .wrapping_sub(buffered[d].0);
            r.drift[d] = FixedSum::counts_to_value(drift);
        }
        r
    }
}
