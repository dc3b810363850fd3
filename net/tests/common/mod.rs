//! Test-only support: random link settings run on the crate's link emulator, plain
//! little-endian encodings of the channel packets, bounded random wave signals,
//! and harnesses that run one channel in both directions and record S(k) every tick.
#![allow(dead_code)]

use std::time::Duration;

use teleop_core::rng::Rng;
use teleop_net::csm::{CsmConfig, CsmReceiver, CsmSender};
use teleop_net::emulator::{
    Chance, DelayConfig, DelayDistribution, DeliveryOrder, LinkConfig as EmuConfig, LinkEmulator,
    LossConfig, ReorderConfig,
};
use teleop_net::energy::{ChannelEnergy, PortEnergy};
use teleop_net::fixed::FixedSum;
use teleop_net::wave_integral::{WaveIntegralConfig, WaveIntegralReceiver, WaveIntegralSender};

/// DOF used by the tests.
pub const N: usize = 6;
/// Sample period (s).
pub const T: f64 = 1e-3;

/// Loss process of the test link.
#[derive(Debug, Clone, Copy)]
pub enum Loss {
    /// No loss.
    None,
    /// Independent loss with this probability.
    Iid(f64),
    /// Gilbert–Elliott: good→bad and bad→good transition probabilities per packet;
    /// every packet in the bad state is lost, none in the good state.
    Bursty { p_gb: f64, p_bg: f64 },
}

/// Settings of a test link (mapped onto the emulator's configuration).
#[derive(Debug, Clone, Copy)]
pub struct LinkConfig {
    /// Mean one-way delay.
    pub delay: Duration,
    /// Jitter as a fraction of the delay: uniform in ±jitter·delay.
    pub jitter: f64,
    /// Loss process.
    pub loss: Loss,
    /// Probability a packet is delivered twice (independent delays).
    pub duplicate: f64,
    /// Probability a packet skips the delay (netem `reorder`).
    pub reorder: f64,
}

impl LinkConfig {
    /// A perfect link with a constant delay.
    pub fn constant(delay: Duration) -> Self {
        LinkConfig {
            delay,
            jitter: 0.0,
            loss: Loss::None,
            duplicate: 0.0,
            reorder: 0.0,
        }
    }

    /// Random settings up to 500 ms delay, ±50 % jitter, 50 % loss (iid or bursty),
    /// reordering and duplication.
    pub fn random(rng: &mut Rng) -> Self {
        let delay = Duration::from_micros(rng.below(500_001));
        let loss = match rng.below(3) {
            0 => Loss::None,
            1 => Loss::Iid(0.5 * rng.uniform()),
            _ => {
                // Stationary loss p = p_gb/(p_gb+p_bg) ≤ 0.5, mean burst 1/p_bg.
                let p_bg = 0.05 + 0.5 * rng.uniform();
                let p = 0.5 * rng.uniform();
                Loss::Bursty {
                    p_gb: p_bg * p / (1.0 - p),
                    p_bg,
                }
            }
        };
        LinkConfig {
            delay,
            jitter: 0.5 * rng.uniform(),
            loss,
            duplicate: 0.2 * rng.uniform(),
            reorder: 0.2 * rng.uniform(),
        }
    }
}

/// The crate's link emulator with these settings (seeded).
pub struct TestLink {
    link: LinkEmulator,
}

impl TestLink {
    pub fn new(cfg: LinkConfig, seed: u64) -> Self {
        let mean_ms = cfg.delay.as_secs_f64() * 1e3;
        let loss = match cfg.loss {
            Loss::None => LossConfig::None,
            Loss::Iid(p) => LossConfig::Bernoulli {
                p,
                correlation: 0.0,
            },
            Loss::Bursty { p_gb, p_bg } => LossConfig::GilbertElliott {
                p: p_gb,
                r: Some(p_bg),
                one_minus_h: 1.0,
                one_minus_k: 0.0,
            },
        };
        let config = EmuConfig {
            delay: DelayConfig {
                mean_ms,
                jitter_ms: cfg.jitter * mean_ms,
                correlation: 0.0,
                distribution: DelayDistribution::Uniform,
                order: DeliveryOrder::Jitter,
            },
            loss,
            duplicate: Chance {
                probability: cfg.duplicate,
                correlation: 0.0,
            },
            reorder: ReorderConfig {
                probability: cfg.reorder,
                correlation: 0.0,
                gap: 1,
            },
            ..EmuConfig::default()
        };
        TestLink {
            link: LinkEmulator::new(config, seed).expect("valid emulator settings"),
        }
    }

