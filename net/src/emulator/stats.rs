//! Link statistics: counters by outcome and cause, and a preallocated log-linear
//! histogram of the one-way delay with quantile queries.

use std::time::Duration;

/// Datagrams dropped, by cause. Each dropped copy is counted once, under the first
/// cause that applied (order: oversize, blackout, trace, random/burst, queue overflow).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LossCounts {
    /// Bernoulli loss, or Gilbert–Elliott loss in the Good state.
    pub random: u64,
    /// Gilbert–Elliott loss in the Bad state.
    pub burst: u64,
    /// Sent inside a scheduled blackout window.
    pub blackout: u64,
    /// Lost by the replayed trace.
    pub trace: u64,
    /// Tail-dropped by the rate limiter's byte queue or because the in-flight queue
    /// (`queue_capacity` datagrams) was full.
    pub queue_overflow: u64,
    /// Longer than `max_datagram` bytes.
    pub oversize: u64,
}

impl LossCounts {
    /// Adds `o`'s counts.
    pub fn absorb(&mut self, o: &LossCounts) {
        self.random += o.random;
        self.burst += o.burst;
        self.blackout += o.blackout;
        self.trace += o.trace;
        self.queue_overflow += o.queue_overflow;
        self.oversize += o.oversize;
    }

    /// All losses.
    pub fn total(&self) -> u64 {
        self.random + self.burst + self.blackout + self.trace + self.queue_overflow + self.oversize
    }
}

/// What the link has done so far. Identity: `sent + duplicated = delivered +
/// lost.total() + in flight`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkStats {
    /// Calls to `send`.
    pub sent: u64,
    /// Datagrams handed out by `poll` (duplicates included).
    pub delivered: u64,
    /// Datagrams dropped, by cause.
    pub lost: LossCounts,
    /// Extra copies created by the duplication impairment.
    pub duplicated: u64,
    /// Delivered datagrams that were sent before one already delivered.
    pub reordered: u64,
    /// Copies that had a bit flipped.
    pub corrupted: u64,
    /// Deliveries cut short because the `poll` buffer was smaller than the datagram.
    pub truncated: u64,
    /// One-way delay (scheduled delivery − send time) of delivered datagrams.
    pub delay: DelayHistogram,
}

impl Default for LinkStats {
    fn default() -> Self {
        Self::new()
    }
}

impl LinkStats {
    /// All zero: a link that has carried nothing.
    pub fn new() -> Self {
        LinkStats {
            sent: 0,
            delivered: 0,
            lost: LossCounts::default(),
            duplicated: 0,
            reordered: 0,
            corrupted: 0,
            truncated: 0,
            delay: DelayHistogram::new(),
        }
    }

    /// Adds `o`'s counters and delays (two links' totals, or a link's over
    /// several emulators: the relay's expired clients).
    pub fn absorb(&mut self, o: &LinkStats) {
        self.sent += o.sent;
        self.delivered += o.delivered;
        self.lost.absorb(&o.lost);
        self.duplicated += o.duplicated;
        self.reordered += o.reordered;
        self.corrupted += o.corrupted;
        self.truncated += o.truncated;
        self.delay.absorb(&o.delay);
    }

    /// Fraction of sent datagrams lost (0 when nothing was sent).
    pub fn loss_rate(&self) -> f64 {
        if self.sent == 0 {
            0.0
        } else {
            self.lost.total() as f64 / self.sent as f64
        }
    }
}

/// Sub-buckets per power of two above the linear range.
const SUB_BUCKETS: u64 = 64;
/// Values below this (ns) have one bucket each.
const LINEAR: u64 = 2 * SUB_BUCKETS;
/// Bucket count covering all of `u64` ns.
const BUCKETS: usize = (LINEAR + (64 - 7) * SUB_BUCKETS) as usize;

/// Histogram of delays in ns with fixed log-linear buckets: exact below 128 ns, then
/// 64 buckets per power of two, so a quantile is within 0.8 % (relative) of the true
/// sample quantile. The bucket array (about 30 kB) is allocated once.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayHistogram {
    counts: Box<[u64]>,
    count: u64,
    sum_ns: u128,
    min_ns: u64,
    max_ns: u64,
}

impl DelayHistogram {
    /// An empty histogram.
    pub fn new() -> Self {
        DelayHistogram {
            counts: vec![0; BUCKETS].into_boxed_slice(),
            count: 0,
            sum_ns: 0,
            min_ns: u64::MAX,
            max_ns: 0,
        }
    }

    fn index(ns: u64) -> usize {
        if ns < LINEAR {
            return ns as usize;
        }
        let msb = 63 - u64::from(ns.leading_zeros()); // ≥ 7
        let shift = msb - 6;
        let top = ns >> shift; // in [64, 128)
        (LINEAR + (msb - 7) * SUB_BUCKETS + (top - SUB_BUCKETS)) as usize
    }

