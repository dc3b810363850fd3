//! The link's storage: a rate limiter with a bounded byte queue (the bottleneck), and
//! the time-ordered queue of datagrams in flight over a fixed pool of slots.
//!
//! Everything is allocated at construction: `queue_capacity` slots of `max_datagram`
//! bytes, a binary heap and a free list of that capacity. Pushing into a full queue
//! fails (the caller counts a queue overflow) instead of growing it, so the steady
//! state never allocates.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use serde::Deserialize;

/// Bottleneck rate limit (netem's `rate`), applied before the propagation delay: a
/// datagram starts serializing when the link is free, takes `len / bytes_per_s`
/// seconds, then travels with its drawn delay.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct RateConfig {
    /// Link rate (bytes/s), finite and > 0.
    pub bytes_per_s: f64,
    /// Bottleneck queue size (bytes), ≥ `max_datagram`: a datagram arriving when the
    /// bytes still waiting to be serialized plus its own exceed this is tail-dropped.
    pub queue_bytes: u64,
}

/// Runtime state of a [`RateConfig`].
#[derive(Debug, Clone)]
pub(crate) struct RateLimiter {
    ns_per_byte: f64,
    bytes_per_ns: f64,
    queue_bytes: f64,
    /// When the link finishes serializing what it has accepted (ns).
    free_at_ns: u64,
}

impl RateLimiter {
    pub(crate) fn new(config: &RateConfig) -> Self {
        RateLimiter {
            ns_per_byte: 1e9 / config.bytes_per_s,
            bytes_per_ns: config.bytes_per_s / 1e9,
            queue_bytes: config.queue_bytes as f64,
            free_at_ns: 0,
        }
    }

    /// Admits a datagram of `len` bytes arriving at `now_ns`: `Some(departure)` (ns,
    /// when its last byte has left the bottleneck) or `None` when tail-dropped.
    pub(crate) fn admit(&mut self, now_ns: u64, len: usize) -> Option<u64> {
        let backlog = self.free_at_ns.saturating_sub(now_ns) as f64 * self.bytes_per_ns;
        if backlog + len as f64 > self.queue_bytes {
            return None;
        }
        let start = self.free_at_ns.max(now_ns);
        let serialization = super::delay::ns_f64_to_u64(len as f64 * self.ns_per_byte);
        self.free_at_ns = start.saturating_add(serialization);
        Some(self.free_at_ns)
    }
}

/// Bookkeeping of one occupied slot.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SlotMeta {
    /// Payload length (bytes).
    pub(crate) len: usize,
    /// Sequence number of the `send` call that produced this copy.
    pub(crate) seq: u64,
    /// Scheduled delivery − send time (ns).
    pub(crate) delay_ns: u64,
    /// A bit of this copy was flipped.
    pub(crate) corrupted: bool,
}

/// Bits of a heap key holding the slot index (`QUEUE_CAPACITY_LIMIT` = 2²⁰).
const SLOT_BITS: u32 = 20;

/// Datagrams in flight ordered by delivery time (ties: first pushed, first out).
///
/// A heap key is one `u128`: due time (ns) in the high 64 bits, then a 44-bit push
/// counter, then the 20-bit slot index, so a single integer comparison orders by
/// time and then by push order. (The push counter wraps after 2⁴⁴ ≈ 1.8·10¹³
/// datagrams, which would only perturb the order of datagrams due at the very same
/// nanosecond.)
#[derive(Debug, Clone)]
pub(crate) struct TimedQueue {
    heap: BinaryHeap<Reverse<u128>>,
    data: Box<[u8]>,
    meta: Box<[SlotMeta]>,
    free: Vec<u32>,
    max_datagram: usize,
    pushes: u64,
}

