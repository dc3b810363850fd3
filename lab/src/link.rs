//! The channels the lab puts between a scheme's two sides, as
//! [`teleop_core::channel::Channel`]s: the plain constant-delay line of the thesis
//! experiments, and for emulated links the real wire path — each tick's sample is
//! encoded with `teleop-net`'s wire codec, carried by its seeded [`LinkEmulator`]
//! in virtual time, decoded (CRC-checked) at the far end and handed to the
//! receiving block: the plain stream (newest packet only, so nothing is delivered
//! twice), the CSM receiver or the wave-integral energy filter.
//!
//! Virtual time: tick k is at k·T, in whole nanoseconds. Buffers are allocated at
//! construction; `transmit` never allocates.

use crate::scenario::ChannelKind;
use std::time::Duration;
use teleop_core::channel::{Channel, DelayLine, Flags, Sample};
use teleop_net::csm::{CsmConfig, CsmReceiver, CsmSender};
use teleop_net::emulator::{LinkConfig, LinkEmulator, LinkStats};
use teleop_net::wave_integral::{WaveIntegralConfig, WaveIntegralReceiver, WaveIntegralSender};
use teleop_net::wire::{self, Header, Packet, Payload, Quantity};

/// What a plain stream's packets carry, by scheme and direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlainPayload {
    /// A pose (KFB forward).
    Pose,
    /// A velocity (PEB forward).
    Velocity,
    /// A force (KFB, PEB back).
    Force,
    /// A wave variable (wave schemes).
    Wave,
    /// A value and the sender's cumulative input energy (TDPA; one scalar per
    /// port, as the wire carries it).
    Tdpa,
}

/// The receiving block behind an emulated link.
#[derive(Debug)]
enum Block {
    Plain(PlainPayload),
    PlainHold(PlainPayload, Option<Sample>),
    Csm {
        sender: CsmSender<6>,
        receiver: Box<CsmReceiver<6>>,
    },
    WaveIntegral {
        sender: Box<WaveIntegralSender<6>>,
        receiver: Box<WaveIntegralReceiver<6>>,
    },
}

/// One direction of an emulated link with its sending and receiving blocks.
#[derive(Debug)]
pub struct EmulatedChannel {
    emu: LinkEmulator,
    block: Block,
    period_ns: u64,
    session: u64,
    tx: [u8; wire::MAX_PACKET_LEN],
    rx: Vec<u8>,
    last_index: u64,
    last_flags: Flags,
    rejected: u64,
}

impl EmulatedChannel {
    /// A direction over `link` (seeded by `seed`) at sample period `period_s`,
    /// with the receiving block of `kind` (`payload` for the plain stream).
    pub fn new(
        link: LinkConfig,
        seed: u64,
        period_s: f64,
        kind: ChannelKind,
        payload: PlainPayload,
        csm: CsmConfig,
        wave_integral: WaveIntegralConfig,
    ) -> Result<Self, String> {
        let max = link.max_datagram;
        let emu = LinkEmulator::new(link, seed).map_err(|e| e.to_string())?;
        let block = match kind {
            ChannelKind::Plain => Block::Plain(payload),
            ChannelKind::PlainHold => Block::PlainHold(payload, None),
            ChannelKind::Csm => Block::Csm {
                sender: CsmSender::new(),
                receiver: Box::new(
                    CsmReceiver::new(CsmConfig {
                        sample_period: period_s,
                        ..csm
                    })
                    .map_err(|e| e.to_string())?,
                ),
            },
            ChannelKind::WaveIntegral => {
                let cfg = WaveIntegralConfig {
                    sample_period: period_s,
                    ..wave_integral
                };
                Block::WaveIntegral {
                    sender: Box::new(WaveIntegralSender::new(cfg).map_err(|e| e.to_string())?),
                    receiver: Box::new(WaveIntegralReceiver::new(cfg).map_err(|e| e.to_string())?),
                }
            }
        };
        Ok(EmulatedChannel {
            emu,
            block,
            period_ns: (period_s * 1e9).round() as u64,
            session: seed | 1,
            tx: [0; wire::MAX_PACKET_LEN],
            rx: vec![0; max.max(wire::MAX_PACKET_LEN)],
            last_index: 0,
            last_flags: Flags::default(),
            rejected: 0,
        })
    }

