//! The receiving end: datagrams in (decoded, CRC-checked, validated, counted),
//! one [`Sample`] or nothing per tick out.

use super::stats::ReceiveStats;
use super::{EndpointConfig, EndpointConfigError, Transmission};
use crate::csm::{CsmReceiver, PacketRejected};
use crate::wave_integral::WaveIntegralReceiver;
use crate::wire::{self, Echo, Kind, Payload, WireError};
use teleop_core::channel::{Flags, Sample};

/// How many indices below the highest received one are remembered, so that a
/// repeated index is told apart from a late one exactly (older ones count as stale).
pub const DUPLICATE_WINDOW: u64 = 64;

/// What the receiver did with one datagram (also counted in [`ReceiveStats`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received {
    /// Fed to the block.
    Accepted,
    /// The CRC-32C did not match ([`WireError::BadCrc`]).
    CrcRejected(WireError),
    /// Another decode error.
    Malformed(WireError),
    /// A valid packet of another session.
    WrongSession {
        /// The packet's session id.
        session: u64,
    },
    /// A valid packet of a kind this transmission does not carry.
    UnexpectedKind(Kind),
    /// An index already received.
    Duplicate {
        /// The repeated index.
        index: u64,
    },
    /// Not newer than the last accepted index.
    Stale {
        /// The packet's index.
        index: u64,
        /// The last accepted index.
        last: u64,
    },
    /// Refused by the block (a wave-integral energy total decreased).
    RefusedByBlock(PacketRejected),
}

/// The receiving block.
#[derive(Debug, Clone)]
enum Block {
    Plain { hold: bool, held: Option<Sample> },
    Csm(Box<CsmReceiver<6>>),
    WaveIntegral(Box<WaveIntegralReceiver<6>>),
}

/// The receiving end of one direction. Hand it every datagram with
/// [`ReceiveEndpoint::on_datagram`], then once per tick take the sample for the
/// scheme with [`ReceiveEndpoint::tick`]. The module docs list what is refused and
/// how it is counted. Allocation-free after [`ReceiveEndpoint::new`].
#[derive(Debug, Clone)]
pub struct ReceiveEndpoint {
    block: Block,
    kind: Kind,
    session: u64,
    /// Newest plain sample accepted since the last tick.
    newest: Option<Sample>,
    /// Last accepted index (0: none yet).
    last_index: u64,
    last_flags: Flags,
    last_arrival_us: u64,
    peer_echo: Option<Echo>,
    /// Highest index received (valid, this session and kind) and the bitmap of
    /// received indices below it: bit j is `highest − j`.
    highest: u64,
    seen: u64,
    stats: ReceiveStats,
}

impl ReceiveEndpoint {
    /// A receiver for `cfg`; the CSM FIFO (and nothing else) is allocated here.
    pub fn new(cfg: &EndpointConfig) -> Result<Self, EndpointConfigError> {
        let block = match cfg.transmission {
            Transmission::Plain(_) => Block::Plain {
                hold: false,
                held: None,
            },
            Transmission::PlainHold(_) => Block::Plain {
                hold: true,
                held: None,
            },
            Transmission::Csm(c) => Block::Csm(Box::new(CsmReceiver::new(c)?)),
            Transmission::WaveIntegral(c) => {
                Block::WaveIntegral(Box::new(WaveIntegralReceiver::new(c)?))
            }
        };
        Ok(ReceiveEndpoint {
            block,
            kind: cfg.transmission.kind(),
            session: cfg.session,
            newest: None,
            last_index: 0,
            last_flags: Flags::default(),
            last_arrival_us: 0,
            peer_echo: None,
            highest: 0,
            seen: 0,
            stats: ReceiveStats::default(),
        })
    }

