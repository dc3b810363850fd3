//! The subtractor of figure 1.9, (1.12) and (1.13), with the rule of the passivity
//! notes §1: accept a packet only if its index is newer than the last accepted.

use crate::fixed::FixedSum;
use thiserror::Error;

/// Why a packet was dropped by the subtractor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum PacketRejected {
    /// The index is not newer than the last accepted one (a duplicate, or a
    /// reordered packet overtaken by a newer one): its information was delivered.
    #[error("stale packet: index {index} is not newer than the last accepted {last}")]
    Stale {
        /// Index of the dropped packet.
        index: u64,
        /// Index of the last accepted packet.
        last: u64,
    },
    /// The packet's energy sum decreased (wave integral only): an energy total
    /// never decreases, so the packet is corrupt or from another session.
    #[error("packet {index}: energy sum decreased on DOF {dof} by {decrease} counts")]
    EnergyDecreased {
        /// Index of the dropped packet.
        index: u64,
        /// The offending DOF.
        dof: usize,
        /// How much the sum decreased (counts of 2⁻³²).
        decrease: i64,
    },
}

/// One accepted increment: t̃ = k_new − k_last (1.13) and ũ = Σu(k_new) − Σu(k_last)
/// (1.12) per DOF, in counts of 2⁻³² (exact).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Increment<const N: usize> {
    /// t̃ in ticks (≥ 1).
    pub ticks: u64,
    /// ũ per DOF in counts of 2⁻³² (wave units × ticks).
    pub counts: [i64; N],
}

/// Remembers the last accepted index and sums; turns packets into increments.
#[derive(Debug, Clone)]
pub struct Subtractor<const N: usize> {
    last_index: u64,
    last_sums: [FixedSum; N],
    accepted: u64,
    stale: u64,
}

impl<const N: usize> Default for Subtractor<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Subtractor<N> {
    /// Starts from the sender's initial state: index 0, all sums 0.
    pub fn new() -> Self {
        Subtractor {
            last_index: 0,
            last_sums: [FixedSum::default(); N],
            accepted: 0,
            stale: 0,
        }
    }

    /// (1.12), (1.13) for a received packet; stale packets are counted and refused.
    pub fn on_packet(
        &mut self,
        index: u64,
        sums: &[FixedSum; N],
    ) -> Result<Increment<N>, PacketRejected> {
        if index <= self.last_index {
            self.stale += 1;
            return Err(PacketRejected::Stale {
                index,
                last: self.last_index,
            });
        }
        let mut counts = [0i64; N];
        for d in 0..N {
            counts[d] = sums[d].counts_since(self.last_sums[d]);
        }
        let ticks = index - self.last_index;
        self.last_index = index;
        self.last_sums = *sums;
        self.accepted += 1;
        Ok(Increment { ticks, counts })
    }

    /// Index of the last accepted packet (0 before any).
    pub fn last_index(&self) -> u64 {
        self.last_index
    }

    /// Sums of the last accepted packet.
    pub fn last_sums(&self) -> &[FixedSum; N] {
        &self.last_sums
    }

    /// Packets accepted.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// Packets dropped as stale or duplicate.
    pub fn stale(&self) -> u64 {
        self.stale
    }
}