    pub fn send(&mut self, now: Duration, bytes: &[u8]) {
        self.link.send(now, bytes);
    }

    pub fn poll(&mut self, now: Duration, out: &mut [u8]) -> Option<usize> {
        self.link.poll(now, out)
    }

    pub fn next_event(&self, now: Duration) -> Option<Duration> {
        self.link.next_event(now)
    }

    /// Datagrams lost so far (all causes).
    pub fn lost(&self) -> u64 {
        self.link.stats().lost.total()
    }
}

/// Tick k as a time.
pub fn at(k: u64) -> Duration {
    Duration::from_micros(k * 1000)
}

// ---- plain encodings (index, then i64 counts), little-endian ----

pub fn encode_sums(index: u64, a: &[FixedSum; N], b: Option<&[FixedSum; N]>, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&index.to_le_bytes());
    for s in a {
        out.extend_from_slice(&s.0.to_le_bytes());
    }
    if let Some(b) = b {
        for s in b {
            out.extend_from_slice(&s.0.to_le_bytes());
        }
    }
}

pub fn decode_sums(bytes: &[u8]) -> (u64, [FixedSum; N], [FixedSum; N]) {
    let word = |i: usize| i64::from_le_bytes(bytes[8 * i..8 * i + 8].try_into().unwrap());
    let index = word(0) as u64;
    let mut a = [FixedSum::default(); N];
    let mut b = [FixedSum::default(); N];
    for d in 0..N {
        a[d] = FixedSum(word(1 + d));
        if bytes.len() >= 8 * (1 + 2 * N) {
            b[d] = FixedSum(word(1 + N + d));
        }
    }
    (index, a, b)
}

pub fn encode_sample(index: u64, u: &[f64; N], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&index.to_le_bytes());
    for x in u {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

pub fn decode_sample(bytes: &[u8]) -> (u64, [f64; N]) {
    let index = u64::from_le_bytes(bytes[..8].try_into().unwrap());
    let mut u = [0.0; N];
    for (d, x) in u.iter_mut().enumerate() {
        *x = f64::from_le_bytes(bytes[8 + 8 * d..16 + 8 * d].try_into().unwrap());
    }
    (index, u)
}

// ---- bounded random signals ----

/// A bounded random wave signal per DOF.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum Signal {
    /// Σ of 3 sinusoids per DOF: amplitude, frequency (Hz), phase.
    Sines([[(f64, f64, f64); 3]; N]),
    /// Bursts of bounded white noise (amplitude ≤ `amp`) lasting `on` ticks,
    /// separated by `off` ticks of silence.
    NoiseBursts {
        amp: f64,
        on: u64,
        off: u64,
        rng: Rng,
    },
}

impl Signal {
    pub fn random_sines(rng: &mut Rng) -> Self {
        let mut p = [[(0.0, 0.0, 0.0); 3]; N];
        for dof in p.iter_mut() {
            for s in dof.iter_mut() {
                *s = (
                    5.0 * rng.uniform(),
                    0.1 + 20.0 * rng.uniform(),
                    std::f64::consts::TAU * rng.uniform(),
                );
            }
        }
        Signal::Sines(p)
    }

    pub fn noise_bursts(amp: f64, on: u64, off: u64, seed: u64) -> Self {
        Signal::NoiseBursts {
            amp,
            on,
            off,
            rng: Rng::new(seed),
        }
    }