    /// One received datagram at `now_us` (µs of the receiver's clock, any epoch):
    /// decoded, checked and, if it passes, fed to the block. Total: any byte string
    /// is counted under exactly one outcome, never a panic.
    pub fn on_datagram(&mut self, now_us: u64, bytes: &[u8]) -> Received {
        self.stats.datagrams += 1;
        let p = match wire::decode(bytes) {
            Ok(p) => p,
            Err(e @ WireError::BadCrc { .. }) => {
                self.stats.crc_rejected += 1;
                return Received::CrcRejected(e);
            }
            Err(e) => {
                self.stats.malformed.count(&e);
                return Received::Malformed(e);
            }
        };
        if p.header.session != self.session {
            self.stats.wrong_session += 1;
            return Received::WrongSession {
                session: p.header.session,
            };
        }
        let kind = p.kind();
        if kind != self.kind {
            return self.unexpected(kind);
        }
        let index = p.header.index;
        if self.mark_seen(index) {
            self.stats.duplicates += 1;
            return Received::Duplicate { index };
        }
        if index <= self.last_index {
            self.stats.stale += 1;
            return Received::Stale {
                index,
                last: self.last_index,
            };
        }
        let flags = core_flags(p.header.flags);
        let fed = match (&mut self.block, p.payload) {
            (Block::Plain { .. }, payload) => {
                let (value, energy) = match payload {
                    Payload::Sample { values, .. } | Payload::Wave(values) => (values, 0.0),
                    Payload::Tdpa { value, energy } => (value, energy),
                    // Excluded by the kind check above; counted all the same.
                    _ => return self.unexpected(kind),
                };
                self.newest = Some(Sample {
                    value,
                    energy,
                    flags,
                });
                Ok(())
            }
            (Block::Csm(r), Payload::CsmSums(sums)) => r.on_packet(index, &sums),
            (Block::WaveIntegral(r), Payload::WaveIntegral { u, e }) => r.on_packet(index, &u, &e),
            // Excluded by the kind check above; counted all the same.
            _ => return self.unexpected(kind),
        };
        if let Err(e) = fed {
            self.stats.refused_by_block += 1;
            return Received::RefusedByBlock(e);
        }
        self.stats.accepted += 1;
        self.last_index = index;
        self.last_flags = flags;
        self.last_arrival_us = now_us;
        self.peer_echo = p.header.echo;
        Received::Accepted
    }

    /// The sample for the scheme at tick `tick` (the receiver's own tick count),
    /// after this tick's datagrams; call once per tick. Plain: the newest sample
    /// accepted since the last call, else `None` (`PlainHold`: else the last one
    /// again). CSM and wave integral: the block's output every tick (thesis (1.14)–
    /// (1.16), resp. the energy filter of (1.11)), with the flags of the newest
    /// accepted packet and energy 0.
    pub fn tick(&mut self, tick: u64) -> Option<Sample> {
        let flags = self.last_flags;
        match &mut self.block {
            Block::Plain { hold: false, .. } => self.newest.take(),
            Block::Plain { hold: true, held } => {
                if let Some(s) = self.newest.take() {
                    *held = Some(s);
                }
                *held
            }
            Block::Csm(r) => Some(Sample {
                value: r.pull(tick),
                energy: 0.0,
                flags,
            }),
            Block::WaveIntegral(r) => Some(Sample {
                value: r.tick(),
                energy: 0.0,
                flags,
            }),
        }
    }

    /// The echo to put in this side's next packet to the peer at `now_us` (µs):
    /// the newest accepted index and how long ago it arrived (saturating at
    /// `u32::MAX` µs); `None` before the first accepted packet.
    pub fn echo(&self, now_us: u64) -> Option<Echo> {
        (self.last_index > 0).then(|| Echo {
            index: self.last_index,
            held_us: now_us
                .saturating_sub(self.last_arrival_us)
                .min(u32::MAX as u64) as u32,
        })
    }

    /// The echo carried by the newest accepted packet (the peer's view of our
    /// packets, for [`Echo::rtt_us`]).
    pub fn peer_echo(&self) -> Option<Echo> {
        self.peer_echo
    }

    /// Flags of the newest accepted packet (all clear before the first).
    pub fn last_flags(&self) -> Flags {
        self.last_flags
    }

    /// Index of the newest accepted packet (0 before the first).
    pub fn last_index(&self) -> u64 {
        self.last_index
    }

    /// What the receiver did with its datagrams so far.
    pub fn stats(&self) -> &ReceiveStats {
        &self.stats
    }

    /// The CSM receiver, for its report (CSM transmissions only).
    pub fn csm(&self) -> Option<&CsmReceiver<6>> {
        match &self.block {
            Block::Csm(r) => Some(r),
            _ => None,
        }
    }

    /// The wave-integral receiver and energy filter (wave-integral transmissions only).
    pub fn wave_integral(&self) -> Option<&WaveIntegralReceiver<6>> {
        match &self.block {
            Block::WaveIntegral(r) => Some(r),
            _ => None,
        }
    }

    fn unexpected(&mut self, kind: Kind) -> Received {
        self.stats.unexpected_kind += 1;
        Received::UnexpectedKind(kind)
    }

    /// Records `index` as received; whether it had been already (exact within
    /// [`DUPLICATE_WINDOW`] of the highest; older indices read as new, and are
    /// then refused as stale).
    fn mark_seen(&mut self, index: u64) -> bool {
        if index > self.highest {
            let shift = index - self.highest;
            self.seen = if shift >= DUPLICATE_WINDOW {
                0
            } else {
                self.seen << shift
            };
            self.seen |= 1;
            self.highest = index;
            return false;
        }
        let back = self.highest - index;
        if back >= DUPLICATE_WINDOW {
            return false;
        }
        let bit = 1u64 << back;
        let was = self.seen & bit != 0;
        self.seen |= bit;
        was
    }
}

fn core_flags(f: wire::Flags) -> Flags {
    Flags {
        clutch: f.clutch,
        button: f.button,
        estop: f.estop,
    }
}
