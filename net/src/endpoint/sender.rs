//! The sending end: one [`Sample`] per tick in, the bytes of one datagram out.

use super::stats::SendStats;
use super::{ENDPOINT_DOF, EndpointConfig, EndpointConfigError, PlainPayload, Transmission};
use crate::csm::CsmSender;
use crate::wave_integral::WaveIntegralSender;
use crate::wire::{self, Echo, Header, Packet, Payload, Quantity, WireError};
use teleop_core::channel::{Flags, Sample};

/// The sender-side state per transmission.
#[derive(Debug, Clone)]
enum State {
    Plain(PlainPayload),
    Csm(CsmSender<6>),
    WaveIntegral(Box<WaveIntegralSender<6>>),
}

/// The sending end of one direction: builds each tick's packet (header, payload of
/// the configured kind, CRC-32C) into the caller's buffer. Holds the summer of the
/// CSM (thesis figure 1.9) or the wave integrator (thesis (1.11)) when the
/// transmission needs one. Allocation-free after [`SendEndpoint::new`].
#[derive(Debug, Clone)]
pub struct SendEndpoint {
    state: State,
    kind: wire::Kind,
    session: u64,
    stats: SendStats,
}

impl SendEndpoint {
    /// A sender for `cfg` (validates the CSM / wave-integral configuration, so both
    /// ends of a direction refuse the same configurations).
    pub fn new(cfg: &EndpointConfig) -> Result<Self, EndpointConfigError> {
        let state = match cfg.transmission {
            Transmission::Plain(p) | Transmission::PlainHold(p) => State::Plain(p),
            Transmission::Csm(c) => {
                c.validate()?;
                State::Csm(CsmSender::new())
            }
            Transmission::WaveIntegral(c) => {
                State::WaveIntegral(Box::new(WaveIntegralSender::new(c)?))
            }
        };
        Ok(SendEndpoint {
            state,
            kind: cfg.transmission.kind(),
            session: cfg.session,
            stats: SendStats::default(),
        })
    }

    /// Length in bytes of every packet this sender writes.
    pub fn packet_len(&self) -> usize {
        self.kind.encoded_len(ENDPOINT_DOF as usize)
    }

    /// Writes the packet of tick `tick` (integer, the sender's own tick count) into
    /// the start of `buf` and returns its length in bytes. The packet's index is
    /// `tick + 1`, its send time `now_us` (µs of the sender's clock, any epoch),
    /// its flags the sample's, its echo `echo` (the last packet received from the
    /// peer, for RTT, see [`wire::Echo::rtt_us`]). CSM and wave-integral senders add
    /// the sample to their running sums (thesis (1.12), (1.11)); call once per tick.
    ///
    /// A NaN/∞ in the sample (which the wire refuses) is sent as 0 and counted in
    /// [`SendStats::sanitized`]. Errors: `BufferTooSmall` if `buf` is shorter than
    /// [`SendEndpoint::packet_len`]; the sums are then left as they were.
    pub fn encode(
        &mut self,
        tick: u64,
        now_us: u64,
        sample: &Sample,
        echo: Option<Echo>,
        buf: &mut [u8],
    ) -> Result<usize, WireError> {
        let need = self.packet_len();
        if buf.len() < need {
            self.stats.failed += 1;
            return Err(WireError::BufferTooSmall {
                need,
                got: buf.len(),
            });
        }
        let (sample, changed) = finite(sample);
        if changed {
            self.stats.sanitized += 1;
        }
        let packet = Packet {
            header: Header {
                flags: wire_flags(sample.flags),
                dof: ENDPOINT_DOF,
                session: self.session,
                index: tick.saturating_add(1),
                sent_us: now_us,
                echo,
            },
            payload: self.payload(&sample),
        };
        let n = wire::encode(&packet, buf).inspect_err(|_| self.stats.failed += 1)?;
        self.stats.packets += 1;
        Ok(n)
    }

    /// What this sender has built so far.
    pub fn stats(&self) -> &SendStats {
        &self.stats
    }

    fn payload(&mut self, sample: &Sample) -> Payload {
        let v = sample.value;
        match &mut self.state {
            State::Plain(p) => match p {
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
            State::Csm(sender) => Payload::CsmSums(sender.push(&v, None).sums),
            State::WaveIntegral(sender) => {
                let s = sender.push(&v, None);
                Payload::WaveIntegral {
                    u: s.u_sum,
                    e: s.e_sum,
                }
            }
        }
    }
}

/// The core flags as the wire's.
fn wire_flags(f: Flags) -> wire::Flags {
    wire::Flags {
        clutch: f.clutch,
        button: f.button,
        estop: f.estop,
    }
}

/// The sample with every NaN/∞ replaced by 0 (the codec refuses them), and
/// whether anything was replaced.
fn finite(s: &Sample) -> (Sample, bool) {
    let mut s = *s;
    let mut changed = false;
    for v in &mut s.value {
        if !v.is_finite() {
            *v = 0.0;
            changed = true;
        }
    }
    if !s.energy.is_finite() {
        s.energy = 0.0;
        changed = true;
    }
    (s, changed)
}