    /// The sample at tick k (call with k = 1, 2, … in order).
    pub fn sample(&mut self, k: u64) -> [f64; N] {
        let mut u = [0.0; N];
        match self {
            Signal::Sines(p) => {
                let t = k as f64 * T;
                for d in 0..N {
                    u[d] = p[d]
                        .iter()
                        .map(|(a, f, ph)| a * (std::f64::consts::TAU * f * t + ph).sin())
                        .sum();
                }
            }
            Signal::NoiseBursts { amp, on, off, rng } => {
                if k % (*on + *off) < *on {
                    for x in u.iter_mut() {
                        *x = *amp * (2.0 * rng.uniform() - 1.0);
                    }
                }
            }
        }
        u
    }
}

// ---- channel harnesses: both directions, S(k) every tick ----

/// Which transmission a harness runs.
#[derive(Debug, Clone, Copy)]
pub enum Channel {
    Csm(CsmConfig),
    WaveIntegral(WaveIntegralConfig),
    /// Plain wave samples; on a tick with no new sample output the last one (hold)
    /// or zero.
    Plain {
        hold: bool,
    },
}

/// One direction's ends (test-only: the size difference of the variants is moot).
#[allow(clippy::large_enum_variant)]
enum Ends {
    Csm(CsmSender<N>, CsmReceiver<N>),
    Wi(WaveIntegralSender<N>, WaveIntegralReceiver<N>),
    Plain {
        index: u64,
        last_index: u64,
        last: [f64; N],
        fresh: bool,
        hold: bool,
        /// Energy (T/2)·|v|² output on ticks without a fresh sample (hold only).
        held_energy: f64,
    },
}

impl Ends {
    fn new(ch: Channel) -> Self {
        match ch {
            Channel::Csm(c) => Ends::Csm(CsmSender::new(), CsmReceiver::new(c).unwrap()),
            Channel::WaveIntegral(c) => Ends::Wi(
                WaveIntegralSender::new(c).unwrap(),
                WaveIntegralReceiver::new(c).unwrap(),
            ),
            Channel::Plain { hold } => Ends::Plain {
                index: 0,
                last_index: 0,
                last: [0.0; N],
                fresh: false,
                hold,
                held_energy: 0.0,
            },
        }
    }

    /// Sender side: returns the wave as it entered the channel; fills `buf`.
    fn send(&mut self, u: &[f64; N], buf: &mut Vec<u8>) -> [f64; N] {
        let mut entered = [0.0; N];
        match self {
            Ends::Csm(tx, _) => {
                let p = tx.push(u, Some(&mut entered));
                encode_sums(p.index, &p.sums, None, buf);
            }
            Ends::Wi(tx, _) => {
                let p = tx.push(u, Some(&mut entered));
                encode_sums(p.index, &p.u_sum, Some(&p.e_sum), buf);
            }
            Ends::Plain { index, .. } => {
                *index += 1;
                entered = *u;
                encode_sample(*index, u, buf);
            }
        }
        entered
    }

    fn receive(&mut self, bytes: &[u8]) {
        match self {
            Ends::Csm(_, rx) => {
                let (i, a, _) = decode_sums(bytes);
                let _ = rx.on_packet(i, &a);
            }
            Ends::Wi(_, rx) => {
                let (i, a, b) = decode_sums(bytes);
                let _ = rx.on_packet(i, &a, &b);
            }
            Ends::Plain {
                last_index,
                last,
                fresh,
                ..
            } => {
                let (i, u) = decode_sample(bytes);
                if i > *last_index {
                    *last_index = i;
                    *last = u;
                    *fresh = true;
                }
            }
        }
    }

    fn output(&mut self, k: u64) -> [f64; N] {
        match self {
            Ends::Csm(_, rx) => rx.pull(k),
            Ends::Wi(_, rx) => rx.tick(),
            Ends::Plain {
                last,
                fresh,
                hold,
                held_energy,
                ..
            } => {
                let out = if *fresh || *hold { *last } else { [0.0; N] };
                if !*fresh && *hold {
                    *held_energy += 0.5 * T * out.iter().map(|x| x * x).sum::<f64>();
                }
                *fresh = false;
                out
            }
        }
    }