    /// The link's statistics so far.
    pub fn stats(&self) -> &LinkStats {
        self.emu.stats()
    }

    /// Datagrams refused at the receiver (CRC or format errors, stale or
    /// duplicate indices).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    fn payload(&mut self, sample: &Sample) -> Payload {
        let v = sample.value;
        match &mut self.block {
            Block::Plain(p) | Block::PlainHold(p, _) => match p {
                PlainPayload::Pose => Payload::Sample {
                    quantity: Quantity::Pose,
                    values: v,
                },
                PlainPayload::Velocity => Payload::Sample {
                    quantity: Quantity::Velocity,
                    values: v,
                },
                PlainPayload::Force => Payload::Sample {
                    quantity: Quantity::Force,
                    values: v,
                },
                PlainPayload::Wave => Payload::Wave(v),
                PlainPayload::Tdpa => Payload::Tdpa {
                    value: v,
                    energy: sample.energy,
                },
            },
            Block::Csm { sender, .. } => Payload::CsmSums(sender.push(&v, None).sums),
            Block::WaveIntegral { sender, .. } => {
                let s = sender.push(&v, None);
                Payload::WaveIntegral {
                    u: s.u_sum,
                    e: s.e_sum,
                }
            }
        }
    }
}

fn wire_flags(f: Flags) -> wire::Flags {
    wire::Flags {
        clutch: f.clutch,
        button: f.button,
        estop: f.estop,
    }
}

fn core_flags(f: wire::Flags) -> Flags {
    Flags {
        clutch: f.clutch,
        button: f.button,
        estop: f.estop,
    }
}

/// Replaces non-finite values by 0 so that the codec (which refuses NaN/∞) always
/// encodes; the sides' own guards see the zero.
fn finite(mut s: Sample) -> Sample {
    for v in &mut s.value {
        if !v.is_finite() {
            *v = 0.0;
        }
    }
    if !s.energy.is_finite() {
        s.energy = 0.0;
    }
    s
}

impl Channel for EmulatedChannel {
    fn transmit(&mut self, tick: u64, sample: &Sample) -> Option<Sample> {
        let now_ns = tick.saturating_mul(self.period_ns);
        let now = Duration::from_nanos(now_ns);
        let sample = finite(*sample);
        let packet = Packet {
            header: Header {
                flags: wire_flags(sample.flags),
                dof: 6,
                session: self.session,
                index: tick + 1,
                sent_us: now_ns / 1000,
                echo: None,
            },
            payload: self.payload(&sample),
        };
        if let Ok(n) = wire::encode(&packet, &mut self.tx) {
            self.emu.send(now, &self.tx[..n]);
        }
        let mut newest: Option<Sample> = None;
        while let Some(n) = self.emu.poll(now, &mut self.rx) {
            let Ok(p) = wire::decode(&self.rx[..n]) else {
                self.rejected += 1;
                continue;
            };
            if p.header.session != self.session {
                self.rejected += 1;
                continue;
            }
            let index = p.header.index;
            let accepted = match (&mut self.block, p.payload) {
                (Block::Csm { receiver, .. }, Payload::CsmSums(sums)) => {
                    receiver.on_packet(index, &sums).is_ok()
                }
                (Block::WaveIntegral { receiver, .. }, Payload::WaveIntegral { u, e }) => {
                    receiver.on_packet(index, &u, &e).is_ok()
                }
                (Block::Plain(_) | Block::PlainHold(..), payload) if index > self.last_index => {
                    let (value, energy) = match payload {
                        Payload::Sample { values, .. } | Payload::Wave(values) => (values, 0.0),
                        Payload::Tdpa { value, energy } => (value, energy),
                        _ => ([0.0; 6], 0.0),
                    };
                    newest = Some(Sample {
                        value,
                        energy,
                        flags: core_flags(p.header.flags),
                    });
                    true
                }
                _ => false,
            };
            if accepted {
                if index > self.last_index {
                    self.last_index = index;
                    self.last_flags = core_flags(p.header.flags);
                }
            } else {
                self.rejected += 1;
            }
        }
        let flags = self.last_flags;
        match &mut self.block {
            Block::Plain(_) => newest,
            Block::PlainHold(_, last) => {
                if newest.is_some() {
                    *last = newest;
                }
                *last
            }
            Block::Csm { receiver, .. } => Some(Sample {
                value: receiver.pull(tick),
                energy: 0.0,
                flags,
            }),
            Block::WaveIntegral { receiver, .. } => Some(Sample {
                value: receiver.tick(),
                energy: 0.0,
                flags,
            }),
        }
    }
}

