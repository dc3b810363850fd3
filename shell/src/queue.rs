//! The bounded lock-free queues between the loop thread and the async side.
//!
//! Each queue is an `rtrb` single-producer single-consumer ring, allocated once.
//! The loop thread owns one end of each; pushing into a full ring drops the item
//! and counts it ([`DropCounter`]), so the loop never blocks. Zenoh delivers
//! received samples on its own threads, possibly more than one: their side of the
//! receive ring sits behind a mutex that only those threads take ([`SharedProducer`]);
//! the loop thread's consumer end takes no lock.
//!
//! `rtrb` (mgeier/rtrb, MIT/Apache-2.0, released 2025, used by real-time audio
//! code) is chosen over writing our own ring: it is small, wait-free, and has no
//! dependencies.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

pub use rtrb::{Consumer, Producer, RingBuffer};

/// Bytes a datagram slot holds: more than any wire packet
/// (`teleop_net::wire::MAX_PACKET_LEN` = 144), so a longer payload is visibly
/// longer than any valid packet and refused as malformed by the endpoint.
pub const SLOT_BYTES: usize = 160;

/// One datagram in a queue slot (copied, no allocation).
#[derive(Clone, Copy)]
pub struct Datagram {
    /// Bytes used in [`Datagram::bytes`].
    pub len: u16,
    /// Arrival (received) or creation (sent) time, ns of the monotonic clock.
    pub at_ns: u64,
    /// The bytes; a payload longer than [`SLOT_BYTES`] keeps its first bytes.
    pub bytes: [u8; SLOT_BYTES],
}

impl Datagram {
    /// A slot holding `bytes` (cut at [`SLOT_BYTES`]).
    pub fn from_bytes(at_ns: u64, bytes: &[u8]) -> Self {
        let n = bytes.len().min(SLOT_BYTES);
        let mut d = Datagram {
            len: n as u16,
            at_ns,
            bytes: [0; SLOT_BYTES],
        };
        d.bytes[..n].copy_from_slice(&bytes[..n]);
        d
    }

    /// The bytes in use.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..self.len as usize]
    }
}

impl std::fmt::Debug for Datagram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Datagram")
            .field("len", &self.len)
            .field("at_ns", &self.at_ns)
            .finish()
    }
}

/// Counts items dropped because a queue was full.
#[derive(Debug, Default)]
pub struct DropCounter(AtomicU64);

impl DropCounter {
    /// One more drop.
    pub fn add(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }
    /// Drops so far.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Pushes `item`, or counts a drop if the ring is full. Never blocks.
#[inline]
pub fn push_or_drop<T>(p: &mut Producer<T>, item: T, drops: &DropCounter) -> bool {
    match p.push(item) {
        Ok(()) => true,
        Err(_) => {
            drops.add();
            false
        }
    }
}

/// A ring of `capacity` slots whose memory has been written once, so the loop
/// thread never takes a page fault on a slot it reaches for the first time (a
/// fresh allocation is mapped lazily: an 8192-slot snapshot ring is about a
/// thousand pages, one fault every few ticks during its first lap).
pub fn prefaulted<T: Copy>(capacity: usize, filler: T) -> (Producer<T>, Consumer<T>) {
    let (mut p, mut c) = RingBuffer::new(capacity);
    for _ in 0..2 {
        // Twice round: rtrb's slots are reached through its read/write indices,
        // so one lap of pushes and pops touches every slot.
        while p.push(filler).is_ok() {}
        while c.pop().is_ok() {}
    }
    (p, c)
}

/// The producer end of a ring fed from several threads (Zenoh's): a mutex that
/// only those threads take. The consumer end stays lock-free.
pub struct SharedProducer<T> {
    inner: Mutex<Producer<T>>,
    /// Items dropped because the ring was full.
    pub drops: DropCounter,
}

impl<T> SharedProducer<T> {
    /// Wraps a producer.
    pub fn new(p: Producer<T>) -> Self {
        SharedProducer {
            inner: Mutex::new(p),
            drops: DropCounter::default(),
        }
    }

    /// Pushes or counts a drop.
    pub fn push(&self, item: T) {
        match self.inner.lock() {
            Ok(mut p) => {
                push_or_drop(&mut p, item, &self.drops);
            }
            Err(_) => self.drops.add(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_ring_drops_and_counts_instead_of_blocking() {
        let (mut p, mut c) = RingBuffer::<u32>::new(4);
        let drops = DropCounter::default();
        for i in 0..10 {
            push_or_drop(&mut p, i, &drops);
        }
        assert_eq!(drops.get(), 6);
        let got: Vec<u32> = std::iter::from_fn(|| c.pop().ok()).collect();
        assert_eq!(got, vec![0, 1, 2, 3]);
    }

    #[test]
    fn a_prefaulted_ring_starts_empty_with_its_whole_capacity() {
        let (mut p, mut c) = prefaulted(16, 0u64);
        assert!(c.pop().is_err());
        for i in 0..16 {
            assert!(p.push(i).is_ok());
        }
        assert!(p.push(99).is_err());
        assert_eq!(c.pop().ok(), Some(0));
    }

    #[test]
    fn oversize_payload_keeps_its_prefix_and_stays_longer_than_any_packet() {
        let big = vec![7u8; 1000];
        let d = Datagram::from_bytes(5, &big);
        assert_eq!(d.as_slice().len(), SLOT_BYTES);
        const { assert!(SLOT_BYTES > teleop_net::wire::MAX_PACKET_LEN) };
        assert_eq!(d.at_ns, 5);
    }
}