    /// Plain hold only: energy output on ticks without a fresh sample, J.
    fn held_energy(&self) -> f64 {
        match self {
            Ends::Plain { held_energy, .. } => *held_energy,
            _ => 0.0,
        }
    }

    /// Wave integral only: E_o ≤ E_d (received) ≤ E sent, per DOF, in counts.
    fn energy_bound_holds(&self) -> bool {
        match self {
            Ends::Wi(tx, rx) => {
                let sent = tx.packet().e_sum;
                (0..N).all(|d| {
                    rx.e_received_sums()[d].counts_since(rx.e_out_sums()[d]) >= 0
                        && sent[d].counts_since(rx.e_received_sums()[d]) >= 0
                })
            }
            _ => true,
        }
    }
}

/// Result of a two-direction run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Smallest S(k) seen.
    pub min_s: f64,
    /// Tick of the smallest S.
    pub min_at: u64,
    /// Final S.
    pub final_s: f64,
    /// Whether E_out ≤ E_in held at every tick (wave integral).
    pub energy_bound_held: bool,
    /// Energy put into the channel by both ends.
    pub energy_in: f64,
    /// Plain hold only: energy both receivers output on ticks without a fresh
    /// sample (the held value repeated), J; 0 for the other channels.
    pub held_energy: f64,
    /// Per tick k = 1, 2, …: (S(k), held energy so far H(k)).
    pub trace: Vec<(f64, f64)>,
}

/// Runs `ticks` ticks of a channel in both directions over two links (seeded
/// independently) with signals for the master (u_m) and slave (u_s) waves; then
/// `drain` more ticks of silence. Records S(k) every tick.
pub fn run_both_directions(
    ch: Channel,
    links: (LinkConfig, LinkConfig),
    signals: (&mut Signal, &mut Signal),
    ticks: u64,
    drain: u64,
    seed: u64,
) -> RunResult {
    let mut fwd = Ends::new(ch);
    let mut back = Ends::new(ch);
    let mut link_ms = TestLink::new(links.0, seed ^ 0xA5A5);
    let mut link_sm = TestLink::new(links.1, seed ^ 0x5A5A);
    let mut pm = PortEnergy::new(T);
    let mut ps = PortEnergy::new(T);
    let mut obs = ChannelEnergy::default();
    let mut buf = Vec::with_capacity(256);
    let mut rx_buf = [0u8; 256];
    let mut bound = true;
    let mut trace = Vec::with_capacity((ticks + drain) as usize);
    for k in 1..=ticks + drain {
        let now = at(k);
        let (um, us) = if k <= ticks {
            (signals.0.sample(k), signals.1.sample(k))
        } else {
            ([0.0; N], [0.0; N])
        };
        let um_in = fwd.send(&um, &mut buf);
        link_ms.send(now, &buf);
        let us_in = back.send(&us, &mut buf);
        link_sm.send(now, &buf);
        while let Some(n) = link_ms.poll(now, &mut rx_buf) {
            fwd.receive(&rx_buf[..n]);
        }
        while let Some(n) = link_sm.poll(now, &mut rx_buf) {
            back.receive(&rx_buf[..n]);
        }
        let vs = fwd.output(k);
        let vm = back.output(k);
        pm.record(&um_in, &vm);
        ps.record(&us_in, &vs);
        let s = obs.observe(&pm, &ps);
        trace.push((s, fwd.held_energy() + back.held_energy()));
        bound &= fwd.energy_bound_holds() && back.energy_bound_holds();
    }
    RunResult {
        min_s: obs.min(),
        min_at: obs.min_at(),
        final_s: obs.last(),
        energy_bound_held: bound,
        energy_in: pm.into_channel() + ps.into_channel(),
        held_energy: fwd.held_energy() + back.held_energy(),
        trace,
    }
}
