//! The channels the lab puts between a scheme's two sides, as
//! [`teleop_core::channel::Channel`]s: the plain constant-delay line of the thesis
//! experiments, and for emulated links the real wire path, composed of
//! `teleop-net`'s pieces — each tick's sample is written into a datagram by a
//! [`SendEndpoint`], carried by the seeded [`LinkEmulator`] in virtual time, and
//! handed to a [`ReceiveEndpoint`] that decodes it (CRC-checked), counts what it
//! refuses and feeds the receiving block: the plain stream (newest packet only, so
//! nothing is delivered twice), the hold-last negative control, the CSM receiver
//! or the wave-integral energy filter. The sites use the same two endpoints over
//! their transport.
//!
//! Virtual time: tick k is at k·T, in whole nanoseconds. Buffers are allocated at
//! construction; `transmit` never allocates.

use crate::scenario::ChannelKind;
use std::time::Duration;
use teleop_core::channel::{Channel, DelayLine, Sample};
use teleop_net::csm::CsmConfig;
use teleop_net::emulator::{LinkConfig, LinkEmulator, LinkStats};
pub use teleop_net::endpoint::PlainPayload;
use teleop_net::endpoint::{
    EndpointConfig, ReceiveEndpoint, ReceiveStats, SendEndpoint, Transmission,
};
use teleop_net::wave_integral::WaveIntegralConfig;
use teleop_net::wire;

/// One direction of an emulated link: sending endpoint → emulator → receiving endpoint.
#[derive(Debug)]
pub struct EmulatedChannel {
    tx: SendEndpoint,
    emu: LinkEmulator,
    rx: ReceiveEndpoint,
    period_ns: u64,
    tx_buf: [u8; wire::MAX_PACKET_LEN],
    rx_buf: Vec<u8>,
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
        let transmission = match kind {
            ChannelKind::Plain => Transmission::Plain(payload),
            ChannelKind::PlainHold => Transmission::PlainHold(payload),
            ChannelKind::Csm => Transmission::Csm(CsmConfig {
                sample_period: period_s,
                ..csm
            }),
            ChannelKind::WaveIntegral => Transmission::WaveIntegral(WaveIntegralConfig {
                sample_period: period_s,
                ..wave_integral
            }),
        };
        let cfg = EndpointConfig {
            session: seed | 1,
            transmission,
        };
        Ok(EmulatedChannel {
            tx: SendEndpoint::new(&cfg).map_err(|e| e.to_string())?,
            emu,
            rx: ReceiveEndpoint::new(&cfg).map_err(|e| e.to_string())?,
            period_ns: (period_s * 1e9).round() as u64,
            tx_buf: [0; wire::MAX_PACKET_LEN],
            rx_buf: vec![0; max.max(wire::MAX_PACKET_LEN)],
        })
    }

    /// The link's statistics so far.
    pub fn stats(&self) -> &LinkStats {
        self.emu.stats()
    }

    /// What the receiving endpoint did with the delivered datagrams (accepted, and
    /// refused by cause: CRC, malformed, session, kind, duplicate, stale, block).
    pub fn receive_stats(&self) -> &ReceiveStats {
        self.rx.stats()
    }
}

impl Channel for EmulatedChannel {
    fn transmit(&mut self, tick: u64, sample: &Sample) -> Option<Sample> {
        let now_ns = tick.saturating_mul(self.period_ns);
        let now = Duration::from_nanos(now_ns);
        let now_us = now_ns / 1000;
        if let Ok(n) = self.tx.encode(tick, now_us, sample, None, &mut self.tx_buf) {
            self.emu.send(now, &self.tx_buf[..n]);
        }
        while let Some(n) = self.emu.poll(now, &mut self.rx_buf) {
            self.rx.on_datagram(now_us, &self.rx_buf[..n]);
        }
        self.rx.tick(tick)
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

    /// The receiving endpoint's statistics for emulated links.
    pub fn receive_stats(&self) -> Option<&ReceiveStats> {
        match self {
            LabChannel::Delay(_) => None,
            LabChannel::Emulated(e) => Some(e.receive_stats()),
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
        assert_eq!(emu.receive_stats().refused(), 0);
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
        assert_eq!(emu.receive_stats().refused(), 0);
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

    #[test]
    fn corrupted_datagrams_are_counted_by_cause_and_never_reach_the_scheme() {
        let mut link = constant_delay(20.0);
        link.corrupt.probability = 0.05;
        let mut ch = EmulatedChannel::new(
            link,
            11,
            1e-3,
            ChannelKind::Plain,
            PlainPayload::Wave,
            CsmConfig::default(),
            WaveIntegralConfig::default(),
        )
        .unwrap();
        let mut line = DelayLine::new(20);
        for k in 0..10_000u64 {
            let s = sample(k as f64 * 1e-3);
            let got = ch.transmit(k, &s);
            // A constant delay in order: exactly the delay line's sample, or
            // nothing where the packet was corrupted.
            if let Some(g) = got {
                assert_eq!(
                    Some(g.value),
                    line.transmit(k, &s).map(|s| s.value),
                    "tick {k}"
                );
            } else {
                line.transmit(k, &s);
            }
        }
        // Deliver what is still in flight, so every corrupted copy is accounted.
        while let Some(n) = ch.emu.poll(Duration::from_secs(3600), &mut ch.rx_buf) {
            ch.rx.on_datagram(0, &ch.rx_buf[..n]);
        }
        let (link, r) = (ch.stats(), ch.receive_stats());
        assert!(link.corrupted > 0);
        assert_eq!(r.crc_rejected + r.malformed.total(), link.corrupted);
        assert_eq!(r.accepted, link.delivered - link.corrupted);
        assert!(r.is_consistent());
    }
}