impl TimedQueue {
    /// A queue of `capacity` slots of `max_datagram` bytes (both ≥ 1, validated).
    pub(crate) fn new(capacity: usize, max_datagram: usize) -> Self {
        TimedQueue {
            heap: BinaryHeap::with_capacity(capacity),
            data: vec![0; capacity * max_datagram].into_boxed_slice(),
            meta: vec![SlotMeta::default(); capacity].into_boxed_slice(),
            free: (0..capacity as u32).rev().collect(),
            max_datagram,
            pushes: 0,
        }
    }

    /// Datagrams in flight.
    pub(crate) fn len(&self) -> usize {
        self.heap.len()
    }

    /// Stores a copy of `bytes` (≤ `max_datagram`) due at `due_ns`; returns the
    /// payload's storage for in-place impairment, or `None` when full.
    pub(crate) fn push(&mut self, due_ns: u64, meta: SlotMeta, bytes: &[u8]) -> Option<&mut [u8]> {
        let slot = self.free.pop()?;
        let start = slot as usize * self.max_datagram;
        let payload = &mut self.data[start..start + bytes.len()];
        payload.copy_from_slice(bytes);
        self.meta[slot as usize] = SlotMeta {
            len: bytes.len(),
            ..meta
        };
        let order = (self.pushes << SLOT_BITS) | u64::from(slot);
        self.heap
            .push(Reverse((u128::from(due_ns) << 64) | u128::from(order)));
        self.pushes = self.pushes.wrapping_add(1) & ((1 << (64 - SLOT_BITS)) - 1);
        Some(payload)
    }

    /// When the earliest datagram is due (ns).
    pub(crate) fn next_due(&self) -> Option<u64> {
        self.heap.peek().map(|Reverse(key)| (key >> 64) as u64)
    }

    /// Removes the earliest datagram if it is due at or before `now_ns`, copies its
    /// payload into `out` (truncated to `out.len()`) and returns its bookkeeping.
    pub(crate) fn pop_due(&mut self, now_ns: u64, out: &mut [u8]) -> Option<SlotMeta> {
        if self.next_due()? > now_ns {
            return None;
        }
        let Reverse(key) = self.heap.pop()?;
        let slot = (key as u64 & ((1 << SLOT_BITS) - 1)) as u32;
        let meta = self.meta[slot as usize];
        let start = slot as usize * self.max_datagram;
        let n = meta.len.min(out.len());
        out[..n].copy_from_slice(&self.data[start..start + n]);
        self.free.push(slot);
        Some(meta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queue_delivers_by_time_then_push_order_and_refuses_when_full() {
        let mut q = TimedQueue::new(3, 4);
        let m = SlotMeta::default();
        assert!(q.push(20, SlotMeta { seq: 0, ..m }, b"a").is_some());
        assert!(q.push(10, SlotMeta { seq: 1, ..m }, b"bb").is_some());
        assert!(q.push(10, SlotMeta { seq: 2, ..m }, b"ccc").is_some());
        assert!(q.push(5, m, b"d").is_none());
        let mut out = [0u8; 4];
        assert!(q.pop_due(9, &mut out).is_none());
        assert_eq!(q.next_due(), Some(10));
        let a = q.pop_due(30, &mut out).unwrap();
        assert_eq!((a.seq, a.len, &out[..2]), (1, 2, &b"bb"[..]));
        assert_eq!(q.pop_due(30, &mut out).unwrap().seq, 2);
        assert_eq!(q.pop_due(30, &mut out).unwrap().seq, 0);
        assert_eq!(q.len(), 0);
    }

    #[test]
    fn rate_limiter_serializes_back_to_back_and_tail_drops() {
        let mut r = RateLimiter::new(&RateConfig {
            bytes_per_s: 1000.0,
            queue_bytes: 250,
        });
        // 100 B at 1000 B/s = 100 ms each.
        assert_eq!(r.admit(0, 100), Some(100_000_000));
        assert_eq!(r.admit(0, 100), Some(200_000_000));
        // Backlog 200 B + 100 B > 250 B.
        assert_eq!(r.admit(0, 100), None);
        assert_eq!(r.admit(150_000_000, 100), Some(300_000_000));
    }
}