    /// Lower bound and width (ns) of bucket `i`.
    fn bucket(i: usize) -> (u64, u64) {
        let i = i as u64;
        if i < LINEAR {
            return (i, 1);
        }
        let octave = (i - LINEAR) / SUB_BUCKETS;
        let sub = (i - LINEAR) % SUB_BUCKETS;
        let shift = octave + 1;
        ((SUB_BUCKETS + sub) << shift, 1 << shift)
    }

    /// Adds one delay sample (ns).
    pub fn record(&mut self, ns: u64) {
        self.counts[Self::index(ns)] += 1;
        self.count += 1;
        self.sum_ns += u128::from(ns);
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
    }

    /// Adds `o`'s samples: the histogram of both sets.
    pub fn absorb(&mut self, o: &DelayHistogram) {
        for (c, oc) in self.counts.iter_mut().zip(o.counts.iter()) {
            *c += oc;
        }
        self.count += o.count;
        self.sum_ns += o.sum_ns;
        self.min_ns = self.min_ns.min(o.min_ns);
        self.max_ns = self.max_ns.max(o.max_ns);
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Exact mean delay, `None` when empty.
    pub fn mean(&self) -> Option<Duration> {
        (self.count > 0).then(|| duration_ns((self.sum_ns / u128::from(self.count)) as u64))
    }

    /// Exact smallest delay, `None` when empty.
    pub fn min(&self) -> Option<Duration> {
        (self.count > 0).then(|| duration_ns(self.min_ns))
    }

    /// Exact largest delay, `None` when empty.
    pub fn max(&self) -> Option<Duration> {
        (self.count > 0).then(|| duration_ns(self.max_ns))
    }

    /// The `q`-quantile (q in [0, 1]) of the recorded delays: the midpoint of the
    /// bucket holding the ⌈q·n⌉-th smallest sample, clamped to [min, max]. `None`
    /// when empty or `q` is not in [0, 1].
    pub fn quantile(&self, q: f64) -> Option<Duration> {
        if self.count == 0 || !(0.0..=1.0).contains(&q) {
            return None;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let (lo, width) = Self::bucket(i);
                let mid = lo + (width - 1) / 2;
                return Some(duration_ns(mid.clamp(self.min_ns, self.max_ns)));
            }
        }
        Some(duration_ns(self.max_ns))
    }
}

impl Default for DelayHistogram {
    fn default() -> Self {
        Self::new()
    }
}

fn duration_ns(ns: u64) -> Duration {
    Duration::from_nanos(ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_buckets_tile_u64_and_contain_their_values() {
        for ns in [
            0u64,
            1,
            127,
            128,
            129,
            255,
            256,
            1_000_000,
            123_456_789,
            u64::MAX,
        ] {
            let i = DelayHistogram::index(ns);
            assert!(i < BUCKETS, "{ns}");
            let (lo, w) = DelayHistogram::bucket(i);
            assert!(
                lo <= ns && ns - lo < w,
                "{ns} not in bucket {i} = [{lo}, +{w})"
            );
            assert!(w as f64 / lo.max(1) as f64 <= 1.0 / 64.0 || lo < LINEAR);
        }
    }

    #[test]
    fn absorbed_statistics_are_those_of_both_sets() {
        let (mut a, mut b, mut both) = (LinkStats::new(), LinkStats::new(), DelayHistogram::new());
        for v in 1..=1000u64 {
            let h = if v % 3 == 0 {
                &mut a.delay
            } else {
                &mut b.delay
            };
            h.record(v * 997);
            both.record(v * 997);
        }
        a.sent = 5;
        a.lost.burst = 2;
        b.sent = 7;
        b.lost.burst = 1;
        b.lost.oversize = 4;
        b.delivered = 3;
        a.absorb(&b);
        assert_eq!(
            (a.sent, a.delivered, a.lost.burst, a.lost.total()),
            (12, 3, 3, 7)
        );
        assert_eq!(a.delay, both);
        // An empty one changes nothing.
        let before = a.clone();
        a.absorb(&LinkStats::new());
        assert_eq!(a, before);
    }

    #[test]
    fn histogram_quantiles_are_within_bucket_precision() {
        let mut h = DelayHistogram::new();
        for v in 1..=100_000u64 {
            h.record(v * 1000);
        }
        for q in [0.01, 0.5, 0.9, 0.99] {
            let exact = q * 100_000_000.0;
            let got = h.quantile(q).unwrap().as_nanos() as f64;
            assert!(
                (got - exact).abs() / exact < 0.008,
                "q {q}: {got} vs {exact}"
            );
        }
        assert_eq!(h.min(), Some(Duration::from_micros(1)));
        assert_eq!(h.max(), Some(Duration::from_millis(100)));
        assert_eq!(h.quantile(1.5), None);
        assert_eq!(h.quantile(f64::NAN), None);
    }
}