/// One direction of whatever link a scenario asked for, statically dispatched.
#[derive(Debug)]
pub enum LabChannel {
    /// The thesis's constant delay (lossless, in order).
    Delay(DelayLine),
    /// An emulated link with its blocks.
    Emulated(Box<EmulatedChannel>),
}

impl LabChannel {
    /// Link statistics for emulated links.
    pub fn stats(&self) -> Option<&LinkStats> {
        match self {
            LabChannel::Delay(_) => None,
            LabChannel::Emulated(e) => Some(e.stats()),
        }
    }
}

impl Channel for LabChannel {
    #[inline]
    fn transmit(&mut self, tick: u64, sample: &Sample) -> Option<Sample> {
        match self {
            LabChannel::Delay(d) => d.transmit(tick, sample),
            LabChannel::Emulated(e) => e.transmit(tick, sample),
        }
    }
}

/// A constant one-way delay as an emulator configuration (FIFO, no jitter, no loss).
pub fn constant_delay(delay_ms: f64) -> LinkConfig {
    let mut c = LinkConfig::default();
    c.delay.mean_ms = delay_ms;
    c.delay.order = teleop_net::emulator::DeliveryOrder::Fifo;
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(x: f64) -> Sample {
        Sample {
            value: [x; 6],
            ..Sample::default()
        }
    }

    #[test]
    fn emulated_constant_delay_delivers_like_the_delay_line() {
        let mut emu = EmulatedChannel::new(
            constant_delay(5.0),
            7,
            1e-3,
            ChannelKind::Plain,
            PlainPayload::Wave,
            CsmConfig::default(),
            WaveIntegralConfig::default(),
        )
        .unwrap();
        let mut line = DelayLine::new(5);
        for k in 0..50u64 {
            let s = sample(k as f64 * 0.5);
            let a = emu.transmit(k, &s).map(|s| s.value);
            let b = line.transmit(k, &s).map(|s| s.value);
            assert_eq!(a, b, "tick {k}");
        }
        assert_eq!(emu.rejected(), 0);
    }

    #[test]
    fn tdpa_value_and_port_energy_arrive_intact_over_the_wire() {
        let mut emu = EmulatedChannel::new(
            constant_delay(4.0),
            7,
            1e-3,
            ChannelKind::Plain,
            PlainPayload::Tdpa,
            CsmConfig::default(),
            WaveIntegralConfig::default(),
        )
        .unwrap();
        let mut line = DelayLine::new(4);
        for k in 0..50u64 {
            let s = Sample {
                value: core::array::from_fn(|i| k as f64 - i as f64 * 0.25),
                energy: 0.125 * k as f64,
                ..Sample::default()
            };
            let a = emu.transmit(k, &s).map(|s| (s.value, s.energy));
            let b = line.transmit(k, &s).map(|s| (s.value, s.energy));
            assert_eq!(a, b, "tick {k}");
        }
        assert_eq!(emu.rejected(), 0);
    }

    #[test]
    fn csm_over_a_lossless_link_keeps_the_integral() {
        let mut ch = EmulatedChannel::new(
            constant_delay(3.0),
            7,
            1e-3,
            ChannelKind::Csm,
            PlainPayload::Wave,
            CsmConfig {
                mode: teleop_net::csm::CsmMode::Fifo,
                ..CsmConfig::default()
            },
            WaveIntegralConfig::default(),
        )
        .unwrap();
        let mut sent = 0.0;
        let mut got = 0.0;
        for k in 0..200u64 {
            let u = (k as f64 * 0.1).sin();
            sent += u;
            got += ch.transmit(k, &sample(u)).map_or(0.0, |s| s.value[0]);
        }
        for k in 200..260u64 {
            got += ch.transmit(k, &sample(0.0)).map_or(0.0, |s| s.value[0]);
        }
        assert!((sent - got).abs() < 1e-6, "sent {sent} got {got}");
    }
}
